"""Argument types that validate at parse time, so that a bad value is one line and exit 2."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any


def bounded(
    kind: type,
    what: str,
    *,
    low: float | None = None,
    high: float | None = None,
    strict_low: bool = False,
) -> Callable[[str], Any]:
    """A parser of ``kind`` (int or float) values, finite and within the given bounds."""

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        ok = math.isfinite(value)
        ok = ok and (low is None or (value > low if strict_low else value >= low))
        ok = ok and (high is None or value <= high)
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    parse.__name__ = what
    return parse


nonneg_int = bounded(int, "an integer >= 0", low=0)
positive_int = bounded(int, "an integer >= 1", low=1)
nonneg_float = bounded(float, "a number >= 0", low=0.0)
positive_float = bounded(float, "a number > 0", low=0.0, strict_low=True)
unit_float = bounded(float, "a number in [0, 1]", low=0.0, high=1.0)


def int_range(low: int, high: int) -> Callable[[str], Any]:
    """An integer from ``low`` to ``high`` (the message spells the range out)."""
    return bounded(int, f"an integer from {low:,} to {high:,}", low=low, high=high)


workers_int = int_range(1, 1024)
"""Processes or threads: more than 1024 is a typo, not a machine."""


def device(text: str) -> str:
    """``cpu``, ``cuda`` or ``cuda:N`` that this machine has (torch is imported only here)."""
    from sandreg.errors import OptionError
    from sandreg.models.runtime import check_device

    try:
        check_device(text)
    except OptionError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def name_list(what: str, known: Callable[[], Sequence[str]]) -> Callable[[str], str]:
    """A comma-separated list of at least one name, each among ``known()``."""

    def parse(text: str) -> str:
        names = [s.strip() for s in text.split(",") if s.strip()]
        if not names:
            raise argparse.ArgumentTypeError(f"expected at least one {what}, got {text!r}")
        choices = list(known())
        for name in names:
            if name not in choices:
                raise argparse.ArgumentTypeError(
                    f"unknown {what} {name!r}; choose from: {', '.join(choices)}"
                )
        return ",".join(names)

    parse.__name__ = f"list of {what}s"
    return parse


def loss_weights(text: str) -> tuple[float, ...]:
    """Three or four comma-separated finite numbers >= 0, not all 0 (loss weights)."""
    parts = [s.strip() for s in text.split(",")]
    try:
        values = [float(s) for s in parts]
    except ValueError:
        values = []
    if len(values) not in (3, 4) or not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError(
            f"expected three or four comma-separated numbers >= 0, got {text!r}"
        )
    if not any(values):
        raise argparse.ArgumentTypeError(f"the weights cannot all be 0, got {text!r}")
    return tuple(values)
