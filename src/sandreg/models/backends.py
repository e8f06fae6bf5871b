"""What runs a network's graph: one backend per runtime, the same for every kind of network.

A backend takes a batch of drawn ``uint8`` input images ``(B, C, S, S)`` and returns the
graph's named outputs (:attr:`sandreg.models.kinds.ModelKind.outputs`) as float32 arrays.
Pair predictors (:mod:`sandreg.models.pairs`, :mod:`sandreg.models.field_pairs`) are built
on a backend, so any kind of network runs in any runtime:

* ``openvino``: OpenVINO on the CPU, computing in bfloat16 where the CPU has it (AMX or
  AVX-512 BF16), else in float32; the graph scales the ``uint8`` inputs itself.  Several
  compiled copies with different thread counts, the faster chosen batch by batch
  (:class:`ThreadPolicy`).
* ``onnx``: ONNX Runtime on the CPU (the shipped S&Reg file for it is int8).
* ``torch``: PyTorch on a checkpoint (``.pt``), on the CPU or CUDA; imports torch.

Adding a runtime (e.g. TensorRT) is one class with :meth:`Backend.forward` and one
:data:`BACKENDS` entry.  Torch is imported only by the ``torch`` backend.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sandreg._cpu import usable_cpus
from sandreg._extras import require
from sandreg.errors import OptionError, SandregError
from sandreg.models.kinds import ModelKind
from sandreg.registry import Registry

OPENVINO_PRECISIONS = ("auto", "bf16", "f32")
ONNX_METADATA = ("model_name", "config", "precision", "source", "source_sha256")


class WeightsError(SandregError):
    """A weights file is missing, unreadable, or not a sandreg model of the kind asked for."""


class Backend(Protocol):
    """A compiled graph of one kind of network, ready to run batches.

    Attributes:
        name: the runtime (``openvino``, ``onnx``, ``torch``).
        kind: the kind of network.
        path: the weights file.
        config: the network's configuration (its init arguments).
        input_size: ``S``, the side of the input images.
        precision: what it computes in, for reports.
        threads: the threads it runs on.
    """

    name: str
    kind: ModelKind
    path: Path
    config: dict[str, Any]
    input_size: int
    precision: str
    threads: int

    def forward(self, x: NDArray[np.uint8]) -> dict[str, NDArray[np.float32]]:
        """The graph's outputs, by name, for the ``(B, C, S, S)`` uint8 batch ``x``."""
        ...


BackendFactory = Callable[..., Backend]
BACKENDS: Registry[BackendFactory] = Registry("runtime", sort=False)
"""Runtime name -> ``factory(path, kind, *, device, threads, batch_size, precision)``."""


def shipped_path(kind: ModelKind, runtime: str) -> Path:
    """The shipped weights file of ``kind`` that ``runtime`` runs (it may be absent)."""
    name = kind.shipped.get(runtime) or kind.shipped.get("openvino") or ""
    return Path(str(resources.files("sandreg.models") / "weights" / name))


def weights_file(kind: ModelKind, runtime: str, path: str | os.PathLike[str] | None) -> Path:
    """``path``, or the shipped file ``runtime`` runs; a clear error when it is missing."""
    if path is None and runtime not in kind.shipped and "openvino" not in kind.shipped:
        raise WeightsError(f"no {kind.title} network is shipped for the {runtime} runtime")
    p = Path(path) if path is not None else shipped_path(kind, runtime)
    if path is None and not p.is_file():
        raise WeightsError(
            f"no {kind.title} network is shipped: give one with --weights FILE.onnx "
            f"(sandreg train --model {kind.name}, then sandreg export-onnx; docs/MODEL.md)"
        )
    if not p.is_file():
        raise WeightsError(f"weights file not found: {p}")
    return p


def onnx_config(meta: dict[str, str], path: Path, kind: ModelKind) -> dict[str, Any]:
    """The model config in an ONNX file's metadata, or a clear error if it is not a
    ``kind`` network of sandreg's."""
    if meta.get("model_name") != kind.name:
        raise WeightsError(f"{path} is not a sandreg {kind.title} model (no {kind.name} metadata)")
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


class OnnxBackend:
    """A graph in ONNX Runtime on the CPU.

    Args:
        path: an ``.onnx`` file written by ``sandreg export-onnx``.
        kind: the network's kind (its metadata must say so).
        threads: intra-op threads (default: the cores this process may use).
        spin: let idle worker threads spin (faster on an idle machine, much slower when
            another process holds a core; default off).
    """

    name = "onnx"

    def __init__(
        self, path: Path, kind: ModelKind, *, threads: int | None = None, spin: bool = False
    ) -> None:
        ort = require("onnxruntime", "the onnx runtime")
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.intra_op_num_threads = int(threads) if threads else usable_cpus()
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        # Idle worker threads spin by default; when another process holds a core they spin
        # against it and inference slows sharply. Not spinning costs a little on an idle
        # machine and keeps inference far quicker under load
        # (docs/experiments/2026-12-14-cpu-inference-threads.md).
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        try:
            self.session = ort.InferenceSession(
                str(path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own kinds on corrupt files
            raise WeightsError(f"cannot load ONNX weights {path}: {exc}") from None
        self.kind = kind
        self.meta: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        self.config = onnx_config(self.meta, path, kind)
        self.input_size = int(self.config.get("input_size", 256))
        self.precision = f"onnx {self.meta.get('precision', '?')}"
        self.path = path
        self.threads = opts.intra_op_num_threads
        names = {o.name for o in self.session.get_outputs()}
        if not set(kind.outputs) <= names:
            raise WeightsError(
                f"{path} is not a {kind.title} graph (outputs {', '.join(sorted(names))})"
            )

    def forward(self, x: NDArray[np.uint8]) -> dict[str, NDArray[np.float32]]:
        xf = x.astype(np.float32) / np.float32(255.0)
        out = self.session.run(list(self.kind.outputs), {"image": xf})
        return dict(zip(self.kind.outputs, out))


class OpenVinoBackend:
    """A graph in OpenVINO on the CPU (:class:`_OpenVinoGraph`).

    Args:
        path: an ``.onnx`` file written by ``sandreg export-onnx``.
        kind: the network's kind.
        threads: inference threads (default: the cores this process may use, and one: the
            faster, batch by batch; :class:`ThreadPolicy`).
        precision: ``auto`` (bf16 where the CPU has it, else f32), ``bf16`` or ``f32``: what
            OpenVINO computes the float layers in.
        warm_batch: run one batch of this size on each compiled copy while loading.
    """

    name = "openvino"

    def __init__(
        self,
        path: Path,
        kind: ModelKind,
        *,
        threads: int | None = None,
        precision: str = "auto",
        warm_batch: int = 0,
    ) -> None:
        self.graph = _OpenVinoGraph(path, kind, threads, precision, warm_batch)
        self.kind = kind
        self.meta, self.config, self.threads = (
            self.graph.meta,
            self.graph.config,
            self.graph.threads,
        )
        self.input_size = self.graph.size
        self.path = self.graph.path
        self.precision = self.graph.precision

    def forward(self, x: NDArray[np.uint8]) -> dict[str, NDArray[np.float32]]:
        out = self.graph.infer(x)
        return {name: np.array(out[name], dtype=np.float32) for name in self.kind.outputs}


class TorchBackend:
    """A network in PyTorch, from a checkpoint (imports torch).

    Args:
        path: a ``.pt`` checkpoint of ``kind``.
        kind: the network's kind.
        device: ``cpu`` or ``cuda[:N]``.
        threads: intra-op threads (default: torch's).
        precision: ``auto`` (bf16 where the hardware has it), ``bf16`` or ``fp32``.
        model: an already loaded network (then ``path`` is only for reports).
    """

    name = "torch"

    def __init__(
        self,
        path: Path,
        kind: ModelKind,
        *,
        device: str = "cpu",
        threads: int | None = None,
        precision: str = "auto",
        model: Any = None,
    ) -> None:
        torch = require("torch", "the torch runtime (.pt weights, CUDA devices)")
        from sandreg.models.checkpoint import load_model
        from sandreg.models.precision import resolve_precision

        if threads:
            torch.set_num_threads(int(threads))
        self.kind = kind
        self.model = model if model is not None else load_model(path, model_name=kind.name)
        self.model = self.model.to(device).eval()
        self.model.to(memory_format=torch.channels_last)
        self.device = device
        self.path = path
        self.config = self.model.config.to_dict()
        self.input_size = int(self.model.config.input_size)
        self.precision = resolve_precision(precision, device)
        self.threads = torch.get_num_threads()
        self._outputs = kind.load("torch_outputs")

    def forward(self, x: NDArray[np.uint8]) -> dict[str, NDArray[np.float32]]:
        import torch

        from sandreg.models.precision import autocast

        size, c = self.input_size, self.kind.in_channels
        if x.shape[1:] != (c, size, size):
            raise ValueError(f"inputs must be ({c}, {size}, {size}), got {x.shape[1:]}")
        xf = x.astype(np.float32) / np.float32(255.0)
        with torch.inference_mode():
            t = torch.from_numpy(np.ascontiguousarray(xf)).to(self.device)
            t = t.contiguous(memory_format=torch.channels_last)
            with autocast(self.device, self.precision):
                out = self._outputs(self.model, t)
            return {k: v.float().cpu().numpy() for k, v in out.items()}


def _onnx_backend(
    path: Path, kind: ModelKind, *, device: str, threads: int | None, **_: Any
) -> Backend:
    return OnnxBackend(path, kind, threads=threads)


def _openvino_backend(
    path: Path,
    kind: ModelKind,
    *,
    device: str,
    threads: int | None,
    batch_size: int,
    precision: str = "auto",
    **_: Any,
) -> Backend:
    return OpenVinoBackend(path, kind, threads=threads, precision=precision, warm_batch=batch_size)


def _torch_backend(
    path: Path,
    kind: ModelKind,
    *,
    device: str,
    threads: int | None,
    precision: str = "auto",
    **_: Any,
) -> Backend:
    return TorchBackend(path, kind, device=device, threads=threads, precision=precision)


BACKENDS.add("openvino", _openvino_backend)
BACKENDS.add("onnx", _onnx_backend)
BACKENDS.add("torch", _torch_backend)


class _OpenVinoGraph:
    """An ONNX file of ``sandreg export-onnx`` compiled by OpenVINO for uint8 images
    ``(B, C, S, S)`` (scaled by 1/255 inside the graph), with the named outputs; with
    ``warm_batch``, each compiled copy runs one batch of that size at once."""

    def __init__(
        self,
        path: Path,
        kind: ModelKind,
        threads: int | None,
        precision: str,
        warm_batch: int = 0,
    ) -> None:
        from sandreg._native import keep_signal_stack

        with keep_signal_stack():
            self._build(path, kind, threads, precision, warm_batch)

    def _build(
        self,
        p: Path,
        kind: ModelKind,
        threads: int | None,
        precision: str,
        warm_batch: int,
    ) -> None:
        ov = require("openvino", "the openvino runtime")
        from openvino.preprocess import PrePostProcessor

        if precision not in OPENVINO_PRECISIONS:
            choices = ", ".join(OPENVINO_PRECISIONS)
            raise OptionError(f"precision must be one of {choices}, got {precision!r}")
        outputs = kind.outputs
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
        self.config = onnx_config(meta, p, kind)
        size = int(self.config.get("input_size", 256))
        channels = int(self.config.get("in_channels", kind.in_channels))
        self.threads = int(threads) if threads else usable_cpus()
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
