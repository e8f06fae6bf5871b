"""Argument types that validate at parse time, so that a bad value is one line and exit 2."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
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
