"""Strict JSON: every file sandreg writes parses with strict parsers (no NaN, no Infinity)."""

from __future__ import annotations

import json
import math
from typing import IO, Any

import numpy as np


def strict(obj: Any) -> Any:
    """``obj`` with non-finite floats as None, numpy scalars and arrays as Python values."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    if isinstance(obj, np.generic):
        return strict(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dump(obj: Any, fh: IO[str], *, indent: int | None = 1) -> None:
    """Write ``obj`` as strict JSON (see :func:`strict`) and a final newline."""
    json.dump(strict(obj), fh, indent=indent, allow_nan=False)
    fh.write("\n")
