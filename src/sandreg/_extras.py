"""Optional dependencies, and the one-line error that names the extra which installs them.

The core package (maps, the exact oracle, tours, the sampling baselines, pictures of tours)
needs none of them.  The learned planners' CPU runtimes, training, figures, Ray and OMPL are
extras of the ``sandreg`` distribution::

    pip install "sandreg[learned]"   # ONNX Runtime and OpenVINO: sreg, sreg-field
    pip install "sandreg[train]"     # PyTorch and ONNX: train, export-onnx, .pt weights
    pip install "sandreg[plots]"     # matplotlib: data show/stats, evaluate, bench figures
    pip install "sandreg[fleet]"     # OR-Tools: several robots (--robots)
    pip install "sandreg[ros]"       # the ROS 2 node (sandreg ros)
"""

from __future__ import annotations

import importlib
from importlib.util import find_spec
from types import ModuleType

from sandreg.errors import SandregError

EXTRA_OF = {
    "onnxruntime": "learned",
    "openvino": "learned",
    "torch": "train",
    "onnx": "train",
    "matplotlib": "plots",
    "ray": "cluster",
    "ompl": "ompl",
    "rclpy": "ros",
    "ortools": "fleet",
}
"""Top-level module -> the extra of ``sandreg`` that installs it."""


class MissingExtra(SandregError):
    """An optional dependency a command needs is not installed."""


def install_hint(module: str) -> str:
    """``pip install "sandreg[extra]"`` for ``module`` (or ``pip install module``)."""
    extra = EXTRA_OF.get(module.split(".")[0])
    return f'pip install "sandreg[{extra}]"' if extra else f"pip install {module}"


def available(module: str) -> bool:
    """Whether ``module`` can be imported (without importing it)."""
    try:
        return find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require(module: str, what: str) -> ModuleType:
    """Import ``module``, or raise :class:`MissingExtra` saying that ``what`` needs it and
    which install provides it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        if exc.name is not None and exc.name.split(".")[0] != top:
            raise  # the module is there but one of its own dependencies is broken
        hint = install_hint(top)
        raise MissingExtra(f"{what} needs {top}, which is not installed: {hint}") from None
