"""Checkpoints: the model's name and init arguments beside its weights.

The shipped weights live in ``sandreg/models/weights/`` and load by default.
"""

from __future__ import annotations

import os
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from sandreg._atomic import atomic_path
from sandreg.errors import SandregError
from sandreg.models.sreg import SRegConfig, SRegNet

SHIPPED_WEIGHTS = "sreg-compact.pt"


class CheckpointError(SandregError):
    """A checkpoint file is missing, corrupt or not a sandreg model."""


def shipped_weights_path() -> Path:
    return Path(str(resources.files("sandreg.models") / "weights" / SHIPPED_WEIGHTS))


def save_checkpoint(path: str | os.PathLike[str], model: SRegNet, **extra: Any) -> None:
    """Save ``model`` (name, config, state) and any ``extra`` entries, atomically."""
    doc = {
        "model_name": model.model_name,
        "config": model.config.to_dict(),
        "state_dict": model.state_dict(),
        **extra,
    }
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(doc, tmp)


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"weights file not found: {p}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch warns about what it then refuses
            doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on corrupt files, with long texts
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise CheckpointError(
            f"cannot read weights {p}: not a readable PyTorch checkpoint ({first})"
        ) from None
    if not isinstance(doc, dict) or doc.get("model_name") != SRegNet.model_name:
        raise CheckpointError(f"{p} is not a sandreg S&Reg checkpoint")
    return doc


def load_model(path: str | os.PathLike[str] | None = None, *, device: str = "cpu") -> SRegNet:
    """Load a model from a checkpoint (the shipped weights when ``path`` is None), in eval mode."""
    doc = read_checkpoint(path if path is not None else shipped_weights_path())
    model = SRegNet(SRegConfig.from_dict(doc["config"]))
    state = {k: v.float() if v.is_floating_point() else v for k, v in doc["state_dict"].items()}
    model.load_state_dict(state)
    return model.to(device).eval()


def export_weights(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], *, half: bool = True, **info: Any
) -> None:
    """Strip a training checkpoint to name, config and (fp16) weights for shipping."""
    doc = read_checkpoint(src)
    state = {
        k: (v.half() if half and v.is_floating_point() else v) for k, v in doc["state_dict"].items()
    }
    kept: dict[str, Any] = {
        k: doc[k] for k in ("epoch", "data_checksum", "train_config") if k in doc
    }
    out = {
        "model_name": doc["model_name"],
        "config": doc["config"],
        "state_dict": state,
        "info": {**kept, **info},
    }
    with atomic_path(dst, suffix=".pt") as tmp:
        torch.save(out, tmp)
