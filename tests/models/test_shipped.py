"""The shipped weights: they load by default, and reproduce docs/MODEL.md's CEMP numbers.

The evaluation of all 1,200 CEMP TEST/SEEN cases is slow; the default run evaluates 12 of
them, spread over the split, through the same command and holds them to the documented
numbers' neighbourhood."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clirun import sandreg
from sandreg.models import load_model, shipped_weights_path
from sandreg.models.checkpoint import read_checkpoint
from sandreg.models.sreg import PRESETS, SRegConfig

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def test_shipped_weights_load_by_default() -> None:
    path = shipped_weights_path()
    assert path.is_file() and path.stat().st_size < 20 * 2**20
    model = load_model()
    assert model.config == PRESETS["compact"]
    doc = read_checkpoint(path)
    assert SRegConfig.from_dict(doc["config"]) == PRESETS["compact"]
    assert not model.training


@pytest.mark.slow
def test_shipped_weights_estimate_lengths(cemp_root) -> None:
    """A quick honest check on 40 CEMP TEST/SEEN cases against the exact lengths."""
    from sandreg.data.cemp import CempSplit
    from sandreg.evaluation import evaluate_samples
    from sandreg.models.backends import TorchBackend
    from sandreg.models.kinds import get_kind
    from sandreg.models.pairs import NetworkPairPredictor

    split = CempSplit(cemp_root / "TEST" / "SEEN")
    samples = [split.sample(c) for c in split.cases[::30]]
    backend = TorchBackend(shipped_weights_path(), get_kind("sreg"), model=load_model())
    ev = evaluate_samples(NetworkPairPredictor(backend, batch_size=32), samples)
    m = ev.metrics()
    assert m["median_rel_error"] < 0.10
    assert m["mse"] < m["mse_euclidean"]


@pytest.mark.slow
def test_evaluate_reproduces_the_documented_cemp_numbers(cemp_root, tmp_path) -> None:
    documented = json.loads((RESULTS / "cemp-seen-metrics.json").read_text())
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sandreg",
            "evaluate",
            "--cemp",
            str(cemp_root / "TEST" / "SEEN"),
            "--out",
            str(tmp_path / "rep"),
            "--precision",
            documented["precision"],
        ],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert got["n"] == documented["n"]
    for key in ("median_rel_error", "mae", "mse", "mse_euclidean", "dice", "iou", "coverage"):
        assert got[key] == pytest.approx(documented[key], rel=2e-3, abs=1e-6), key
    assert np.isfinite(got["seconds_per_pair"])


def _cemp_subset(split: Path, out: Path, step: int) -> list[int]:
    """A CEMP split folder at ``out`` holding every ``step``-th case of ``split`` (links)."""
    from sandreg.data.cemp import COORD_DIR, COST_DIR, MAP_DIR, CempSplit

    cases = CempSplit(split).cases[::step]
    for sub, suffix in ((MAP_DIR, ".jpg"), (COORD_DIR, ".txt"), (COST_DIR, ".txt")):
        (out / sub).mkdir(parents=True)
        for c in cases:
            (out / sub / f"{c}{suffix}").symlink_to(split / sub / f"{c}{suffix}")
    return cases


def test_evaluate_on_cemp_cases_across_the_split_is_near_the_documented_numbers(
    cemp_root, tmp_path, monkeypatch
) -> None:
    """``sandreg evaluate`` (in this process) on 12 CEMP TEST/SEEN cases, every 100th, at
    the documented precision: the headline metrics are near the documented ones of all 1,200
    (measured on these 12: median 0.069%, p90 0.17%, Dice 0.833, IoU 0.730, all regions
    connected).
    The two pictures are not drawn (most of the time at this size; tests/cli draws them):
    the report's drawing functions are stubs that record what they were given."""
    import sandreg.plotting as plotting

    documented = json.loads((RESULTS / "cemp-seen-metrics.json").read_text())
    cases = _cemp_subset(cemp_root / "TEST" / "SEEN", tmp_path / "split", 100)
    assert len(cases) == 12
    drawn: dict[str, int] = {}
    monkeypatch.setattr(
        plotting,
        "save_length_scatter",
        lambda exact, pred, eucl, path, **kw: drawn.update(lengths=len(exact)),
    )
    monkeypatch.setattr(
        plotting,
        "save_sample_grid",
        lambda samples, path, predictions: drawn.update(regions=len(predictions)),
    )
    r = sandreg(
        "evaluate",
        "--cemp",
        tmp_path / "split",
        "--out",
        tmp_path / "rep",
        "--precision",
        documented["precision"],
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "cases             12 (skipped 0)" in r.stdout
    got = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert got["n"] == 12 and got["skipped"] == []
    assert got["precision"] == documented["precision"] and got["lengths"] == "region"
    assert drawn == {"lengths": 12, "regions": 12}
    rows = (tmp_path / "rep" / "predictions.csv").read_text().splitlines()
    assert len(rows) == 13 and sorted(int(r.split(",")[0]) for r in rows[1:]) == cases
    # lengths: within a few times the documented errors, far below the straight line's
    assert 0 < got["median_rel_error"] < 3 * documented["median_rel_error"]
    assert got["p90_rel_error"] < 3 * documented["p90_rel_error"]
    assert got["mse_ratio_to_euclidean"] < 10 * documented["mse_ratio_to_euclidean"]
    assert got["median_rel_error_euclidean"] > 0.03
    assert got["worse_than_straight_line"] <= 0.05
    # regions: near the documented overlap, holding the exact paths, joining the goals
    assert got["dice"] == pytest.approx(documented["dice"], abs=0.05)
    assert got["iou"] == pytest.approx(documented["iou"], abs=0.07)
    assert got["coverage"] >= documented["coverage"] - 0.01
    assert got["region_connected"] >= documented["region_connected"] - 0.05
    assert got["region_length_share"] >= 0.95
    assert np.isfinite(got["seconds_per_pair"])
