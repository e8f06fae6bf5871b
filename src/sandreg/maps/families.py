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

Families like the maps people plan on. The default mix of ``sandreg data
generate`` and ``GeneratorConfig`` is all fourteen; ``PAPER_FAMILIES`` names the seven
above, on which the first shipped weights were trained:

| family | what it draws (sizes at 256 px) |
|---|---|
| ``maze_widths`` | a perfect maze (corridors 1-8 px, walls 1-3 px, a few loops) with 3-6
  chambers of 18-28 px where goals fit |
| ``rooms_doors`` | rooms 40-110 px, walls 1-3 px, one door of 1-4 px per wall segment |
| ``office`` | a corridor of 10-24 px with rooms on both sides, doors 2-4 px, desks |
| ``caves`` | a 42-48% random fill smoothed 4-6 times by a 4-5 cellular automaton |
| ``city`` | buildings on a street grid (streets 3-12 px), open squares, alleys of 1-3 px |
| ``slam`` | rooms with 1-2 px walls and 3-10 px doors, clutter, 0.2-1% speckle, and the space
  outside a ragged scanned outline as obstacle |
| ``long_walls`` | 1-3 full-length walls of 2-4 px, each with 1-2 gaps of 1-3 px |
"""

from __future__ import annotations

import itertools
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
    right, down = _perfect_maze(rng, n, n)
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


# --- families like the maps people plan on ----------------------------------------------------

PAPER_FAMILIES = ("blocks", "gaps", "gaps_and_blocks", "bugtrap", "multi_bugtrap", "narrow", "maze")
"""The seven original families (the first shipped weights' training mix)."""


def _perfect_maze(rng: np.random.Generator, n_rows: int, n_cols: int) -> tuple[NDArray, NDArray]:
    """Walls ``right[r, c]`` and ``down[r, c]`` of a perfect maze (randomised DFS)."""
    right = np.ones((n_rows, n_cols), dtype=bool)
    down = np.ones((n_rows, n_cols), dtype=bool)
    seen = np.zeros((n_rows, n_cols), dtype=bool)
    stack = [(int(rng.integers(n_rows)), int(rng.integers(n_cols)))]
    seen[stack[0]] = True
    while stack:
        r, c = stack[-1]
        nbrs = [
            (r + dr, c + dc)
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
            if 0 <= r + dr < n_rows and 0 <= c + dc < n_cols and not seen[r + dr, c + dc]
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
    return right, down


@register_family("maze_widths")
def maze_widths(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """A perfect maze with corridors 1-8 px wide and walls 1-3 px thick (a few loops), and
    3-6 chambers of 18-28 px where goals fit."""
    width = int(rng.integers(1, 9))
    wall = int(rng.integers(1, 4))
    pitch = width + wall
    n = max(2, (size - wall) // pitch)
    right, down = _perfect_maze(rng, n, n)
    for _ in range(int(rng.integers(0, 1 + n // 2))):
        r, c = (int(v) for v in rng.integers(0, n - 1, size=2))
        (right if rng.integers(2) else down)[r, c] = False
    occ = np.ones((size, size), dtype=bool)
    for r in range(n):
        for c in range(n):
            y, x = wall + r * pitch, wall + c * pitch
            occ[y : y + width, x : x + width] = False
            if c < n - 1 and not right[r, c]:
                occ[y : y + width, x + width : x + pitch] = False
            if r < n - 1 and not down[r, c]:
                occ[y + width : y + pitch, x : x + width] = False
    # 3-6 chambers (18-28 px) on the maze's corridors: room for goals at the ends of
    # corridors too narrow to hold one (carving only frees space, so all stays connected)
    for _ in range(int(rng.integers(3, 7))):
        side = _s(size, int(rng.integers(18, 29)))
        r, c = (int(v) for v in rng.integers(0, n, size=2))
        cy, cx = wall + r * pitch + width // 2, wall + c * pitch + width // 2
        y0, x0 = max(1, cy - side // 2), max(1, cx - side // 2)
        occ[y0 : min(size - 1, y0 + side), x0 : min(size - 1, x0 + side)] = False
    return occ


def _room_walls(
    occ: NDArray[np.bool_],
    rng: np.random.Generator,
    room: tuple[int, int],
    wall: int,
    door: tuple[int, int],
) -> None:
    """Walls on a jittered grid of rooms, one door per wall segment."""
    size = occ.shape[0]
    cuts: list[list[int]] = []
    for _axis in range(2):
        at = [0]
        while at[-1] < size - room[0]:
            at.append(at[-1] + int(rng.integers(room[0], room[1] + 1)))
        cuts.append([a for a in at[1:] if a < size - wall - 2])
    ys, xs = cuts
    for y in ys:
        occ[y : y + wall, :] = True
    for x in xs:
        occ[:, x : x + wall] = True
    # doors in the vertical walls, band by band; then the same on the transposed view for the
    # horizontal walls
    for grid, bands, walls in ((occ, ys, xs), (occ.T, xs, ys)):
        for a0, a1 in itertools.pairwise([0, *bands, size]):
            for x in walls:
                d = int(rng.integers(door[0], door[1] + 1))
                lo, hi = a0 + wall + 1, a1 - d - 1
                if hi > lo:
                    pos = int(rng.integers(lo, hi))
                    grid[pos : pos + d, x : x + wall] = False


@register_family("rooms_doors")
def rooms_doors(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """Rooms 40-110 px with walls 1-3 px and doors 1-4 px wide."""
    occ = np.zeros((size, size), dtype=bool)
    _room_walls(occ, rng, (_s(size, 40), _s(size, 110)), int(rng.integers(1, 4)), (1, 4))
    return occ


@register_family("office")
def office(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """An office floor: a corridor (10-24 px) with rooms on both sides, doors 2-4 px, desks."""
    occ = np.zeros((size, size), dtype=bool)
    wall = int(rng.integers(1, 3))
    corridor = _s(size, int(rng.integers(10, 25)))
    mid = size // 2 + int(rng.integers(-size // 8, size // 8 + 1))
    top, bottom = mid - corridor // 2, mid + corridor // 2
    occ[top - wall : top, :] = True
    occ[bottom : bottom + wall, :] = True
    for y0, y1, door_row in ((0, top - wall, top - wall), (bottom + wall, size, bottom)):
        x = 0
        while x < size:
            w = _s(size, int(rng.integers(30, 70)))
            x1 = min(size, x + w)
            occ[y0:y1, x1 : x1 + wall] = True
            d = int(rng.integers(2, 5))
            if x1 - x > d + 4:
                at = int(rng.integers(x + 2, x1 - d - 1))
                occ[door_row : door_row + wall, at : at + d] = False
            for _ in range(int(rng.integers(0, 3))):  # desks
                if y1 - y0 > 12 and x1 - x > 12:
                    r = int(rng.integers(y0 + 3, y1 - 8))
                    c = int(rng.integers(x + 3, x1 - 8))
                    occ[r : r + int(rng.integers(3, 7)), c : c + int(rng.integers(4, 9))] = True
            x = x1 + wall
    return occ


@register_family("caves")
def caves(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """Cave-like maps: a random fill (42-48%) smoothed by a 4-5 cellular automaton."""
    occ = rng.random((size, size)) < rng.uniform(0.42, 0.48)
    for _ in range(int(rng.integers(4, 7))):
        pad = np.pad(occ, 1, constant_values=True).astype(np.int8)
        walls = sum(
            pad[1 + dr : 1 + dr + size, 1 + dc : 1 + dc + size]
            for dr in (-1, 0, 1)
            for dc in (-1, 0, 1)
            if dr or dc
        )
        occ = np.where(occ, walls >= 4, walls >= 5)
    return np.asarray(occ, dtype=bool)


@register_family("city")
def city(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """City blocks: buildings on a street grid, streets 3-12 px wide, some blocks split."""
    occ = np.zeros((size, size), dtype=bool)
    lines: list[list[tuple[int, int]]] = []
    for _axis in range(2):
        at, cuts = 0, []
        while at < size:
            street = int(rng.integers(3, 13))
            block = _s(size, int(rng.integers(20, 60)))
            cuts.append((at + street, min(size, at + street + block)))
            at += street + block
        lines.append(cuts)
    for y0, y1 in lines[0]:
        for x0, x1 in lines[1]:
            if rng.random() < 0.1:
                continue  # a square
            occ[y0:y1, x0:x1] = True
            if rng.random() < 0.3 and x1 - x0 > 10:  # an alley through the block
                a = int(rng.integers(x0 + 3, x1 - 3))
                occ[y0:y1, a : a + int(rng.integers(1, 4))] = False
    return occ


@register_family("slam")
def slam(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """SLAM-like scans: rooms with 1-2 px walls and 3-10 px doors, clutter, 0.2-1% speckle,
    and unscanned space (outside a ragged outline) as obstacle."""
    occ = np.zeros((size, size), dtype=bool)
    _room_walls(occ, rng, (_s(size, 50), _s(size, 120)), int(rng.integers(1, 3)), (3, 10))
    for _ in range(int(rng.integers(5, 20))):
        _rect(occ, rng, 2, 8)
    occ |= rng.random((size, size)) < rng.uniform(0.002, 0.01)
    yy, xx = np.mgrid[:size, :size] / size - 0.5
    angle = np.arctan2(yy, xx)
    wobble = sum(rng.uniform(0, 0.04) * np.cos(k * angle + rng.uniform(0, 6.3)) for k in (3, 5, 7))
    occ |= np.hypot(yy, xx) > 0.45 + wobble
    return occ


@register_family("long_walls")
def long_walls(rng: np.random.Generator, size: int = 256) -> NDArray[np.bool_]:
    """1-3 long walls (2-4 px thick) across the map, each with 1-2 small gaps (1-3 px)."""
    occ = np.zeros((size, size), dtype=bool)
    _gapped_walls(occ, rng, walls=(1, 4), thick=(2, 5), n_gaps=(1, 3), gap=(1, 4))
    return occ
