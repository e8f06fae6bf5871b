"""Regenerate the bundled scenarios in src/sandreg/scenarios/data (deterministic).

python tools/make_scenarios.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

OUT = Path(__file__).resolve().parents[1] / "src" / "sandreg" / "scenarios" / "data"
N = 256


def simple_map() -> np.ndarray:
    occ = np.zeros((N, N), dtype=bool)
    for r0, r1, c0, c1 in [
        (40, 110, 60, 100),
        (150, 200, 40, 120),
        (60, 120, 150, 210),
        (170, 230, 170, 200),
    ]:
        occ[r0:r1, c0:c1] = True
    return occ


def complex_map() -> np.ndarray:
    rng = np.random.default_rng(2023)
    occ = np.zeros((N, N), dtype=bool)
    walls = (84, 170)
    # two vertical and two horizontal walls cut the map into nine rooms; every stretch of
    # wall between two rooms gets one narrow gap (5-7 px), so the rooms form a grid graph
    for w in walls:
        occ[:, w : w + 6] = True
        occ[w : w + 6, :] = True
    stretches = [(0, walls[0]), (walls[0] + 6, walls[1]), (walls[1] + 6, N)]
    for w in walls:
        for a, b in stretches:
            g = int(rng.integers(a + 8, b - 14))
            width = int(rng.integers(5, 8))
            occ[g : g + width, w : w + 6] = False  # gap in the vertical wall
            g = int(rng.integers(a + 8, b - 14))
            occ[w : w + 6, g : g + width] = False  # gap in the horizontal wall
    # dense blocks, kept clear of the gaps
    for _ in range(70):
        h, w = int(rng.integers(5, 20)), int(rng.integers(5, 20))
        r, c = int(rng.integers(0, N - h)), int(rng.integers(0, N - w))
        trial = occ.copy()
        trial[r : r + h, c : c + w] = True
        _, n = ndimage.label(~trial)
        if n == 1:  # never cut the free space apart
            occ = trial
    return occ


def paper_complex_map() -> np.ndarray:
    """The complex map's layout (nine rooms, one gap per wall stretch, dense blocks) with gaps
    of 12-16 px: wide enough for the paper's baselines (8 px RRT* steps) to cross them
    within 2000 samples, as the paper's baselines do in its complex scenario."""
    rng = np.random.default_rng(2024)
    occ = np.zeros((N, N), dtype=bool)
    walls = (84, 170)
    for w in walls:
        occ[:, w : w + 6] = True
        occ[w : w + 6, :] = True
    stretches = [(0, walls[0]), (walls[0] + 6, walls[1]), (walls[1] + 6, N)]
    for w in walls:
        for a, b in stretches:
            width = int(rng.integers(12, 17))
            g = int(rng.integers(a + 8, b - width - 8))
            occ[g : g + width, w : w + 6] = False
            g = int(rng.integers(a + 8, b - width - 8))
            occ[w : w + 6, g : g + width] = False
    for _ in range(45):
        h, w = int(rng.integers(5, 18)), int(rng.integers(5, 18))
        r, c = int(rng.integers(0, N - h)), int(rng.integers(0, N - w))
        trial = occ.copy()
        trial[r : r + h, c : c + w] = True
        _, n = ndimage.label(~trial)
        if n == 1:
            occ = trial
    return occ


def pick_goals(
    occ: np.ndarray, m: int, seed: int, clearance: float = 5.0, spacing: float = 28.0
) -> list[list[float]]:
    rng = np.random.default_rng(seed)
    dist = ndimage.distance_transform_edt(~np.pad(occ, 1, constant_values=True))[1:-1, 1:-1]
    rows, cols = np.nonzero(dist > clearance)
    goals: list[list[float]] = []
    for k in rng.permutation(len(rows)):
        p = np.array([cols[k] + 0.5, rows[k] + 0.5])
        if all(np.hypot(*(p - np.array(g))) >= spacing for g in goals):
            goals.append(p.tolist())
        if len(goals) == m:
            return goals
    raise RuntimeError("could not place goals")


def save(name: str, occ: np.ndarray, image: str, goals: list[list[float]], desc: str) -> None:
    Image.fromarray(np.where(occ, 0, 255).astype(np.uint8)).save(OUT / image)
    doc = {"name": name, "description": desc, "map": image, "goals": goals}
    (OUT / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    s = simple_map()
    save(
        "simple",
        s,
        "simple.png",
        pick_goals(s, 5, 1, spacing=60),
        "256x256, four rectangular blocks, 5 goals (paper Fig. 8, simple scenario)",
    )
    c = complex_map()
    save(
        "complex",
        c,
        "complex.png",
        pick_goals(c, 12, 2, spacing=40),
        "256x256, walls with narrow gaps and dense blocks, 12 goals (paper Fig. 8, complex)",
    )
    save(
        "complex-24",
        c,
        "complex.png",
        pick_goals(c, 24, 3, spacing=28),
        "the complex map with 24 goals (paper Sec. IV-C)",
    )
    pc = paper_complex_map()
    goals24 = pick_goals(pc, 24, 5, spacing=30)
    save(
        "paper-complex",
        pc,
        "paper-complex.png",
        goals24[:12],
        "256x256, nine rooms joined by 12-16 px gaps, dense blocks, 12 goals "
        "(modelled on paper Fig. 8, complex; the baselines can cross its gaps)",
    )
    save(
        "paper-complex-24",
        pc,
        "paper-complex.png",
        goals24,
        "the paper-complex map with 24 goals; its first N are the goal sweep's (paper Fig. 12)",
    )


if __name__ == "__main__":
    main()
