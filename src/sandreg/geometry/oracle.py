"""Exact any-angle shortest paths on occupancy grids (the ground-truth oracle).

The obstacles are unions of closed unit squares, so a Euclidean shortest collision-free path
is a polyline that bends only at *convex* obstacle corners: grid points where exactly one of
the four surrounding pixels is occupied (outside the map counts as occupied).  The oracle
searches the visibility graph over those corners, keeping only edges that are *taut* at both
ends (a shortest path wraps around a corner; it never turns away from it), with the exact
integer line-of-sight test of :mod:`sandreg.geometry.segments`.  Edges come from an exact
octant sweep per corner (:mod:`sandreg.geometry.sweep`) that visits only what the corner can
see, instead of testing every corner pair.

Two ways to answer a query, both exact:

* **whole graph**: every corner's edges, then Dijkstra from each query point.  Used for maps
  with few corners (every map of the training families) and whenever it is cheaper.
* **ellipses** (maps with many corners): a shortest path from a to b of length at most L lies
  in the ellipse {x : |xa| + |xb| <= L} (every point of it does), and a segment between two
  points of that convex set stays in it.  So the graph restricted to the corners inside the
  ellipses of all pairs, with bound L = (1 + slack) |ab|, contains every pair's shortest
  path that is no longer than its bound: a pair whose search returns a length within its
  bound is exact.  A pair that does not gets a second round with its returned length (a
  real path, so an upper bound) as the bound, or the whole graph when that would cost more.

The method is exact up to the fixed-point rounding of non-dyadic query points
(1/65536 px; corners and pixel centres are exact).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg import _cpu, _native
from sandreg.errors import SandregError
from sandreg.geometry.segments import FIXED_SCALE, to_fixed

Progress = Callable[[str], None]
"""Receives one-line progress messages of long builds."""

FULL_GRAPH_CORNERS = 4000
"""Maps with at most this many corners always use the whole graph."""

GRAPH_SECONDS = 3.0
"""Larger maps use the whole graph when its build is estimated to take less than this."""

ASTAR_EXPANSIONS = 20_000
"""An A* run that expands more corners than this hands its pair to the whole graph."""

ASTAR_SECONDS = 2.0
"""The A* pass may take max(this, 1.5x the whole graph's estimate); then the rest of the
pairs go to the whole graph."""

ASTAR_SLACK = (0.25, 64.0)
"""A pair whose ellipse would grow past (1 + a) |ab| + b goes to the whole graph: long
detours (rooms, mazes) are what the whole graph does best."""


class OracleTimeLimit(SandregError):
    """The exact oracle ran past its time limit."""


def convex_corners(occupied: NDArray[np.bool_]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Convex corners of the obstacles.

    Returns:
        ``corners``: ``(V, 2)`` int ``(x, y)`` grid points; ``quadrant``: ``(V, 2)`` signs
        ``(sx, sy)`` of the direction from the corner into its one occupied pixel.
    """
    pad = np.pad(np.asarray(occupied, dtype=bool), 1, constant_values=True)
    ul, ur = pad[:-1, :-1], pad[:-1, 1:]  # pixels (r-1, c-1), (r-1, c) around point (c, r)
    dl, dr = pad[1:, :-1], pad[1:, 1:]  # pixels (r, c-1), (r, c)
    count = ul.astype(np.int8) + ur + dl + dr
    convex = count == 1
    rows, cols = np.nonzero(convex)
    sx = np.where(ur[rows, cols] | dr[rows, cols], 1, -1)
    sy = np.where(dl[rows, cols] | dr[rows, cols], 1, -1)
    corners = np.stack([cols, rows], axis=1).astype(np.int64)
    return corners, np.stack([sx, sy], axis=1).astype(np.int64)


def _threads() -> int:
    """:func:`sandreg._cpu.usable_cpus`, the thread count of this module's :func:`in_chunks`
    (kept for the callers not yet moved to :mod:`sandreg._cpu`, and the tests that patch it)."""
    return _cpu.usable_cpus()


def in_chunks(
    run: Callable[[int, int], None], n: int, *, per_thread: int = 32, min_per_thread: int = 8
) -> None:
    """:func:`sandreg._cpu.in_chunks` on :func:`_threads` threads (kept for the callers not
    yet moved to :mod:`sandreg._cpu`)."""
    _cpu.in_chunks(run, n, per_thread=per_thread, min_per_thread=min_per_thread, threads=_threads())


def _csr(
    n: int, src: NDArray[np.int64], dst: NDArray[np.int64], w: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Undirected CSR adjacency of ``n`` nodes from an edge list."""
    a = np.concatenate([src, dst])
    b = np.concatenate([dst, src])
    ww = np.concatenate([w, w])
    order = np.argsort(a, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(a, minlength=n), out=indptr[1:])
    return indptr, b[order].astype(np.int64), ww[order]


@dataclass(frozen=True)
class ShortestPaths:
    """All-pairs exact shortest paths between query points.

    Attributes:
        points: ``(M, 2)`` the query points (after fixed-point rounding).
        lengths: ``(M, M)`` path lengths in pixels; ``inf`` where unreachable.
        method: ``"graph"`` (the whole visibility graph) or ``"ellipses"`` (see the module).
    """

    points: NDArray[np.float64]
    lengths: NDArray[np.float64]
    method: str
    _paths: dict[tuple[int, int], NDArray[np.float64]] = field(repr=False)

    def path(self, i: int, j: int) -> NDArray[np.float64]:
        """``(N, 2)`` polyline from point ``i`` to point ``j`` (empty when unreachable)."""
        if i == j:
            return self.points[[i]].copy()
        if not np.isfinite(self.lengths[i, j]):
            return np.empty((0, 2))
        if (i, j) in self._paths:
            return self._paths[(i, j)].copy()
        return self._paths[(j, i)][::-1].copy()


class _Clock:
    """Deadline checks and a progress line every few seconds."""

    EVERY = 2.0

    def __init__(self, progress: Progress | None, time_limit: float | None) -> None:
        self.t0 = time.perf_counter()
        self.progress = progress
        self.deadline = None if time_limit is None else self.t0 + time_limit
        self.time_limit = time_limit
        self.last = self.t0

    def tick(self, what: str) -> None:
        now = time.perf_counter()
        if self.deadline is not None and now > self.deadline:
            raise OracleTimeLimit(
                f"the exact oracle ran past its time limit of {self.time_limit:g} s ({what})"
            )
        if self.progress is not None and now - self.last >= self.EVERY:
            self.last = now
            self.progress(f"oracle: {what} ({now - self.t0:.0f} s)")


@dataclass(frozen=True)
class VisibilityGraph:
    """The corners of one map and their exact visibility (build once, query many times)."""

    occupied: NDArray[np.bool_]
    corners: NDArray[np.int64]
    quadrant: NDArray[np.int64]
    _cache: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def build(cls, occupied: NDArray[np.bool_]) -> VisibilityGraph:
        """The map's convex corners; edges are computed when a query needs them."""
        occ = np.ascontiguousarray(occupied, dtype=np.bool_)
        corners, quad = convex_corners(occ)
        return cls(occ, corners, quad)

    @property
    def n_corners(self) -> int:
        return len(self.corners)

    def _workers(self) -> int:
        return _cpu.usable_cpus()

    def _tables(self) -> tuple[np.ndarray, ...]:
        tables = self._cache.get("tables")
        if tables is None:
            tables = _native.build_tables(self.occupied, self.corners)
            self._cache["tables"] = tables
        return tables  # type: ignore[return-value]

    def _sweep(
        self,
        order: NDArray[np.int64],
        ell: NDArray[np.float64],
        ptr: NDArray[np.int64],
        idx: NDArray[np.int64],
        clock: _Clock,
        what: str,
    ) -> NDArray[np.int64]:
        """Corner edges from the corners ``order`` (clipped per ``ptr``/``idx``), threaded."""
        tables = self._tables()
        n = len(order)
        if n == 0:
            return np.empty((0, 2), dtype=np.int64)
        n_chunks = min(256, max(1, n // 64))
        bounds = np.linspace(0, n, n_chunks + 1).astype(np.int64)
        # interleave so that every chunk gets corners from everywhere (balanced work)
        perm = np.concatenate([np.arange(c, n, n_chunks) for c in range(n_chunks)])
        order_p = order[perm]
        counts = np.diff(ptr)[perm]
        ptr_p = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=ptr_p[1:])
        idx_p = (
            np.concatenate([idx[ptr[k] : ptr[k + 1]] for k in perm])
            if len(idx)
            else np.empty(0, dtype=np.int64)
        )

        sweep = _native.corner_edges_sweep

        def run(c: int) -> NDArray[np.int64]:
            a, b = bounds[c], bounds[c + 1]
            return sweep(
                self.occupied,
                tables,
                self.corners,
                self.quadrant,
                order_p[a:b],
                ell,
                ptr_p[a : b + 1] - ptr_p[a],
                idx_p[ptr_p[a] : ptr_p[b]],
            )

        if n_chunks == 1:
            return run(0)  # small maps: no pool to start
        parts: list[NDArray[np.int64]] = []
        done = 0
        with ThreadPoolExecutor(max_workers=self._workers()) as pool:
            futures = [pool.submit(run, c) for c in range(n_chunks)]
            try:
                for c, fut in enumerate(futures):
                    while True:
                        try:
                            parts.append(fut.result(timeout=0.5))
                            break
                        except TimeoutError:
                            clock.tick(f"{what}: {done:,} of {n:,} corners")
                    done = int(bounds[c + 1])
                    clock.tick(f"{what}: {done:,} of {n:,} corners")
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        return np.concatenate(parts)

    def edges(
        self, *, progress: Progress | None = None, time_limit: float | None = None
    ) -> NDArray[np.int64]:
        """Every taut visible corner pair ``(i, j)``, ``i < j`` (the whole graph; cached)."""
        return self._edges(_Clock(progress, time_limit))

    def _edges(self, clock: _Clock) -> NDArray[np.int64]:
        edges = self._cache.get("edges")
        if edges is None:
            v = self.n_corners
            edges = self._sweep(
                np.arange(v, dtype=np.int64),
                np.zeros((0, 5)),
                np.zeros(v + 1, dtype=np.int64),
                np.zeros(0, dtype=np.int64),
                clock,
                "visibility graph",
            )
            self._cache["edges"] = edges
        return edges  # type: ignore[return-value]

    def shortest_paths(
        self,
        points: ArrayLike,
        *,
        progress: Progress | None = None,
        time_limit: float | None = None,
    ) -> ShortestPaths:
        """Exact shortest paths between every pair of ``(M, 2)`` points.

        Points must be free (see :func:`sandreg.geometry.segments.point_free`); a point in an
        obstacle simply sees nothing and gets infinite distances.

        Args:
            points: the query points.
            progress: receives a line every few seconds while a long search runs.
            time_limit: seconds; past it, :class:`OracleTimeLimit` is raised.
        """
        clock = _Clock(progress, time_limit)
        pts_fx = to_fixed(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        m = len(pts_fx)
        lengths = np.full((m, m), np.inf)
        np.fill_diagonal(lengths, 0.0)
        paths: dict[tuple[int, int], NDArray[np.float64]] = {}
        pairs = [(a, b) for a in range(m) for b in range(a + 1, m)]
        method = "graph" if self._whole_graph_pays() else "a-star"
        if pairs and method == "graph":
            edges = self._edges(clock)
            every = np.arange(self.n_corners, dtype=np.int64)
            self._solve(pts_fx, pairs, edges, [every] * m, lengths, paths, clock)
        elif pairs and self._astar_pairs(pts_fx, pairs, lengths, paths, clock):
            method = "a-star+graph"
        lengths = np.minimum(lengths, lengths.T)
        return ShortestPaths(pts_fx / FIXED_SCALE, lengths, method, paths)

    def component(self, point_fx: NDArray[np.int64]) -> int:
        """The free-space component of a fixed-point point (-1 when it touches no free pixel)."""
        label = self._cache.get("components")
        if label is None:
            label = _native.free_components(self.occupied)
            self._cache["components"] = label
        assert isinstance(label, np.ndarray)
        h, w = self.occupied.shape
        x, y = int(point_fx[0]), int(point_fx[1])
        cols = {x // FIXED_SCALE, (x - 1) // FIXED_SCALE}
        rows = {y // FIXED_SCALE, (y - 1) // FIXED_SCALE}
        for r in sorted(rows):
            for c in sorted(cols):
                if 0 <= r < h and 0 <= c < w and label[r, c] >= 0:
                    return int(label[r, c])
        return -1

    def _whole_graph_pays(self) -> bool:
        """Whole graph when it is built, small, or estimated (on a sample) to take less than
        :data:`GRAPH_SECONDS`."""
        if "edges" in self._cache or self.n_corners <= max(FULL_GRAPH_CORNERS, 0):
            return True
        if "graph_seconds" not in self._cache:
            rng = np.random.default_rng(0)
            n = min(256, self.n_corners)
            sample = np.sort(rng.choice(self.n_corners, n, replace=False)).astype(np.int64)
            tables = self._tables()
            no_clip = (np.zeros((0, 5)), np.zeros(n + 1, dtype=np.int64), np.zeros(0, np.int64))
            args = (self.occupied, tables, self.corners, self.quadrant)
            sweep = _native.corner_edges_sweep
            sweep(*args, sample[:1], no_clip[0], no_clip[1][:2], no_clip[2])
            t0 = time.perf_counter()
            sweep(*args, sample, *no_clip)
            per_corner = (time.perf_counter() - t0) / n
            self._cache["graph_seconds"] = per_corner * self.n_corners / _cpu.usable_cpus()
        return float(self._cache["graph_seconds"]) < GRAPH_SECONDS  # type: ignore[arg-type]

    def _astar_pairs(
        self,
        pts_fx: NDArray[np.int64],
        pairs: list[tuple[int, int]],
        lengths: NDArray[np.float64],
        paths: dict[tuple[int, int], NDArray[np.float64]],
        clock: _Clock,
    ) -> int:
        """One A* per pair, inside ellipses that grow until the answer is proven exact.

        Pairs with long detours (or when the A* time budget is spent) go to the whole graph;
        returns how many did.
        """
        tables = self._tables()
        nodes = self.corners.astype(np.float64)

        comp = [self.component(p) for p in pts_fx]
        astar = _native.astar
        estimate = float(self._cache.get("graph_seconds", 0.0))  # type: ignore[arg-type]
        budget = max(ASTAR_SECONDS, 1.5 * estimate)
        give_up = time.perf_counter() + budget
        empty = np.empty(0, dtype=np.int64)

        def solve(pair: tuple[int, int]) -> tuple[float, NDArray[np.int64]]:
            """The exact length and path, or ``nan`` to hand the pair to the whole graph."""
            a, b = pair
            pa, pb = pts_fx[a], pts_fx[b]
            if comp[a] < 0 or comp[a] != comp[b]:
                return np.inf, empty  # different free components
            straight = float(np.hypot(*(pb - pa))) / FIXED_SCALE
            slack = 1.0 + 1e-3 * straight
            cap = ASTAR_SLACK[0] * straight + ASTAR_SLACK[1]
            while time.perf_counter() < give_up:
                bound = straight + slack
                ell = np.array([[*(pa / FIXED_SCALE), *(pb / FIXED_SCALE), bound]])
                length, seq, _ = astar(
                    self.occupied,
                    tables,
                    self.corners,
                    self.quadrant,
                    pa,
                    pb,
                    ell,
                    ASTAR_EXPANSIONS,
                )
                if length <= bound:
                    return length, seq  # every shorter path lies in this ellipse
                if np.isnan(length):
                    break
                if np.isfinite(length):
                    slack = length * (1 + 1e-12) - straight  # a real path: the last round
                else:
                    slack *= 16.0
                if slack > cap:
                    break
            return np.nan, empty

        hard: list[tuple[int, int]] = []
        with ThreadPoolExecutor(max_workers=self._workers()) as pool:
            futures = {pool.submit(solve, pair): pair for pair in pairs}
            try:
                for k, (fut, (a, b)) in enumerate(futures.items()):
                    while True:
                        try:
                            length, seq = fut.result(timeout=0.5)
                            break
                        except TimeoutError:
                            clock.tick(f"goal pairs: {k:,} of {len(pairs):,} done")
                    if np.isnan(length):
                        hard.append((a, b))
                        continue
                    lengths[a, b] = length
                    if np.isfinite(length):
                        pts = [
                            pts_fx[a] / FIXED_SCALE
                            if n == -1
                            else (pts_fx[b] / FIXED_SCALE if n == -2 else nodes[n])
                            for n in seq
                        ]
                        paths[(a, b)] = np.array(pts)
                    clock.tick(f"goal pairs: {k + 1:,} of {len(pairs):,} done")
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        if hard:
            clock.tick(f"{len(hard)} goal pairs with long detours: the whole graph")
            edges = self._edges(clock)
            every = np.arange(self.n_corners, dtype=np.int64)
            self._solve(pts_fx, hard, edges, [every] * len(pts_fx), lengths, paths, clock)
        return len(hard)

    def _solve(
        self,
        pts_fx: NDArray[np.int64],
        pairs: list[tuple[int, int]],
        corner_edges: NDArray[np.int64],
        candidates: list[NDArray[np.int64]],
        lengths: NDArray[np.float64],
        paths: dict[tuple[int, int], NDArray[np.float64]],
        clock: _Clock,
    ) -> None:
        """Dijkstra over corners + points; fills ``lengths``/``paths`` for ``pairs``."""
        v = self.n_corners
        m = len(pts_fx)
        nodes = np.vstack([self.corners.astype(np.float64), pts_fx / FIXED_SCALE])
        src = [corner_edges[:, 0]]
        dst = [corner_edges[:, 1]]
        for a in range(m):
            seen = _native.query_edges(
                self.occupied, self.corners, self.quadrant, pts_fx[a], candidates[a]
            )
            src.append(np.full(len(seen), v + a, dtype=np.int64))
            dst.append(seen)
        for a, b in pairs:
            if _native.segment_free_fixed(
                self.occupied, *(int(c) for c in (*pts_fx[a], *pts_fx[b]))
            ):
                src.append(np.array([v + a], dtype=np.int64))
                dst.append(np.array([v + b], dtype=np.int64))
        s = np.concatenate(src)
        d = np.concatenate(dst)
        w = np.hypot(*(nodes[d] - nodes[s]).T)
        indptr, indices, weights = _csr(v + m, s, d, w)
        by_source: dict[int, list[int]] = {}
        for a, b in pairs:
            by_source.setdefault(a, []).append(b)

        dijkstra = _native.dijkstra

        def run(a: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
            targets = np.array(by_source[a], dtype=np.int64) + v
            return dijkstra(indptr, indices, weights, v + a, targets)

        sources = list(by_source)
        if len(sources) == 1 or self._workers() == 1:
            for a in sources:
                clock.tick(f"shortest paths from goal {a}")
                dist, pred = run(a)
                self._collect(a, by_source[a], dist, pred, nodes, lengths, paths)
            return
        with ThreadPoolExecutor(max_workers=self._workers()) as pool:
            results = pool.map(run, sources)
            for a, (dist, pred) in zip(sources, results, strict=True):
                clock.tick(f"shortest paths from goal {a}")
                self._collect(a, by_source[a], dist, pred, nodes, lengths, paths)

    @staticmethod
    def _collect(
        a: int,
        targets: list[int],
        dist: NDArray[np.float64],
        pred: NDArray[np.int64],
        nodes: NDArray[np.float64],
        lengths: NDArray[np.float64],
        paths: dict[tuple[int, int], NDArray[np.float64]],
    ) -> None:
        """Lengths and paths from goal ``a`` out of one Dijkstra's ``dist``/``pred``."""
        v = len(nodes) - len(lengths)
        for b in targets:
            lengths[a, b] = dist[v + b]
            if np.isfinite(dist[v + b]):
                seq = [v + b]
                while seq[-1] != v + a:
                    seq.append(int(pred[seq[-1]]))
                paths[(a, b)] = nodes[seq[::-1]]


def shortest_paths(occupied: NDArray[np.bool_], points: ArrayLike) -> ShortestPaths:
    """Exact all-pairs shortest paths between ``(M, 2)`` points on a grid (one-shot)."""
    return VisibilityGraph.build(occupied).shortest_paths(points)


def shortest_path(
    occupied: NDArray[np.bool_], start: ArrayLike, goal: ArrayLike
) -> tuple[float, NDArray[np.float64]]:
    """Exact shortest path between two points: ``(length, (N, 2) polyline)``."""
    sp = shortest_paths(occupied, np.stack([np.asarray(start, float), np.asarray(goal, float)]))
    return float(sp.lengths[0, 1]), sp.path(0, 1)
