"""`data generate --workers 2`: Ctrl-C stops within 2 s, and no worker outlives its parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from procs import alive, children


def _start(tmp_path: Path) -> tuple[subprocess.Popen, list[int]]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sandreg",
            "data",
            "generate",
            "--out",
            str(tmp_path / "d"),
            "--n",
            "20000",
            "--shard-size",
            "200",
            "--workers",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.time() + 60
    workers: list[int] = []
    while time.time() < deadline and len(workers) < 2:
        time.sleep(0.2)
        workers = children(proc.pid)
    assert len(workers) >= 2, "the workers did not start"
    time.sleep(1.0)  # let them be mid-shard
    return proc, workers


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_ctrl_c_stops_within_2_seconds_and_leaves_no_worker(tmp_path) -> None:
    proc, workers = _start(tmp_path)
    t0 = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
    proc.wait(timeout=10)
    assert time.perf_counter() - t0 < 2.0
    assert proc.returncode == 130
    time.sleep(0.5)
    assert alive(workers) == []


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_workers_die_with_a_killed_parent(tmp_path) -> None:
    proc, workers = _start(tmp_path)
    proc.kill()  # SIGKILL: no cleanup in the parent at all
    proc.wait(timeout=10)
    deadline = time.time() + 5
    while time.time() < deadline and alive(workers):
        time.sleep(0.1)
    assert alive(workers) == []
