"""Checkpoints: the model's name and init arguments beside its weights, sealed by a checksum.

A checkpoint is an ordinary ``torch.save`` zip archive whose zip comment (the archive's last
bytes, which zip readers and ``torch.load`` skip) holds ``sandreg-sha256:<hex>``, the SHA-256
of every byte before it.  :func:`read_checkpoint` verifies it, so one flipped byte anywhere in
the file, or a file with no seal, is refused with a one-line :class:`CheckpointError`.  The
shipped weights are sealed like any checkpoint; a failed check on them says to reinstall.

The shipped weights live in ``sandreg/models/weights/`` and load by default.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from sandreg._atomic import atomic_path
from sandreg._files import sha256_file
from sandreg.errors import SandregError
from sandreg.models.kinds import MODEL_KINDS, get_kind

SHIPPED_WEIGHTS = "sreg-compact.pt"

SEAL_MAGIC = b"sandreg-sha256:"
SEAL_LEN = len(SEAL_MAGIC) + 64
_EOCD = b"PK\x05\x06"  # a zip archive's end-of-central-directory record: 22 bytes + comment
_EOCD_LEN = 22


def network_class(model_name: str) -> Any:
    """The network class of a kind (:mod:`sandreg.models.kinds`); each has a
    ``config_class`` with ``from_dict``/``to_dict``."""
    return get_kind(model_name).load("network")


class CheckpointError(SandregError):
    """A checkpoint file is missing, corrupt or not a sandreg model."""


def shipped_weights_path() -> Path:
    return Path(str(resources.files("sandreg.models") / "weights" / SHIPPED_WEIGHTS))


def seal_file(path: str | os.PathLike[str]) -> str:
    """Append the checksum to a file just written by ``torch.save`` and fsync it.

    Returns the digest.  The file must be a zip archive without a comment (as torch writes).
    """
    with open(path, "r+b") as fh:
        size = fh.seek(0, os.SEEK_END)
        fh.seek(size - _EOCD_LEN)
        eocd = fh.read(_EOCD_LEN)
        if len(eocd) != _EOCD_LEN or eocd[:4] != _EOCD or eocd[20:22] != b"\0\0":
            raise CheckpointError(f"cannot seal {path}: not a zip archive without a comment")
        fh.seek(size - 2)
        fh.write(SEAL_LEN.to_bytes(2, "little"))
        fh.flush()
        digest = sha256_file(fh, size)
        fh.seek(size)
        fh.write(SEAL_MAGIC + digest.encode("ascii"))
        fh.flush()
        os.fsync(fh.fileno())
    return digest


def verify_file(path: str | os.PathLike[str]) -> bool:
    """Check a checkpoint's seal: True when sealed and intact, False when it carries no seal
    (written by an older sandreg); raises CheckpointError when the check fails."""
    p = Path(path)
    with open(p, "rb") as fh:
        size = fh.seek(0, os.SEEK_END)
        if size >= SEAL_LEN + _EOCD_LEN:
            fh.seek(size - SEAL_LEN - _EOCD_LEN)
            tail = fh.read()
            eocd, trailer = tail[:_EOCD_LEN], tail[_EOCD_LEN:]
            if eocd[:4] == _EOCD and int.from_bytes(eocd[20:22], "little") == SEAL_LEN:
                if not trailer.startswith(SEAL_MAGIC):
                    raise CheckpointError(f"checkpoint {p} is corrupted (its checksum is damaged)")
                expected = trailer[len(SEAL_MAGIC) :]
                if sha256_file(fh, size - SEAL_LEN).encode("ascii") != expected:
                    raise CheckpointError(
                        f"checkpoint {p} is corrupted (checksum mismatch); refusing to load it"
                    )
                return True
        fh.seek(max(0, size - _EOCD_LEN))
        tail = fh.read()
    if len(tail) == _EOCD_LEN and tail[:4] == _EOCD and tail[20:22] == b"\0\0":
        return False
    raise CheckpointError(
        f"cannot read weights {p}: not a readable PyTorch checkpoint (truncated or corrupted)"
    )


def write_checkpoint_file(path: str | os.PathLike[str], doc: dict[str, Any]) -> str:
    """Write ``doc`` to ``path`` (not atomically), sealed and fsynced; returns the digest."""
    torch.save(doc, path)
    return seal_file(path)


def checkpoint_doc(model: Any, **extra: Any) -> dict[str, Any]:
    return {
        "model_name": model.model_name,
        "config": model.config.to_dict(),
        "state_dict": model.state_dict(),
        **extra,
    }


def save_checkpoint(path: str | os.PathLike[str], model: Any, **extra: Any) -> None:
    """Save ``model`` (name, config, state) and any ``extra`` entries, atomically and sealed."""
    with atomic_path(path, suffix=".pt") as tmp:
        write_checkpoint_file(tmp, checkpoint_doc(model, **extra))


def _is_shipped(p: Path) -> bool:
    shipped = shipped_weights_path()
    return shipped.is_file() and p.resolve() == shipped.resolve()


def read_checkpoint(
    path: str | os.PathLike[str], model_name: str | None = "sreg"
) -> dict[str, Any]:
    """The checkpoint's document after verifying its checksum (raises CheckpointError);
    it must hold a ``model_name`` network (``sreg``: S&Reg, ``field``: a distance field;
    None: any kind of :mod:`sandreg.models.kinds`)."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"weights file not found: {p}")
    try:
        sealed = verify_file(p)
    except OSError as exc:
        raise CheckpointError(f"cannot read weights {p}: {exc.strerror or exc}") from None
    except CheckpointError:
        if _is_shipped(p):
            raise CheckpointError(
                f"the shipped weights {p} are corrupted (checksum mismatch); reinstall sandreg"
            ) from None
        raise
    if not sealed:
        raise CheckpointError(
            f"{p} carries no checksum: not a checkpoint sandreg wrote (it seals every one)"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch warns about what it then refuses
            doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on corrupt files, with long texts
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise CheckpointError(
            f"cannot read weights {p}: not a readable PyTorch checkpoint ({first})"
        ) from None
    names = MODEL_KINDS.names() if model_name is None else [model_name]
    if not isinstance(doc, dict) or doc.get("model_name") not in names:
        what = get_kind(model_name).title if model_name is not None else "model"
        raise CheckpointError(f"{p} is not a sandreg {what} checkpoint")
    for key in ("config", "state_dict"):
        if not isinstance(doc.get(key), dict):
            raise CheckpointError(f"checkpoint {p} is incomplete: it has no {key!r}")
    return doc


def _names(keys: list[str]) -> str:
    shown = ", ".join(keys[:3])
    return shown + (f" (+{len(keys) - 3} more)" if len(keys) > 3 else "")


def check_state_fits(
    model: torch.nn.Module, state: Mapping[str, Any], path: str | os.PathLike[str]
) -> None:
    """Raise a one-line CheckpointError when ``state`` lacks keys of ``model``, has keys it
    does not know, or holds tensors of the wrong shape."""
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    wrong = []
    for k, v in own.items():
        got = state.get(k)
        if k in state and (not isinstance(got, torch.Tensor) or got.shape != v.shape):
            shape = list(got.shape) if isinstance(got, torch.Tensor) else type(got).__name__
            wrong.append(f"{k} (file {shape}, model {list(v.shape)})")
    parts = []
    if missing:
        parts.append(f"missing {_names(missing)}")
    if unexpected:
        parts.append(f"unexpected {_names(unexpected)}")
    if wrong:
        parts.append(f"wrong shape {_names(wrong)}")
    if parts:
        raise CheckpointError(
            f"checkpoint {path} does not fit its model configuration: {'; '.join(parts)}"
        )


def model_config_of(doc: dict[str, Any], path: str | os.PathLike[str]) -> Any:
    """The checkpoint's model configuration (an :class:`SRegConfig` for an S&Reg
    checkpoint; raises a one-line CheckpointError)."""
    try:
        return network_class(doc["model_name"]).config_class.from_dict(doc["config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {path} has a broken model configuration ({type(exc).__name__}: {exc})"
        ) from None


def model_from_checkpoint(doc: dict[str, Any], path: str | os.PathLike[str]) -> Any:
    """A model built from the checkpoint's configuration holding its weights (as float):
    an :class:`SRegNet` for an S&Reg checkpoint."""
    config = model_config_of(doc, path)
    try:
        model = network_class(doc["model_name"])(config)
    except (TypeError, ValueError, RuntimeError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise CheckpointError(
            f"checkpoint {path} has a broken model configuration ({first})"
        ) from None
    state = {
        k: v.float() if isinstance(v, torch.Tensor) and v.is_floating_point() else v
        for k, v in doc["state_dict"].items()
    }
    check_state_fits(model, state, path)
    model.load_state_dict(state)
    return model


def load_model(
    path: str | os.PathLike[str] | None = None, *, device: str = "cpu", model_name: str = "sreg"
) -> Any:
    """Load a ``model_name`` model from a checkpoint (the shipped weights when ``path`` is
    None), in eval mode: an :class:`SRegNet` by default."""
    p = path if path is not None else shipped_weights_path()
    model = model_from_checkpoint(read_checkpoint(p, model_name), p)
    return model.to(device).eval()


def export_weights(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], *, half: bool = True, **info: Any
) -> None:
    """Strip a training checkpoint to name, config and (fp16) weights for shipping (sealed)."""
    doc = read_checkpoint(src, None)
    model_from_checkpoint(doc, src)  # refuse a checkpoint that does not fit its config
    state = {
        k: (v.half() if half and v.is_floating_point() else v) for k, v in doc["state_dict"].items()
    }
    kept: dict[str, Any] = {
        k: doc[k] for k in ("epoch", "data_checksum", "train_config", "train_families") if k in doc
    }
    out = {
        "model_name": doc["model_name"],
        "config": doc["config"],
        "state_dict": state,
        "info": {**kept, **info},
    }
    with atomic_path(dst, suffix=".pt") as tmp:
        write_checkpoint_file(tmp, out)
