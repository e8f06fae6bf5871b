"""Bad option values for every command: exit 2, one line naming the option, no traceback,
nothing written (a start of the table issue 12 asks for)."""

from __future__ import annotations

import subprocess
import sys

import pytest

CASES = [
    (["data", "generate", "--out", "d", "--n", "0"], "--n"),
    (["data", "generate", "--out", "d", "--n", "10", "--seed", "-1"], "--seed"),
    (["data", "generate", "--out", "d", "--n", "10", "--seed", str(2**80)], "--seed"),
    (["data", "generate", "--out", "d", "--n", "10", "--size", "0"], "--size"),
    (["data", "generate", "--out", "d", "--n", "10", "--shard-size", "0"], "--shard-size"),
    (["data", "generate", "--out", "d", "--n", "10", "--band", "-5"], "--band"),
    (["data", "generate", "--out", "d", "--n", "10", "--band", "nan"], "--band"),
    (["data", "generate", "--out", "d", "--n", "10", "--workers", "0"], "--workers"),
    (["data", "show", "d", "--n", "0", "--out", "x.png"], "--n"),
    (["train", "--data", "d", "--batch-size", "0"], "--batch-size"),
    (["train", "--data", "d", "--lr", "nan"], "--lr"),
    (["train", "--data", "d", "--epochs", "0"], "--epochs"),
    (["train", "--data", "d", "--seed", "-1"], "--seed"),
    (["evaluate", "--data", "d", "--out", "r", "--batch-size", "0"], "--batch-size"),
    (["evaluate", "--data", "d", "--out", "r", "--max", "-3"], "--max"),
    (["bench", "planners", "--budget", "0"], "--budget"),
    (["bench", "planners", "--step-size", "-1"], "--step-size"),
    (["bench", "planners", "--seeds", "0"], "--seeds"),
    (["bench", "sreg", "--seeds", "0"], "--seeds"),
    (["bench", "sreg", "--many-goals", "-3"], "--many-goals"),
    (["bench", "paper", "--runs", "0"], "--runs"),
    (["bench", "paper", "--workers", "0"], "--workers"),
    (["export-onnx", "--out", "m.onnx", "--precision", "int4"], "--precision"),
]


@pytest.mark.parametrize(("args", "named"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_value_is_one_line_exit_2(tmp_path, args, named) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "sandreg", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-500:])
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []
