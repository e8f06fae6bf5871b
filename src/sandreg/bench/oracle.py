"""``sandreg bench oracle``: the exact oracle on large, cluttered maps, beside its peers.

Maps (generated from a seed; none is vendored): a SLAM-like building scan, a random-obstacle
grid in the style of the MovingAI ``random512`` maps, a speckled building scan, a large
floor of rooms and an open field.  On each, 12 goals in the largest free component; every
method answers all 66 pair distances:

* ``oracle``: sandreg's exact oracle (in process: map to distances, then the whole
  ``plan_tour``, then the whole ``sandreg plan`` process);
* ``grid-8`` / ``grid-16``: Dijkstra over pixel centres with 8 or 16 neighbours (a move is
  allowed when every pixel its segment enters is free), as a user would write it with SciPy;
* ``scikit-fmm``: the fast marching travel distance from each goal (when installed);
* ``extremitypathfinder``: the visibility-graph library on the free space as polygons (when
  installed, and only where the polygon conversion is small enough to be worth trying).

Errors are relative to the exact lengths; times are wall seconds, medians of ``repeats``.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg._cpu import usable_cpus

Grid = NDArray[np.bool_]


def _rooms(rng: np.random.Generator, h: int, w: int, room: tuple[int, int], wall: int) -> Grid:
    """A floor of rooms: walls on a jittered grid, one door (6-16 px) per wall segment."""
    occ = np.zeros((h, w), bool)
    occ[:wall], occ[-wall:], occ[:, :wall], occ[:, -wall:] = True, True, True, True
    ys = [0]
    while ys[-1] < h - room[0]:
        ys.append(ys[-1] + int(rng.integers(*room)))
    xs = [0]
    while xs[-1] < w - room[0]:
        xs.append(xs[-1] + int(rng.integers(*room)))
    for y in ys[1:-1]:
        occ[y : y + wall, :] = True
    for x in xs[1:-1]:
        occ[:, x : x + wall] = True
    for y0, y1 in itertools.pairwise(ys):
        for x in xs[1:-1]:
            d = int(rng.integers(6, 17))
            if y1 - y0 > d + 4:
                at = int(rng.integers(y0 + 2 + wall, y1 - d - 1))
                occ[at : at + d, x : x + wall] = False
    for x0, x1 in itertools.pairwise(xs):
        for y in ys[1:-1]:
            d = int(rng.integers(6, 17))
            if x1 - x0 > d + 4:
                at = int(rng.integers(x0 + 2 + wall, x1 - d - 1))
                occ[y : y + wall, at : at + d] = False
    return occ


def _furniture(rng: np.random.Generator, occ: Grid, n: int, size: tuple[int, int]) -> None:
    h, w = occ.shape
    for _ in range(n):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        occ[r : r + int(rng.integers(*size)), c : c + int(rng.integers(*size))] = True


def _speckle(rng: np.random.Generator, occ: Grid, density: float) -> None:
    occ |= rng.random(occ.shape) < density


def slam_608(rng: np.random.Generator) -> Grid:
    """608x566 building scan: rooms, furniture, 0.55% speckle, a ragged scanned outline."""
    occ = _rooms(rng, 566, 608, (70, 160), 2)
    _furniture(rng, occ, 60, (3, 14))
    _speckle(rng, occ, 0.0055)
    yy, xx = np.mgrid[:566, :608]
    ragged = (xx - 304) ** 2 / 300**2 + (yy - 283) ** 2 / 280**2 > 1 + 0.05 * rng.random((566, 608))
    return occ | ragged


def random_512(rng: np.random.Generator) -> Grid:
    """512x512 random obstacles at 45% (like MovingAI's random512 maps)."""
    return rng.random((512, 512)) < 0.45


def speckle_1024(rng: np.random.Generator) -> Grid:
    """1024x1024 scan of a floor of rooms with 0.65% speckle noise."""
    occ = _rooms(rng, 1024, 1024, (120, 300), 3)
    _furniture(rng, occ, 80, (4, 20))
    _speckle(rng, occ, 0.0065)
    return occ


def rooms_2000(rng: np.random.Generator) -> Grid:
    """2000x2000 floor of rooms with furniture (a large building map)."""
    occ = _rooms(rng, 2000, 2000, (150, 400), 3)
    _furniture(rng, occ, 2600, (4, 30))
    return occ


def speckle_open_1024(rng: np.random.Generator) -> Grid:
    """1024x1024 open field with 0.65% speckle noise: long sight lines, almost no detours."""
    return rng.random((1024, 1024)) < 0.0065


def complex_scenario(rng: np.random.Generator) -> Grid:
    """The bundled ``complex`` scenario (small enough for a polygon library)."""
    from sandreg.scenarios import load_scenario

    del rng
    return np.asarray(load_scenario("complex").map.occupied)


def open_2000(rng: np.random.Generator) -> Grid:
    """2000x2000 open field with 300 blocks (long sight lines)."""
    occ = np.zeros((2000, 2000), bool)
    _furniture(rng, occ, 300, (5, 60))
    return occ


MAPS: dict[str, Callable[[np.random.Generator], Grid]] = {
    "complex": complex_scenario,
    "slam-608": slam_608,
    "random-512": random_512,
    "speckle-1024": speckle_1024,
    "speckle-open-1024": speckle_open_1024,
    "rooms-2000": rooms_2000,
    "open-2000": open_2000,
}


def make_map(name: str, seed: int = 0) -> Grid:
    return MAPS[name](np.random.default_rng(seed))


def pick_goals(occ: Grid, m: int, seed: int) -> NDArray[np.float64]:
    """``m`` pixel centres in the largest free component."""
    from sandreg import _native

    label = _native.free_components(np.ascontiguousarray(occ, dtype=np.bool_))
    counts = np.bincount(label[label >= 0])
    cells = np.argwhere(label == int(np.argmax(counts)))
    rng = np.random.default_rng(seed)
    pick = cells[rng.choice(len(cells), m, replace=False)]
    return np.asarray(pick[:, ::-1] + 0.5, dtype=np.float64)


# --- peers -------------------------------------------------------------------------------


def _grid_moves(n: int) -> list[tuple[int, int]]:
    moves = [(0, 1), (1, 0), (1, 1), (1, -1)]
    if n == 16:
        moves += [(1, 2), (2, 1), (2, -1), (1, -2)]
    return moves


def _move_free(occ: Grid, dr: int, dc: int) -> NDArray[np.bool_]:
    """Which pixels may move by (dr, dc): every pixel the centre-to-centre segment enters."""
    from sandreg.geometry.segments import segment_free

    h, w = occ.shape
    free = ~occ
    ok = np.zeros((h, w), bool)
    r0, r1 = max(0, -dr), min(h, h - dr)
    c0, c1 = max(0, -dc), min(w, w - dc)
    ok[r0:r1, c0:c1] = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
    if abs(dr) == 1 and abs(dc) == 1:
        # a diagonal step passes the corner between four pixels: blocked at a pinch point
        # (both other pixels occupied), which the one-pixel stencils below cannot see
        side_a = np.ones((h, w), bool)
        side_b = np.ones((h, w), bool)
        side_a[r0:r1, c0:c1] = occ[r0 + dr : r1 + dr, c0:c1]
        side_b[r0:r1, c0:c1] = occ[r0:r1, c0 + dc : c1 + dc]
        ok &= ~(side_a & side_b)
    # the pixels the segment passes through, from the exact checker on a small stencil
    pad = 3
    for rr in range(-pad, pad + 1):
        for cc in range(-pad, pad + 1):
            stencil = np.zeros((2 * pad + 1, 2 * pad + 1), bool)
            stencil[pad + rr, pad + cc] = True
            a = (pad + 0.5, pad + 0.5)
            b = (pad + dc + 0.5, pad + dr + 0.5)
            if (rr, cc) in ((0, 0), (dr, dc)) or segment_free(stencil, a, b):
                continue
            rs0, rs1 = max(0, -rr), min(h, h - rr)
            cs0, cs1 = max(0, -cc), min(w, w - cc)
            blocked = np.zeros((h, w), bool)
            blocked[rs0:rs1, cs0:cs1] = occ[rs0 + rr : rs1 + rr, cs0 + cc : cs1 + cc]
            ok &= ~blocked
    return ok


def grid_dijkstra(occ: Grid, goals: NDArray[np.float64], neighbours: int) -> NDArray[np.float64]:
    """The peer's pair distances: SciPy's Dijkstra over pixel centres with 8 or 16
    neighbours, by the peer's own move rule (:func:`_move_free`: the exact checker's, which
    lets a diagonal step touch an occupied pixel's corner, unlike the planners' grid rule
    in :mod:`sandreg.geometry.grid`), on that module's sparse graph."""
    from scipy.sparse.csgraph import dijkstra

    from sandreg.geometry.grid import Move, sparse_graph

    h, w = occ.shape
    steps = [
        Move(dr, dc, float(np.hypot(dr, dc)), _move_free(occ, dr, dc))
        for dr, dc in _grid_moves(neighbours)
    ]
    g = sparse_graph((h, w), steps)
    cells = goals[:, 1].astype(int) * w + goals[:, 0].astype(int)
    dist = dijkstra(g, directed=False, indices=cells)
    return np.asarray(dist[:, cells], dtype=np.float64)


def fmm_distances(occ: Grid, goals: NDArray[np.float64]) -> NDArray[np.float64] | None:
    try:
        import skfmm
    except ImportError:
        return None
    m = len(goals)
    out = np.zeros((m, m))
    rows, cols = goals[:, 1].astype(int), goals[:, 0].astype(int)
    for a in range(m):
        phi = np.ones(occ.shape)
        phi[rows[a], cols[a]] = -1
        d = skfmm.distance(np.ma.MaskedArray(phi, occ))
        # the zero contour sits half a pixel from the goal centre: add it back
        out[a] = np.asarray(d.filled(np.inf))[rows, cols] + 0.5
        out[a, a] = 0.0
    return out


def extremity_distances(
    occ: Grid, goals: NDArray[np.float64], max_vertices: int
) -> tuple[NDArray[np.float64] | None, str]:
    try:
        import shapely
        from extremitypathfinder import PolygonEnvironment
        from shapely.geometry import box
        from shapely.ops import unary_union
    except ImportError:
        return None, "not installed"
    h, w = occ.shape
    rows, cols = np.nonzero(occ)
    obstacles = unary_union([box(c, r, c + 1, r + 1) for r, c in zip(rows, cols, strict=True)])
    free = box(0, 0, w, h).difference(obstacles)
    parts = list(getattr(free, "geoms", [free]))
    from shapely.geometry import Point

    home = [p for p in parts if p.covers(Point(*goals[0]))]
    if not home:
        return None, "goal outside the polygons"
    poly = shapely.geometry.polygon.orient(home[0], 1.0)
    n_vertices = len(poly.exterior.coords) + sum(len(r.coords) for r in poly.interiors)
    if n_vertices > max_vertices:
        return None, f"not run: {n_vertices:,} polygon vertices (> {max_vertices:,})"
    env = PolygonEnvironment()
    try:
        env.store(
            list(poly.exterior.coords)[:-1],
            [list(r.coords)[:-1] for r in poly.interiors],
            validate=False,
        )
        m = len(goals)
        out = np.zeros((m, m))
        for a, b in itertools.combinations(range(m), 2):
            _, length = env.find_shortest_path(tuple(goals[a]), tuple(goals[b]))
            out[a, b] = out[b, a] = np.inf if length is None else length
    except Exception as exc:
        return None, f"failed: {type(exc).__name__}: {str(exc)[:80]}"
    return out, ""


# --- the benchmark -----------------------------------------------------------------------


def _errors(est: NDArray[np.float64], exact: NDArray[np.float64]) -> dict[str, float | None]:
    iu = np.triu_indices(len(exact), 1)
    e, x = est[iu], exact[iu]
    ok = np.isfinite(x) & (x > 0)
    rel = (e[ok] - x[ok]) / x[ok]
    finite = np.isfinite(rel)
    return {
        "median_rel_error": float(np.median(rel[finite])) if finite.any() else None,
        "max_rel_error": float(np.max(rel[finite])) if finite.any() else None,
        "min_rel_error": float(np.min(rel[finite])) if finite.any() else None,
        "missing": int((~finite).sum()),
    }


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[Any, float]:
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def _process(path: Path, goals: NDArray[np.float64]) -> dict[str, float]:
    """Wall and CPU seconds of a whole ``sandreg plan --planner oracle`` process."""
    spec = ";".join(f"{x},{y}" for x, y in goals)
    cmd = [sys.executable, "-m", "sandreg", "plan", "--map", str(path), "--goals", spec]
    cmd += ["--planner", "oracle"]
    t0 = time.perf_counter()
    before = os.times()
    subprocess.run(cmd, check=True, capture_output=True)
    after = os.times()
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    return {"wall_s": time.perf_counter() - t0, "cpu_s": cpu}


def _bench_map(
    name: str,
    seed: int,
    goals: int,
    repeats: int,
    peers: bool,
    max_polygon_vertices: int,
    tmp: Path,
    log: Callable[[str], None],
) -> dict[str, Any]:
    from sandreg.geometry.oracle import VisibilityGraph
    from sandreg.maps.occupancy import OccupancyMap
    from sandreg.planners import plan_tour

    occ = make_map(name, seed)
    if name == "complex" and goals == 12:
        from sandreg.scenarios import load_scenario

        pts = np.asarray(load_scenario("complex").goals, dtype=np.float64)  # its own goals
    else:
        pts = pick_goals(occ, goals, seed)
    n_corners = VisibilityGraph.build(occ).n_corners
    log(f"{name}: {occ.shape[1]}x{occ.shape[0]}, {n_corners:,} corners")
    sp, t_exact = _timed(lambda: VisibilityGraph.build(occ).shortest_paths(pts), repeats)
    omap = OccupancyMap(occ)
    tour, t_plan = _timed(lambda: plan_tour(omap, pts, planner="oracle"), 1)
    path = tmp / f"{name}.npy"
    np.save(path, occ)
    proc = [_process(path, pts) for _ in range(repeats)]
    row: dict[str, Any] = {
        "map": name,
        "size": [int(occ.shape[1]), int(occ.shape[0])],
        "corners": n_corners,
        "goals": goals,
        "oracle": {
            "method": sp.method,
            "distances_s": t_exact,
            "plan_tour_s": t_plan,
            "process_wall_s": float(np.median([p["wall_s"] for p in proc])),
            "process_cpu_s": float(np.median([p["cpu_s"] for p in proc])),
            "tour_cost": float(tour.cost),
        },
        "peers": {},
    }
    log(
        f"  oracle ({sp.method}): distances {t_exact:.2f} s, plan_tour {t_plan:.2f} s, "
        f"process {row['oracle']['process_wall_s']:.2f} s"
    )
    if not peers:
        return row
    for n in (8, 16):
        est, t = _timed(partial(grid_dijkstra, occ, pts, n), 1)
        row["peers"][f"grid-{n}"] = {"seconds": t, **_errors(est, sp.lengths)}
        log(f"  grid-{n}: {t:.2f} s")
    fmm, t = _timed(lambda: fmm_distances(occ, pts), 1)
    row["peers"]["scikit-fmm"] = (
        {"seconds": t, **_errors(fmm, sp.lengths)} if fmm is not None else {"note": "not installed"}
    )
    log(f"  scikit-fmm: {t:.2f} s")
    (epf, note), t = _timed(lambda: extremity_distances(occ, pts, max_polygon_vertices), 1)
    row["peers"]["extremitypathfinder"] = (
        {"seconds": t, **_errors(epf, sp.lengths)} if epf is not None else {"note": note}
    )
    log(f"  extremitypathfinder: {t:.2f} s {note}")
    return row


def bench_oracle(
    names: list[str],
    *,
    goals: int = 12,
    seed: int = 0,
    repeats: int = 3,
    peers: bool = True,
    max_polygon_vertices: int = 10_000,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the benchmark on the maps ``names`` (keys of :data:`MAPS`)."""
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            _bench_map(n, seed, goals, repeats, peers, max_polygon_vertices, Path(tmp), log)
            for n in names
        ]
    return {
        "schema": "sandreg.bench-oracle/1",
        "goals": goals,
        "seed": seed,
        "repeats": repeats,
        "cpus": usable_cpus(),
        "rows": rows,
    }


def format_table(doc: dict[str, Any]) -> str:
    lines = [
        "| map | size | corners | oracle method | distances s | plan_tour s | process wall s "
        "(CPU s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        o = r["oracle"]
        lines.append(
            f"| {r['map']} | {r['size'][0]}x{r['size'][1]} | {r['corners']:,} | {o['method']} | "
            f"{o['distances_s']:.2f} | {o['plan_tour_s']:.2f} | {o['process_wall_s']:.2f} "
            f"({o['process_cpu_s']:.2f}) |"
        )
    if any(r["peers"] for r in doc["rows"]):
        lines += [
            "",
            "| map | method | seconds | median / max error vs exact | pairs missing |",
            "|---|---|---|---|---|",
        ]
        for r in doc["rows"]:
            lines.append(
                f"| {r['map']} | sandreg oracle (exact) | {r['oracle']['distances_s']:.2f}"
                " | 0 / 0 | 0 |"
            )
            for name, p in r["peers"].items():
                if "note" in p:
                    lines.append(f"| {r['map']} | {name} | - | {p['note']} | - |")
                    continue
                med, mx = p["median_rel_error"], p["max_rel_error"]
                err = "-" if med is None else f"{100 * med:+.2f}% / {100 * mx:+.2f}%"
                lines.append(
                    f"| {r['map']} | {name} | {p['seconds']:.2f} | {err} | {p['missing']} |"
                )
    return "\n".join(lines)
