"""The S&Reg network: shapes, the presets, the loss, checkpoints, a training step.

The 99M-parameter ``paper`` preset's real forward pass and the compact network's training
step and round trip at 256 px are slow; the default run checks the paper preset on the meta
device and a tiny network of input size 64."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from sandreg.errors import RegistryError
from sandreg.models import PRESETS, SRegNet, geometric_loss, preset
from sandreg.models.checkpoint import load_model, save_checkpoint
from sandreg.models.loss import PATH_LOG_FLOOR, dice_loss, path_recall_loss
from sandreg.models.sreg import SRegConfig, SRegOutput


@pytest.mark.parametrize("name", ["compact", pytest.param("paper", marks=pytest.mark.slow)])
def test_output_shapes(name) -> None:
    torch.manual_seed(0)
    model = SRegNet(preset(name)).eval()
    with torch.no_grad():
        out = model(torch.rand(2, 3, 256, 256))
    assert isinstance(out, SRegOutput)
    assert out.region_logits.shape == (2, 1, 256, 256)
    assert out.region.shape == (2, 1, 256, 256)
    assert out.length.shape == (2,)
    assert torch.all((out.region >= 0) & (out.region <= 1))


@pytest.mark.slow
def test_paper_preset_matches_the_paper() -> None:
    m = SRegNet(PRESETS["paper"])
    assert m.encoder.out_channels == (64, 128, 256, 512, 1024)
    fc1 = m.reg_head.fc[1]
    assert fc1.in_features == 65536 and fc1.out_features == 1024  # 16 x 16 x 256 flattened
    assert 95e6 < m.n_parameters() < 105e6
    assert len(m.decoder.se) == 4  # on the bottleneck and after the first three decode blocks
    assert all(se.fc1.out_channels == se.fc1.in_channels // 16 for se in m.decoder.se)
    assert SRegNet(PRESETS["compact"]).n_parameters() < 6e6


def test_bad_input_shape_and_preset() -> None:
    m = SRegNet(preset("compact"))
    with pytest.raises(ValueError, match=r"expected input \(B, 3, 256, 256\)"):
        m(torch.rand(1, 3, 128, 128))
    with pytest.raises(RegistryError, match="compact, paper"):
        preset("huge")


def test_loss_equals_hand_computation() -> None:
    logits = torch.tensor([[[[0.0, 2.0], [-1.0, 1.0]]]])
    target = torch.tensor([[[[0.0, 1.0], [0.0, 1.0]]]])
    out = SRegOutput(logits, torch.sigmoid(logits), torch.tensor([0.5]))
    p = [0.5, 1 / (1 + math.exp(-2)), 1 / (1 + math.exp(1)), 1 / (1 + math.exp(-1))]
    y = [0, 1, 0, 1]
    bce = -np.mean([yi * math.log(pi) + (1 - yi) * math.log(1 - pi) for pi, yi in zip(p, y)])
    dice = 1 - 2 * sum(pi * yi for pi, yi in zip(p, y)) / (
        sum(yi * yi for yi in y) + sum(pi * pi for pi in p)
    )
    mse = (0.5 - 0.8) ** 2
    terms = geometric_loss(out, target, torch.tensor([0.8]), alphas=(1.0, 2.0, 0.5), eps=0.0)
    assert float(terms.bce) == pytest.approx(bce, rel=1e-6)
    assert float(terms.dice) == pytest.approx(dice, rel=1e-6)
    assert float(terms.mse) == pytest.approx(mse, rel=1e-6)
    expected = math.log(bce) + 2 * math.log(dice) + 0.5 * math.log(mse)
    assert float(terms.total) == pytest.approx(expected, rel=1e-6)
    assert float(dice_loss(target, target)) == pytest.approx(0.0, abs=1e-6)


def test_path_recall_term_is_the_uncovered_share_of_the_path() -> None:
    logits = torch.tensor([[[[0.0, 2.0], [-1.0, 1.0]]]])
    target = torch.tensor([[[[0.0, 1.0], [0.0, 1.0]]]])
    path = torch.tensor([[[[0.0, 1.0], [1.0, 0.0]]]])
    out = SRegOutput(logits, torch.sigmoid(logits), torch.tensor([0.5]))
    p = torch.sigmoid(logits)[0, 0]
    recall = 1 - (float(p[0, 1]) + float(p[1, 0])) / 2
    three = geometric_loss(out, target, torch.tensor([0.8]), alphas=(1.0, 2.0, 0.5), eps=0.0)
    four = geometric_loss(
        out, target, torch.tensor([0.8]), alphas=(1.0, 2.0, 0.5, 0.3), eps=0.0, path=path
    )
    assert float(four.path) == pytest.approx(recall, rel=1e-6)
    assert float(four.total) == pytest.approx(
        float(three.total) + 0.3 * math.log(recall + PATH_LOG_FLOOR)
    )
    # path_floor: 0 is the plain log of the term (it pulls as 1 / L); negative is refused
    bare = geometric_loss(
        out, target, torch.tensor([0.8]), (1.0, 2.0, 0.5, 0.3), eps=0.0, path=path, path_floor=0
    )
    assert float(bare.total) == pytest.approx(float(three.total) + 0.3 * math.log(recall))
    with pytest.raises(ValueError, match="path_floor"):
        geometric_loss(out, target, torch.tensor([0.8]), (1, 1, 0.1, 0.5), path=path, path_floor=-1)
    # a region that covers the whole path has nothing left to recall
    sure = SRegOutput(torch.full_like(logits, 30.0), torch.ones_like(logits), torch.tensor([0.5]))
    assert float(path_recall_loss(sure.region, path)) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="path mask"):
        geometric_loss(out, target, torch.tensor([0.8]), alphas=(1.0, 1.0, 0.1, 0.5))
    with pytest.raises(ValueError, match="three or four"):
        geometric_loss(out, target, torch.tensor([0.8]), alphas=(1.0, 1.0))


@pytest.mark.slow
def test_checkpoint_round_trip_is_exact(tmp_path) -> None:
    torch.manual_seed(1)
    cfg = dataclasses.replace(preset("compact"), head_hidden=64)
    m = SRegNet(cfg)
    with torch.no_grad():  # make batch-norm buffers non-trivial
        m.train()(torch.rand(2, 3, 256, 256))
    save_checkpoint(tmp_path / "m.pt", m, note="x")
    back = load_model(tmp_path / "m.pt")
    assert back.config == cfg
    for (k, a), (_, b) in zip(m.state_dict().items(), back.state_dict().items()):
        assert torch.equal(a, b), k
    x = torch.rand(1, 3, 256, 256)
    m.eval()
    with torch.no_grad():
        assert torch.equal(m(x).length, back(x).length)


def test_config_round_trip() -> None:
    for cfg in PRESETS.values():
        assert SRegConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.slow
def test_one_step_lowers_the_loss_on_a_fixed_batch() -> None:
    torch.manual_seed(0)
    m = SRegNet(dataclasses.replace(preset("compact"), dropout=0.0))
    opt = torch.optim.Adam(m.parameters(), lr=1e-5)  # larger first Adam steps overshoot MSE
    x = torch.rand(4, 3, 256, 256)
    y = (torch.rand(4, 1, 256, 256) > 0.7).float()
    length = torch.rand(4)
    before = geometric_loss(m(x), y, length).total
    opt.zero_grad()
    before.backward()
    opt.step()
    after = geometric_loss(m(x), y, length).total
    assert after.item() < before.item()


@pytest.mark.slow
def test_bf16_agrees_with_fp32() -> None:
    from sandreg.models.precision import cpu_has_fast_bf16

    if not cpu_has_fast_bf16():
        pytest.skip("no native bf16 on this CPU")
    torch.manual_seed(0)
    m = SRegNet(preset("compact")).eval()
    x = torch.rand(2, 3, 256, 256)
    with torch.no_grad():
        ref = m(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = m(x)
    assert torch.allclose(low.region.float(), ref.region, atol=0.05)
    assert torch.allclose(low.length.float(), ref.length, atol=0.05 * ref.length.abs().max())


# the default run's versions


TINY = SRegConfig(
    input_size=64, encoder_channels=(4, 8, 8, 8, 8), head_channels=(4, 4, 4, 4), head_hidden=16
)


def test_paper_preset_on_the_meta_device() -> None:
    """The paper's architecture and size, and its forward shapes, without its weights'
    memory or arithmetic (tensors on the meta device have shapes and no data)."""
    with torch.device("meta"):
        m = SRegNet(PRESETS["paper"]).eval()
        compact = SRegNet(PRESETS["compact"])
    assert m.encoder.out_channels == (64, 128, 256, 512, 1024)
    fc1 = m.reg_head.fc[1]
    assert fc1.in_features == 65536 and fc1.out_features == 1024  # 16 x 16 x 256 flattened
    assert 95e6 < m.n_parameters() < 105e6
    assert len(m.decoder.se) == 4  # on the bottleneck and after the first three decode blocks
    assert all(se.fc1.out_channels == se.fc1.in_channels // 16 for se in m.decoder.se)
    assert compact.n_parameters() < 6e6
    with torch.no_grad():
        out = m(torch.empty(2, 3, 256, 256, device="meta"))
    assert isinstance(out, SRegOutput)
    assert out.region_logits.shape == (2, 1, 256, 256)
    assert out.region.shape == (2, 1, 256, 256)
    assert out.length.shape == (2,)
    with pytest.raises(ValueError, match=r"expected input \(B, 3, 256, 256\)"):
        m(torch.empty(1, 3, 128, 128, device="meta"))


def test_small_checkpoint_round_trip_is_exact(tmp_path) -> None:
    torch.manual_seed(1)
    m = SRegNet(TINY)
    with torch.no_grad():  # make batch-norm buffers non-trivial
        m.train()(torch.rand(2, 3, 64, 64))
    save_checkpoint(tmp_path / "m.pt", m, note="x")
    back = load_model(tmp_path / "m.pt")
    assert back.config == TINY
    for (k, a), (_, b) in zip(m.state_dict().items(), back.state_dict().items()):
        assert torch.equal(a, b), k
    x = torch.rand(1, 3, 64, 64)
    m.eval()
    with torch.no_grad():
        assert torch.equal(m(x).length, back(x).length)
        assert torch.equal(m(x).region, back(x).region)


def test_one_step_lowers_the_loss_of_a_small_network() -> None:
    torch.manual_seed(0)
    m = SRegNet(dataclasses.replace(TINY, dropout=0.0))
    opt = torch.optim.Adam(m.parameters(), lr=1e-5)
    x = torch.rand(4, 3, 64, 64)
    y = (torch.rand(4, 1, 64, 64) > 0.7).float()
    length = torch.rand(4)
    before = geometric_loss(m(x), y, length).total
    opt.zero_grad()
    before.backward()
    opt.step()
    after = geometric_loss(m(x), y, length).total
    assert after.item() < before.item()


def test_bf16_agrees_with_fp32_on_a_small_network() -> None:
    from sandreg.models.precision import cpu_has_fast_bf16

    if not cpu_has_fast_bf16():
        pytest.skip("no native bf16 on this CPU")
    torch.manual_seed(0)
    m = SRegNet(TINY).eval()
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        ref = m(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = m(x)
    assert low.region.dtype == torch.bfloat16 or low.region_logits.dtype == torch.bfloat16
    assert torch.allclose(low.region.float(), ref.region, atol=0.05)
    assert torch.allclose(low.length.float(), ref.length, atol=0.05 * ref.length.abs().max())
