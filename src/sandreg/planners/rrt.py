"""Single-query planners: RRT and RRT* with one ``plan()`` shape.

``plan(map, start, goal, *, rng, budget) -> PlanResult``.  The budget is a number of samples
(default 2000, the paper's setting) and an optional time limit.  RRT stops at the first
feasible path; RRT* (Karaman and Frazzoli) keeps improving until the budget is spent, with
choose-parent and rewiring inside the shrinking radius
``min(gamma * sqrt(log n / n), step_size)``, ``gamma = 2 * sqrt(1.5) * sqrt(free area / pi)``
(the RRT* bound for d = 2, times 1.0).

The tree grows in C (``src/csrc/rrt.c``): nearest and near neighbours by a linear scan over
the node arrays, every edge checked with the exact fixed-point segment test, nodes snapped to
the fixed-point grid so that the returned path passes :func:`sandreg.geometry.path_free`.
RRT* differs from RRT only in its choose-parent and rewire steps (``_choose_parent``,
``_rewire``), switched on by one flag of the same loop.
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg._native import F64, I64, INT, PTR, contiguous, fn, grid_arg
from sandreg.errors import GoalError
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


_c_fx = fn("sr_rrt_fx", I64, F64, I64)
_c_free = fn("sr_rrt_free", INT, PTR, I64, I64, F64, F64, F64, F64, I64)
_c_link = fn("sr_rrt_link", None, PTR, PTR, PTR, I64, I64)
_c_unlink = fn("sr_rrt_unlink", None, PTR, PTR, PTR, I64)
_c_choose_parent = fn(
    "sr_rrt_choose_parent", I64, PTR, I64, I64, PTR, PTR, PTR, I64, F64, F64, I64, PTR, I64
)
_c_rewire = fn(
    "sr_rrt_rewire", I64, PTR, I64, I64, PTR, PTR, PTR, PTR, PTR, PTR, I64, I64, PTR, I64
)
_c_grow = fn(
    "sr_rrt_grow",
    I64,
    *(PTR, I64, I64),  # occ, h, w
    *(PTR, I64, I64),  # samples, i0, i1
    *(PTR, PTR, PTR, PTR, PTR, PTR, PTR),  # nodes, parent, cost, first_child, next_sib, near, stack
    *(PTR, PTR),  # meta_i, meta_f
    *(F64, F64, F64, F64, INT, I64),  # gx, gy, step, gamma, star, scale
)


def _buf(a: np.ndarray, dtype: type, ndim: int = 1, cols: int = 2) -> int:
    """The buffer of ``a``, which a kernel writes in place: it must already be a writeable
    C-contiguous array of ``dtype`` with ``ndim`` dimensions (a copy would lose the writes),
    ``cols`` columns when it has two."""
    if (
        not isinstance(a, np.ndarray)
        or a.dtype != dtype
        or a.ndim != ndim
        or not a.flags.c_contiguous
        or not a.flags.writeable
    ):
        raise TypeError(
            f"expected a writeable C-contiguous {np.dtype(dtype)} array of {ndim} dimension(s)"
        )
    if ndim == 2 and a.shape[1] != cols:
        raise TypeError(f"expected an (N, {cols}) array, got shape {a.shape}")
    return int(a.ctypes.data)


def _fx(v: float, scale: int) -> int:
    """``v`` in fixed point of ``scale``: ``round(v * scale)`` (half to even)."""
    return int(_c_fx(float(v), int(scale)))


def _free(occ: np.ndarray, ax: float, ay: float, bx: float, by: float, scale: int) -> bool:
    """The exact segment test between two points rounded to the fixed-point grid of ``scale``."""
    _g, gp, h, w = grid_arg(occ)
    return bool(_c_free(gp, h, w, float(ax), float(ay), float(bx), float(by), int(scale)))


def _link(
    parent: np.ndarray, first_child: np.ndarray, next_sib: np.ndarray, child: int, par: int
) -> None:
    """Make ``par`` the parent of ``child`` (its new first child)."""
    _c_link(
        _buf(parent, np.int64),
        _buf(first_child, np.int64),
        _buf(next_sib, np.int64),
        int(child),
        int(par),
    )


def _unlink(parent: np.ndarray, first_child: np.ndarray, next_sib: np.ndarray, child: int) -> None:
    """Take ``child`` out of its parent's list of children (``parent[child]`` is kept)."""
    _c_unlink(
        _buf(parent, np.int64), _buf(first_child, np.int64), _buf(next_sib, np.int64), int(child)
    )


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
    _g, gp, h, w = grid_arg(occ)
    nodes, cost = contiguous(nodes, np.float64).reshape(-1, 2), contiguous(cost, np.float64)
    near = contiguous(near, np.int64)
    if not 0 <= n_near <= len(near):
        raise ValueError(f"n_near must be in [0, {len(near)}], got {n_near}")
    pc_io = F64(float(pc))
    par = _c_choose_parent(
        gp,
        h,
        w,
        nodes.ctypes.data,
        cost.ctypes.data,
        near.ctypes.data,
        int(n_near),
        float(nx),
        float(ny),
        int(par),
        ctypes.byref(pc_io),
        int(scale),
    )
    return int(par), float(pc_io.value)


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
    _g, gp, h, w = grid_arg(occ)
    nodes, near = contiguous(nodes, np.float64).reshape(-1, 2), contiguous(near, np.int64)
    if not 0 <= n_near <= len(near):
        raise ValueError(f"n_near must be in [0, {len(near)}], got {n_near}")
    return int(
        _c_rewire(
            gp,
            h,
            w,
            nodes.ctypes.data,
            _buf(parent, np.int64),
            _buf(cost, np.float64),
            _buf(first_child, np.int64),
            _buf(next_sib, np.int64),
            near.ctypes.data,
            int(n_near),
            int(new),
            _buf(stack, np.int64),
            int(scale),
        )
    )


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
    grow = _Grower(
        occ,
        samples,
        (nodes, parent, cost, first_child, next_sib, near, stack, meta_i, meta_f),
        (gx, gy, step, gamma, star, scale),
    )
    return grow(i0, i1)


class _Grower:
    """:func:`_grow` for one tree: ``grow(i0, i1)`` consumes ``samples[i0:i1]``.  The arrays
    are checked and their buffers taken once, for the many calls of one query.

    Args:
        tree: ``(nodes, parent, cost, first_child, next_sib, near, stack, meta_i, meta_f)``.
        params: ``(gx, gy, step, gamma, star, scale)``.
    """

    def __init__(
        self,
        occ: np.ndarray,
        samples: np.ndarray,
        tree: tuple[np.ndarray, ...],
        params: tuple[float, float, float, float, bool, int],
    ) -> None:
        grid, gp, h, w = grid_arg(occ)
        samples = contiguous(samples, np.float64).reshape(-1, 2)
        nodes, parent, cost, first_child, next_sib, near, stack, meta_i, meta_f = tree
        if len(meta_i) < 5 or len(meta_f) < 1:
            raise ValueError("meta_i needs 5 slots and meta_f 1")
        gx, gy, step, gamma, star, scale = params
        self._head = (gp, h, w, samples.ctypes.data)
        self._tail = (
            _buf(nodes, np.float64, 2),
            _buf(parent, np.int64),
            _buf(cost, np.float64),
            *(_buf(a, np.int64) for a in (first_child, next_sib, near, stack, meta_i)),
            _buf(meta_f, np.float64),
            float(gx),
            float(gy),
            float(step),
            float(gamma),
            bool(star),
            int(scale),
        )
        self._keep = (grid, samples, tree)  # the buffers live as long as this does
        self._meta_i = meta_i
        self._n_samples = len(samples)
        self._cap = min(len(a) for a in tree[:7])

    def __call__(self, i0: int, i1: int) -> int:
        # the C loop indexes unchecked: every sample may add a node
        if not (
            0 <= i0
            and i1 <= self._n_samples
            and int(self._meta_i[_N]) + max(0, i1 - i0) <= self._cap
        ):
            raise ValueError("samples[i0:i1] is out of range, or the tree arrays are too small")
        return int(_c_grow(*self._head, int(i0), int(i1), *self._tail))


def _as_point(p: ArrayLike, what: str) -> NDArray[np.float64]:
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise GoalError(f"{what} must be a finite (x, y) point, got {p!r}")
    return np.round(a * FIXED_SCALE) / FIXED_SCALE


def _query_points(
    occupancy: OccupancyMap, start: ArrayLike, goal: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``start`` and ``goal`` on the fixed-point grid, each checked to be a free point."""
    s, g = _as_point(start, "start"), _as_point(goal, "goal")
    for p, what in ((s, "start"), (g, "goal")):
        if not occupancy.contains(p)[0] or not occupancy.point_free(p):
            raise GoalError(f"{what} ({p[0]:g}, {p[1]:g}) is outside the map or in an obstacle")
    return s, g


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
        s, g = _query_points(occupancy, start, goal)
        if sampler is None:
            sampler = GoalBiasedSampler(UniformSampler(occupancy), g, self.goal_bias)
        name, fell_back = sampler.name, bool(sampler.fell_back)
        if occupancy.component_of(s) != occupancy.component_of(g):
            outcome = _Outcome.unreachable(s)
        elif occupancy.segment_free(s, g):
            outcome = _Outcome.straight(s, g)
        else:
            samples = sampler.draw(rng, budget.max_samples)
            outcome = self._grow_tree(occupancy, s, g, samples, budget, t0)
        return outcome.result(time.perf_counter() - t0, sampler=name, fell_back=fell_back)

    def _grow_tree(
        self,
        occupancy: OccupancyMap,
        s: NDArray[np.float64],
        g: NDArray[np.float64],
        samples: NDArray[np.float64],
        budget: Budget,
        t0: float,
    ) -> _Outcome:
        """Grow the tree from ``s`` over ``samples`` until the goal is reached (RRT), the
        samples are spent, or the time limit (counted from ``t0``) passes."""
        tree = _Tree(budget.max_samples + 1, s)
        params = (float(g[0]), float(g[1]), self.step_size, self.radius_gamma(occupancy))
        grow = _Grower(occupancy.occupied, samples, tree.arrays, (*params, self.star, FIXED_SCALE))
        meta_i = tree.meta_i
        i, first_time, stopped = 0, math.nan, ""
        while i < budget.max_samples:
            i = grow(i, min(i + self.chunk, budget.max_samples))
            if meta_i[_FIRST_IT] >= 0 and math.isnan(first_time):
                first_time = time.perf_counter() - t0
            if meta_i[_DONE]:
                break
            if budget.time_limit_s is not None and time.perf_counter() - t0 > budget.time_limit_s:
                stopped = "time limit"
                break
        nodes, parents = tree.grown()
        rewires = int(meta_i[_REWIRES])
        goal_parent = int(meta_i[_GOAL_PARENT])
        if goal_parent < 0:
            why = stopped or f"no path found within {budget.max_samples} samples"
            return _Outcome(None, why, i, nodes, parents, rewires=rewires)
        first = (int(meta_i[_FIRST_IT]), float(tree.meta_f[0]), first_time)
        path = np.vstack([nodes[_chain_to_root(parents, goal_parent)], g[None]])
        return _Outcome(path, "", i, nodes, parents, first, rewires)


class _Tree:
    """The node arrays of one query's tree, for ``capacity`` nodes, rooted at ``root``; the
    C loop fills them in place (``meta_i`` counts nodes and records the goal's parent)."""

    def __init__(self, capacity: int, root: NDArray[np.float64]) -> None:
        self.nodes = np.zeros((capacity, 2))
        self.nodes[0] = root
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.cost = np.zeros(capacity)
        self.first_child = np.full(capacity, -1, dtype=np.int64)
        self.next_sib = np.full(capacity, -1, dtype=np.int64)
        self.near = np.empty(capacity, dtype=np.int64)
        self.stack = np.empty(capacity, dtype=np.int64)
        self.meta_i = np.array([1, -1, -1, 0, 0], dtype=np.int64)
        self.meta_f = np.array([math.inf])

    @property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """In the order :class:`_Grower` takes them."""
        return (
            self.nodes,
            self.parent,
            self.cost,
            self.first_child,
            self.next_sib,
            self.near,
            self.stack,
            self.meta_i,
            self.meta_f,
        )

    def grown(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Copies of the nodes ``(K, 2)`` and parents ``(K,)`` grown so far."""
        n = int(self.meta_i[_N])
        return self.nodes[:n].copy(), self.parent[:n].copy()


def _chain_to_root(parents: NDArray[np.int64], k: int) -> list[int]:
    """The node indices from the root down to node ``k``."""
    chain = [k]
    while parents[chain[-1]] >= 0:
        chain.append(int(parents[chain[-1]]))
    return chain[::-1]


@dataclass(frozen=True)
class _Outcome:
    """How a query ended: the path (None when none was found) or why not, and the tree.

    Attributes:
        first_solution: ``(samples, cost, time_s)`` when the first feasible path appeared.
    """

    path: NDArray[np.float64] | None
    reason: str
    samples: int
    tree_nodes: NDArray[np.float64]
    tree_parents: NDArray[np.int64]
    first_solution: tuple[int, float, float] = (-1, math.inf, math.nan)
    rewires: int = 0

    @classmethod
    def unreachable(cls, s: NDArray[np.float64]) -> _Outcome:
        """Start and goal in different free components: no samples drawn, the tree its root."""
        why = "goal unreachable: start and goal lie in different free components"
        return cls(None, why, 0, s[None].copy(), np.full(1, -1, dtype=np.int64))

    @classmethod
    def straight(cls, s: NDArray[np.float64], g: NDArray[np.float64]) -> _Outcome:
        """The straight segment is free: it is the path, found with no samples and no tree
        (a placeholder node at the origin)."""
        path = np.stack([s, g])
        no_tree = (np.zeros((1, 2)), np.full(1, -1, dtype=np.int64))
        return cls(path, "", 0, *no_tree, first_solution=(0, path_length(path), 0.0))

    def result(self, time_s: float, *, sampler: str, fell_back: bool) -> PlanResult:
        """The :class:`PlanResult` of this outcome (the one place one is made)."""
        found = self.path is not None
        samples, cost, first_time = self.first_solution
        return PlanResult(
            found,
            self.path if self.path is not None else np.empty((0, 2)),
            path_length(self.path) if self.path is not None else math.inf,
            self.samples,
            len(self.tree_nodes),
            time_s,
            self.tree_nodes,
            self.tree_parents,
            reason=self.reason,
            first_solution_samples=samples,
            first_solution_cost=cost,
            first_solution_time_s=first_time,
            rewires=self.rewires,
            sampler=sampler,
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
