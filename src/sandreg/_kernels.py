"""Where the compiled kernels come from: the ahead-of-time build, or numba.

The exact geometry runs in numba kernels.  Importing numba and loading even cached kernels
costs about 0.6 s of CPU, most of a small job such as ``sandreg plan --planner oracle`` on a
bundled scenario.  So the package build also compiles the kernels a small job needs ahead of
time into the extension ``sandreg._aot`` (``python -m sandreg._aot_build``), which needs
only NumPy to load.  :func:`kernels` hands out that module when it is there and the job is
serial, and numba's kernels otherwise: numba's release the GIL, so large maps use threads.

``SANDREG_KERNELS=jit`` (or ``aot``) forces one of the two.
"""

from __future__ import annotations

import importlib
import os
import sys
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

    def __init__(self, source: str, module: Any = None) -> None:
        self.source = source  # "aot" or "jit"
        self._module = module

    def __getattr__(self, name: str) -> Any:
        if name not in _JIT:
            raise AttributeError(name)
        if self._module is not None:
            fn = getattr(self._module, name)
        else:
            mod, attr = _JIT[name]
            fn = getattr(importlib.import_module(mod), attr)
        setattr(self, name, fn)
        return fn


_JIT_KERNELS = Kernels("jit")
_AOT_KERNELS: Kernels | None = None
_AOT_TRIED = False


def aot_kernels() -> Kernels | None:
    """The ahead-of-time kernels, or None when the build has none (or they do not load)."""
    global _AOT_KERNELS, _AOT_TRIED
    if not _AOT_TRIED:
        _AOT_TRIED = True
        try:
            module = importlib.import_module("sandreg._aot")
        except ImportError:
            module = None
        if module is not None and all(hasattr(module, n) for n in NAMES):
            _AOT_KERNELS = Kernels("aot", module)
    return _AOT_KERNELS


def kernels(*, parallel: bool = False) -> Kernels:
    """The kernels to use: ahead-of-time ones for serial work when numba is not loaded yet."""
    force = os.environ.get("SANDREG_KERNELS", "")
    if force == "jit":
        return _JIT_KERNELS
    aot = aot_kernels()
    if force == "aot" and aot is not None:
        return aot
    if parallel or "numba" in sys.modules or aot is None:
        return _JIT_KERNELS
    return aot
