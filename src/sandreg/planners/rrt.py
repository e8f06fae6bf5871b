"""Single-query planners: RRT and RRT* with one ``plan()`` shape.

``plan(map, start, goal, *, rng, budget) -> PlanResult``.  The budget is a number of samples
(default 2000, the paper's setting) and an optional time limit.  RRT stops at the first
feasible path; RRT* (Karaman and Frazzoli) keeps improving until the budget is spent, with
choose-parent and rewiring inside the shrinking radius
``min(gamma * sqrt(log n / n), step_size)``, ``gamma = 2 * sqrt(1.5) * sqrt(free area / pi)``
(the RRT* bound for d = 2, times 1.0).

The tree grows in compiled code (numba): nearest and near neighbours by a linear scan over
the node arrays, every edge checked with the exact fixed-point segment test, nodes snapped to
the fixed-point grid so that the returned path passes :func:`sandreg.geometry.path_free`.
RRT* differs from RRT only in its choose-parent and rewire steps (``_choose_parent``,
``_rewire``), switched on by one flag of the same loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from sandreg.errors import GoalError
from sandreg.geometry._segjit import segment_free_fixed
from sandreg.geometry.segments import FIXED_SCALE, path_length
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.sampling import GoalBiasedSampler, Sampler, UniformSampler
from sandreg.registry import Registry

# meta_i slots
_N, _GOAL_PARENT, _FIRST_IT, _REWIRES, _DONE = range(5)


MAX_SAMPLES = 5_000_000
"""The largest budget of one query (its tree takes about 100 bytes a sample)."""


@dataclass(frozen=True)
class Budget:
    """Stop after ``max_samples`` samples or ``time_limit_s`` seconds, whichever is first."""

    max_samples: int = 2000
    time_limit_s: float | None = None

    def __post_init__(self) -> None:
        if not 1 <= self.max_samples <= MAX_SAMPLES:
            raise ValueError(
                f"max_samples must be in [1, {MAX_SAMPLES:,}] (the tree is held in memory), "
                f"got {self.max_samples}"
            )
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s must be > 0, got {self.time_limit_s}")


@dataclass(frozen=True)
class PlanResult:
    """The result of a single query.

    Attributes:
        success: a collision-free path from start to goal was found.
        path: ``(N, 2)`` from start to goal (empty when unsuccessful).
        cost: the polyline length of ``path`` (``inf`` when unsuccessful).
        samples: samples drawn; nodes: tree size; time_s: wall time of the query.
        tree_nodes: ``(K, 2)``; tree_parents: ``(K,)`` (-1 for the root), for pictures.
        reason: why it failed ("" on success).
        first_solution_samples / first_solution_cost / first_solution_time_s: when the first
            feasible path appeared (``-1`` / ``inf`` / ``nan`` if never).
        rewires: how many edges RRT* rewired.
        sampler: the name of the sampler that drew the samples.
        fell_back: True when that sampler could not sample as configured (an empty region:
            it drew uniformly instead).
    """

    success: bool
    path: NDArray[np.float64]
    cost: float
    samples: int
    nodes: int
    time_s: float
    tree_nodes: NDArray[np.float64] = field(repr=False)
    tree_parents: NDArray[np.int64] = field(repr=False)
    reason: str = ""
    first_solution_samples: int = -1
    first_solution_cost: float = math.inf
    first_solution_time_s: float = math.nan
    rewires: int = 0
    sampler: str = ""
    fell_back: bool = False


@njit(cache=True)
def _fx(v: float, scale: int) -> int:
    return int(round(v * scale))  # noqa: RUF046  (numba: keep the int)


@njit(cache=True)
def _free(occ: np.ndarray, ax: float, ay: float, bx: float, by: float, scale: int) -> bool:
    return segment_free_fixed(occ, _fx(ax, scale), _fx(ay, scale), _fx(bx, scale), _fx(by, scale))


@njit(cache=True)
def _link(
    parent: np.ndarray, first_child: np.ndarray, next_sib: np.ndarray, child: int, par: int
) -> None:
    parent[child] = par
    next_sib[child] = first_child[par]
    first_child[par] = child


@njit(cache=True)
def _unlink(parent: np.ndarray, first_child: np.ndarray, next_sib: np.ndarray, child: int) -> None:
    par = parent[child]
    if first_child[par] == child:
        first_child[par] = next_sib[child]
    else:
        k = first_child[par]
        while next_sib[k] != child:
            k = next_sib[k]
        next_sib[k] = next_sib[child]
    next_sib[child] = -1


@njit(cache=True)
def _choose_parent(
    occ: np.ndarray,
    nodes: np.ndarray,
    cost: np.ndarray,
    near: np.ndarray,
    n_near: int,
    nx: float,
    ny: float,
    par: int,
    pc: float,
    scale: int,
) -> tuple[int, float]:
    """RRT*: the cheapest collision-free parent among the near nodes."""
    for k in range(n_near):
        j = near[k]
        if j == par:
            continue
        c = cost[j] + math.hypot(nodes[j, 0] - nx, nodes[j, 1] - ny)
        if c < pc - 1e-12 and _free(occ, nodes[j, 0], nodes[j, 1], nx, ny, scale):
            par, pc = j, c
    return par, pc


@njit(cache=True)
def _rewire(
    occ: np.ndarray,
    nodes: np.ndarray,
    parent: np.ndarray,
    cost: np.ndarray,
    first_child: np.ndarray,
    next_sib: np.ndarray,
    near: np.ndarray,
    n_near: int,
    new: int,
    stack: np.ndarray,
    scale: int,
) -> int:
    """RRT*: route near nodes through ``new`` where that is cheaper; returns rewires done."""
    done = 0
    nx, ny = nodes[new, 0], nodes[new, 1]
    for k in range(n_near):
        j = near[k]
        if j == parent[new]:
            continue
        c = cost[new] + math.hypot(nodes[j, 0] - nx, nodes[j, 1] - ny)
        if c < cost[j] - 1e-12 and _free(occ, nx, ny, nodes[j, 0], nodes[j, 1], scale):
            _unlink(parent, first_child, next_sib, j)
            _link(parent, first_child, next_sib, j, new)
            delta = c - cost[j]
            top = 0
            stack[0] = j
            top = 1
            while top > 0:  # the whole subtree of j gets cheaper by delta
                top -= 1
                u = stack[top]
                cost[u] += delta
                ch = first_child[u]
                while ch >= 0:
                    stack[top] = ch
                    top += 1
                    ch = next_sib[ch]
            done += 1
    return done


@njit(cache=True)
def _grow(
    occ: np.ndarray,
    samples: np.ndarray,
    i0: int,
    i1: int,
    nodes: np.ndarray,
    parent: np.ndarray,
    cost: np.ndarray,
    first_child: np.ndarray,
    next_sib: np.ndarray,
    near: np.ndarray,
    stack: np.ndarray,
    meta_i: np.ndarray,
    meta_f: np.ndarray,
    gx: float,
    gy: float,
    step: float,
    gamma: float,
    star: bool,
    scale: int,
) -> int:
    """Consume samples[i0:i1]; returns the index of the next unused sample."""
    for it in range(i0, i1):
        if meta_i[_DONE]:
            return it
        sx, sy = samples[it, 0], samples[it, 1]
        n = meta_i[_N]
        best, bd = 0, np.inf
        for j in range(n):
            d = (nodes[j, 0] - sx) ** 2 + (nodes[j, 1] - sy) ** 2
            if d < bd:
                best, bd = j, d
        d = math.sqrt(bd)
        if d == 0.0:
            continue
        qx, qy = nodes[best, 0], nodes[best, 1]
        if d > step:
            sx = qx + (sx - qx) * step / d
            sy = qy + (sy - qy) * step / d
        nx = round(sx * scale) / scale  # on the fixed-point grid: exact checks agree
        ny = round(sy * scale) / scale
        if not _free(occ, qx, qy, nx, ny, scale):
            continue
        par, pc = best, cost[best] + math.hypot(nx - qx, ny - qy)
        n_near = 0
        if star:
            r = min(gamma * math.sqrt(math.log(n + 1) / (n + 1)), step)
            r2 = r * r
            for j in range(n):
                if (nodes[j, 0] - nx) ** 2 + (nodes[j, 1] - ny) ** 2 <= r2:
                    near[n_near] = j
                    n_near += 1
            par, pc = _choose_parent(occ, nodes, cost, near, n_near, nx, ny, par, pc, scale)
        nodes[n, 0], nodes[n, 1] = nx, ny
        cost[n] = pc
        first_child[n] = -1
        _link(parent, first_child, next_sib, n, par)
        meta_i[_N] = n + 1
        if star:
            meta_i[_REWIRES] += _rewire(
                occ, nodes, parent, cost, first_child, next_sib, near, n_near, n, stack, scale
            )
        dg = math.hypot(nx - gx, ny - gy)
        if dg <= step:
            gp = meta_i[_GOAL_PARENT]
            current = np.inf
            if gp >= 0:
                current = cost[gp] + math.hypot(nodes[gp, 0] - gx, nodes[gp, 1] - gy)
            if pc + dg < current - 1e-12 and _free(occ, nx, ny, gx, gy, scale):
                meta_i[_GOAL_PARENT] = n
                if meta_i[_FIRST_IT] < 0:
                    meta_i[_FIRST_IT] = it + 1
                    meta_f[0] = pc + dg
                if not star:
                    meta_i[_DONE] = 1
                    return it + 1
    return i1


def _as_point(p: ArrayLike, what: str) -> NDArray[np.float64]:
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise GoalError(f"{what} must be a finite (x, y) point, got {p!r}")
    return np.round(a * FIXED_SCALE) / FIXED_SCALE


class RRT:
    """Rapidly-exploring random tree; stops at the first feasible path.

    Args:
        step_size: the largest extension (pixels); also the goal connection distance.
        goal_bias: probability of sampling the goal with the default sampler (goal-biased
            uniform); a query may pass its own sampler to :meth:`plan`.
        chunk: samples per compiled call between time-limit checks.
    """

    name = "rrt"
    star = False

    def __init__(
        self,
        step_size: float = 8.0,
        goal_bias: float = 0.05,
        chunk: int = 256,
    ) -> None:
        if not (step_size > 0 and math.isfinite(step_size)):
            raise ValueError(f"step_size must be a positive number, got {step_size}")
        if not 0 <= goal_bias <= 1:
            raise ValueError(f"goal_bias must be in [0, 1], got {goal_bias}")
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        self.step_size = float(step_size)
        self.goal_bias = float(goal_bias)
        self.chunk = int(chunk)

    def radius_gamma(self, occupancy: OccupancyMap) -> float:
        return 0.0

    def plan(
        self,
        occupancy: OccupancyMap,
        start: ArrayLike,
        goal: ArrayLike,
        *,
        rng: np.random.Generator,
        budget: Budget | None = None,
        sampler: Sampler | None = None,
    ) -> PlanResult:
        """Plan from ``start`` to ``goal`` (``(x, y)`` pixel points).

        Args:
            rng: the random generator of this query.
            budget: samples and time (default: 2000 samples, no time limit).
            sampler: the sampler of this query (default: goal-biased uniform with this
                planner's ``goal_bias``); the result names it and whether it fell back.
        """
        t0 = time.perf_counter()
        budget = budget or Budget()
        s, g = _as_point(start, "start"), _as_point(goal, "goal")
        for p, what in ((s, "start"), (g, "goal")):
            if not occupancy.contains(p)[0] or not occupancy.point_free(p):
                raise GoalError(f"{what} ({p[0]:g}, {p[1]:g}) is outside the map or in an obstacle")
        if sampler is None:
            sampler = GoalBiasedSampler(UniformSampler(occupancy), g, self.goal_bias)
        query_sampler = sampler
        sampler_name, fell_back = sampler.name, bool(sampler.fell_back)
        cap = budget.max_samples + 1
        nodes = np.zeros((cap, 2))
        nodes[0] = s
        parent = np.full(cap, -1, dtype=np.int64)
        empty = (np.zeros((1, 2)), np.full(1, -1, dtype=np.int64))
        if occupancy.component_of(s) != occupancy.component_of(g):
            return PlanResult(
                False,
                np.empty((0, 2)),
                math.inf,
                0,
                1,
                time.perf_counter() - t0,
                nodes[:1].copy(),
                empty[1],
                reason="goal unreachable: start and goal lie in different free components",
                sampler=sampler_name,
                fell_back=fell_back,
            )
        if occupancy.segment_free(s, g):
            path = np.stack([s, g])
            return PlanResult(
                True,
                path,
                path_length(path),
                0,
                1,
                time.perf_counter() - t0,
                *empty,
                first_solution_samples=0,
                first_solution_cost=path_length(path),
                first_solution_time_s=0.0,
                sampler=sampler_name,
                fell_back=fell_back,
            )
        samples = query_sampler.draw(rng, budget.max_samples)
        cost = np.zeros(cap)
        first_child = np.full(cap, -1, dtype=np.int64)
        next_sib = np.full(cap, -1, dtype=np.int64)
        near = np.empty(cap, dtype=np.int64)
        stack = np.empty(cap, dtype=np.int64)
        meta_i = np.array([1, -1, -1, 0, 0], dtype=np.int64)
        meta_f = np.array([math.inf])
        gamma = self.radius_gamma(occupancy)
        occ = occupancy.occupied
        i = 0
        first_time = math.nan
        reason = ""
        while i < budget.max_samples:
            i = _grow(
                occ,
                samples,
                i,
                min(i + self.chunk, budget.max_samples),
                nodes,
                parent,
                cost,
                first_child,
                next_sib,
                near,
                stack,
                meta_i,
                meta_f,
                g[0],
                g[1],
                self.step_size,
                gamma,
                self.star,
                FIXED_SCALE,
            )
            if meta_i[_FIRST_IT] >= 0 and math.isnan(first_time):
                first_time = time.perf_counter() - t0
            if meta_i[_DONE]:
                break
            if budget.time_limit_s is not None and time.perf_counter() - t0 > budget.time_limit_s:
                reason = "time limit"
                break
        n = int(meta_i[_N])
        gp = int(meta_i[_GOAL_PARENT])
        elapsed = time.perf_counter() - t0
        tree = (nodes[:n].copy(), parent[:n].copy())
        if gp < 0:
            why = reason or f"no path found within {budget.max_samples} samples"
            return PlanResult(
                False,
                np.empty((0, 2)),
                math.inf,
                i,
                n,
                elapsed,
                *tree,
                reason=why,
                rewires=int(meta_i[_REWIRES]),
                sampler=sampler_name,
                fell_back=fell_back,
            )
        chain = [gp]
        while parent[chain[-1]] >= 0:
            chain.append(int(parent[chain[-1]]))
        path = np.vstack([nodes[chain[::-1]], g[None]])
        return PlanResult(
            True,
            path,
            path_length(path),
            i,
            n,
            elapsed,
            *tree,
            first_solution_samples=int(meta_i[_FIRST_IT]),
            first_solution_cost=float(meta_f[0]),
            first_solution_time_s=first_time,
            rewires=int(meta_i[_REWIRES]),
            sampler=sampler_name,
            fell_back=fell_back,
        )


class RRTStar(RRT):
    """RRT* (Karaman and Frazzoli): RRT plus choose-parent and rewiring; uses the whole budget.

    Args:
        gamma_factor: multiplies the RRT* radius constant (>= 1 keeps asymptotic optimality).
    """

    name = "rrt-star"
    star = True

    def __init__(
        self,
        step_size: float = 8.0,
        goal_bias: float = 0.05,
        chunk: int = 256,
        gamma_factor: float = 1.0,
    ) -> None:
        super().__init__(step_size, goal_bias, chunk)
        if not (gamma_factor > 0 and math.isfinite(gamma_factor)):
            raise ValueError(f"gamma_factor must be a positive number, got {gamma_factor}")
        self.gamma_factor = float(gamma_factor)

    def radius_gamma(self, occupancy: OccupancyMap) -> float:
        free_area = float(occupancy.free.sum())
        return self.gamma_factor * 2.0 * math.sqrt(1.5) * math.sqrt(free_area / math.pi)


SINGLE_PLANNERS: Registry[type[RRT]] = Registry("single-query planner")
SINGLE_PLANNERS.add("rrt", RRT)
SINGLE_PLANNERS.add("rrt-star", RRTStar)
list_single_planners = SINGLE_PLANNERS.names


def get_single_planner(name: str, **options: Any) -> RRT:
    """A single-query planner by name (``rrt``, ``rrt-star``), configured with ``options``."""
    return SINGLE_PLANNERS.get(name)(**options)
