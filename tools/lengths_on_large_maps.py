"""Region lengths against the regression head on maps larger than the network's input.

    python tools/lengths_on_large_maps.py

For each family and size: a generated map, 8 random free goals (seed 0), every pair the map
joins; the shipped network's lengths (``lengths="region"`` and ``"regression"``) against the
exact oracle's. Prints median / p90 / worst relative error and the region lengths' time.
"""

from __future__ import annotations

import time

import numpy as np

from sandreg.geometry.oracle import shortest_paths
from sandreg.maps.families import generate_map
from sandreg.maps.occupancy import OccupancyMap
from sandreg.models.runtime import OnnxPredictor

CASES = (("maze_widths", 512), ("rooms_doors", 450), ("office", 500), ("caves", 400), ("slam", 384))


def main() -> None:
    rng = np.random.default_rng(0)
    region, regression = OnnxPredictor(), OnnxPredictor(lengths="regression")
    for family, size in CASES:
        occ = generate_map(family, rng, size)
        free = np.argwhere(~occ)
        goals = free[rng.choice(len(free), 8, replace=False)][:, ::-1] + 0.5
        exact_all = shortest_paths(occ, goals).lengths
        ia, ib = np.triu_indices(len(goals), 1)
        joined = np.isfinite(exact_all[ia, ib])
        pairs = np.stack([goals[ia], goals[ib]], axis=1)[joined]
        exact = exact_all[ia, ib][joined]
        region.predict_pairs(OccupancyMap(occ), pairs[:2])  # warm up
        t0 = time.perf_counter()
        a = region.predict_pairs(OccupancyMap(occ), pairs)
        wall = time.perf_counter() - t0
        b = regression.predict_pairs(OccupancyMap(occ), pairs)
        ra, rb = a.lengths / exact - 1, np.abs(b.lengths / exact - 1)
        print(
            f"{family:12s} {size}: region median {np.median(ra):.2%} p90 "
            f"{np.percentile(ra, 90):.2%} worst {ra.max():+.1%} | regression median "
            f"{np.median(rb):.1%} p90 {np.percentile(rb, 90):.1%} | {wall:.2f} s, region "
            f"lengths {1e3 * a.timings['lengths'] / len(pairs):.1f} ms a pair"
        )


if __name__ == "__main__":
    main()
