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


def _goal_error(k: int, p: ArrayLike, reason: str) -> GoalError:
    """``goal k at (x, y) <reason>``, with its parts."""
    x, y = (float(v) for v in np.asarray(p, dtype=float).ravel()[:2])
    return GoalError(f"goal {k} at {_fmt((x, y))} {reason}", index=k, point=(x, y), reason=reason)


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
    """Read goals from a file, by its suffix:

    * ``.json``: a list of ``[x, y]`` pairs of numbers, or ``{"goals": [...]}`` (no other
      key).  ``true``/``false``, strings and objects are not coordinates and are refused.
    * ``.csv``: exactly two columns ``x,y`` per line, or a header line that names columns
      ``x`` and ``y`` (other named columns, e.g. ``name``, are ignored) and rows with as many
      fields as the header.  A row with a field more or less is refused with its line.

    Raises:
        GoalError: naming the file and, where there is one, the goal or line.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise GoalError(f"goals file not found: {p}") from None
    except IsADirectoryError:
        raise GoalError(f"goals file {p} is a folder") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GoalError(f"cannot read goals file {p}: {exc}") from None
    if p.suffix.lower() == ".json":
        goals = _json_goals(p, text)
    elif p.suffix.lower() == ".csv":
        goals = _csv_goals(p, text)
    else:
        raise GoalError(f"goals file {p}: unknown format {p.suffix!r} (use .json or .csv)")
    return np.asarray(goals, dtype=np.float64).reshape(-1, 2)


def _no_duplicate_keys(pairs: list[tuple[str, object]]) -> dict[str, object]:
    keys = [k for k, _ in pairs]
    for k in keys:
        if keys.count(k) > 1:
            raise ValueError(f"key {k!r} appears twice")
    return dict(pairs)


def _json_goals(p: Path, text: str) -> list[tuple[float, float]]:
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as exc:
        raise GoalError(f"goals file {p} is not valid JSON: {exc}") from None
    except ValueError as exc:
        raise GoalError(f"goals file {p}: {exc}") from None
    if isinstance(data, dict):
        other = sorted(k for k in data if k != "goals")
        if other or "goals" not in data:
            raise GoalError(
                f'goals file {p}: expected a list of [x, y] or {{"goals": [...]}}, got '
                f"key(s) {', '.join(map(repr, other or list(data)))}"
            )
        data = data["goals"]
    if not isinstance(data, list):
        raise GoalError(f"goals file {p}: expected a list of [x, y]")
    goals = []
    for k, row in enumerate(data):
        ok = isinstance(row, list) and len(row) == 2
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
        try:
            x, y = (float(row[0]), float(row[1])) if ok else (math.nan, math.nan)
        except OverflowError:
            x = y = math.inf
        if not ok or not (math.isfinite(x) and math.isfinite(y)):
            raise GoalError(
                f"goals file {p}: goal {k} is not a pair of finite numbers: {_show(row)}"
            )
        goals.append((x, y))
    return goals


def _show(value: object) -> str:
    text = json.dumps(value) if not isinstance(value, float) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _csv_goals(p: Path, text: str) -> list[tuple[float, float]]:
    reader = csv.reader(text.splitlines())
    lines: list[tuple[int, list[str]]] = []
    try:
        for r in reader:
            if r and any(s.strip() for s in r):
                lines.append((reader.line_num, [s.strip() for s in r]))
    except csv.Error as exc:
        raise GoalError(f"goals file {p} line {reader.line_num}: {exc}") from None
    if not lines:
        return []
    columns, ix, iy, header_line = 2, 0, 1, 0
    if not _is_number(lines[0][1][0]):
        header_line, names = lines[0][0], [h.lower() for h in lines[0][1]]
        for name in ("x", "y"):
            if names.count(name) != 1:
                raise GoalError(
                    f"goals file {p} line {header_line}: the CSV header must name column "
                    f"{name} once, got {','.join(lines[0][1])!r}"
                )
        columns, ix, iy = len(names), names.index("x"), names.index("y")
        lines = lines[1:]
    goals = []
    for k, (line, row) in enumerate(lines):
        if len(row) != columns:
            expected = (
                f"the header (line {header_line}) has {columns}"
                if header_line
                else "expected 2 (x,y; a header line naming x and y allows more columns)"
            )
            raise GoalError(
                f"goals file {p} line {line}: {len(row)} fields in {','.join(row)!r}, {expected}"
            )
        try:
            x, y = float(row[ix]), float(row[iy])
        except ValueError:
            raise GoalError(
                f"goals file {p} line {line}: goal {k} is not a pair of numbers: {','.join(row)!r}"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise GoalError(
                f"goals file {p} line {line}: goal {k} has non-finite coordinates {','.join(row)!r}"
            )
        goals.append((x, y))
    return goals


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
            The message names the offending goal's index and coordinates, and the error
            carries them as ``index``, ``point`` and ``reason`` (None, None and the message
            for an error about the set of goals).
    """
    g = np.asarray(goals, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 2:
        raise GoalError(f"goals must be an (M, 2) array of (x, y), got shape {g.shape}")
    if len(g) < min_goals:
        raise GoalError(f"need at least {min_goals} goals, got {len(g)}")
    for k, p in enumerate(g):
        if not np.all(np.isfinite(p)):
            reason = f"has non-finite coordinates {_fmt(p)}"
            raise GoalError(f"goal {k} {reason}", index=k, reason=reason)
    inside = m.contains(g)
    for k in map(int, np.flatnonzero(~inside)):
        raise _goal_error(
            k, g[k], f"is outside the map (x in [0, {m.width}), y in [0, {m.height}))"
        )
    free = m.points_free(g)
    for k in map(int, np.flatnonzero(~free)):
        raise _goal_error(k, g[k], "is inside an obstacle")
    fixed = to_fixed(g)
    seen: dict[tuple[int, int], int] = {}
    for k, key in enumerate(map(tuple, fixed.tolist())):
        if key in seen:
            raise _goal_error(k, g[k], f"duplicates goal {seen[key]}")
        seen[key] = k
    labels = [m.component_of(p) for p in g]
    for k in range(1, len(g)):
        if labels[k] != labels[0]:
            raise _goal_error(
                k,
                g[k],
                f"is unreachable from goal 0 at {_fmt(g[0])}: "
                "they lie in different connected components of free space",
            )
    return g


def validate_route(
    m: OccupancyMap,
    goals: ArrayLike,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """:func:`validate_goals`, and a route's fixed ends checked the same way: each a finite
    point inside the map, free, in the goals' free component, and not on a goal (the end
    may be the start).  Returns ``(goals, start, end)``.

    Raises:
        GoalError: as :func:`validate_goals`, or naming ``start`` or ``end`` (its ``label``)
            and its coordinates; an ``end`` without a ``start``.
    """
    g = validate_goals(m, goals)
    if end is not None and start is None:
        raise GoalError("a route's end needs its start (give the start too)")
    out: list[NDArray[np.float64] | None] = []
    taken = {tuple(k) for k in to_fixed(g).tolist()}
    for label, p in (("start", start), ("end", end)):
        if p is None:
            out.append(None)
            continue
        q = np.asarray(p, dtype=np.float64).reshape(-1)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise GoalError(f"the {label} must be a finite point (x, y), got {_show_point(p)}")
        x, y = float(q[0]), float(q[1])
        if label == "end" and out[0] is not None and np.array_equal(to_fixed(q), to_fixed(out[0])):
            out.append(out[0])  # the end is the start: a closed route
            continue

        def fail(reason: str, label: str = label, x: float = x, y: float = y) -> GoalError:
            return GoalError(
                f"the {label} at {_fmt((x, y))} {reason}",
                point=(x, y),
                reason=reason,
                label=label,
            )

        if not m.contains(q[None])[0]:
            raise fail(f"is outside the map (x in [0, {m.width}), y in [0, {m.height}))")
        if not m.point_free(q):
            raise fail("is inside an obstacle")
        key = tuple(to_fixed(q).tolist())
        if key in taken and not (
            label == "end" and out[0] is not None and np.array_equal(q, out[0])
        ):
            raise fail("is on a goal (a route's ends are not goals: give it once)")
        if m.component_of(q) != m.component_of(g[0]):
            raise fail(
                f"is unreachable from goal 0 at {_fmt(g[0])}: "
                "they lie in different connected components of free space"
            )
        taken.add(key)
        out.append(q)
    return g, out[0], out[1]


def _show_point(p: object) -> str:
    try:
        return repr(np.asarray(p).tolist())
    except Exception:  # pragma: no cover - anything we cannot show
        return type(p).__name__
