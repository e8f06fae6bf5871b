"""Choosing and loading what runs the network, without importing torch unless it is needed.

* ``openvino``: OpenVINO on the CPU with the shipped ``sreg-compact-fp32.onnx`` (the float
  graph, batch norm folded), computing in bfloat16 where the CPU has it (AMX or AVX-512
  BF16), else in float32.  Computing in bfloat16 it is faster than ONNX Runtime on the int8
  file, and ``import openvino`` is quick (docs/MODEL.md, Inference on the CPU).
* ``onnx``: ONNX Runtime on the CPU with the shipped int8 ``sreg-compact.onnx``.  Both
  ``.onnx`` files are written from the shipped PyTorch weights by ``sandreg export-onnx``.
  ``import onnxruntime`` is quick where ``import torch`` is most of a short planning run
  (docs/MODEL.md, Inference on the CPU).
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
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg._extras import MissingExtra, available, install_hint, require
from sandreg.errors import OptionError, SandregError
from sandreg.models.field_pairs import BAND_PX, BAND_REL, FieldPairPredictor
from sandreg.models.pairs import NetworkPairPredictor

SHIPPED_ONNX = "sreg-compact.onnx"
SHIPPED_FLOAT_ONNX = "sreg-compact-fp32.onnx"
SHIPPED_FIELD_ONNX = "field-compact-fp32.onnx"
RUNTIMES = ("auto", "openvino", "onnx", "torch")


class WeightsError(SandregError):
    """A weights file is missing, unreadable, or not a sandreg S&Reg model."""


def shipped_onnx_path(runtime: str = "onnx") -> Path:
    """The shipped ONNX file ``runtime`` runs: the int8 one for ``onnx``, the float one for
    ``openvino``, the distance-field model for ``field``."""
    name = {"openvino": SHIPPED_FLOAT_ONNX, "field": SHIPPED_FIELD_ONNX}.get(runtime, SHIPPED_ONNX)
    return Path(str(resources.files("sandreg.models") / "weights" / name))


def _onnx_file(path: str | os.PathLike[str] | None, runtime: str) -> Path:
    """``path``, or the shipped file ``runtime`` runs; a clear error when it is missing."""
    p = Path(path) if path is not None else shipped_onnx_path(runtime)
    if path is None and runtime == "field" and not p.is_file():
        raise WeightsError(
            "no distance-field network is shipped: give one with --weights FILE.onnx "
            "(sandreg train --model field, then sandreg export-onnx --precision fp32; "
            "docs/MODEL.md)"
        )
    if not p.is_file():
        raise WeightsError(f"weights file not found: {p}")
    return p


def _model_config(meta: dict[str, str], path: Path, model_name: str = "sreg") -> dict[str, Any]:
    """The model config in an ONNX file's metadata, or a clear error if it is not ours."""
    if meta.get("model_name") != model_name:
        what = "distance-field" if model_name == "field" else "S&Reg"
        raise WeightsError(f"{path} is not a sandreg {what} model (no {model_name} metadata)")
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
        spin: let idle worker threads spin (faster on an idle machine, much slower when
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
        ort = require("onnxruntime", "the onnx runtime")
        p = _onnx_file(path, "onnx")
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.intra_op_num_threads = int(threads) if threads else default_threads()
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        # Idle worker threads spin by default; when another process holds a core they spin
        # against it and inference slows sharply. Not spinning costs a little on an idle
        # machine and keeps inference far quicker under load
        # (docs/experiments/2026-12-14-cpu-inference-threads.md).
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        try:
            self.session = ort.InferenceSession(
                str(p), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own kinds on corrupt files
            raise WeightsError(f"cannot load ONNX weights {p}: {exc}") from None
        self.meta: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        self.config = _model_config(self.meta, p)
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
        threads: inference threads (default: the cores this process may use, and one: the
            faster, batch by batch; :class:`ThreadPolicy`).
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
        c = _OpenVinoGraph(path, "openvino", ("region", "length"), threads, precision, batch_size)
        self.meta, self.config, self.threads = c.meta, c.config, c.threads
        self._outputs = c.outputs
        self.graph = c
        super().__init__(c.size, batch_size, lengths)
        self.path = c.path
        self.precision = c.precision

    def forward_uint8(
        self, x: NDArray[np.uint8]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        out = self.graph.infer(x)
        region, length = (out[o] for o in self._outputs)
        return region[:, 0].copy(), np.array(length, dtype=np.float32).reshape(-1)

    def forward(self, x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        return self.forward_uint8(np.rint(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8))


class OpenVinoFieldPredictor(FieldPairPredictor):
    """A distance-field network (``sandreg export-onnx`` of a field checkpoint) in OpenVINO;
    a pair predictor for the ``sreg-field`` planner (:mod:`sandreg.models.field_pairs`).

    Args:
        path: the ``.onnx`` file (default: the shipped ``field-compact-fp32.onnx``).
        batch_size: goals per forward pass.
        threads, precision: as :class:`OpenVinoPredictor`'s.
        band_rel, band_px, lengths, join: as
            :class:`~sandreg.models.field_pairs.FieldPairPredictor`'s.
    """

    name = "field"

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        batch_size: int = 8,
        threads: int | None = None,
        precision: str = "auto",
        band_rel: float = BAND_REL,
        band_px: float = BAND_PX,
        lengths: str = "region",
        join: bool = True,
    ) -> None:
        c = _OpenVinoGraph(path, "field", ("field",), threads, precision, batch_size)
        self.meta, self.config, self.threads = c.meta, c.config, c.threads
        self._output = c.outputs[0]
        self.graph = c
        super().__init__(
            c.size, batch_size, band_rel=band_rel, band_px=band_px, lengths=lengths, join=join
        )
        self.path = c.path
        self.precision = c.precision

    def forward_fields(self, x: NDArray[np.uint8]) -> NDArray[np.float32]:
        out = self.graph.infer(x)
        return np.array(out[self._output][:, 0], dtype=np.float32)


class _OpenVinoGraph:
    """An ONNX file of ``sandreg export-onnx`` compiled by OpenVINO for uint8 images
    ``(B, C, S, S)`` (scaled by 1/255 inside the graph), with the named outputs; with
    ``warm_batch``, each compiled copy runs one batch of that size at once."""

    def __init__(
        self,
        path: str | os.PathLike[str] | None,
        runtime: str,
        outputs: tuple[str, ...],
        threads: int | None,
        precision: str,
        warm_batch: int = 0,
    ) -> None:
        from sandreg._native import keep_signal_stack

        with keep_signal_stack():
            self._build(path, runtime, outputs, threads, precision, warm_batch)

    def _build(
        self,
        path: str | os.PathLike[str] | None,
        runtime: str,
        outputs: tuple[str, ...],
        threads: int | None,
        precision: str,
        warm_batch: int,
    ) -> None:
        ov = require("openvino", "the openvino runtime")
        from openvino.preprocess import PrePostProcessor

        if precision not in OPENVINO_PRECISIONS:
            choices = ", ".join(OPENVINO_PRECISIONS)
            raise OptionError(f"precision must be one of {choices}, got {precision!r}")
        p = _onnx_file(path, runtime)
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
        self.config = _model_config(meta, p, "field" if runtime == "field" else "sreg")
        size = int(self.config.get("input_size", 256))
        channels = int(self.config.get("in_channels", 3))
        self.threads = int(threads) if threads else default_threads()
        # threads=None on several cores: a graph compiled for all of them and one for a single
        # thread, the faster chosen batch by batch (ThreadPolicy); their outputs are the same
        counts = [self.threads, 1] if threads is None and self.threads > 1 else [self.threads]
        try:
            model.reshape({"image": [-1, channels, size, size]})
            ppp = PrePostProcessor(model)
            ppp.input("image").tensor().set_element_type(ov.Type.u8)
            ppp.input("image").preprocess().convert_element_type(ov.Type.f32).scale(255.0)
            built = ppp.build()
            compiled = [
                core.compile_model(
                    built,
                    "CPU",
                    {
                        "INFERENCE_NUM_THREADS": n,
                        "PERFORMANCE_HINT": "LATENCY",
                        "INFERENCE_PRECISION_HINT": precision,
                    },
                )
                for n in counts
            ]
            for c in compiled:  # each named output exists (else: not our graph)
                for name in outputs:
                    c.output(name)
            self.outputs = outputs
        except Exception as exc:
            raise WeightsError(
                f"{p} is not a (B, {channels}, {size}, {size}) image -> {', '.join(outputs)} "
                f"graph: {_one_line(exc)}"
            ) from None
        requests = [(n, c.create_infer_request()) for n, c in zip(counts, compiled)]
        if warm_batch > 0:
            # a compiled copy's first batch takes several times a later one
            # (docs/experiments/2026-12-14-cpu-inference-threads.md); pay it while loading
            zeros = np.zeros((warm_batch, channels, size, size), np.uint8)
            for _, request in requests:
                request.infer({"image": zeros}, share_inputs=True)
        self.policy = ThreadPolicy(requests)
        self.warm_batch = int(warm_batch)
        self.size = size
        self.path = p
        self.precision = f"openvino {precision} ({meta.get('precision', '?')} graph)"

    def infer(self, x: NDArray[np.uint8]) -> dict[str, NDArray[Any]]:
        """The graph's outputs (by name) for the uint8 batch ``x``.  Only full batches (of
        ``warm_batch``, when given) teach the thread policy: OpenVINO's first run of a new
        batch shape takes longer than later ones
        (docs/experiments/2026-12-14-cpu-inference-threads.md), which would mislead it."""
        n = len(x)
        full = n >= self.warm_batch
        out = self.policy.infer({"image": np.ascontiguousarray(x)}, n, learn=full)
        return {name: np.asarray(out[name]) for name in self.outputs}


class ThreadPolicy:
    """Runs each batch on one of several compiled copies of a graph (different thread
    counts, the same outputs bit for bit: tested), choosing by the time per item measured.

    Each copy is tried once, then the one with the lowest recent time per item (an
    exponential average) runs, and every ``probe_every``-th batch runs another, so that a
    change of load is seen.  Why: on a small CPU OpenVINO on all its cores is faster than on
    one thread while idle, but slower while another process holds a core (docs/MODEL.md,
    Inference on the CPU); no fixed count is best in both cases.
    """

    def __init__(self, requests: list[tuple[int, Any]], probe_every: int = 16) -> None:
        self.requests = requests
        self.probe_every = int(probe_every)
        self.per_item: list[float | None] = [None] * len(requests)
        self.runs = [0] * len(requests)
        self._batches = 0

    def choose(self) -> int:
        """The index of the copy the next batch runs on."""
        if None in self.per_item:
            return self.per_item.index(None)
        best, n = self._best(), len(self.per_item)
        if n > 1 and self._batches % self.probe_every == self.probe_every - 1:
            turn = self._batches // self.probe_every % (n - 1)  # the other copies in turn
            return (best + 1 + turn) % n
        return best

    def infer(self, inputs: dict[str, Any], items: int, *, learn: bool = True) -> Any:
        """Run one batch of ``items`` on the chosen copy; with ``learn``, its time per item
        updates the copy's average and the batch counts towards the next probe (a batch
        that does not learn runs on the best copy known)."""
        i = self.choose() if learn else self._best()
        t0 = time.perf_counter()
        out = self.requests[i][1].infer(inputs, share_inputs=True)
        self.runs[i] += 1
        if learn:
            per = (time.perf_counter() - t0) / max(items, 1)
            old = self.per_item[i]
            self.per_item[i] = per if old is None else 0.5 * old + 0.5 * per
            self._batches += 1
        return out

    def _best(self) -> int:
        known = [(t, i) for i, t in enumerate(self.per_item) if t is not None]
        return min(known)[1] if known else 0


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
    return available("onnxruntime")


def openvino_available() -> bool:
    return available("openvino")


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
        if runtime == "torch" and suffix != ".pt" and on_cpu and not available("torch"):
            raise MissingExtra(
                "the learned planners need a network runtime (ONNX Runtime or OpenVINO), "
                f"and none is installed: {install_hint('openvino')}"
            )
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
            raise MissingExtra(
                f"the onnx runtime needs onnxruntime, which is not installed: "
                f"{install_hint('onnxruntime')}"
            )
        if runtime == "openvino" and not openvino_available():
            raise MissingExtra(
                f"the openvino runtime needs openvino, which is not installed: "
                f"{install_hint('openvino')}"
            )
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
    torch = require("torch", "the torch runtime (.pt weights, CUDA devices)")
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
