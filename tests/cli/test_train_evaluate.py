"""`sandreg train` and `sandreg evaluate` through real subprocesses, on tiny data."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys

import pytest

from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.data.store import Dataset

TINY = [
    "--set",
    "encoder_channels=[4,8,8,8,8]",
    "--set",
    "head_channels=[4,4,4,4]",
    "--set",
    "head_hidden=16",
]


def sandreg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sandreg", *args], capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("te")
    generate_dataset(
        root / "ds",
        30,
        seed=2,
        config=GeneratorConfig(families=("blocks",)),
        shard_size=30,
        workers=1,
    )
    r = sandreg(
        "train",
        "--data",
        str(root / "ds"),
        "--out",
        str(root / "run"),
        "--epochs",
        "1",
        "--batch-size",
        "8",
        "--max-val",
        "6",
        "--threads",
        "1",
        *TINY,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return root


def _evaluate(trained, out, *options: str) -> tuple[dict, list[dict]]:
    """``sandreg evaluate`` of the trained run on its test split: metrics and CSV rows."""
    r = sandreg(
        "evaluate",
        "--weights",
        str(trained / "run" / "best.pt"),
        "--data",
        str(trained / "ds"),
        "--out",
        str(out),
        *options,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads((out / "metrics.json").read_text()), list(
        csv.DictReader(open(out / "predictions.csv"))
    )


def test_evaluate_on_our_split(trained) -> None:
    out = trained / "report"
    m, rows = _evaluate(trained, out)
    for key in ("n", "median_rel_error", "mae", "mse", "mse_euclidean", "dice", "iou", "coverage"):
        assert key in m
    n_test = len(Dataset.open(trained / "ds").split("test"))  # by map identity
    assert m["n"] == n_test > 0
    assert len(rows) == n_test and set(rows[0]) >= {"case", "predicted", "exact", "euclidean"}
    assert all(float(r["exact"]) >= float(r["euclidean"]) - 1e-6 for r in rows)
    # planners never use a length below the straight line; the network's own output is kept
    assert all(float(r["predicted"]) >= float(r["euclidean"]) - 1e-4 for r in rows)
    assert 0.0 <= m["below_straight_line"] <= 1.0 and m["median_rel_error_network"] > 0
    # by default a length is a real path's (kept to the region): never below the exact one
    assert m["lengths"] == "region" and m["region_length_share"] == 1.0
    assert all(r["from_region"] == "True" for r in rows)
    assert all(float(r["predicted"]) >= float(r["exact"]) - 1e-4 for r in rows)
    assert m["median_rel_error"] < m["median_rel_error_network"]
    for f in ("lengths.png", "regions.png"):
        assert (out / f).stat().st_size > 5000
    # the regression head's lengths, raised to the straight line
    m2, rows2 = _evaluate(trained, trained / "report-regression", "--lengths", "regression")
    assert m2["lengths"] == "regression" and m2["region_length_share"] == 0.0
    assert all(float(r["predicted"]) >= float(r["network"]) - 1e-4 for r in rows2)
    assert [r["network"] for r in rows2] == [r["network"] for r in rows]
    assert m2["median_rel_error_network"] == pytest.approx(m["median_rel_error_network"])


def test_evaluate_on_cemp_folder(trained, cemp_root) -> None:
    mini = trained / "cemp"
    src = cemp_root / "TEST" / "SEEN"
    for sub, suffix in (
        ("MAP [BINARY]", ".jpg"),
        ("COORDINATE [TARGET&GOAL]", ".txt"),
        ("PATH [COST]", ".txt"),
    ):
        (mini / sub).mkdir(parents=True, exist_ok=True)
        for c in (3, 40, 1100):
            shutil.copy(src / sub / f"{c}{suffix}", mini / sub / f"{c}{suffix}")
    r = sandreg(
        "evaluate",
        "--weights",
        str(trained / "run" / "best.pt"),
        "--cemp",
        str(mini),
        "--out",
        str(trained / "cemp-report"),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    rows = list(csv.DictReader(open(trained / "cemp-report" / "predictions.csv")))
    assert [int(r["case"]) for r in rows] == [3, 40, 1100]


def test_bad_weights_file(tmp_path) -> None:
    (tmp_path / "w.pt").write_bytes(b"garbage")
    r = sandreg(
        "evaluate",
        "--weights",
        str(tmp_path / "w.pt"),
        "--data",
        str(tmp_path),
        "--out",
        str(tmp_path / "r"),
    )
    assert r.returncode == 2 and "w.pt" in r.stderr
