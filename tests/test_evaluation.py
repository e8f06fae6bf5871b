"""Evaluation metrics that the planner needs."""

from __future__ import annotations

import numpy as np
import pytest

from sandreg.evaluation import Evaluation


def test_metrics_by_detour_family_and_against_the_straight_line() -> None:
    ev = Evaluation()
    for k, (pred, exact, eucl, fam) in enumerate(
        [(100, 100, 99, "a"), (130, 100, 80, "a"), (150, 200, 100, "b"), (210, 200, 100, "b")]
    ):
        ev.cases.append(
            {
                "case": k,
                "predicted": pred,
                "exact": exact,
                "euclidean": eucl,
                "dice": 1.0,
                "iou": 1.0,
                "coverage": 1.0,
                "area": 0.1 * (k + 1),
                "region_connected": k != 2,
                "family": fam,
            }
        )
    m = ev.metrics()
    assert m["region_connected"] == 0.75
    assert m["worse_than_straight_line"] == 0.25  # case 1: 30% off against the line's 20%
    assert m["by_detour"]["<1.05"]["n"] == 1 and m["by_detour"][">1.5"]["n"] == 2
    assert m["by_family"]["b"]["region_connected"] == 0.5
    assert m["area"] == pytest.approx(0.25)


def test_region_area_counts_free_pixels_only() -> None:
    from sandreg.evaluation import region_area

    occ = np.zeros((10, 10), bool)
    occ[:, :5] = True
    region = np.zeros((10, 10), bool)
    region[:, 3:7] = True  # 2 columns on obstacles, 2 on the 50 free pixels
    assert region_area(occ, region) == pytest.approx(20 / 50)
    assert region_area(np.ones((4, 4), bool), np.ones((4, 4), bool)) == 0.0
