"""Goals: parsing from the command line or files, and validation against a map."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sandreg.errors import GoalError
from sandreg.geometry.segments import to_fixed
from sandreg.maps.occupancy import OccupancyMap


def _fmt(p: ArrayLike) -> str:
    x, y = (float(v) for v in np.asarray(p, dtype=float).ravel()[:2])
    return f"({x:g}, {y:g})"


def parse_goals(text: str) -> NDArray[np.float64]:
    """Parse ``"x,y;x,y;..."`` into an ``(M, 2)`` array."""
    goals = []
    for k, item in enumerate(s for s in text.split(";") if s.strip()):
        parts = [s for s in item.replace(" ", ",").split(",") if s.strip()]
        if len(parts) != 2:
            raise GoalError(f"goal {k}: expected 'x,y', got {item.strip()!r}")
        try:
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise GoalError(f"goal {k}: not a number in {item.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise GoalError(f"goal {k}: coordinates must be finite, got {item.strip()!r}")
        goals.append((x, y))
    return np.asarray(goals, dtype=np.float64).reshape(-1, 2)


def load_goals(path: str | os.PathLike[str]) -> NDArray[np.float64]:
    """Read goals from JSON (a list of ``[x, y]``, or ``{"goals": [...]}``) or CSV (x,y columns)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise GoalError(f"goals file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GoalError(f"cannot read goals file {p}: {exc}") from None
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise GoalError(f"goals file {p} is not valid JSON: {exc}") from None
        if isinstance(data, dict):
            data = data.get("goals")
        if not isinstance(data, list):
            raise GoalError(f"goals file {p}: expected a list of [x, y]")
        rows = data
    elif p.suffix.lower() == ".csv":
        reader = csv.reader(text.splitlines())
        table = [r for r in reader if r and any(s.strip() for s in r)]
        if table and not _is_number(table[0][0]):
            header = [h.strip().lower() for h in table[0]]
            if "x" not in header or "y" not in header:
                raise GoalError(f"goals file {p}: CSV header must name columns x and y")
            ix, iy = header.index("x"), header.index("y")
            rows = [[r[ix], r[iy]] for r in table[1:]]
        else:
            rows = [r[:2] for r in table]
    else:
        raise GoalError(f"goals file {p}: unknown format {p.suffix!r} (use .json or .csv)")
    goals = []
    for k, row in enumerate(rows):
        try:
            x, y = float(row[0]), float(row[1])
            if len(row) != 2 or not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError
        except (TypeError, ValueError, IndexError):
            raise GoalError(f"goals file {p}: goal {k} is not a pair of numbers: {row!r}") from None
        goals.append((x, y))
    return np.asarray(goals, dtype=np.float64).reshape(-1, 2)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def validate_goals(m: OccupancyMap, goals: ArrayLike, *, min_goals: int = 2) -> NDArray[np.float64]:
    """Check goals against a map and return them as an ``(M, 2)`` float array.

    Raises:
        GoalError: fewer than ``min_goals`` goals; a goal outside the map or in an obstacle;
            two goals at the same point; goals in different free components (unreachable).
            The message names the offending goal's index and coordinates.
    """
    g = np.asarray(goals, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 2:
        raise GoalError(f"goals must be an (M, 2) array of (x, y), got shape {g.shape}")
    if len(g) < min_goals:
        raise GoalError(f"need at least {min_goals} goals, got {len(g)}")
    for k, p in enumerate(g):
        if not np.all(np.isfinite(p)):
            raise GoalError(f"goal {k} has non-finite coordinates {_fmt(p)}")
    inside = m.contains(g)
    for k in map(int, np.flatnonzero(~inside)):
        raise GoalError(
            f"goal {k} at {_fmt(g[k])} is outside the map "
            f"(x in [0, {m.width}), y in [0, {m.height}))"
        )
    free = m.points_free(g)
    for k in map(int, np.flatnonzero(~free)):
        raise GoalError(f"goal {k} at {_fmt(g[k])} is inside an obstacle")
    fixed = to_fixed(g)
    seen: dict[tuple[int, int], int] = {}
    for k, key in enumerate(map(tuple, fixed.tolist())):
        if key in seen:
            raise GoalError(f"goal {k} at {_fmt(g[k])} duplicates goal {seen[key]}")
        seen[key] = k
    labels = [m.component_of(p) for p in g]
    for k in range(1, len(g)):
        if labels[k] != labels[0]:
            raise GoalError(
                f"goal {k} at {_fmt(g[k])} is unreachable from goal 0 at {_fmt(g[0])}: "
                "they lie in different connected components of free space"
            )
    return g
