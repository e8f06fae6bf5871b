"""`sandreg train` through real processes: SIGKILL and SIGTERM inside a commit, then
`--resume`; `--resume` with a changed setting is refused naming the option."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sandreg.data.build import generate_dataset
from sandreg.data.generate import GeneratorConfig
from sandreg.models.checkpoint import read_checkpoint

TINY = [
    "--set",
    "input_size=64",
    "--set",
    "encoder_channels=[4,8,8,8,8]",
    "--set",
    "head_channels=[4,4,4,4]",
    "--set",
    "head_hidden=16",
]


def sandreg(*args: str, kill_at: str | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("SANDREG_TEST_KILL_AT", None)
    if kill_at:
        env["SANDREG_TEST_KILL_AT"] = kill_at
    return subprocess.run(
        [sys.executable, "-m", "sandreg", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tk") / "ds"
    generate_dataset(
        root,
        30,
        seed=2,
        config=GeneratorConfig(families=("blocks",), size=64),
        shard_size=30,
        workers=1,
    )
    return root


def _train(data: Path, out: Path, *extra: str, kill_at: str | None = None):
    return sandreg(
        "train",
        "--data",
        str(data),
        "--out",
        str(out),
        *extra,
        kill_at=kill_at,
    )


FIRST = ["--epochs", "3", "--batch-size", "8", "--max-val", "6", "--threads", "1", *TINY]


def _epochs(out: Path) -> list[int]:
    with open(out / "metrics.csv", newline="") as fh:
        return [int(r["epoch"]) for r in csv.DictReader(fh)]


def _hidden(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith(".") or p.suffix == ".json")


def test_sigkill_after_last_pt_is_replaced_then_resume(data, tmp_path) -> None:
    """The measured bug: a kill just after last.pt is replaced lost best.pt and a row."""
    out = tmp_path / "run"
    r = _train(data, out, *FIRST, kill_at="rename-last.pt@1")
    assert r.returncode == -9, r.stderr[-2000:]
    r = _train(data, out, "--resume")  # the recorded settings: 3 epochs, the tiny model
    assert r.returncode == 0, r.stderr[-2000:]
    assert "completed the commit of epoch 1" in r.stderr
    assert _epochs(out) == [1, 2, 3]
    assert read_checkpoint(out / "last.pt")["epoch"] == 3
    assert (out / "best.pt").is_file() and _hidden(out) == []


def test_resume_refuses_a_changed_lr(data, tmp_path) -> None:
    out = tmp_path / "run"
    r = _train(data, out, *FIRST[:1], "1", *FIRST[2:])
    assert r.returncode == 0, r.stderr[-2000:]
    before = (out / "last.pt").read_bytes()
    r = _train(data, out, "--resume", "--epochs", "2", "--lr", "0.1")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--lr 0.1" in lines[0] and "0.0003" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert (out / "last.pt").read_bytes() == before
    # the recorded value given explicitly is no change
    r = _train(data, out, "--resume", "--epochs", "2", "--lr", "3e-4")
    assert r.returncode == 0, r.stderr[-2000:]
    doc = read_checkpoint(out / "last.pt")
    assert doc["epoch"] == 2 and doc["train_config"]["lr"] == 3e-4
    assert _epochs(out) == [1, 2]


def test_sigterm_while_writing_removes_the_temporary_files(data, tmp_path) -> None:
    out = tmp_path / "run"
    r = _train(data, out, *FIRST, kill_at="write-last.pt@2:TERM")
    assert r.returncode == 143, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "terminated"
    assert _hidden(out) == []  # the pending files of epoch 2 are gone
    assert read_checkpoint(out / "last.pt")["epoch"] == 1 and _epochs(out) == [1]


def test_sigterm_inside_a_commit_waits_for_it(data, tmp_path) -> None:
    out = tmp_path / "run"
    r = _train(data, out, *FIRST, kill_at="journal@2:TERM")
    assert r.returncode == 143, r.stderr[-2000:]
    assert _hidden(out) == []  # the commit finished before the signal was taken
    assert read_checkpoint(out / "last.pt")["epoch"] == 2 and _epochs(out) == [1, 2]


def test_resume_refuses_a_changed_model_setting(data, tmp_path) -> None:
    out = tmp_path / "run"
    r = _train(data, out, *FIRST[:1], "1", *FIRST[2:])
    assert r.returncode == 0, r.stderr[-2000:]
    r = _train(data, out, "--resume", "--epochs", "2", "--set", "head_hidden=32")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--set" in lines[0] and "head_hidden 32 (recorded: 16)" in lines[0]
