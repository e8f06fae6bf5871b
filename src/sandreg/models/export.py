"""``sandreg export-onnx``: the network as an ONNX file that ONNX Runtime runs without torch.

The graph takes ``image`` ``(B, 3, S, S)`` float32 in [0, 1] and returns ``region``
``(B, 1, R, R)`` probabilities at the UNet's own resolution ``R = S / input_downsample``
(128 for the compact preset: the final bilinear upsampling is left to the caller, who
resamples to the map's grid anyway) and ``length`` ``(B,)`` normalised by ``S * sqrt(2)``,
the same length as :class:`~sandreg.models.sreg.SRegNet`'s.  One exact rewrite: each decode
block applies its 1x1 ``reduce`` convolution before the nearest x2 upsampling instead of
after (they commute), which is cheaper and lets ONNX Runtime keep its fast layouts.  Its
metadata holds ``model_name`` ("sreg"), the model's ``config`` (JSON), the precision and the
SHA-256 of the ``.pt`` file it came from.

Precisions:

* ``int8`` (shipped): static QDQ quantisation (per-channel int8 weights, uint8
  activations, percentile calibration on 256 inputs drawn from the map families the model
  was trained on (:func:`calibration_families`), seed 0), leaving the first convolution,
  the segmentation convolution and the fully connected layers in float.  Faster than
  float32 on the CPU; its speed and accuracy are measured in
  docs/experiments/2026-12-14-onnx-export-and-int8-calibration.md.
* ``fp32``: float32 throughout (batch norm folded into the convolutions by the exporter;
  lengths agree with PyTorch's to about 1e-4 relative).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray

from sandreg._atomic import atomic_path
from sandreg._files import sha256_file
from sandreg.models.blocks import DecodeBlock
from sandreg.models.checkpoint import load_model, read_checkpoint, shipped_weights_path
from sandreg.models.kinds import ModelKind, get_kind
from sandreg.models.sreg import SRegNet

OPSET = 17


PRECISIONS = ("int8", "fp32")
CALIBRATION_INPUTS = 256


class InnerResolution(torch.nn.Module):
    """:class:`SRegNet`'s forward pass, stopped before the final upsampling (see above)."""

    def __init__(self, model: SRegNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = self.model
        d = m.config.input_downsample
        if d > 1:
            x = F.avg_pool2d(x, d)
        feats = m.encoder(x)
        y = feats[-1]
        blocks: list[DecodeBlock] = list(m.decoder.blocks)  # type: ignore[arg-type]
        for se, block, skip in zip(m.decoder.se, blocks, reversed(feats[:-1])):
            # == block(se(y), skip): a 1x1 convolution commutes with nearest upsampling
            y = F.interpolate(block.reduce(se(y)), scale_factor=2, mode="nearest")
            y = block.convs(torch.cat([y, skip], dim=1))
        region = torch.sigmoid(m.seg_head(y))
        return region, m.reg_head(region)


class FieldInner(torch.nn.Module):
    """:class:`~sandreg.models.field.FieldNet`'s forward pass, stopped before the final
    upsampling: the field ``(B, 1, R, R)`` at the network's own resolution, normalised by
    the input's diagonal."""

    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        m: Any = self.model
        d = m.config.input_downsample
        if d > 1:
            x = F.avg_pool2d(x, d)
        return F.softplus(m.head(m.decoder(m.encoder(x))))


def _export(
    kind: ModelKind, model: torch.nn.Module, example: torch.Tensor, buf: io.BytesIO
) -> None:
    """The kind's export wrapper around ``model``, traced to ONNX with its named outputs."""
    names = list(kind.outputs)
    torch.onnx.export(
        kind.load("export_wrapper")(model),
        (example,),
        buf,  # type: ignore[arg-type]  # a file object works too
        input_names=["image"],
        output_names=names,
        dynamic_axes={n: {0: "batch"} for n in ["image", *names]},
        opset_version=OPSET,
        dynamo=False,
    )


def calibration_families(doc: dict[str, Any]) -> tuple[str, ...]:
    """The map families to calibrate a checkpoint on: those it records it was trained on
    (``train_families``, at the top level or in a shipped file's ``info``) that sandreg still
    draws, else the paper's seven, which checkpoints from before the record were trained on.

    Calibrating on families the model never saw costs accuracy: the shipped weights
    calibrated on all fourteen families have larger length errors than calibrated on
    their own seven (docs/experiments/2026-12-14-onnx-export-and-int8-calibration.md).
    """
    from sandreg.maps.families import PAPER_FAMILIES, list_families

    recorded = doc.get("train_families") or dict(doc.get("info") or {}).get("train_families")
    known = set(list_families())
    families = tuple(f for f in (recorded or ()) if f in known)
    return families or tuple(PAPER_FAMILIES)


def calibration_images(
    n: int = CALIBRATION_INPUTS, seed: int = 0, families: Sequence[str] | None = None
) -> NDArray[np.float32]:
    """``(n, 3, 256, 256)`` network inputs on maps of ``families`` in turn (default: all
    families), two random free goals each."""
    from sandreg.encoding import render_input
    from sandreg.maps.families import generate_map, list_families

    rng = np.random.default_rng(seed)
    fams = list(families) if families else list_families()
    out = np.empty((n, 3, 256, 256), dtype=np.float32)
    for k in range(n):
        occ = generate_map(fams[k % len(fams)], rng)
        rows, cols = np.nonzero(~occ)
        i, j = rng.choice(len(rows), 2, replace=False)
        a = np.array([cols[i] + 0.5, rows[i] + 0.5])
        b = np.array([cols[j] + 0.5, rows[j] + 0.5])
        out[k] = render_input(occ, a, b).astype(np.float32) / np.float32(255.0)
    return out


def _quantize_int8(proto: Any, workdir: Path, families: Sequence[str]) -> Any:
    """Static int8 QDQ quantisation of the float graph ``proto`` (see the module docstring)."""
    import onnx
    from onnxruntime.quantization.shape_inference import quant_pre_process

    src, prep, dst = workdir / "fp32.onnx", workdir / "prep.onnx", workdir / "int8.onnx"
    onnx.save(proto, str(src))
    quant_pre_process(str(src), str(prep), skip_symbolic_shape=True)
    nodes = [n for n in onnx.load(str(prep)).graph.node if n.op_type in ("Conv", "Gemm")]
    # float where quantisation costs accuracy: the input convolution, the region's
    # convolution and the length head's fully connected layers
    keep_float = [
        n.name for k, n in enumerate(nodes) if k == 0 or "seg_head" in n.name or n.op_type == "Gemm"
    ]
    with contextlib.redirect_stdout(io.StringIO()):  # the calibrator prints its settings
        _quantize(prep, dst, keep_float, calibration_images(families=families))
    return onnx.load(str(dst))


def _quantize(prep: Path, dst: Path, keep_float: list[str], images: NDArray[np.float32]) -> None:
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def __init__(self, images: NDArray[np.float32], batch: int = 8) -> None:
            self.batches = [images[i : i + batch] for i in range(0, len(images), batch)]
            self.it = iter(self.batches)

        def get_next(self) -> dict[str, NDArray[np.float32]] | None:
            x = next(self.it, None)
            return None if x is None else {"image": x}

        def rewind(self) -> None:
            self.it = iter(self.batches)

    quantize_static(
        str(prep),
        str(dst),
        Reader(images),
        quant_format=QuantFormat.QDQ,
        per_channel=True,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        calibrate_method=CalibrationMethod.Percentile,
        nodes_to_exclude=keep_float,
    )


def export_onnx(
    out: str | os.PathLike[str],
    weights: str | os.PathLike[str] | None = None,
    *,
    precision: str = "int8",
) -> Path:
    """Write ``weights`` (default: the shipped ``.pt``) as an ONNX file at ``out``."""
    import onnx

    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")

    src = Path(weights) if weights is not None else shipped_weights_path()
    doc = read_checkpoint(src, None)
    kind = get_kind(str(doc["model_name"]))
    if precision not in kind.export_precisions:
        raise ValueError(
            f"a {kind.title} model exports in {' or '.join(kind.export_precisions)} only"
        )
    model = load_model(src, model_name=kind.name).eval()
    families = calibration_families(doc)
    size = model.config.input_size
    example = torch.rand(2, model.config.in_channels, size, size)
    buf = io.BytesIO()
    with warnings.catch_warnings():  # the input-shape check traces as a constant: as meant
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        _export(kind, model, example, buf)
    proto = onnx.load_from_string(buf.getvalue())
    if precision == "int8":
        with tempfile.TemporaryDirectory() as tmp:
            proto = _quantize_int8(proto, Path(tmp), families)
    meta = {
        "model_name": model.model_name,
        "config": json.dumps(model.config.to_dict(), sort_keys=True),
        "source_sha256": sha256_file(src),
        "source": src.name,
        "precision": precision,
        "region_resolution": str(size // model.config.input_downsample),
    }
    if precision == "int8":
        meta["calibration_families"] = ",".join(families)
    del proto.metadata_props[:]
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    target = Path(out)
    with atomic_path(target, suffix=".onnx") as tmp:
        onnx.save(proto, str(tmp))
    return target
