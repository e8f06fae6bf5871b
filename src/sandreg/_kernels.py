"""The exact geometry's compiled kernels, by name, imported on first use.

The kernels are numba functions (``cache=True``, compiled on first use and cached; see
:mod:`sandreg._numba_cache`).  Reaching them through :func:`kernels` keeps numba out of
``import sandreg`` and of modules that only need the kernels in some of their functions.
"""

from __future__ import annotations

import importlib
from typing import Any

# kernel name -> (numba module, attribute)
_JIT = {
    "point_free_fixed": ("sandreg.geometry._segjit", "point_free_fixed"),
    "points_free_fixed": ("sandreg.geometry._segjit", "points_free_fixed"),
    "segment_free_fixed": ("sandreg.geometry._segjit", "segment_free_fixed"),
    "segments_free_fixed": ("sandreg.geometry._segjit", "segments_free_fixed"),
    "build_tables": ("sandreg.geometry.sweep", "build_tables"),
    "corner_edges_sweep": ("sandreg.geometry.sweep", "corner_edges_sweep"),
    "query_edges": ("sandreg.geometry._oraclejit", "_query_edges"),
    "dijkstra": ("sandreg.geometry._oraclejit", "_dijkstra"),
    "astar": ("sandreg.geometry._oraclejit", "_astar"),
    "free_components": ("sandreg.geometry._oraclejit", "_free_components"),
}
NAMES = tuple(_JIT)


class Kernels:
    """The kernels by name (attributes ``segment_free_fixed``, ``dijkstra``...)."""

    def __getattr__(self, name: str) -> Any:
        if name not in _JIT:
            raise AttributeError(name)
        mod, attr = _JIT[name]
        fn = getattr(importlib.import_module(mod), attr)
        setattr(self, name, fn)
        return fn


_KERNELS = Kernels()


def kernels() -> Kernels:
    """The kernels (numba's; they release the GIL where they are marked ``nogil``)."""
    return _KERNELS
