"""``sandreg export-onnx``: the network as an ONNX file that ONNX Runtime runs without torch.

The graph takes ``image`` ``(B, 3, S, S)`` float32 in [0, 1] and returns ``region``
``(B, 1, S, S)`` probabilities and ``length`` ``(B,)`` normalised by ``S * sqrt(2)``, exactly
as :class:`~sandreg.models.sreg.SRegNet` does.  Its metadata holds ``model_name`` ("sreg"),
the model's ``config`` (JSON) and the SHA-256 of the ``.pt`` file it came from.

With ``fp16_weights`` (the default for shipping) every float weight is stored in half
precision behind a ``Cast`` to float32, which ONNX Runtime folds into float32 constants when
it loads the model: the file is half the size and the arithmetic stays float32 (the shipped
``.pt`` weights are fp16 already, so nothing is lost).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sandreg._atomic import atomic_path
from sandreg.models.checkpoint import load_model, shipped_weights_path

OPSET = 17


class _Exported(torch.nn.Module):
    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.model(x)
        return out.region, out.length


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fp16_initializers(model: Any) -> None:
    """Store float32 initializers as float16 behind Cast nodes (folded back at load)."""
    import onnx
    from onnx import helper, numpy_helper

    graph = model.graph
    casts = []
    for init in list(graph.initializer):
        if init.data_type != onnx.TensorProto.FLOAT:
            continue
        arr = numpy_helper.to_array(init)
        if arr.size < 16:  # scalars and tiny vectors: not worth a node
            continue
        half_name = init.name + "__fp16"
        graph.initializer.remove(init)
        graph.initializer.append(numpy_helper.from_array(arr.astype(np.float16), half_name))
        casts.append(helper.make_node("Cast", [half_name], [init.name], to=onnx.TensorProto.FLOAT))
    for k, node in enumerate(casts):
        graph.node.insert(k, node)


def _export(model: torch.nn.Module, example: torch.Tensor, buf: io.BytesIO) -> None:
    torch.onnx.export(
        _Exported(model),
        (example,),
        buf,  # type: ignore[arg-type]  # a file object works too (torch documents it)
        input_names=["image"],
        output_names=["region", "length"],
        dynamic_axes={"image": {0: "batch"}, "region": {0: "batch"}, "length": {0: "batch"}},
        opset_version=OPSET,
        dynamo=False,
    )


def export_onnx(
    out: str | os.PathLike[str],
    weights: str | os.PathLike[str] | None = None,
    *,
    fp16_weights: bool = True,
) -> Path:
    """Write ``weights`` (default: the shipped ``.pt``) as an ONNX file at ``out``."""
    import onnx

    src = Path(weights) if weights is not None else shipped_weights_path()
    model = load_model(src).eval()
    size = model.config.input_size
    example = torch.rand(2, 3, size, size)
    buf = io.BytesIO()
    with warnings.catch_warnings():  # the input-shape check traces as a constant: as meant
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        _export(model, example, buf)
    proto = onnx.load_from_string(buf.getvalue())
    if fp16_weights:
        _fp16_initializers(proto)
    meta = {
        "model_name": model.model_name,
        "config": json.dumps(model.config.to_dict(), sort_keys=True),
        "source_sha256": _sha256(src),
        "source": src.name,
    }
    del proto.metadata_props[:]
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    target = Path(out)
    with atomic_path(target, suffix=".onnx") as tmp:
        onnx.save(proto, str(tmp))
    return target
