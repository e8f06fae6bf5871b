"""`sandreg train` and `sandreg evaluate` in the test process: on tiny 64 px data (the
default run) and on 256 px maps, the model's own size (``-m slow``)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from tiny_runs import tiny_dataset, tiny_run, train

from clirun import sandreg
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
    r = train(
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


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """A folder holding the shared tiny dataset and run (see ``tiny_runs``) as ``trained``
    holds its own: ``ds`` and ``run``."""
    root = tmp_path_factory.mktemp("te-tiny")
    (root / "ds").symlink_to(tiny_dataset(tmp_path_factory), target_is_directory=True)
    (root / "run").symlink_to(tiny_run(tmp_path_factory), target_is_directory=True)
    return root


@pytest.fixture
def one_torch_thread():
    """torch on one thread for the tiny model (as for ``OMP_NUM_THREADS=1 sandreg
    evaluate``; its layers are too small to share), as it was afterwards."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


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


def _check_evaluation_on_our_split(trained, out: Path) -> None:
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
    m2, rows2 = _evaluate(
        trained, out.with_name(out.name + "-regression"), "--lengths", "regression"
    )
    assert m2["lengths"] == "regression" and m2["region_length_share"] == 0.0
    assert all(float(r["predicted"]) >= float(r["network"]) - 1e-4 for r in rows2)
    assert [r["network"] for r in rows2] == [r["network"] for r in rows]
    assert m2["median_rel_error_network"] == pytest.approx(m["median_rel_error_network"])


@pytest.mark.slow
def test_evaluate_on_our_split(trained) -> None:
    _check_evaluation_on_our_split(trained, trained / "report")


def test_evaluate_tiny_run_on_its_split(tiny, tmp_path, one_torch_thread) -> None:
    """The same checks of ``train`` then ``evaluate`` (region and regression lengths) for a
    64 px model of one epoch on the shared tiny dataset."""
    assert (tiny / "run" / "best.pt").is_file() and (tiny / "run" / "metrics.csv").is_file()
    _check_evaluation_on_our_split(tiny, tmp_path / "report")


def _mini_cemp(cemp_root: Path, mini: Path) -> Path:
    src = cemp_root / "TEST" / "SEEN"
    for sub, suffix in (
        ("MAP [BINARY]", ".jpg"),
        ("COORDINATE [TARGET&GOAL]", ".txt"),
        ("PATH [COST]", ".txt"),
    ):
        (mini / sub).mkdir(parents=True, exist_ok=True)
        for c in (3, 40, 1100):
            shutil.copy(src / sub / f"{c}{suffix}", mini / sub / f"{c}{suffix}")
    return mini


@pytest.mark.slow
def test_evaluate_on_cemp_folder(trained, cemp_root) -> None:
    mini = _mini_cemp(cemp_root, trained / "cemp")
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


def test_evaluate_tiny_run_on_a_cemp_folder_skips_what_64_px_cannot_hold(
    tiny, cemp_root, tmp_path, one_torch_thread
) -> None:
    """The 64 px model on three CEMP cases (resized to its 64 px): the two that stay
    solvable are evaluated, in order; case 1100, whose goals the resizing cuts apart, is
    skipped with a warning naming it."""
    mini = _mini_cemp(cemp_root, tmp_path / "cemp")
    out = tmp_path / "cemp-report"
    r = sandreg("evaluate", "--weights", tiny / "run" / "best.pt", "--cemp", mini, "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = list(csv.DictReader(open(out / "predictions.csv")))
    assert [int(r["case"]) for r in rows] == [3, 40]
    assert "CEMP case 1100: goals disconnected after resizing to 64" in r.stderr
    assert "(skipped 1)" in r.stdout
    assert json.loads((out / "metrics.json").read_text())["n"] == 2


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
