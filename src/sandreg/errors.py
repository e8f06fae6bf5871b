"""Exceptions raised by sandreg.

Every error that a user can cause with bad input derives from :class:`SandregError`;
the command-line interface turns these into a one-line message and exit code 2.
"""

from __future__ import annotations


class SandregError(Exception):
    """Base class of all user-facing sandreg errors."""


class MapError(SandregError):
    """A map file is missing, unreadable, corrupt or inconsistent."""


class GoalError(SandregError):
    """A goal is outside the map, in an obstacle, duplicated, unreachable, or too few."""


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
