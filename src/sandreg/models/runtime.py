"""Loading a network as a pair predictor: one :func:`load_predictor` for every kind of network
and every runtime, without importing torch unless the runtime is PyTorch.

* ``openvino``: OpenVINO on the CPU with the shipped float graph (batch norm folded),
  computing in bfloat16 where the CPU has it (AMX or AVX-512 BF16), else in float32.
  Computing in bfloat16 it is faster than ONNX Runtime on the int8 file, and
  ``import openvino`` is quick (docs/MODEL.md, Inference on the CPU).
* ``onnx``: ONNX Runtime on the CPU (the shipped S&Reg file for it is int8).  The ``.onnx``
  files are written from PyTorch weights by ``sandreg export-onnx``.
* ``torch``: PyTorch, for CUDA devices and ``.pt`` checkpoints.
* ``auto`` (default): on the CPU with the shipped weights or an ``.onnx`` file, the first of
  the kind's CPU runtimes that is installed (:attr:`~sandreg.models.kinds.ModelKind.
  cpu_runtimes`; for S&Reg: OpenVINO where it computes in bfloat16, else ONNX Runtime's
  int8, else OpenVINO); otherwise ``torch``.  An ``.onnx`` file of your own runs in the
  runtime chosen, whichever its precision (OpenVINO runs int8 QDQ graphs too).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from sandreg._extras import MissingExtra, available, install_hint, require
from sandreg.errors import OptionError
from sandreg.models.backends import (
    BACKENDS,
    OPENVINO_PRECISIONS,
    WeightsError,
    openvino_has_bf16,
    shipped_path,
    weights_file,
)
from sandreg.models.kinds import ModelKind, get_kind
from sandreg.prediction import PairPredictor

RUNTIMES = ("auto", "openvino", "onnx", "torch")
PRECISIONS = ("auto", "bf16", "f32", "fp32")
"""What a network computes in: ``auto`` (bf16 where the hardware has it), ``bf16``, or
float32 (``f32`` or ``fp32``, both accepted)."""

__all__ = [
    "OPENVINO_PRECISIONS",
    "PRECISIONS",
    "RUNTIMES",
    "WeightsError",
    "check_device",
    "load_predictor",
    "onnxruntime_available",
    "openvino_available",
    "resolve_runtime",
    "shipped_path",
]


def onnxruntime_available() -> bool:
    return available("onnxruntime")


def openvino_available() -> bool:
    return available("openvino")


def _cpu_choice(kind: ModelKind) -> str | None:
    """The first of the kind's CPU runtimes that can run here, or None."""
    for choice in kind.cpu_runtimes:
        if choice == "openvino-bf16":
            if openvino_available() and openvino_has_bf16():
                return "openvino"
        elif available({"onnx": "onnxruntime"}.get(choice, choice)):
            return choice
    return None


def resolve_runtime(
    runtime: str,
    device: str,
    weights: str | os.PathLike[str] | None,
    kind: str | ModelKind = "sreg",
) -> str:
    """The runtime ``auto`` stands for, or a clear error for an impossible choice."""
    k = kind if isinstance(kind, ModelKind) else get_kind(kind)
    if runtime not in RUNTIMES:
        raise OptionError(f"runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
    suffix = Path(weights).suffix.lower() if weights is not None else ""
    if suffix not in ("", ".onnx", ".pt"):
        raise OptionError(f"weights must be a .pt or .onnx file, got {weights}")
    on_cpu = device == "cpu"
    if runtime == "auto":
        runtime = "torch"
        if on_cpu and suffix in ("", ".onnx"):
            choice = _cpu_choice(k)
            if choice is not None:
                runtime = choice
            elif suffix == ".onnx" or "torch" not in k.shipped or not available("torch"):
                raise MissingExtra(
                    "the learned planners need a network runtime (ONNX Runtime or OpenVINO), "
                    f"and none is installed: {install_hint('openvino')}"
                )
    if runtime in ("onnx", "openvino"):
        if not on_cpu:
            raise OptionError(
                f"the {runtime} runtime runs on the CPU only, not on device {device!r}"
            )
        if suffix == ".pt":
            raise OptionError(
                f"the {runtime} runtime needs .onnx weights, got {weights} "
                "(see sandreg export-onnx)"
            )
        module = "onnxruntime" if runtime == "onnx" else "openvino"
        if not available(module):
            raise MissingExtra(
                f"the {runtime} runtime needs {module}, which is not installed: "
                f"{install_hint(module)}"
            )
    if runtime == "torch" and suffix == ".onnx":
        raise OptionError("the torch runtime needs .pt weights, not an .onnx file")
    return runtime


def load_predictor(
    kind: str = "sreg",
    runtime: str = "auto",
    weights: str | os.PathLike[str] | None = None,
    *,
    device: str = "cpu",
    batch_size: int | None = None,
    threads: int | None = None,
    precision: str = "auto",
    **options: Any,
) -> PairPredictor:
    """A network of ``kind`` as a pair predictor (its shipped weights when ``weights`` is
    None), run by ``runtime``.

    Args:
        kind: a registered kind of network (:mod:`sandreg.models.kinds`: ``sreg``, ``field``).
        runtime: ``auto``, ``openvino``, ``onnx`` or ``torch`` (module docstring).
        weights: an ``.onnx`` file of ``sandreg export-onnx`` or a ``.pt`` checkpoint.
        device: ``cpu`` or ``cuda[:N]`` (``cuda`` runs PyTorch).
        batch_size: inputs per forward pass (default 8; 16 in PyTorch).
        threads: inference threads (default: the cores this process may use).
        precision: :data:`PRECISIONS` (OpenVINO's and PyTorch's; ONNX Runtime runs the
            file's own).
        options: the kind's predictor options (e.g. a field network's ``band_rel``).

    Raises:
        OptionError: an impossible choice, or an option the kind's predictor does not take.
        MissingExtra: the runtime is not installed.
        WeightsError: the weights are missing or not a network of ``kind``.
    """
    k = get_kind(kind)
    unknown = sorted(set(options) - set(k.predictor_options))
    if unknown:
        takes = ", ".join(k.predictor_options) or "none"
        raise OptionError(
            f"the {k.title} network has no option {unknown[0]!r} (its options: {takes})"
        )
    if batch_size is not None and batch_size < 1:
        raise OptionError(f"batch_size must be >= 1, got {batch_size}")
    if threads is not None and threads < 1:
        raise OptionError(f"threads must be >= 1, got {threads}")
    if precision not in PRECISIONS:
        raise OptionError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    chosen = resolve_runtime(runtime, device, weights, k)
    # one name per precision for every runtime: OpenVINO calls float32 f32, PyTorch fp32
    precision = {"fp32": "f32"}.get(precision, precision) if chosen != "torch" else precision
    precision = {"f32": "fp32"}.get(precision, precision) if chosen == "torch" else precision
    if chosen == "torch":
        check_device(device)
    path = weights_file(k, chosen, weights)
    batch = batch_size or (16 if chosen == "torch" else 8)
    backend = BACKENDS.get(chosen)(
        path, k, device=device, threads=threads, batch_size=batch, precision=precision
    )
    predictor: PairPredictor = k.load("predictor")(backend, batch_size=batch, **options)
    return predictor


def check_device(device: str) -> None:
    """Refuse a device this machine does not have, with one clear line."""
    if device == "cpu":
        return
    torch = require("torch", f"device {device!r}")
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise OptionError(f"unknown device {device!r} (use cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise OptionError(f"device {device!r} is not available: this machine has no CUDA GPU")
    if dev.type not in ("cpu", "cuda"):
        raise OptionError(f"device {device!r} is not supported (use cpu, cuda or cuda:N)")
