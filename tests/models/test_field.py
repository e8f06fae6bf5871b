"""The distance-field network: model, loss, its pair predictor cross-checked with
exact fields, its ONNX export in OpenVINO against torch."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from sandreg.encoding import render_field_input
from sandreg.geometry.discs import GOAL_RADIUS_PX, disc_mask
from sandreg.geometry.fields import geodesic_field
from sandreg.geometry.oracle import shortest_paths
from sandreg.geometry.regions import region_joins
from sandreg.maps.occupancy import OccupancyMap
from sandreg.models.field import FIELD_FLOOR, FieldConfig, FieldNet, FieldOutput, field_loss
from sandreg.models.field_pairs import FieldPairPredictor
from sandreg.models.kinds import get_kind
from sandreg.models.runtime import load_predictor
from sandreg.planners.lengths import RegionLengths
from sandreg.scenarios import load_scenario

TINY = FieldConfig(encoder_channels=(4, 8, 8, 8, 8))


def test_field_net_shapes_and_bad_input() -> None:
    m = FieldNet(TINY).eval()
    out = m(torch.rand(3, 2, 256, 256))
    assert isinstance(out, FieldOutput)
    assert out.field.shape == (3, 1, 256, 256)
    assert (out.field >= 0).all()  # softplus: a distance is never negative
    with pytest.raises(ValueError, match=r"expected input \(B, 2, 256, 256\)"):
        m(torch.rand(1, 3, 256, 256))
    with pytest.raises(ValueError, match="divisible"):
        FieldNet(dataclasses.replace(TINY, input_size=250))
    assert FieldConfig.from_dict(TINY.to_dict()) == TINY


def test_field_input_is_free_space_and_the_goal_disc() -> None:
    occ = np.zeros((32, 32), bool)
    occ[:, 20] = True
    img = render_field_input(occ, np.array([5.5, 7.5]))
    assert img.shape == (2, 32, 32) and img.dtype == np.uint8
    assert np.array_equal(img[0] == 0, occ)
    assert np.array_equal(img[1] == 255, disc_mask(occ.shape, np.array([5.5, 7.5]), 3.0))


def test_field_loss_is_the_relative_error_plus_the_slope_error() -> None:
    t = torch.tensor([[[[0.1, 0.2, math.inf], [0.2, 0.3, 0.4]]]])
    exact = torch.where(torch.isfinite(t), t, torch.zeros_like(t))
    zero = field_loss(FieldOutput(exact.clone()), t)
    assert float(zero.rel) == 0.0 and float(zero.grad) == 0.0 and float(zero.total) == 0.0
    # a constant offset: relative error only (the slopes are the exact ones)
    off = field_loss(FieldOutput(exact + 0.05), t)
    reached = t[torch.isfinite(t)]
    assert float(off.rel) == pytest.approx(float((0.05 / reached.clamp_min(FIELD_FLOOR)).mean()))
    assert float(off.grad) == pytest.approx(0.0, abs=1e-7)
    # the unreached pixel counts in neither term, whatever is predicted there
    wild = exact.clone()
    wild[0, 0, 0, 2] = 100.0
    assert float(field_loss(FieldOutput(wild), t).total) == 0.0
    # a wrong slope: only the gradient term sees a field that is exact on average
    tilted = exact.clone()
    tilted[0, 0, 1, :] += torch.tensor([-0.01, 0.0, 0.01])
    assert float(field_loss(FieldOutput(tilted), t).grad) > 0


_EXACT: dict[tuple[bytes, bytes], np.ndarray] = {}


def _exact_field(occ: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The exact field of ``goal`` on ``occ`` (a copy), computed once per map and goal: the
    tests below ask for the same few fields many times."""
    key = (np.packbits(occ).tobytes() + bytes(str(occ.shape), "ascii"), goal.tobytes())
    if key not in _EXACT:
        _EXACT[key] = geodesic_field(occ, goal)
    return _EXACT[key].copy()


class _NoNetwork:
    """What a field predictor asks of its backend, for predictors that bring their own
    fields (no network runs)."""

    name = "exact"
    input_size = 256
    precision = "exact"


class ExactFields(FieldPairPredictor):
    """The pair predictor over the oracle's exact fields in place of a network."""

    def __init__(self, **kw: object) -> None:
        super().__init__(_NoNetwork(), **kw)  # type: ignore[arg-type]
        self.calls = 0

    def _fields(self, maps, goals):  # type: ignore[no-untyped-def]
        self.calls += len(goals)
        out = np.stack(
            [
                _exact_field(np.asarray(m, bool), np.asarray(g, np.float64))
                for m, g in zip(maps, goals)
            ]
        ).astype(np.float32)
        out[~np.isfinite(out)] = 1e4
        return out


@pytest.mark.slow
def test_pair_predictor_on_exact_fields_gives_exact_lengths_and_joined_bands() -> None:
    """With exact fields, a pair's field reading is its exact length (to the bilinear read
    between pixel centres), the band holds the exact shortest path and joins the goals,
    and the fields cost one pass per distinct goal."""
    _exact_fields_check("complex", 6)


def test_pair_predictor_on_exact_fields_of_the_simple_scenario() -> None:
    """The same on `simple`, 4 goals (6 pairs), whose fields take a tenth of the time of
    `complex`'s: the default run's version."""
    _exact_fields_check("simple", 4)


def _exact_fields_check(scenario: str, n_goals: int) -> None:
    sc = load_scenario(scenario)
    goals = sc.goals[:n_goals]
    ia, ib = np.triu_indices(len(goals), 1)
    pairs = np.stack([goals[ia], goals[ib]], axis=1)
    exact = shortest_paths(sc.map.occupied, goals)
    pred = ExactFields().predict_pairs(sc.map, pairs)
    assert pred.passes == len(goals)
    want = exact.lengths[ia, ib]
    np.testing.assert_allclose(pred.lengths, want, rtol=0.01, atol=1.5)
    assert pred.disagreement is not None and (pred.disagreement < 1.5).all()
    for k in range(len(pairs)):
        region = pred.regions[k] >= 0.5
        assert region_joins(sc.map.occupied, region, pairs[k, 0], pairs[k, 1], GOAL_RADIUS_PX)
        path = exact.path(int(ia[k]), int(ib[k]))
        t = np.linspace(0.02, 0.98, 25)[:, None, None]
        on = (path[:-1] + t * (path[1:] - path[:-1])).reshape(-1, 2).astype(int)
        free = ~sc.map.occupied[on[:, 1], on[:, 0]]  # a path along a wall touches its pixels
        assert region[on[free, 1], on[free, 0]].all()
    # region lengths (the planner's): real paths kept to the bands, never below the exact
    byregion = RegionLengths().lengths(sc.map, pairs, ExactFields().predict_pairs(sc.map, pairs))
    assert byregion.measured is not None and byregion.measured.all()
    assert (byregion.lengths >= want - 1e-6).all()
    np.testing.assert_allclose(byregion.lengths, want, rtol=0.03)  # see planners.lengths


def test_the_predictor_draws_what_training_drew() -> None:
    """The predictor paints each goal's disc into a reused buffer; its inputs are
    byte-identical to render_field_input's, on one map and across maps."""

    class Capture(FieldPairPredictor):
        def __init__(self) -> None:
            super().__init__(_NoNetwork(), batch_size=3)
            self.seen: list[np.ndarray] = []

        def forward_fields(self, x):  # type: ignore[no-untyped-def]
            self.seen.extend(x.copy())
            return np.zeros((len(x), 128, 128), np.float32)

    rng = np.random.default_rng(3)
    maps = [rng.random((256, 256)) < 0.2 for _ in range(2)]
    goals = np.array([[10.5, 20.25], [200.0, 3.7], [128.5, 128.5], [0.4, 255.6], [77.7, 5.1]])
    which = [0, 0, 1, 1, 0]
    p = Capture()
    p._fields([maps[i] for i in which], goals)
    for x, i, g in zip(p.seen, which, goals):
        assert np.array_equal(x, render_field_input(maps[i], g))


def test_band_slack_widens_the_region_and_bad_slack_is_refused() -> None:
    occ = np.zeros((256, 256), bool)
    pairs = np.array([[[40.5, 128.5], [216.5, 128.5]]])
    tight = ExactFields(band_rel=0.0, band_px=2.0).predict_pairs(OccupancyMap(occ), pairs)
    wide = ExactFields(band_rel=0.2, band_px=2.0).predict_pairs(OccupancyMap(occ), pairs)
    a, b = tight.regions[0] >= 0.5, wide.regions[0] >= 0.5
    assert a.sum() < b.sum() and not (a & ~b).any()
    with pytest.raises(ValueError, match="band_rel"):
        ExactFields(band_rel=-0.1)
    with pytest.raises(ValueError, match="pairs must have shape"):
        ExactFields().predict_pairs(OccupancyMap(occ), np.zeros((2, 2)))


class BlockedFields(ExactFields):
    """Exact fields with a false ridge across the door of a wall: the fields are off by
    far more than the band's slack there."""

    def _fields(self, maps, goals):  # type: ignore[no-untyped-def]
        out = super()._fields(maps, goals)
        out[:, 100:156, 120:136] += 80.0
        return out


def _wall_with_door() -> tuple[np.ndarray, np.ndarray]:
    occ = np.zeros((256, 256), bool)
    occ[:, 120:136] = True
    occ[110:146, 120:136] = False  # a door in the middle of the wall
    return occ, np.array([[[40.5, 60.5], [216.5, 60.5]]])


def test_a_band_cut_by_bad_fields_is_raised_until_it_joins() -> None:
    """Where the fields are wrong at the door, the fixed-slack band is cut there; the
    joined band (the default) rises to the slack above the lowest level that passes the
    door, holds the exact path, and is no wider where the fixed band already joins."""
    occ, pairs = _wall_with_door()
    om = OccupancyMap(occ)
    fixed = BlockedFields(join=False).predict_pairs(om, pairs)
    joined = BlockedFields().predict_pairs(om, pairs)
    cut, band = fixed.regions[0] >= 0.5, joined.regions[0] >= 0.5
    assert not region_joins(occ, cut, pairs[0, 0], pairs[0, 1], GOAL_RADIUS_PX)
    assert region_joins(occ, band, pairs[0, 0], pairs[0, 1], GOAL_RADIUS_PX)
    assert not (cut & ~band).any()  # only raised
    # raised to the same slack above the joining level t*: t* (1 + band_rel) + band_px
    from sandreg.geometry.regions import BandLevels

    a, b = pairs[0]
    fa, fb = BlockedFields()._fields([occ, occ], np.stack([a, b]))
    lowest = BandLevels(occ).level(fa + fb, a, b)
    assert np.isfinite(lowest)
    assert np.array_equal(band, (fa + fb) <= lowest * 1.1 + 12.0)
    assert band[110:146, 120:136].any(axis=0).all()  # through the door
    # exact fields: the fixed band joins already, and joining changes nothing
    a = ExactFields(join=False).predict_pairs(om, pairs).regions[0]
    b = ExactFields().predict_pairs(om, pairs).regions[0]
    assert np.array_equal(a, b)
    # evaluate's path: the same band from the samples' side
    from sandreg.data.sample import Sample

    none = np.zeros_like(occ)
    sample = Sample(occ, pairs[0, 0], pairs[0, 1], none, 0.0, np.zeros((1, 2)), "x", 0, 0)
    regions, _ = BlockedFields().predict_samples([sample])
    assert region_joins(occ, regions[0] >= 0.5, pairs[0, 0], pairs[0, 1], GOAL_RADIUS_PX)
    regions, _ = BlockedFields(join=False).predict_samples([sample])
    assert not region_joins(occ, regions[0] >= 0.5, pairs[0, 0], pairs[0, 1], GOAL_RADIUS_PX)


def test_predict_samples_reads_two_fields_per_sample() -> None:
    from sandreg.data.sample import Sample

    occ = np.zeros((256, 256), bool)
    occ[60:200, 120:136] = True
    none = np.zeros_like(occ)
    samples = [
        Sample(occ, np.array(a), np.array(b), none, 0.0, np.zeros((1, 2)), "x", 0, 0)
        for a, b in (([30.5, 128.5], [220.5, 128.5]), ([30.5, 30.5], [60.5, 40.5]))
    ]
    p = ExactFields()
    regions, lengths = p.predict_samples(samples)
    assert p.calls == 4 and regions.shape == (2, 256, 256)
    exact = [shortest_paths(occ, np.stack([s.start, s.goal])).lengths[0, 1] for s in samples]
    np.testing.assert_allclose(lengths, exact, rtol=0.01)


def test_the_shipped_field_network_reads_lengths_off_its_fields() -> None:
    """Its fields' own lengths on `complex`'s 66 pairs are near the exact ones (median
    6.6%, within 15%; an untrained network is off by 30%), from 12 passes."""
    sc = load_scenario("complex")
    ia, ib = np.triu_indices(len(sc.goals), 1)
    pairs = np.stack([sc.goals[ia], sc.goals[ib]], axis=1)
    pred = load_predictor("field", "openvino").predict_pairs(sc.map, pairs)
    exact = shortest_paths(sc.map.occupied, sc.goals).lengths[ia, ib]
    assert pred.passes == len(sc.goals)
    assert np.median(np.abs(pred.lengths - exact) / exact) < 0.15


def test_openvino_runs_the_exported_field_network_as_torch_does(tmp_path) -> None:
    """The exported graph (f32 in OpenVINO) gives torch's fields at the inner resolution."""
    from sandreg.models.backends import WeightsError, shipped_path
    from sandreg.models.checkpoint import save_checkpoint
    from sandreg.models.export import FieldInner, export_onnx

    torch.manual_seed(0)
    m = FieldNet(TINY)
    with torch.no_grad():
        m.train()(torch.rand(2, 2, 256, 256))  # non-trivial batch-norm statistics
    m.eval()
    save_checkpoint(tmp_path / "f.pt", m)
    onnx_path = export_onnx(tmp_path / "f.onnx", tmp_path / "f.pt", precision="fp32")
    with pytest.raises(ValueError, match="fp32 only"):
        export_onnx(tmp_path / "g.onnx", tmp_path / "f.pt", precision="int8")
    p = load_predictor("field", "openvino", onnx_path, precision="f32")
    occ = np.zeros((256, 256), bool)
    occ[100:140, 50:200] = True
    x = np.stack([render_field_input(occ, np.array([30.5, 30.5]))] * 2)
    got = p.forward_fields(x)
    with torch.no_grad():
        want = FieldInner(m)(torch.from_numpy(x.astype(np.float32) / 255.0))[:, 0].numpy()
    assert got.shape == (2, 128, 128)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
    # an S&Reg file is not a field network, and the other way round
    with pytest.raises(WeightsError, match="not a sandreg distance-field model"):
        load_predictor("field", "openvino", shipped_path(get_kind("sreg"), "openvino"))
    with pytest.raises(WeightsError, match="not a sandreg S&Reg model"):
        load_predictor("sreg", "openvino", onnx_path)
