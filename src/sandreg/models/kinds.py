"""The kinds of network sandreg knows, one registry entry each (torch-free).

A :class:`ModelKind` says everything that differs between the S&Reg network (``sreg``: a
region and a length per goal pair) and the distance-field network (``field``: one distance
field per goal): its graph's outputs, its shipped files, its pair predictor, its network,
presets, loss and training data, and how it exports.  Everything else (the runtimes that
run a graph, :mod:`sandreg.models.backends`; loading, :func:`sandreg.models.runtime.
load_predictor`; checkpoints; training; the command line) is written once and asks the
kind.  A third kind of network is one more :func:`register_kind` call.

The torch side of a kind (network, presets, loss, dataset, export wrapper) is named by
dotted paths and imported only when asked for (:meth:`ModelKind.load`).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sandreg.registry import Registry


@dataclass(frozen=True)
class ModelKind:
    """One kind of network.

    Attributes:
        name: the ``model_name`` its checkpoints and ONNX files carry.
        title: for messages ("S&Reg", "distance-field").
        in_channels: channels of its ``uint8`` input image.
        outputs: its graph's outputs, by name, in order (the ONNX export's output names).
        shipped: the shipped weights each runtime runs (file names in
            ``sandreg/models/weights``); a runtime missing here has no shipped file.
        cpu_runtimes: what ``runtime="auto"`` tries on the CPU with ``.onnx`` weights, in
            order (``openvino-bf16``: OpenVINO only where it computes in bfloat16).
        predictor: ``"module:Class"`` of its pair predictor, built as
            ``Class(backend, batch_size=..., **options)``.
        predictor_options: the options that predictor takes beyond ``batch_size``.
        export_precisions: the precisions ``sandreg export-onnx`` writes it in.
        network, presets, loss, dataset, export_wrapper, torch_outputs: ``"module:name"``
            of its torch network class, its presets registry, its loss, its training
            dataset, the module that wraps it for ONNX export, and the function that turns
            the network's output into the graph's named outputs.
    """

    name: str
    title: str
    in_channels: int
    outputs: tuple[str, ...]
    shipped: Mapping[str, str]
    cpu_runtimes: tuple[str, ...]
    predictor: str
    predictor_options: tuple[str, ...] = ()
    export_precisions: tuple[str, ...] = ("fp32",)
    network: str = ""
    presets: str = ""
    loss: str = ""
    dataset: str = ""
    export_wrapper: str = ""
    torch_outputs: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def load(self, what: str) -> Any:
        """The object one of the dotted-path attributes names (imported now)."""
        target = getattr(self, what)
        if not target:
            raise AttributeError(f"the {self.title} network has no {what}")
        module, _, attr = target.partition(":")
        return getattr(importlib.import_module(module), attr)


MODEL_KINDS: Registry[ModelKind] = Registry("model kind")


def register_kind(kind: ModelKind) -> ModelKind:
    """Add a kind of network (its name must be new)."""
    return MODEL_KINDS.add(kind.name, kind)


def get_kind(name: str) -> ModelKind:
    """The kind called ``name``; an unknown name raises RegistryError listing the known."""
    return MODEL_KINDS.get(name)


register_kind(
    ModelKind(
        name="sreg",
        title="S&Reg",
        in_channels=3,
        outputs=("region", "length"),
        shipped={
            "torch": "sreg-compact.pt",
            "onnx": "sreg-compact.onnx",
            "openvino": "sreg-compact-fp32.onnx",
        },
        cpu_runtimes=("openvino-bf16", "onnx", "openvino"),
        predictor="sandreg.models.pairs:NetworkPairPredictor",
        export_precisions=("int8", "fp32"),
        network="sandreg.models.sreg:SRegNet",
        presets="sandreg.models.sreg:PRESETS",
        loss="sandreg.models.loss:geometric_loss",
        dataset="sandreg.train.data:PairTensors",
        export_wrapper="sandreg.models.export:InnerResolution",
        torch_outputs="sandreg.models.sreg:graph_outputs",
    )
)
register_kind(
    ModelKind(
        name="field",
        title="distance-field",
        in_channels=2,
        outputs=("field",),
        shipped={"onnx": "field-compact-fp32.onnx", "openvino": "field-compact-fp32.onnx"},
        cpu_runtimes=("openvino", "onnx"),
        predictor="sandreg.models.field_pairs:FieldPairPredictor",
        predictor_options=("band_rel", "band_px", "join"),
        export_precisions=("fp32",),
        network="sandreg.models.field:FieldNet",
        presets="sandreg.models.field:FIELD_PRESETS",
        loss="sandreg.models.field:field_loss",
        dataset="sandreg.train.data:FieldTensors",
        export_wrapper="sandreg.models.export:FieldInner",
        torch_outputs="sandreg.models.field:graph_outputs",
    )
)
