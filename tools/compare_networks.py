"""Two networks in the S&Reg planner, side by side: fallback legs and cost over the optimum.

python tools/compare_networks.py OLD.onnx NEW.onnx

Part 1: 4 maps of each new family (seeds 100-103, 6 goals 4 px clear of obstacles), the
default (refined) planner, seed 0. Part 2: the bundled scenarios, refined and raw, seeds
0-4. The optimum is the oracle's. Prints Markdown tables (docs/MODEL.md).
"""

from __future__ import annotations

import sys

import numpy as np

from sandreg.data.generate import free_points_with_clearance
from sandreg.maps.families import generate_map
from sandreg.maps.occupancy import OccupancyMap
from sandreg.models.runtime import OnnxPredictor
from sandreg.planners import get_planner
from sandreg.scenarios import load_scenario

FAMILIES = ("rooms_doors", "maze_widths", "office", "slam", "caves", "long_walls", "city")
SCENARIOS = ("simple", "complex", "complex-24", "paper-complex")


def _row(name: str, cells: list[tuple[int, int, list[float]]]) -> str:
    return f"| {name} | " + " | ".join(f"{f}/{n} | {np.median(c):.3f}" for f, n, c in cells) + " |"


def main(old: str, new: str) -> None:
    preds = {"old": OnnxPredictor(old), "new": OnnxPredictor(new)}
    print("| family | old fallback legs | old cost / opt | new fallback legs | new cost / opt |")
    print("|---|---|---|---|---|")
    total = {k: (0, 0, []) for k in preds}
    for fam in FAMILIES:
        cells = {k: (0, 0, list[float]()) for k in preds}
        for i in range(4):
            rng = np.random.default_rng(100 + i)
            occ = generate_map(fam, rng)
            goals = free_points_with_clearance(occ, 4, 6, rng)
            m = OccupancyMap(occ)
            opt = get_planner("oracle").plan(m, goals, rng=rng).cost
            for k, p in preds.items():
                r = get_planner("sreg", predictor=p).plan(m, goals, rng=np.random.default_rng(0))
                for acc in (cells, total):
                    f, n, c = acc[k]
                    acc[k] = (f + len(r.fallback_legs), n + len(r.leg_records), [*c, r.cost / opt])
        print(_row(fam, list(cells.values())), flush=True)
    print(_row("all", list(total.values())))
    print()
    cols = ["scenario", "variant", "old fallback legs", "old cost / opt", "new fallback legs"]
    print("| " + " | ".join([*cols, "new cost / opt"]) + " |")
    print("|---|---|---|---|---|---|")
    for name in SCENARIOS:
        sc = load_scenario(name)
        opt = get_planner("oracle").plan(sc.map, sc.goals, rng=np.random.default_rng(0)).cost
        for variant, options in (("refined", {}), ("raw", {"refine": False})):
            cells = []
            for p in preds.values():
                f, n, c = 0, 0, []
                for seed in range(5):
                    planner = get_planner("sreg", predictor=p, **options)
                    r = planner.plan(sc.map, sc.goals, rng=np.random.default_rng(seed))
                    f, n = f + len(r.fallback_legs), n + len(r.leg_records)
                    c.append(r.cost / opt)
                cells.append((f, n, c))
            print(_row(f"{name} | {variant}", cells), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
