"""``sandreg export-onnx``: the exported graph computes what the PyTorch network computes.

On the shipped network these are slow; the default run makes the same checks on a tiny
network of input size 64 (the same graph, of few channels)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sandreg.models import load_model
from sandreg.models.export import InnerResolution, export_onnx
from sandreg.models.runtime import load_predictor
from sandreg.scenarios import load_scenario


@pytest.fixture(scope="module")
def model():
    return load_model()


def _images(n: int = 4) -> np.ndarray:
    """``n`` drawn inputs of `complex` (uint8), as the runtimes take them."""
    from sandreg.encoding import render_input

    sc = load_scenario("complex")
    return np.stack([render_input(sc.map.occupied, sc.goals[k], sc.goals[k + 1]) for k in range(n)])


def _inputs(n: int = 4) -> torch.Tensor:
    return torch.from_numpy(_images(n).astype(np.float32) / 255.0)


@pytest.mark.slow
def test_inner_resolution_rewrite_is_exact(model) -> None:
    """Reduce-before-upsample gives the network's own pre-upsampling logits and lengths."""
    x = _inputs()
    seen = {}
    hook = model.seg_head.register_forward_hook(lambda m, i, o: seen.update(logits=o))
    with torch.no_grad():
        out = model(x)
        region, length = InnerResolution(model)(x)
    hook.remove()
    assert region.shape == (4, 1, 128, 128)
    torch.testing.assert_close(region, torch.sigmoid(seen["logits"]), atol=1e-5, rtol=0)
    torch.testing.assert_close(length, out.length, atol=1e-5, rtol=1e-5)


@pytest.mark.slow
def test_fp32_export_runs_in_onnxruntime_like_pytorch(model, tmp_path) -> None:
    path = export_onnx(tmp_path / "m.onnx", precision="fp32")
    onnx = load_predictor("sreg", "onnx", path)
    images = _images()
    x = torch.from_numpy(images.astype(np.float32) / 255.0)
    region, length = onnx.forward_uint8(images)
    with torch.no_grad():
        ref_region, ref_length = InnerResolution(model)(x)
    np.testing.assert_allclose(length, ref_length.numpy(), rtol=1e-3)  # folded batch norm
    np.testing.assert_allclose(region, ref_region[:, 0].numpy(), atol=1e-4)
    meta = onnx.backend.meta
    assert meta["precision"] == "fp32" and meta["region_resolution"] == "128"


def test_export_refuses_an_unknown_precision(tmp_path) -> None:
    with pytest.raises(ValueError, match="precision"):
        export_onnx(tmp_path / "m.onnx", precision="int4")
    assert not list(tmp_path.iterdir())


def test_int8_calibrates_on_the_families_a_model_was_trained_on() -> None:
    from sandreg.maps.families import PAPER_FAMILIES
    from sandreg.models.export import calibration_families

    assert calibration_families({}) == tuple(PAPER_FAMILIES)  # checkpoints before the record
    doc = {"train_families": ["caves", "cemp", "maze", "no-such-family"]}
    assert calibration_families(doc) == ("caves", "maze")
    assert calibration_families({"info": doc}) == ("caves", "maze")
    assert calibration_families({"train_families": ["cemp"]}) == tuple(PAPER_FAMILIES)


# the default run's versions, on a tiny network


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A tiny network (input size 64, regions at 32) with non-trivial batch-norm statistics,
    and its checkpoint."""
    import dataclasses

    from sandreg.models.checkpoint import save_checkpoint
    from sandreg.models.sreg import SRegNet, preset

    torch.manual_seed(0)
    cfg = dataclasses.replace(  # the compact network's design (inputs halved), narrow
        preset("compact"),
        input_size=64,
        encoder_channels=(4, 8, 8, 8, 8),
        head_channels=(4, 4, 4, 4),
        head_hidden=16,
    )
    assert cfg.input_downsample == 2
    m = SRegNet(cfg)
    with torch.no_grad():
        m.train()(torch.rand(4, 3, 64, 64))
    m.eval()
    path = tmp_path_factory.mktemp("small") / "m.pt"
    save_checkpoint(path, m)
    return m, path


def _small_images(n: int = 4) -> np.ndarray:
    """``n`` drawn 64 px inputs (uint8), as the runtimes take them."""
    from sandreg.encoding import render_input

    occ = load_scenario("complex").map.occupied[96:160, 96:160]
    free = np.argwhere(~occ)[:, ::-1] + 0.5
    return np.stack([render_input(occ, free[7 * k], free[-1 - 5 * k]) for k in range(n)])


def _small_inputs(n: int = 4) -> torch.Tensor:
    return torch.from_numpy(_small_images(n).astype(np.float32) / 255.0)


def test_inner_resolution_rewrite_is_exact_on_a_small_network(small) -> None:
    m, _ = small
    x = _small_inputs()
    seen = {}
    hook = m.seg_head.register_forward_hook(lambda mod, i, o: seen.update(logits=o))
    with torch.no_grad():
        out = m(x)
        region, length = InnerResolution(m)(x)
    hook.remove()
    assert region.shape == (4, 1, 32, 32)
    torch.testing.assert_close(region, torch.sigmoid(seen["logits"]), atol=1e-5, rtol=0)
    torch.testing.assert_close(length, out.length, atol=1e-5, rtol=1e-5)


def test_fp32_export_of_a_small_network_runs_in_onnxruntime_like_pytorch(small, tmp_path) -> None:
    m, weights = small
    path = export_onnx(tmp_path / "m.onnx", weights, precision="fp32")
    onnx = load_predictor("sreg", "onnx", path, threads=1)
    assert onnx.input_size == 64
    images = _small_images()
    x = torch.from_numpy(images.astype(np.float32) / 255.0)
    region, length = onnx.forward_uint8(images)
    with torch.no_grad():
        ref_region, ref_length = InnerResolution(m)(x)
    np.testing.assert_allclose(length, ref_length.numpy(), rtol=1e-3)  # folded batch norm
    np.testing.assert_allclose(region, ref_region[:, 0].numpy(), atol=1e-4)
    meta = onnx.backend.meta
    assert meta["precision"] == "fp32" and meta["region_resolution"] == "32"
