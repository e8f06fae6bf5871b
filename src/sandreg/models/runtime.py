"""Choosing and loading what runs the network, without importing torch unless it is needed.

* ``onnx``: ONNX Runtime on the CPU with the shipped ``sreg-compact.onnx`` (exported from the
  shipped PyTorch weights by ``sandreg export-onnx``).  ``import onnxruntime`` takes about
  0.2 s where ``import torch`` takes about 1.2 s, which is most of a short planning run.
* ``torch``: PyTorch (:class:`~sandreg.models.inference.Predictor`), for CUDA devices, for
  ``.pt`` checkpoints of your own, or where ONNX Runtime is not installed.
* ``auto`` (default): ``onnx`` for the CPU when ONNX Runtime is installed and the weights are
  the shipped ones or an ``.onnx`` file; otherwise ``torch``.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg.errors import OptionError, SandregError
from sandreg.models.pairs import NetworkPairPredictor

SHIPPED_ONNX = "sreg-compact.onnx"
RUNTIMES = ("auto", "onnx", "torch")


class WeightsError(SandregError):
    """A weights file is missing, unreadable, or not a sandreg S&Reg model."""


def shipped_onnx_path() -> Path:
    return Path(str(resources.files("sandreg.models") / "weights" / SHIPPED_ONNX))


def default_threads() -> int:
    """Intra-op threads: the cores this process may use (``os.sched_getaffinity``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class OnnxPredictor(NetworkPairPredictor):
    """The S&Reg network in ONNX Runtime (CPU); a pair predictor for the planners.

    Args:
        path: an ``.onnx`` file written by ``sandreg export-onnx`` (default: the shipped one).
        batch_size: pairs per forward pass.
        threads: intra-op threads (default: the cores this process may use).
        spin: let idle worker threads spin (faster on an idle machine, 2x slower when
            another process holds a core; default off).
        lengths: ``region`` (default) or ``regression``
            (:class:`~sandreg.models.pairs.NetworkPairPredictor`).
    """

    name = "onnx"

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        batch_size: int = 8,
        threads: int | None = None,
        spin: bool = False,
        lengths: str = "region",
    ) -> None:
        import onnxruntime as ort

        p = Path(path) if path is not None else shipped_onnx_path()
        if not p.is_file():
            raise WeightsError(f"weights file not found: {p}")
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.intra_op_num_threads = int(threads) if threads else default_threads()
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        # Idle worker threads spin by default; when another process holds a core they spin
        # against it and inference slows 2x (measured: 4.6 -> 9.6 ms a pair, 2 threads). Not
        # spinning costs 8% on an idle machine (5.0 ms) and keeps it at 6.3 ms under load.
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        try:
            self.session = ort.InferenceSession(
                str(p), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own kinds on corrupt files
            raise WeightsError(f"cannot load ONNX weights {p}: {exc}") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get("model_name") != "sreg":
            raise WeightsError(f"{p} is not a sandreg S&Reg model (no sreg metadata)")
        self.config: dict[str, Any] = json.loads(meta.get("config", "{}"))
        super().__init__(int(self.config.get("input_size", 256)), batch_size, lengths)
        self.path = p
        self.threads = opts.intra_op_num_threads

    def forward(self, x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        region, length = self.session.run(["region", "length"], {"image": x})
        return region[:, 0], length


def onnxruntime_available() -> bool:
    return find_spec("onnxruntime") is not None


def resolve_runtime(runtime: str, device: str, weights: str | os.PathLike[str] | None) -> str:
    """The runtime ``auto`` stands for, or a clear error for an impossible choice."""
    if runtime not in RUNTIMES:
        raise OptionError(f"runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
    suffix = Path(weights).suffix.lower() if weights is not None else ""
    if suffix not in ("", ".onnx", ".pt"):
        raise OptionError(f"weights must be a .pt or .onnx file, got {weights}")
    on_cpu = device == "cpu"
    if runtime == "auto":
        if suffix == ".onnx":
            runtime = "onnx"
        elif suffix == "" and on_cpu and onnxruntime_available() and shipped_onnx_path().is_file():
            runtime = "onnx"
        else:
            runtime = "torch"
    if runtime == "onnx":
        if not on_cpu:
            raise OptionError(f"the onnx runtime runs on the CPU only, not on device {device!r}")
        if suffix == ".pt":
            raise OptionError(
                f"the onnx runtime needs .onnx weights, got {weights} (see sandreg export-onnx)"
            )
        if not onnxruntime_available():
            raise OptionError("the onnx runtime needs onnxruntime (pip install onnxruntime)")
    if runtime == "torch" and suffix == ".onnx":
        raise OptionError("the torch runtime needs .pt weights, not an .onnx file")
    return runtime


def load_predictor(
    weights: str | os.PathLike[str] | None = None,
    *,
    device: str = "cpu",
    runtime: str = "auto",
    batch_size: int | None = None,
    threads: int | None = None,
    lengths: str = "region",
) -> NetworkPairPredictor:
    """The S&Reg network as a pair predictor (shipped weights when ``weights`` is None);
    ``lengths``: ``region`` or ``regression`` (:mod:`sandreg.models.pairs`)."""
    from sandreg.models.pairs import check_lengths

    check_lengths(lengths)
    chosen = resolve_runtime(runtime, device, weights)
    if chosen == "onnx":
        return OnnxPredictor(weights, batch_size=batch_size or 8, threads=threads, lengths=lengths)
    check_device(device)
    import torch

    from sandreg.models.checkpoint import load_model
    from sandreg.models.inference import Predictor

    if threads:
        torch.set_num_threads(int(threads))
    return Predictor(
        load_model(weights, device=device),
        device=device,
        batch_size=batch_size or 16,
        lengths=lengths,
    )


def check_device(device: str) -> None:
    """Refuse a device this machine does not have, with one clear line."""
    import torch

    try:
        dev = torch.device(device)
    except RuntimeError:
        raise OptionError(f"unknown device {device!r} (use cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise OptionError(f"device {device!r} is not available: this machine has no CUDA GPU")
    if dev.type not in ("cpu", "cuda"):
        raise OptionError(f"device {device!r} is not supported (use cpu, cuda or cuda:N)")
