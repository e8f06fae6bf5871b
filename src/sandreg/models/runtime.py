"""Choosing and loading what runs the network, without importing torch unless it is needed.

* ``openvino``: OpenVINO on the CPU with the shipped ``sreg-compact-fp32.onnx`` (the float
  graph, batch norm folded), computing in bfloat16 where the CPU has it (AMX or AVX-512
  BF16), else in float32.  On this project's machines it is 2.3x faster than ONNX Runtime
  on the int8 file (docs/MODEL.md, Inference).  ``import openvino`` takes about 0.15 s.
* ``onnx``: ONNX Runtime on the CPU with the shipped int8 ``sreg-compact.onnx``.  Both
  ``.onnx`` files are written from the shipped PyTorch weights by ``sandreg export-onnx``.
  ``import onnxruntime`` takes about 0.1 s where ``import torch`` takes about 1.2 s, which
  is most of a short planning run.
* ``torch``: PyTorch (:class:`~sandreg.models.inference.Predictor`), for CUDA devices, for
  ``.pt`` checkpoints of your own, or where neither of the others is installed.
* ``auto`` (default): on the CPU with the shipped weights or an ``.onnx`` file,
  ``openvino`` when it is installed and the CPU computes in bfloat16, else ``onnx`` when
  ONNX Runtime is installed (where OpenVINO would compute in float32, ONNX Runtime's int8 is
  faster), else ``openvino``; otherwise ``torch``.  An ``.onnx`` file of your own runs in the
  runtime chosen, whichever its precision (OpenVINO runs int8 QDQ graphs too; its bf16 then
  applies to the layers left in float).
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
SHIPPED_FLOAT_ONNX = "sreg-compact-fp32.onnx"
RUNTIMES = ("auto", "openvino", "onnx", "torch")


class WeightsError(SandregError):
    """A weights file is missing, unreadable, or not a sandreg S&Reg model."""


def shipped_onnx_path(runtime: str = "onnx") -> Path:
    """The shipped ONNX file ``runtime`` runs: the int8 one for ``onnx``, the float one for
    ``openvino``."""
    name = SHIPPED_FLOAT_ONNX if runtime == "openvino" else SHIPPED_ONNX
    return Path(str(resources.files("sandreg.models") / "weights" / name))


def _onnx_file(path: str | os.PathLike[str] | None, runtime: str) -> Path:
    """``path``, or the shipped file ``runtime`` runs; a clear error when it is missing."""
    p = Path(path) if path is not None else shipped_onnx_path(runtime)
    if not p.is_file():
        raise WeightsError(f"weights file not found: {p}")
    return p


def _sreg_config(meta: dict[str, str], path: Path) -> dict[str, Any]:
    """The model config in an ONNX file's metadata, or a clear error if it is not ours."""
    if meta.get("model_name") != "sreg":
        raise WeightsError(f"{path} is not a sandreg S&Reg model (no sreg metadata)")
    try:
        config = json.loads(meta.get("config", "{}"))
    except ValueError:
        config = None
    if not isinstance(config, dict):
        raise WeightsError(f"{path} has a damaged model config in its metadata")
    return config


def _one_line(exc: BaseException) -> str:
    """A library's error message on one line (OpenVINO's span several)."""
    return " ".join(str(exc).split())[:300]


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

        p = _onnx_file(path, "onnx")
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
        self.meta: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        self.config = _sreg_config(self.meta, p)
        self.precision = f"onnx {self.meta.get('precision', '?')}"
        super().__init__(int(self.config.get("input_size", 256)), batch_size, lengths)
        self.path = p
        self.threads = opts.intra_op_num_threads

    def forward(self, x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        region, length = self.session.run(["region", "length"], {"image": x})
        return region[:, 0], length


class OpenVinoPredictor(NetworkPairPredictor):
    """The S&Reg network in OpenVINO (CPU); a pair predictor for the planners.

    The graph takes the drawn ``uint8`` inputs and scales them itself (the same float32
    values as ``x / 255``), so no float copy of the batch is made here.

    Args:
        path: an ``.onnx`` file written by ``sandreg export-onnx`` (default: the shipped
            float one, ``sreg-compact-fp32.onnx``).
        batch_size: pairs per forward pass.
        threads: inference threads (default: the cores this process may use).
        precision: ``auto`` (bf16 where the CPU has it, else f32), ``bf16`` or ``f32``: what
            OpenVINO computes the float layers in.
        lengths: ``region`` (default) or ``regression``
            (:class:`~sandreg.models.pairs.NetworkPairPredictor`).
    """

    name = "openvino"

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        batch_size: int = 8,
        threads: int | None = None,
        precision: str = "auto",
        lengths: str = "region",
    ) -> None:
        import openvino as ov
        from openvino.preprocess import PrePostProcessor

        if precision not in OPENVINO_PRECISIONS:
            choices = ", ".join(OPENVINO_PRECISIONS)
            raise OptionError(f"precision must be one of {choices}, got {precision!r}")
        p = _onnx_file(path, "openvino")
        core = ov.Core()
        if precision == "auto":
            precision = "bf16" if openvino_has_bf16(core) else "f32"
        try:
            model = core.read_model(str(p))
        except Exception as exc:  # openvino raises its own kinds on corrupt files
            raise WeightsError(f"cannot load ONNX weights {p}: {_one_line(exc)}") from None
        meta = {  # the ONNX file's metadata, as the ONNX reader keeps it
            key: str(model.get_rt_info(["framework", key]).astype(str))
            for key in ONNX_METADATA
            if model.has_rt_info(["framework", key])
        }
        self.meta = meta
        self.config = _sreg_config(meta, p)
        size = int(self.config.get("input_size", 256))
        self.threads = int(threads) if threads else default_threads()
        config = {
            "INFERENCE_NUM_THREADS": self.threads,
            "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_PRECISION_HINT": precision,
        }
        try:
            model.reshape({"image": [-1, 3, size, size]})
            ppp = PrePostProcessor(model)
            ppp.input("image").tensor().set_element_type(ov.Type.u8)
            ppp.input("image").preprocess().convert_element_type(ov.Type.f32).scale(255.0)
            compiled = core.compile_model(ppp.build(), "CPU", config)
            self._outputs = (compiled.output("region"), compiled.output("length"))
        except Exception as exc:
            raise WeightsError(
                f"{p} is not a (B, 3, {size}, {size}) image -> region, length graph: "
                f"{_one_line(exc)}"
            ) from None
        self.request = compiled.create_infer_request()
        super().__init__(size, batch_size, lengths)
        self.path = p
        self.precision = f"openvino {precision} ({meta.get('precision', '?')} graph)"

    def forward_uint8(
        self, x: NDArray[np.uint8]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        out = self.request.infer({"image": np.ascontiguousarray(x)}, share_inputs=True)
        region, length = (out[o] for o in self._outputs)
        return region[:, 0].copy(), np.array(length, dtype=np.float32).reshape(-1)

    def forward(self, x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        return self.forward_uint8(np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8))


OPENVINO_PRECISIONS = ("auto", "bf16", "f32")
ONNX_METADATA = ("model_name", "config", "precision", "source", "source_sha256")


def openvino_has_bf16(core: Any = None) -> bool:
    """Whether OpenVINO computes in bfloat16 on this CPU (False where OpenVINO is missing or
    its CPU plugin cannot say)."""
    try:
        if core is None:
            import openvino as ov

            core = ov.Core()
        return "BF16" in core.get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    except Exception:  # no openvino, or a plugin that fails to load: not the fast path
        return False


def onnxruntime_available() -> bool:
    return find_spec("onnxruntime") is not None


def openvino_available() -> bool:
    return find_spec("openvino") is not None


def resolve_runtime(runtime: str, device: str, weights: str | os.PathLike[str] | None) -> str:
    """The runtime ``auto`` stands for, or a clear error for an impossible choice."""
    if runtime not in RUNTIMES:
        raise OptionError(f"runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
    suffix = Path(weights).suffix.lower() if weights is not None else ""
    if suffix not in ("", ".onnx", ".pt"):
        raise OptionError(f"weights must be a .pt or .onnx file, got {weights}")
    on_cpu = device == "cpu"
    if runtime == "auto":
        runtime = "torch"
        if on_cpu and suffix in ("", ".onnx"):
            if openvino_available() and openvino_has_bf16():
                runtime = "openvino"
            elif onnxruntime_available():
                runtime = "onnx"
            elif openvino_available():
                runtime = "openvino"
        if suffix == ".onnx" and runtime == "torch":
            runtime = "onnx"  # its own clear error below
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
        if runtime == "onnx" and not onnxruntime_available():
            raise OptionError("the onnx runtime needs onnxruntime (pip install onnxruntime)")
        if runtime == "openvino" and not openvino_available():
            raise OptionError("the openvino runtime needs openvino (pip install openvino)")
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
    if chosen == "openvino":
        return OpenVinoPredictor(
            weights, batch_size=batch_size or 8, threads=threads, lengths=lengths
        )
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
