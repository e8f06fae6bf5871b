"""Exceptions raised by sandreg.

Every error that a user can cause with bad input derives from :class:`SandregError`;
the command-line interface turns these into a one-line message and exit code 2.
"""

from __future__ import annotations

import functools


class SandregError(Exception):
    """Base class of all user-facing sandreg errors."""


class MapError(SandregError):
    """A map file is missing, unreadable, corrupt or inconsistent."""


class GoalError(SandregError):
    """A goal is outside the map, in an obstacle, duplicated, unreachable, or too few.

    The message names the goal; :func:`sandreg.goals.validate_goals` also gives its parts, so
    that a caller can say the same in other words (the command line gives world coordinates)
    without reading the message.

    Attributes:
        index: the position of the goal at fault among the goals as given; None for an error
            about the set (fewer than two goals, a wrong shape) or from reading goals.
        point: that goal's ``(x, y)`` as given, where the message locates the goal there
            (``"goal 3 at (12, 40.5) ..."``); None otherwise (no goal, or one whose
            coordinates are not finite: they are in the reason).
        reason: what is wrong: the message's text after the goal's location (``"is inside an
            obstacle"``), or the whole message when it names no goal.
        label: how the message names the point: ``"goal 3"``, or ``"start"`` / ``"end"`` for
            a route's fixed ends (:func:`sandreg.goals.validate_route`); None when it names
            no point.

    Example::

        try:
            validate_goals(occupancy, goals)
        except GoalError as exc:
            print(exc.index, exc.point, exc.reason)  # 1 (300.0, 20.0) is outside the map ...
    """

    def __init__(
        self,
        message: str,
        *,
        index: int | None = None,
        point: tuple[float, float] | None = None,
        reason: str | None = None,
        label: str | None = None,
    ) -> None:
        super().__init__(message)
        self.index = index
        self.point = point
        self.reason = message if reason is None else reason
        self.label = label if label is not None else (None if index is None else f"goal {index}")

    def __reduce__(self) -> tuple[object, ...]:  # keep the fields across processes
        rebuild = functools.partial(
            type(self), index=self.index, point=self.point, reason=self.reason, label=self.label
        )
        return (rebuild, self.args)


class ScenarioError(SandregError):
    """An unknown or broken bundled scenario."""


class RegistryError(SandregError, KeyError):
    """An unknown name was asked of a registry (planners, tour solvers, ...)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class OutputError(SandregError):
    """An output path cannot be written."""


class OptionError(SandregError, ValueError):
    """A bad option name or value (a planner option, a command-line flag)."""


class Terminated(KeyboardInterrupt):
    """Raised by the command line's SIGTERM handler, so that ``finally`` blocks run (temporary
    files are removed, workers stopped) as on Ctrl-C; the command then exits with 143."""
