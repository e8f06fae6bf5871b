"""The shipped weights: they load by default, and reproduce docs/MODEL.md's CEMP numbers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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


def test_shipped_weights_estimate_lengths(cemp_root) -> None:
    """A quick honest check on 40 CEMP TEST/SEEN cases against the exact lengths."""
    from sandreg.data.cemp import CempSplit
    from sandreg.evaluation import evaluate_samples
    from sandreg.models.inference import Predictor

    split = CempSplit(cemp_root / "TEST" / "SEEN")
    samples = [split.sample(c) for c in split.cases[::30]]
    ev = evaluate_samples(Predictor(load_model()), samples)
    m = ev.metrics()
    assert m["median_rel_error"] < 0.10
    assert m["mse"] < m["mse_euclidean"]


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
