"""Compile every numba kernel once, with the argument types that real runs use.

``pip install .`` runs this while it builds the package (see ``setup.py``), so the compiled
kernels ship in the package's ``__pycache__`` folders and the first ``sandreg`` command on
the same kind of CPU loads them instead of compiling (numba keys its cache on the source's
content hash and the CPU).  Elsewhere numba compiles on first use and caches, as usual.

    python -m sandreg._warmup
"""

from __future__ import annotations

import time

import numpy as np


def compile_kernels() -> float:
    """Run each kernel on a tiny problem; returns the seconds it took."""
    from sandreg.geometry.paths import shorten_path
    from sandreg.maps.occupancy import OccupancyMap
    from sandreg.planners import get_planner
    from sandreg.planners.rrt import RRT, Budget, RRTStar

    t0 = time.perf_counter()
    grid = np.zeros((24, 24), dtype=bool)
    grid[6:18, 10:13] = True
    occ = OccupancyMap(grid)  # read-only grid, as every real map
    goals = np.array([[3.5, 12.5], [20.5, 12.5], [12.5, 2.5]])
    rng = np.random.default_rng(0)
    occ.segment_free(goals[0], goals[1])
    occ.segments_free(goals[:2], goals[1:])
    occ.points_free(goals)
    for planner in (RRT(), RRTStar()):
        r = planner.plan(occ, goals[0], goals[1], rng=rng, budget=Budget(300))
        if r.success:
            shorten_path(occ.occupied, r.path)
    for name in ("oracle", "sff"):  # the exact tour solver: no LKH needed at build time
        get_planner(name, tour_method="exact").plan(occ, goals, rng=rng)
    from sandreg.geometry.regions import region_path

    region_path(grid, ~grid, goals[0], goals[1])  # the region lengths' A*, both heuristics
    from sandreg.geometry.regions import RegionPaths

    RegionPaths(grid).path(~grid, goals[0], goals[1], exact_heuristic=True)
    from sandreg.geometry.fields import geodesic_field

    geodesic_field(grid, goals[0])  # the distance fields' kernel
    from sandreg.geometry.regions import load_band_kernels

    load_band_kernels()  # the field bands' (sreg-field)
    _oracle_kernels(occ, goals)
    return time.perf_counter() - t0


def _oracle_kernels(occ: object, goals: np.ndarray) -> None:
    """The oracle's numba kernels in both of its modes (large maps run them, not the
    ahead-of-time ones): the whole graph and the A* in ellipses."""
    import os

    from sandreg.geometry import oracle

    saved = (oracle.FULL_GRAPH_CORNERS, oracle.GRAPH_SECONDS, oracle.ASTAR_SECONDS)
    force = os.environ.get("SANDREG_KERNELS")
    os.environ["SANDREG_KERNELS"] = "jit"
    try:
        grid = occ.occupied  # type: ignore[attr-defined]
        oracle.VisibilityGraph.build(grid).shortest_paths(goals)
        oracle.FULL_GRAPH_CORNERS, oracle.GRAPH_SECONDS, oracle.ASTAR_SECONDS = -1, -1.0, 1e9
        oracle.VisibilityGraph.build(grid).shortest_paths(goals)
    finally:
        oracle.FULL_GRAPH_CORNERS, oracle.GRAPH_SECONDS, oracle.ASTAR_SECONDS = saved
        if force is None:
            os.environ.pop("SANDREG_KERNELS", None)
        else:
            os.environ["SANDREG_KERNELS"] = force


if __name__ == "__main__":  # pragma: no cover - run by setup.py
    print(f"sandreg: compiled the numba kernels in {compile_kernels():.1f} s")
