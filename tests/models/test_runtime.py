"""The network's runtimes: ONNX against PyTorch, the incremental renderer, torch-freedom.

The comparisons over every pair of a scenario, and the fresh interpreter that plans without
importing torch, are slow; the default run makes each comparison on a few pairs with one
compiled copy of each runtime, and plans in this process with torch made unimportable."""

from __future__ import annotations

import hashlib
import subprocess
import sys

import numpy as np
import pytest

from sandreg.encoding import render_input
from sandreg.errors import OptionError
from sandreg.maps import OccupancyMap
from sandreg.models.backends import (
    OpenVinoBackend,
    ThreadPolicy,
    TorchBackend,
    WeightsError,
    openvino_has_bf16,
    shipped_path,
)
from sandreg.models.kinds import get_kind
from sandreg.models.pairs import NetworkPairPredictor, PairRenderer, at_least_straight
from sandreg.models.runtime import load_predictor, resolve_runtime
from sandreg.planners.lengths import PairLengths, RegionLengths
from sandreg.prediction import PairPredictor
from sandreg.scenarios import load_scenario

SREG = get_kind("sreg")


def _region(predictor: NetworkPairPredictor, occ: OccupancyMap, pairs: np.ndarray) -> PairLengths:
    """The lengths the planner orders the goals on by default: real paths kept to the
    regions ``predictor`` predicts (:class:`~sandreg.planners.lengths.RegionLengths`)."""
    return RegionLengths().lengths(occ, pairs, predictor.predict_pairs(occ, pairs))


def _onnx_floats(predictor: NetworkPairPredictor, xf: np.ndarray) -> tuple[np.ndarray, ...]:
    """Regions ``(B, R, R)`` and normalised lengths of ONNX Runtime's graph fed the float
    inputs ``xf`` itself (its float entry point)."""
    region, length = predictor.backend.session.run(["region", "length"], {"image": xf})
    return region[:, 0], length


def test_incremental_rendering_is_byte_identical(rng) -> None:
    occ = rng.random((256, 256)) < 0.3
    renderer = PairRenderer(occ)
    for _ in range(200):
        # anywhere, including discs cut by the border and overlapping discs
        a = rng.uniform(-4, 260, 2)
        b = a + rng.normal(0, 4, 2) if rng.random() < 0.2 else rng.uniform(-4, 260, 2)
        assert np.array_equal(renderer.render(a, b), render_input(occ, a, b))


@pytest.fixture(scope="module")
def torch_predictor():
    from sandreg.models import load_model, shipped_weights_path

    backend = TorchBackend(shipped_weights_path(), SREG, precision="fp32", model=load_model())
    return NetworkPairPredictor(backend, batch_size=8)


@pytest.mark.slow
def test_shipped_onnx_matches_the_shipped_pytorch_weights(torch_predictor) -> None:
    onnx = load_predictor("sreg", "onnx")  # the network's own outputs, int8 vs fp32
    pt = shipped_path(SREG, "onnx").parent / "sreg-compact.pt"
    meta = onnx.backend.session.get_modelmeta().custom_metadata_map
    assert meta["source_sha256"] == hashlib.sha256(pt.read_bytes()).hexdigest()
    sc = load_scenario("complex")
    pairs = np.stack([sc.goals[:6], sc.goals[6:12]], axis=1)
    assert meta["precision"] == "int8"
    a = onnx.predict_pairs(sc.map, pairs)
    b = torch_predictor.predict_pairs(sc.map, pairs)
    # int8 against fp32 PyTorch: regions (at 0.5) agree on 97% of the pixels (the shipped,
    # fine-tuned network: 97.3% at the least of these 6; its regions are wide, with long
    # edges), and the lengths the planner uses (measured in them) are the same; the
    # regression head, fed
    # the int8 regions, within 2% (median) and 10% (each); measured for the shipped
    # (fine-tuned) network: 1.3% and 5.5% here
    for k in range(len(pairs)):
        assert ((a.regions[k] >= 0.5) == (b.regions[k] >= 0.5)).mean() >= 0.97
    rel = np.abs(a.lengths - b.lengths) / b.lengths
    assert np.median(rel) < 0.02 and rel.max() < 0.10
    used = RegionLengths().lengths(sc.map, pairs, a).lengths
    exact = RegionLengths().lengths(sc.map, pairs, b).lengths
    np.testing.assert_allclose(used, exact, rtol=1e-3)
    assert isinstance(onnx, PairPredictor) and isinstance(torch_predictor, PairPredictor)


def _complex_pairs() -> tuple[OccupancyMap, np.ndarray]:
    sc = load_scenario("complex")
    ia, ib = np.triu_indices(len(sc.goals), 1)
    return sc.map, np.stack([sc.goals[ia], sc.goals[ib]], axis=1)


@pytest.mark.slow
def test_shipped_float_onnx_is_the_shipped_pytorch_weights_exported() -> None:
    """The float file OpenVINO runs is ``export-onnx --precision fp32`` of the shipped .pt:
    same source hash, and in f32 it computes what ONNX Runtime computes on it (which
    test_export checks against PyTorch), through OpenVINO's own uint8 input scaling."""
    path = shipped_path(SREG, "openvino")
    pt = path.parent / "sreg-compact.pt"
    ov = load_predictor("sreg", "openvino", precision="f32")
    assert ov.backend.path == path and ov.backend.meta["precision"] == "fp32"
    assert ov.backend.meta["source_sha256"] == hashlib.sha256(pt.read_bytes()).hexdigest()
    ort = load_predictor("sreg", "onnx", path)
    sc = load_scenario("complex")
    x = np.stack([render_input(sc.map.occupied, sc.goals[k], sc.goals[k + 5]) for k in range(6)])
    r_ov, l_ov = ov.forward_uint8(x)
    r_ort, l_ort = ort.forward_uint8(x)
    assert r_ov.shape == r_ort.shape == (6, 128, 128)
    np.testing.assert_allclose(l_ov, l_ort, rtol=1e-4)
    np.testing.assert_allclose(r_ov, r_ort, atol=1e-4)
    # OpenVINO's uint8 scaling agrees with ONNX Runtime's float entry point fed x / 255
    xf = x.astype(np.float32) / np.float32(255.0)
    r_g, l_g = _onnx_floats(ort, xf)
    np.testing.assert_allclose(l_ov, l_g, rtol=1e-4)
    np.testing.assert_allclose(r_ov, r_g, atol=1e-4)


@pytest.mark.slow
@pytest.mark.skipif(not openvino_has_bf16(), reason="this CPU has no bfloat16")
def test_openvino_bf16_matches_the_shipped_pytorch_weights(torch_predictor) -> None:
    """bf16 on the float graph against fp32 PyTorch: the network's own outputs (regression
    lengths within 1% median, 5% each; regions at 0.5 agree on 98% of pixels), and the
    planner's region lengths within 0.5% of the int8 runtime's."""
    ov = load_predictor("sreg", "openvino")
    assert ov.backend.precision.startswith("openvino bf16")
    occ, pairs = _complex_pairs()
    a = ov.predict_pairs(occ, pairs)
    b = torch_predictor.predict_pairs(occ, pairs)
    rel = np.abs(a.lengths - b.lengths) / b.lengths
    assert np.median(rel) < 0.01 and rel.max() < 0.05
    agree = [((a.regions[k] >= 0.5) == (b.regions[k] >= 0.5)).mean() for k in range(len(pairs))]
    assert min(agree) >= 0.98
    ov_region = RegionLengths().lengths(occ, pairs, a)
    int8_region = _region(load_predictor("sreg", "onnx"), occ, pairs)
    rel = np.abs(ov_region.lengths - int8_region.lengths) / int8_region.lengths
    assert np.median(rel) < 1e-3 and rel.max() < 0.05
    assert isinstance(ov, PairPredictor)


class _Timed:
    """A stand-in for a compiled request that takes ``seconds`` per call (the policy's own
    logic under test, with times we choose)."""

    def __init__(self, seconds: float) -> None:
        self.seconds, self.calls = seconds, 0

    def infer(self, inputs, share_inputs=True):  # type: ignore[no-untyped-def]
        import time

        self.calls += 1
        time.sleep(self.seconds)
        return self.calls


def test_thread_policy_runs_the_faster_copy_and_follows_a_change_of_load() -> None:
    two, one = _Timed(0.001), _Timed(0.006)
    policy = ThreadPolicy([(2, two), (1, one)], probe_every=4)
    for _ in range(12):
        policy.infer({}, 8)
    # each tried once (batches 1, 2), then the faster, probing the other at batches 4, 8, 12
    assert one.calls == 1 + 3 and two.calls == 8
    two.seconds = 0.03  # another process takes a core: the 2-thread copy slows down
    policy.infer({}, 8)  # one slow batch shows it
    before = one.calls
    for _ in range(8):
        policy.infer({}, 8)
    assert one.calls - before == 6  # then the other copy runs, but for 2 probes (batches 16, 20)
    assert policy.runs == [two.calls, one.calls]


@pytest.mark.slow
def test_openvino_threads_auto_compiles_both_counts_with_the_same_outputs() -> None:
    """threads=None keeps a copy per thread count (when the process has several cores), and
    the copies give the same bits, so the choice never changes a plan."""
    import os

    occ, pairs = _complex_pairs()
    auto = load_predictor("sreg", "openvino").backend
    counts = [n for n, _ in auto.graph.policy.requests]
    cores = len(os.sched_getaffinity(0))
    assert counts == ([cores, 1] if cores > 1 else [1])
    x = np.stack([PairRenderer(occ.occupied).render(a, b) for a, b in pairs[:8]])
    got = [auto.graph.policy.requests[i][1].infer({"image": x}) for i in range(len(counts))]
    for other in got[1:]:
        assert np.array_equal(other["region"], got[0]["region"])
        assert np.array_equal(other["length"], got[0]["length"])
    # a short batch runs on the best copy known and does not teach the policy
    learned = list(auto.graph.policy.per_item)
    part = auto.graph.infer(x[:3])
    assert part["region"].shape[0] == 3 and auto.graph.policy.per_item == learned
    two = OpenVinoBackend(shipped_path(SREG, "openvino"), SREG, threads=2).graph.policy
    assert two.requests[0][0] == 2
    assert len(load_predictor("sreg", "openvino", threads=2).backend.graph.policy.requests) == 1


@pytest.mark.slow
def test_openvino_batches_of_any_size_agree(rng) -> None:
    """One compiled model takes any batch size: a pair alone gets what it gets in a batch."""
    occ, pairs = _complex_pairs()
    ov = load_predictor("sreg", "openvino", batch_size=5, precision="f32")
    full = ov.predict_pairs(occ, pairs[:13])
    for k in (0, 7, 12):
        alone = ov.predict_pairs(occ, pairs[k : k + 1])
        assert alone.lengths[0] == pytest.approx(full.lengths[k], rel=1e-5)
        np.testing.assert_allclose(alone.regions[0], full.regions[k], atol=1e-5)


def test_openvino_refuses_files_that_are_not_ours(tmp_path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    with pytest.raises(WeightsError, match="cannot load") as err:
        load_predictor("sreg", "openvino", bad)
    assert "\n" not in str(err.value)  # OpenVINO's own message spans lines
    with pytest.raises(WeightsError, match="not found"):
        load_predictor("sreg", "openvino", tmp_path / "missing.onnx")
    with pytest.raises(OptionError, match="precision"):
        load_predictor("sreg", "openvino", precision="int4")
    with pytest.raises(OptionError, match="precision"):
        OpenVinoBackend(shipped_path(SREG, "openvino"), SREG, precision="int4")
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, [None, 3, 256, 256])
    y = helper.make_tensor_value_info("region", TensorProto.FLOAT, [None, 3, 256, 256])
    graph = helper.make_graph([helper.make_node("Relu", ["image"], ["region"])], "g", [x], [y])
    foreign = tmp_path / "foreign.onnx"
    onnx.save(helper.make_model(graph), str(foreign))
    with pytest.raises(WeightsError, match="not a sandreg S&Reg model"):
        load_predictor("sreg", "openvino", foreign)
    # our metadata on a graph without the outputs: a clear error, not OpenVINO's
    model = helper.make_model(graph)
    for key, value in (("model_name", "sreg"), ("config", '{"input_size": 256}')):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(foreign))
    with pytest.raises(WeightsError, match="region, length graph") as err:
        load_predictor("sreg", "openvino", foreign)
    assert "\n" not in str(err.value)
    model.metadata_props[1].value = "{not json"
    onnx.save(model, str(foreign))
    with pytest.raises(WeightsError, match="damaged model config"):
        load_predictor("sreg", "openvino", foreign)


def test_predictions_come_back_in_the_map_frame(onnx_int8) -> None:
    """A 600x400 map: regions on its grid, lengths in its pixels (the network sees 256 px)."""
    from sandreg.geometry.oracle import shortest_path

    sc = load_scenario("simple")
    big = OccupancyMap(np.kron(sc.map.occupied, np.ones((2, 3), bool)))  # 2x rows, 3x columns
    pairs = np.array([[[20.5, 20.5], [700.5, 420.5]]])
    exact, _ = shortest_path(big.occupied, pairs[0, 0], pairs[0, 1])
    straight = float(np.hypot(*(pairs[0, 1] - pairs[0, 0])))
    pred = onnx_int8.predict_pairs(big, pairs)  # the network's own lengths
    region = RegionLengths().lengths(big, pairs, pred)  # the planner's
    for lengths in (region.lengths, pred.lengths):
        assert pred.regions[0].shape == big.shape
        assert lengths.shape == (1,)
        assert 0.8 * straight < lengths[0] < 2.0 * straight
    # the region length is a real path's in the network frame, brought back to map pixels
    assert set(pred.timings) == {"render", "inference"}
    assert region.seconds > 0
    assert region.measured is not None and region.measured.tolist() == [True]
    assert region.lengths[0] == pytest.approx(exact, rel=0.03)


@pytest.mark.slow
def test_no_predicted_length_is_shorter_than_the_straight_line(rng) -> None:
    a, b = rng.uniform(0, 100, (2, 50, 2))
    raw = np.hypot(*(b - a).T) * rng.uniform(0.5, 1.5, 50)
    out = at_least_straight(raw, a, b)
    straight = np.hypot(*(b - a).T)
    assert np.array_equal(out, np.maximum(raw, straight))
    assert (out < raw).sum() == 0 and (out > raw).sum() == (raw < straight).sum() > 0
    # through the real predictor: on every pair of a scenario, the lengths clear the segment
    sc = load_scenario("complex")
    ia, ib = np.triu_indices(len(sc.goals), 1)
    pairs = np.stack([sc.goals[ia], sc.goals[ib]], axis=1)
    pred = load_predictor("sreg", "onnx").predict_pairs(sc.map, pairs)
    region = RegionLengths().lengths(sc.map, pairs, pred)
    for lengths in (region.lengths, pred.lengths):
        assert np.all(lengths >= np.hypot(*(pairs[:, 1] - pairs[:, 0]).T) - 1e-9)


@pytest.mark.slow
def test_runtime_choice() -> None:
    fast = "openvino" if openvino_has_bf16() else "onnx"
    assert resolve_runtime("auto", "cpu", None) == fast
    assert resolve_runtime("auto", "cpu", "mine.onnx") == fast
    assert resolve_runtime("auto", "cpu", "mine.pt") == "torch"
    assert resolve_runtime("auto", "cuda", None) == "torch"
    assert load_predictor().name == fast
    assert load_predictor(runtime="onnx").name == "onnx"
    for args, message in [
        (("onnx", "cuda", None), "CPU only"),
        (("openvino", "cuda:0", None), "CPU only"),
        (("onnx", "cpu", "m.pt"), "needs .onnx"),
        (("openvino", "cpu", "m.pt"), "needs .onnx"),
        (("torch", "cpu", "m.onnx"), "needs .pt"),
        (("fast", "cpu", None), "runtime must be"),
        (("auto", "cpu", "m.txt"), ".pt or .onnx"),
    ]:
        with pytest.raises(OptionError, match=message):
            resolve_runtime(*args)


@pytest.mark.slow
def test_planning_never_imports_torch(tmp_path) -> None:
    code = (
        "import sys, sandreg\n"
        "assert 'torch' not in sys.modules, 'import sandreg'\n"
        "from sandreg.cli.main import main\n"
        f"rc = main(['plan', '--scenario', 'simple', '--json', {str(tmp_path / 'o.json')!r}])\n"
        "assert rc == 0, rc\n"
        "assert 'torch' not in sys.modules, 'sandreg plan'\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "sreg" in (tmp_path / "o.json").read_text()


@pytest.mark.slow
def test_region_lengths_are_real_paths_close_to_the_exact_ones() -> None:
    """Every pair of `complex`: the default lengths (a real path kept to the predicted region)
    against the exact oracle, and against the regression head's."""
    from sandreg.geometry.oracle import shortest_paths

    sc = load_scenario("complex")
    ia, ib = np.triu_indices(len(sc.goals), 1)
    pairs = np.stack([sc.goals[ia], sc.goals[ib]], axis=1)
    exact = shortest_paths(sc.map.occupied, sc.goals).lengths[ia, ib]
    onnx = load_predictor("sreg", "onnx")
    measured = onnx.predict_pairs(sc.map, pairs)
    region = RegionLengths().lengths(sc.map, pairs, measured)
    regression = onnx.predict_pairs(sc.map, pairs)
    assert region.measured is not None and region.measured.all()
    rel = (region.lengths - exact) / exact
    assert rel.min() >= -1e-9  # a real path is never shorter than the shortest
    assert np.median(rel) < 0.005 and rel.max() < 0.05
    rel_regression = np.abs(regression.lengths - exact) / exact
    assert np.median(rel_regression) > 4 * np.median(rel)
    # the regions (and so the planner's sampling) do not depend on where lengths come from
    for k in (0, 17, 65):
        assert np.array_equal(measured.regions[k], regression.regions[k])


@pytest.mark.slow
def test_region_lengths_on_threads_equal_one_threads(monkeypatch) -> None:
    """The goals' groups of pairs measured on two threads give one thread's lengths, bit for
    bit, in the pairs' order (random regions: some hold the path, some cut it)."""
    import sandreg.geometry.oracle as oracle
    from sandreg.planners.lengths import region_lengths

    sc = load_scenario("complex-24")
    occ = sc.map.occupied
    ia, ib = np.triu_indices(len(sc.goals), 1)
    pairs = np.stack([sc.goals[ia], sc.goals[ib]], axis=1)
    rng = np.random.default_rng(3)
    coarse = rng.random((len(pairs), 8, 8)) < 0.6  # blobs of 32 px squares
    regions = np.repeat(np.repeat(coarse, 32, axis=1), 32, axis=2).astype(np.float32)
    got = {}
    for threads in (1, 2):
        monkeypatch.setattr(oracle, "_threads", lambda threads=threads: threads)
        got[threads] = region_lengths(occ, regions, pairs)
    assert np.isfinite(got[1]).all()
    assert np.array_equal(got[1], got[2])
    order = np.random.default_rng(4).permutation(len(pairs))[:40]  # and alone, in any order
    monkeypatch.setattr(oracle, "_threads", lambda: 1)
    assert np.array_equal(region_lengths(occ, regions[order], pairs[order]), got[1][order])


@pytest.mark.parametrize(
    "name",
    [
        pytest.param("office-500", marks=pytest.mark.slow, id="larger"),
        pytest.param("complex-crop-120x200", id="smaller-non-square"),
    ],
)
def test_region_lengths_are_measured_on_the_maps_own_grid(name, onnx_int8) -> None:
    """Maps the network sees resized: the lengths are real paths on the map itself (never
    below the exact length), not on the resized view, whose pooling closes thin gaps."""
    from sandreg.geometry.oracle import shortest_paths
    from sandreg.maps.families import generate_map

    rng = np.random.default_rng(5)
    if name == "office-500":
        occ = generate_map("office", rng, 500)
    else:
        occ = load_scenario("complex").map.occupied[:120, :200].copy()
    free = np.argwhere(~occ)
    goals = free[rng.choice(len(free), 6, replace=False)][:, ::-1] + 0.5
    exact_all = shortest_paths(occ, goals).lengths
    ia, ib = np.triu_indices(len(goals), 1)
    joined = np.isfinite(exact_all[ia, ib])
    pairs = np.stack([goals[ia], goals[ib]], axis=1)[joined]
    exact = exact_all[ia, ib][joined]
    pred = _region(onnx_int8, OccupancyMap(occ), pairs)
    assert pred.measured is not None and pred.measured.all()
    rel = pred.lengths / exact - 1
    assert rel.min() >= -1e-9 and np.median(rel) < 0.01
    # each pair alone gets the length it gets among the others
    for k in (0, len(pairs) - 1):
        alone = _region(onnx_int8, OccupancyMap(occ), pairs[k : k + 1])
        assert alone.lengths[0] == pred.lengths[k]


# the default run's versions: a few pairs, one compiled copy of each runtime


@pytest.fixture(scope="module")
def onnx_int8() -> NetworkPairPredictor:
    """The shipped int8 file in ONNX Runtime (the network's lengths; :func:`_region` for the
    planner's)."""
    return load_predictor("sreg", "onnx")


@pytest.fixture(scope="module")
def ov_f32() -> NetworkPairPredictor:
    """The shipped float file in OpenVINO, f32, batches of 2, one thread count."""
    return load_predictor("sreg", "openvino", precision="f32", batch_size=2, threads=1)


def _some_pairs(step: int, name: str = "complex") -> tuple[OccupancyMap, np.ndarray]:
    """Every ``step``-th pair of the goals of scenario ``name``."""
    sc = load_scenario(name)
    ia, ib = np.triu_indices(len(sc.goals), 1)
    return sc.map, np.stack([sc.goals[ia], sc.goals[ib]], axis=1)[::step]


@pytest.fixture(scope="module")
def torch_few(torch_predictor):
    """4 pairs of `complex` (every 17th) and PyTorch's predictions of them: the network's
    own (regression lengths), and the region lengths the planner uses."""
    occ, pairs = _some_pairs(17)
    assert len(pairs) == 4
    regression = torch_predictor.predict_pairs(occ, pairs)
    region = RegionLengths().lengths(occ, pairs, regression)
    return occ, pairs, regression, region


def test_shipped_onnx_matches_the_shipped_pytorch_weights_on_a_few_pairs(
    torch_predictor, torch_few, onnx_int8
) -> None:
    """test_shipped_onnx_matches_the_shipped_pytorch_weights's bounds, on 4 pairs."""
    pt = shipped_path(SREG, "onnx").parent / "sreg-compact.pt"
    meta = onnx_int8.backend.session.get_modelmeta().custom_metadata_map
    assert meta["source_sha256"] == hashlib.sha256(pt.read_bytes()).hexdigest()
    assert meta["precision"] == "int8"
    occ, pairs, b, b_region = torch_few
    a = onnx_int8.predict_pairs(occ, pairs)
    for k in range(len(pairs)):
        assert ((a.regions[k] >= 0.5) == (b.regions[k] >= 0.5)).mean() >= 0.97
    rel = np.abs(a.lengths - b.lengths) / b.lengths
    assert np.median(rel) < 0.02 and rel.max() < 0.10
    used = RegionLengths().lengths(occ, pairs, a).lengths
    np.testing.assert_allclose(used, b_region.lengths, rtol=1e-3)
    assert isinstance(onnx_int8, PairPredictor) and isinstance(torch_predictor, PairPredictor)


def test_shipped_float_onnx_is_the_shipped_pytorch_weights_exported_on_two_inputs(
    ov_f32,
) -> None:
    path = shipped_path(SREG, "openvino")
    pt = path.parent / "sreg-compact.pt"
    assert ov_f32.backend.path == path and ov_f32.backend.meta["precision"] == "fp32"
    assert ov_f32.backend.meta["source_sha256"] == hashlib.sha256(pt.read_bytes()).hexdigest()
    ort = load_predictor("sreg", "onnx", path, threads=1)
    sc = load_scenario("complex")
    x = np.stack([render_input(sc.map.occupied, sc.goals[k], sc.goals[k + 5]) for k in (0, 4)])
    r_ov, l_ov = ov_f32.forward_uint8(x)
    r_ort, l_ort = ort.forward_uint8(x)
    assert r_ov.shape == r_ort.shape == (2, 128, 128)
    np.testing.assert_allclose(l_ov, l_ort, rtol=1e-4)
    np.testing.assert_allclose(r_ov, r_ort, atol=1e-4)
    xf = x.astype(np.float32) / np.float32(255.0)  # and ONNX Runtime's float entry point
    r_g, l_g = _onnx_floats(ort, xf)
    np.testing.assert_allclose(l_ov, l_g, rtol=1e-4)
    np.testing.assert_allclose(r_ov, r_g, atol=1e-4)


def test_openvino_batches_of_any_size_agree_on_a_few_pairs(ov_f32) -> None:
    occ, pairs = _complex_pairs()
    full = ov_f32.predict_pairs(occ, pairs[:5])  # batches of 2, 2 and 1
    for k in (0, 3, 4):
        alone = ov_f32.predict_pairs(occ, pairs[k : k + 1])
        assert alone.lengths[0] == pytest.approx(full.lengths[k], rel=1e-5)
        np.testing.assert_allclose(alone.regions[0], full.regions[k], atol=1e-5)


@pytest.fixture(scope="module")
def ov_auto() -> NetworkPairPredictor:
    """What planning runs: the float file at the CPU's precision, a copy per thread count."""
    return load_predictor("sreg", "openvino")


def test_openvino_threads_auto_compiles_both_counts_with_the_same_outputs_small(
    ov_auto,
) -> None:
    import os

    occ, pairs = _complex_pairs()
    graph = ov_auto.backend.graph
    counts = [n for n, _ in graph.policy.requests]
    cores = len(os.sched_getaffinity(0))
    assert counts == ([cores, 1] if cores > 1 else [1])
    x = np.stack([PairRenderer(occ.occupied).render(a, b) for a, b in pairs[:2]])
    got = [graph.policy.requests[i][1].infer({"image": x}) for i in range(len(counts))]
    for other in got[1:]:
        assert np.array_equal(other["region"], got[0]["region"])
        assert np.array_equal(other["length"], got[0]["length"])
    learned = list(graph.policy.per_item)
    part = graph.infer(x[:1])
    assert part["region"].shape[0] == 1 and graph.policy.per_item == learned


def test_openvino_threads_given_compiles_one_copy(ov_f32) -> None:
    assert [n for n, _ in ov_f32.backend.graph.policy.requests] == [1]


@pytest.mark.skipif(not openvino_has_bf16(), reason="this CPU has no bfloat16")
def test_openvino_bf16_matches_the_shipped_pytorch_weights_on_a_few_pairs(
    torch_few, ov_auto, onnx_int8
) -> None:
    """test_openvino_bf16_matches_the_shipped_pytorch_weights's bounds, on 4 pairs."""
    assert ov_auto.backend.precision.startswith("openvino bf16")
    occ, pairs, b, _ = torch_few
    a = ov_auto.predict_pairs(occ, pairs)
    rel = np.abs(a.lengths - b.lengths) / b.lengths
    assert np.median(rel) < 0.01 and rel.max() < 0.05
    agree = [((a.regions[k] >= 0.5) == (b.regions[k] >= 0.5)).mean() for k in range(len(pairs))]
    assert min(agree) >= 0.98
    ov_region = RegionLengths().lengths(occ, pairs, a)
    int8_region = _region(onnx_int8, occ, pairs)
    rel = np.abs(ov_region.lengths - int8_region.lengths) / int8_region.lengths
    assert np.median(rel) < 1e-3 and rel.max() < 0.05
    assert isinstance(ov_auto, PairPredictor)


def test_region_lengths_on_a_few_pairs_are_real_paths_close_to_the_exact_ones(
    onnx_int8,
) -> None:
    """test_region_lengths_are_real_paths_close_to_the_exact_ones's bounds, on every 5th
    pair of `complex` (14 pairs)."""
    from sandreg.geometry.oracle import shortest_paths

    sc = load_scenario("complex")
    ia, ib = np.triu_indices(len(sc.goals), 1)
    ia, ib = ia[::5], ib[::5]
    pairs = np.stack([sc.goals[ia], sc.goals[ib]], axis=1)
    exact = shortest_paths(sc.map.occupied, sc.goals).lengths[ia, ib]
    measured = onnx_int8.predict_pairs(sc.map, pairs)
    region = RegionLengths().lengths(sc.map, pairs, measured)
    regression = onnx_int8.predict_pairs(sc.map, pairs)
    assert region.measured is not None and region.measured.all()
    rel = (region.lengths - exact) / exact
    assert rel.min() >= -1e-9  # a real path is never shorter than the shortest
    assert np.median(rel) < 0.005 and rel.max() < 0.05
    rel_regression = np.abs(regression.lengths - exact) / exact
    assert np.median(rel_regression) > 4 * np.median(rel)
    for k in (0, 7, 13):
        assert np.array_equal(measured.regions[k], regression.regions[k])
    # and never below the straight line
    assert np.all(region.lengths >= np.hypot(*(pairs[:, 1] - pairs[:, 0]).T) - 1e-9)


def test_region_lengths_on_threads_equal_one_threads_on_a_few_pairs(monkeypatch) -> None:
    """test_region_lengths_on_threads_equal_one_threads on every 9th pair of complex-24
    (31 pairs in 10 goals' groups)."""
    import sandreg.geometry.oracle as oracle
    from sandreg.planners.lengths import region_lengths

    occ, pairs = _some_pairs(9, "complex-24")
    occ = occ.occupied
    assert len(np.unique(pairs[:, 1], axis=0)) >= 8  # groups for both threads
    rng = np.random.default_rng(3)
    coarse = rng.random((len(pairs), 8, 8)) < 0.6  # blobs of 32 px squares
    regions = np.repeat(np.repeat(coarse, 32, axis=1), 32, axis=2).astype(np.float32)
    got = {}
    for threads in (1, 2):
        monkeypatch.setattr(oracle, "_threads", lambda threads=threads: threads)
        got[threads] = region_lengths(occ, regions, pairs)
    assert np.isfinite(got[1]).all()
    assert np.array_equal(got[1], got[2])
    order = np.random.default_rng(4).permutation(len(pairs))[:10]
    monkeypatch.setattr(oracle, "_threads", lambda: 1)
    assert np.array_equal(region_lengths(occ, regions[order], pairs[order]), got[1][order])


def _torch_tainted() -> list[str]:
    """The loaded sandreg modules that hold torch, or what holds torch, in their globals
    (a package's own submodules aside)."""
    import sys
    import types

    def origin(v: object) -> str:
        if isinstance(v, types.ModuleType):
            return v.__name__
        return str(getattr(v, "__module__", "") or "")

    sandreg = {n: m for n, m in sys.modules.items() if n.startswith("sandreg.") and m}
    tainted: set[str] = set()

    def holds(name: str, module: types.ModuleType) -> bool:
        for v in list(vars(module).values()):
            o = origin(v)
            if o.startswith(name + "."):  # a package's own submodule
                continue
            if o == "torch" or o.startswith("torch.") or o in tainted:
                return True
        return False

    while True:
        more = {n for n, m in sandreg.items() if n not in tainted and holds(n, m)}
        if not more:
            return sorted(tainted)
        tainted |= more


def test_planning_in_this_process_needs_no_torch(tmp_path, monkeypatch) -> None:
    """test_planning_never_imports_torch in this process: ``import torch`` is made to fail
    (and is recorded), and the loaded sandreg modules that hold torch are unloaded (so
    that planning must import them afresh, which fails); plan still runs the network."""
    import builtins
    import sys

    from clirun import sandreg

    tainted = _torch_tainted()
    assert "sandreg.models.sreg" in tainted or "sandreg.models.sreg" not in sys.modules
    for name in tainted:
        parent, _, child = name.rpartition(".")
        monkeypatch.delitem(sys.modules, name)
        if hasattr(sys.modules.get(parent), child):
            monkeypatch.delattr(sys.modules[parent], child)
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch: ImportError
    asked: list[str] = []
    real_import = builtins.__import__

    def recording_import(name, globals=None, locals=None, fromlist=(), level=0):  # type: ignore[no-untyped-def]
        if level == 0 and (name == "torch" or name.startswith("torch.")):
            asked.append(name)
        return real_import(name, globals, locals, fromlist, level)

    monkeypatch.setattr(builtins, "__import__", recording_import)
    import sandreg.models.runtime as runtime

    loaded: list[str] = []  # and planning loads the runtime test_runtime_choice expects
    real_load = runtime.load_predictor

    def recording_load(*args, **kwargs):  # type: ignore[no-untyped-def]
        predictor = real_load(*args, **kwargs)
        loaded.append(predictor.name)
        return predictor

    monkeypatch.setattr(runtime, "load_predictor", recording_load)
    r = sandreg("plan", "--scenario", "simple", "--json", tmp_path / "o.json")
    assert r.returncode == 0, r.stderr[-2000:]
    assert asked == []
    assert loaded == ["openvino" if openvino_has_bf16() else "onnx"]
    assert not any(n in sys.modules for n in tainted)  # none was imported again
    assert "sreg" in (tmp_path / "o.json").read_text()


def test_runtime_choice_without_compiling_the_default() -> None:
    """test_runtime_choice but for ``load_predictor()`` itself (the default runtime, which
    test_planning_in_this_process_needs_no_torch sees planning load)."""
    fast = "openvino" if openvino_has_bf16() else "onnx"
    assert resolve_runtime("auto", "cpu", None) == fast
    assert resolve_runtime("auto", "cpu", "mine.onnx") == fast
    assert resolve_runtime("auto", "cpu", "mine.pt") == "torch"
    assert resolve_runtime("auto", "cuda", None) == "torch"
    assert load_predictor(runtime="onnx").name == "onnx"
    for args, message in [
        (("onnx", "cuda", None), "CPU only"),
        (("openvino", "cuda:0", None), "CPU only"),
        (("onnx", "cpu", "m.pt"), "needs .onnx"),
        (("openvino", "cpu", "m.pt"), "needs .onnx"),
        (("torch", "cpu", "m.onnx"), "needs .pt"),
        (("fast", "cpu", None), "runtime must be"),
        (("auto", "cpu", "m.txt"), ".pt or .onnx"),
    ]:
        with pytest.raises(OptionError, match=message):
            resolve_runtime(*args)


def test_no_predicted_length_is_shorter_than_the_straight_line_on_a_few_pairs(
    rng, onnx_int8
) -> None:
    a, b = rng.uniform(0, 100, (2, 50, 2))
    raw = np.hypot(*(b - a).T) * rng.uniform(0.5, 1.5, 50)
    out = at_least_straight(raw, a, b)
    straight = np.hypot(*(b - a).T)
    assert np.array_equal(out, np.maximum(raw, straight))
    assert (out < raw).sum() == 0 and (out > raw).sum() == (raw < straight).sum() > 0
    # through the real predictor: the network's own lengths (the region lengths, real
    # paths: test_region_lengths_on_a_few_pairs_are_real_paths_close_to_the_exact_ones)
    occ, pairs = _some_pairs(11)
    pred = onnx_int8.predict_pairs(occ, pairs)
    assert np.all(pred.lengths >= np.hypot(*(pairs[:, 1] - pairs[:, 0]).T) - 1e-9)
