"""The S&Reg network, its loss and checkpoints (needs PyTorch)."""

from sandreg.models.checkpoint import load_model, save_checkpoint, shipped_weights_path
from sandreg.models.loss import geometric_loss
from sandreg.models.sreg import PRESETS, SRegConfig, SRegNet, SRegOutput, preset

__all__ = [
    "PRESETS",
    "SRegConfig",
    "SRegNet",
    "SRegOutput",
    "geometric_loss",
    "load_model",
    "preset",
    "save_checkpoint",
    "shipped_weights_path",
]
