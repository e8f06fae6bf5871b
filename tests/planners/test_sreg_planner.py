"""The S&Reg planner: shipped weights end to end, fallbacks, variants, maps of any size."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import some_slow
from independent import ShapelyChecker
from planners.test_oracle_planner import check_tour
from sandreg.errors import OptionError
from sandreg.maps import OccupancyMap
from sandreg.planners import get_planner, plan_tour
from sandreg.prediction import ArrayRegions, PairPrediction
from sandreg.scenarios import load_scenario


@pytest.fixture(scope="module")
def planner():
    p = get_planner("sreg")
    p.load()
    return p


def _rooms(h: int, w: int) -> tuple[OccupancyMap, np.ndarray]:
    """Two rooms split by a wall with one door near the bottom."""
    grid = np.zeros((h, w), bool)
    grid[:, w // 2 : w // 2 + max(2, w // 40)] = True
    door = max(4, h // 10)
    grid[h - 2 * door : h - door, w // 2 : w // 2 + max(2, w // 40)] = False
    goals = np.array(
        [[0.1 * w, 0.1 * h], [0.9 * w, 0.1 * h], [0.85 * w, 0.6 * h], [0.15 * w, 0.5 * h]]
    )
    return OccupancyMap(grid), goals + 0.5


def test_shipped_weights_plan_a_small_map(planner) -> None:
    occ, goals = _rooms(96, 128)
    r = planner.plan(occ, goals, rng=np.random.default_rng(0))
    check_tour(r, occ, goals)
    assert ShapelyChecker(occ.occupied).path_free(r.path)
    assert r.variant == "refined"
    assert set(r.timings) >= {"render", "inference", "tour", "paths", "refine", "total"}
    # every leg crossed the wall through the door, so the tour is at least twice the detour
    exact = plan_tour(occ, goals, "oracle").cost
    assert exact - 1e-6 <= r.cost <= 1.25 * exact
    assert r.learned is not None and r.learned.model == "sreg"
    assert r.learned.runtime in ("openvino", "onnx", "torch")
    assert len(r.learned.leg_regions) == len(goals)


def test_complex_refined_is_near_optimal_and_raw_is_the_paper(planner) -> None:
    sc = load_scenario("complex")
    exact = plan_tour(sc.map, sc.goals, "oracle").cost
    refined = planner.plan(sc.map, sc.goals, rng=np.random.default_rng(0))
    check_tour(refined, sc.map, sc.goals)
    assert refined.cost <= 1.06 * exact
    raw = get_planner("sreg", predictor=planner.predictor, refine=False).plan(
        sc.map, sc.goals, rng=np.random.default_rng(0)
    )
    check_tour(raw, sc.map, sc.goals)
    assert raw.variant == "raw" and raw.timings["refine"] == 0.0
    assert all(r.cost == r.raw_cost for r in raw.leg_records)
    assert raw.cost > refined.cost


@pytest.mark.parametrize(
    "scenario", ["complex", pytest.param("complex-24", marks=pytest.mark.slow)]
)
def test_the_tour_is_solved_on_region_lengths_by_default(planner, scenario) -> None:
    """The weight matrix against the exact all-pairs lengths: the default (real paths kept to
    the regions) against the regression head's, side by side."""
    from sandreg.geometry.oracle import shortest_paths

    sc = load_scenario(scenario)
    exact = shortest_paths(sc.map.occupied, sc.goals).lengths
    iu = np.triu_indices(len(sc.goals), 1)
    region = planner.plan(sc.map, sc.goals, rng=np.random.default_rng(0))
    regression = get_planner(
        "sreg", predictor=planner.predictor, lengths="regression", repair_rounds=0
    ).plan(sc.map, sc.goals, rng=np.random.default_rng(0))
    assert region.timings["lengths"] > 0 and "lengths" not in regression.timings
    err = {}
    for name, r in (("region", region), ("regression", regression)):
        check_tour(r, sc.map, sc.goals)
        assert r.learned is not None and r.learned.lengths == name
        predicted = r.learned.predicted[iu]
        err[name] = np.abs(predicted - exact[iu]) / exact[iu]
    assert region.learned is not None and region.learned.measured_pairs == len(iu[0])
    assert (region.learned.predicted[iu] >= exact[iu] - 1e-6).all()  # real paths
    assert np.median(err["region"]) < 0.005 and np.percentile(err["region"], 90) < 0.02
    assert np.median(err["regression"]) > 10 * np.median(err["region"])


class MissThePassage:
    """A pair predictor whose regions are straight bands between the goals: through walls."""

    name = "straight-bands"
    kind = "straight-bands"

    def predict_pairs(self, occupancy, pairs) -> PairPrediction:
        h, w = occupancy.shape
        ys, xs = np.mgrid[0:h, 0:w] + 0.5
        regions = []
        for a, b in pairs:
            d = b - a
            t = np.clip(((xs - a[0]) * d[0] + (ys - a[1]) * d[1]) / (d @ d), 0, 1)
            dist = np.hypot(xs - (a[0] + t * d[0]), ys - (a[1] + t * d[1]))
            regions.append((dist <= 4).astype(np.float32))
        lengths = np.hypot(*(pairs[:, 1] - pairs[:, 0]).T)
        return PairPrediction(lengths, ArrayRegions(regions), {"render": 0.0, "inference": 0.0})


def test_a_region_that_misses_the_passage_falls_back_and_is_flagged() -> None:
    grid = np.zeros((120, 120), bool)
    grid[:, 60:63] = True
    grid[2:6, 60:63] = False  # the only door, far from the straight line
    occ = OccupancyMap(grid)
    goals = np.array([[20.5, 100.5], [100.5, 100.5], [100.5, 20.5]])
    p = get_planner("sreg", predictor=MissThePassage(), refine=False, connect_regions=False)
    r = p.plan(occ, goals, rng=np.random.default_rng(1))
    check_tour(r, occ, goals)
    flagged = {rec.pair: rec for rec in r.fallback_legs}
    assert (0, 1) in flagged and (0, 2) in flagged  # both legs that cross the wall
    for rec in flagged.values():
        assert rec.fallback in ("widened-region", "uniform", "grid") and rec.attempts > 1
    assert "needed a fallback" in r.message
    doc = {(x["from"], x["to"]): x["fallback"] for x in r.to_dict()["leg_records"]}
    assert {k for k, v in doc.items() if v} == {(x.start, x.end) for x in r.fallback_legs}


def test_region_repair_joins_a_region_that_misses_the_passage() -> None:
    """The default: the corridor through the door is added, so neither leg falls back."""
    grid = np.zeros((120, 120), bool)
    grid[:, 60:63] = True
    grid[2:6, 60:63] = False
    occ = OccupancyMap(grid)
    goals = np.array([[20.5, 100.5], [100.5, 100.5], [100.5, 20.5]])
    r = get_planner("sreg", predictor=MissThePassage(), refine=False).plan(
        occ, goals, rng=np.random.default_rng(1)
    )
    check_tour(r, occ, goals)
    assert not r.fallback_legs
    assert "2 regions joined by repair" in r.message
    assert r.timings["connect"] > 0


@pytest.mark.parametrize("shape", some_slow([(96, 128), (400, 600), (1024, 1024)], 2))
def test_maps_of_any_size(planner, shape) -> None:
    occ, goals = _rooms(*shape)
    r = planner.plan(occ, goals, rng=np.random.default_rng(2))
    check_tour(r, occ, goals)


def test_options_are_checked() -> None:
    with pytest.raises(OptionError, match="no option 'bogus'"):
        get_planner("sreg", bogus=1)
    with pytest.raises(OptionError, match="k must be in"):
        get_planner("sreg", k=1.5)
    with pytest.raises(OptionError, match="onnx runtime"):
        get_planner("sreg", runtime="onnx", weights="model.pt")
