"""Seeded generators of map families (256x256 by default), for training data and tests.

Each family is a function ``(rng, size) -> (H, W) bool`` registered under a name; the free
space it returns is one 4-connected component (pockets that walls cut off are filled), so
every two free points are mutually reachable.

| family | what it draws (sizes at 256 px) |
|---|---|
| ``blocks`` | 6-22 axis-aligned rectangles, sides 8-56 px |
| ``gaps`` | 1-3 full-length walls (5-9 px thick), each with 1-3 gaps of 10-30 px |
| ``gaps_and_blocks`` | ``gaps`` plus 4-12 rectangles that never close a gap |
| ``bugtrap`` | one U-shaped trap (sides 60-150 px, 5-8 px thick, open on one side), 0-6 blocks |
| ``multi_bugtrap`` | 2-4 smaller traps (40-100 px) and 0-4 blocks |
| ``narrow`` | 2-4 thick walls (10-24 px) with 1-2 narrow passages (4-8 px) each |
| ``maze`` | a perfect maze on a grid of 5-8 cells a side, walls 4-8 px, 0-6 extra openings |
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from sandreg.registry import Registry

Family = Callable[[np.random.Generator, int], NDArray[np.bool_]]
FAMILIES: Registry[Family] = Registry("map family", sort=False)
register_family = FAMILIES.register
list_families = FAMILIES.names
get_family = FAMILIES.get


def generate_map(name: str, rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """Draw one map of family ``name``; the free space is a single 4-connected component."""
    occ = get_family(name)(rng, size)
    return keep_largest_component(occ)


def keep_largest_component(occ: NDArray[np.bool_]) -> NDArray[np.bool_]:
    from scipy import ndimage

    labels, n = ndimage.label(~occ)
    if n <= 1:
        return occ
    sizes = np.bincount(labels.ravel())[1:]
    return occ | (labels != 1 + int(np.argmax(sizes)))


def _s(size: int, v: float) -> int:
    """Scale a length given for 256 px maps to ``size``."""
    return max(1, round(v * size / 256))


def _rect(occ: NDArray[np.bool_], rng: np.random.Generator, lo: int, hi: int) -> None:
    size = occ.shape[0]
    h, w = (int(v) for v in rng.integers(_s(size, lo), _s(size, hi) + 1, size=2))
    r, c = (int(v) for v in rng.integers(0, size - min(h, w), size=2))
    occ[r : r + h, c : c + w] = True


def _wall_with_gaps(
    occ: NDArray[np.bool_],
    rng: np.random.Generator,
    thick: int,
    n_gaps: int,
    gap_lo: int,
    gap_hi: int,
) -> NDArray[np.bool_]:
    """Add a full-length wall; returns the mask of its gaps."""
    size = occ.shape[0]
    pos = int(rng.integers(size // 8, size - size // 8 - thick))
    vertical = bool(rng.integers(2))
    line = np.ones(size, dtype=bool)
    for _ in range(n_gaps):
        g = int(rng.integers(gap_lo, gap_hi + 1))
        a = int(rng.integers(0, size - g))
        line[a : a + g] = False
    gaps = np.zeros_like(occ)
    if vertical:
        occ[:, pos : pos + thick] |= line[:, None]
        gaps[:, pos : pos + thick] = ~line[:, None]
    else:
        occ[pos : pos + thick, :] |= line[None, :]
        gaps[pos : pos + thick, :] = ~line[None, :]
    return gaps


def _gapped_walls(
    occ: NDArray[np.bool_],
    rng: np.random.Generator,
    *,
    walls: tuple[int, int],
    thick: tuple[int, int],
    n_gaps: tuple[int, int],
    gap: tuple[int, int],
) -> NDArray[np.bool_]:
    """Add ``rng.integers(*walls)`` gapped walls; ranges are given for 256 px maps.

    Returns the mask of all gaps.
    """
    size = occ.shape[0]
    gap_mask = np.zeros_like(occ)
    for _ in range(int(rng.integers(*walls))):
        t = _s(size, int(rng.integers(*thick)))
        k = int(rng.integers(*n_gaps))
        gap_mask |= _wall_with_gaps(occ, rng, t, k, _s(size, gap[0]), _s(size, gap[1]))
    return gap_mask


@register_family("blocks")
def blocks(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    occ = np.zeros((size, size), dtype=bool)
    for _ in range(int(rng.integers(6, 23))):
        _rect(occ, rng, 8, 56)
    return occ


@register_family("gaps")
def gaps(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    occ = np.zeros((size, size), dtype=bool)
    _gapped_walls(occ, rng, walls=(1, 4), thick=(5, 10), n_gaps=(1, 4), gap=(10, 30))
    return occ


@register_family("gaps_and_blocks")
def gaps_and_blocks(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    from scipy import ndimage

    occ = np.zeros((size, size), dtype=bool)
    gap_mask = _gapped_walls(occ, rng, walls=(1, 3), thick=(5, 10), n_gaps=(1, 4), gap=(10, 30))
    keep_clear = ndimage.binary_dilation(gap_mask, iterations=_s(size, 6))
    for _ in range(int(rng.integers(4, 13))):
        trial = occ.copy()
        _rect(trial, rng, 8, 40)
        if not np.any(trial & keep_clear & ~occ):
            occ = trial
    return occ


def _bugtrap(occ: NDArray[np.bool_], rng: np.random.Generator, lo: int, hi: int) -> None:
    size = occ.shape[0]
    h, w = (int(v) for v in rng.integers(_s(size, lo), _s(size, hi) + 1, size=2))
    t = _s(size, int(rng.integers(5, 9)))
    r = int(rng.integers(0, max(1, size - h)))
    c = int(rng.integers(0, max(1, size - w)))
    trap = np.zeros((h, w), dtype=bool)
    trap[:t, :] = trap[-t:, :] = True
    trap[:, :t] = trap[:, -t:] = True
    side = int(rng.integers(4))  # open one side, leaving short lips
    lip = max(t, min(h, w) // 4)
    if side == 0:
        trap[:t, lip:-lip] = False
    elif side == 1:
        trap[-t:, lip:-lip] = False
    elif side == 2:
        trap[lip:-lip, :t] = False
    else:
        trap[lip:-lip, -t:] = False
    region = occ[r : r + h, c : c + w]
    region |= trap[: region.shape[0], : region.shape[1]]


@register_family("bugtrap")
def bugtrap(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    occ = np.zeros((size, size), dtype=bool)
    _bugtrap(occ, rng, 60, 150)
    for _ in range(int(rng.integers(0, 7))):
        _rect(occ, rng, 8, 36)
    return occ


@register_family("multi_bugtrap")
def multi_bugtrap(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    occ = np.zeros((size, size), dtype=bool)
    for _ in range(int(rng.integers(2, 5))):
        _bugtrap(occ, rng, 40, 100)
    for _ in range(int(rng.integers(0, 5))):
        _rect(occ, rng, 8, 30)
    return occ


@register_family("narrow")
def narrow(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    occ = np.zeros((size, size), dtype=bool)
    _gapped_walls(occ, rng, walls=(2, 5), thick=(10, 25), n_gaps=(1, 3), gap=(4, 8))
    return occ


@register_family("maze")
def maze(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    n = int(rng.integers(5, 9))
    cell = size / n
    t = _s(size, int(rng.integers(4, 9)))
    # walls between cells: right[r, c] (between (r, c) and (r, c+1)), down[r, c]
    right = np.ones((n, n), dtype=bool)
    down = np.ones((n, n), dtype=bool)
    seen = np.zeros((n, n), dtype=bool)
    stack = [(int(rng.integers(n)), int(rng.integers(n)))]
    seen[stack[0]] = True
    while stack:  # randomized depth-first search: a perfect maze
        r, c = stack[-1]
        nbrs = [
            (r + dr, c + dc)
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
            if 0 <= r + dr < n and 0 <= c + dc < n and not seen[r + dr, c + dc]
        ]
        if not nbrs:
            stack.pop()
            continue
        nr, nc = nbrs[int(rng.integers(len(nbrs)))]
        if nr == r:
            right[r, min(c, nc)] = False
        else:
            down[min(r, nr), c] = False
        seen[nr, nc] = True
        stack.append((nr, nc))
    for _ in range(int(rng.integers(0, 7))):  # a few loops
        r, c = (int(v) for v in rng.integers(0, n - 1, size=2))
        (right if rng.integers(2) else down)[r, c] = False
    occ = np.zeros((size, size), dtype=bool)
    edges = np.round(np.arange(n + 1) * cell).astype(int)
    for r in range(n):
        for c in range(n):
            y0, y1, x0, x1 = edges[r], edges[r + 1], edges[c], edges[c + 1]
            if c < n - 1 and right[r, c]:
                occ[y0 : y1 + t // 2, x1 - t // 2 : x1 - t // 2 + t] = True
            if r < n - 1 and down[r, c]:
                occ[y1 - t // 2 : y1 - t // 2 + t, x0 : x1 + t // 2] = True
    return occ
