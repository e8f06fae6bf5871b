"""The S&Reg network, its loss, checkpoints and runtimes.

The PyTorch parts (network, loss, checkpoints, the torch backend)
load on first use, so that torch-free code (:mod:`sandreg.models.pairs`,
:mod:`sandreg.models.runtime`, used by the planners) can be imported without paying for
``import torch``.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "load_predictor": "sandreg.models.runtime",
    "get_kind": "sandreg.models.kinds",
    "load_model": "sandreg.models.checkpoint",
    "save_checkpoint": "sandreg.models.checkpoint",
    "shipped_weights_path": "sandreg.models.checkpoint",
    "geometric_loss": "sandreg.models.loss",
    "PRESETS": "sandreg.models.sreg",
    "SRegConfig": "sandreg.models.sreg",
    "SRegNet": "sandreg.models.sreg",
    "SRegOutput": "sandreg.models.sreg",
    "preset": "sandreg.models.sreg",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sandreg.models' has no attribute {name!r}")
