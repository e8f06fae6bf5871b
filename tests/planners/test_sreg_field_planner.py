"""The sreg-field planner: sreg's tour and legs on pair predictions read off
distance fields."""

from __future__ import annotations

import numpy as np
import pytest

from independent import ShapelyChecker
from models.test_field import ExactFields
from planners.test_oracle_planner import check_tour
from sandreg.errors import OptionError
from sandreg.planners import get_planner, plan_tour
from sandreg.scenarios import load_scenario


def test_exact_fields_plan_complex_near_optimally_with_one_pass_per_goal() -> None:
    sc = load_scenario("complex")
    predictor = ExactFields()
    planner = get_planner("sreg-field", predictor=predictor)
    r = planner.plan(sc.map, sc.goals, rng=np.random.default_rng(0))
    check_tour(r, sc.map, sc.goals)
    assert ShapelyChecker(sc.map.occupied).path_free(r.path)
    assert predictor.calls == len(sc.goals)  # M passes, not M(M-1)/2
    exact = plan_tour(sc.map, sc.goals, "oracle").cost
    assert exact - 1e-6 <= r.cost <= 1.06 * exact
    assert r.learned is not None and r.learned.model == "field"


def test_the_shipped_field_network_plans_complex_24() -> None:
    """The shipped field network, as `sandreg plan --planner sreg-field` runs it: 24 passes
    for 276 pairs, a valid tour within 2% of the optimum (docs/MODEL.md: 1.002 median)."""
    sc = load_scenario("complex-24")
    planner = get_planner("sreg-field")
    r = planner.plan(sc.map, sc.goals, rng=np.random.default_rng(0))
    check_tour(r, sc.map, sc.goals)
    assert r.learned is not None and r.learned.model == "field" and r.timings["regions"] > 0
    exact = plan_tour(sc.map, sc.goals, "oracle", tour_method="lkh").cost
    assert exact - 1e-6 <= r.cost <= 1.02 * exact
    pred = planner.predictor.predict_pairs(sc.map, np.stack([sc.goals[:-1], sc.goals[1:]], 1))
    assert pred.passes == len(sc.goals)


def test_options_are_checked() -> None:
    with pytest.raises(OptionError, match="onnx runtime needs .onnx"):
        get_planner("sreg-field", weights="model.pt", runtime="onnx")
    with pytest.raises(OptionError, match="band_rel is not an option of the S&Reg network"):
        get_planner("sreg", band_rel=0.2)
    with pytest.raises((OptionError, ValueError), match="band_rel"):
        get_planner("sreg-field", band_rel=-1.0)
    with pytest.raises((OptionError, ValueError), match="k must be"):
        get_planner("sreg-field", k=2.0)
