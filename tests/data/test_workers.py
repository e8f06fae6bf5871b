"""`data generate --workers 2`: Ctrl-C stops within 2 s, and no worker outlives its parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from forkrun import forked, needs_fork, sandreg_forked

from procs import alive, children
from sandreg.data.build import _process_executor, _worker_init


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


@pytest.mark.slow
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


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_workers_die_with_a_killed_parent(tmp_path) -> None:
    proc, workers = _start(tmp_path)
    proc.kill()  # SIGKILL: no cleanup in the parent at all
    proc.wait(timeout=10)
    deadline = time.time() + 5
    while time.time() < deadline and alive(workers):
        time.sleep(0.1)
    assert alive(workers) == []


# ---- fast versions: the same guarantees, in forked copies of this process ----------------


@needs_fork
def test_a_worker_ignores_ctrl_c_dies_on_sigterm_and_with_its_parent() -> None:
    """What ``_worker_init`` sets in every worker: Ctrl-C (sent to the terminal's whole
    group) is left to the parent, SIGTERM ends the worker, and the parent's death sends it
    SIGTERM (Linux's PR_SET_PDEATHSIG)."""

    def child() -> int:
        import ctypes

        _worker_init()
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            return 11
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return 12
        got = ctypes.c_int(0)
        ctypes.CDLL(None, use_errno=True).prctl(2, ctypes.byref(got))  # PR_GET_PDEATHSIG
        return 0 if got.value == signal.SIGTERM else 13

    assert forked(child, timeout=30) == 0


def _pid_then_sleep(task: tuple[int, str]) -> int:
    k, folder = task
    (Path(folder) / f"{os.getpid()}.{k}").touch()
    time.sleep(60)
    return k


@needs_fork
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_workers_die_with_a_killed_parent_fast(tmp_path) -> None:
    """A forked copy of this process runs the process executor with 2 busy workers and is
    killed (SIGKILL: no cleanup in it at all): its workers do not outlive it."""
    pids_dir = tmp_path / "pids"
    pids_dir.mkdir()
    tasks = [(k, str(pids_dir)) for k in range(2)]

    pid = os.fork()
    if pid == 0:  # the parent of the workers, never back into pytest
        try:
            for _ in _process_executor(_pid_then_sleep, tasks, 2):
                pass
        finally:
            os._exit(0)
    try:
        deadline = time.time() + 30
        while len(list(pids_dir.iterdir())) < 2 and time.time() < deadline:
            time.sleep(0.02)
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    workers = sorted({int(p.name.split(".")[0]) for p in pids_dir.iterdir()})
    assert len(workers) == 2, "the workers did not start"
    deadline = time.time() + 5
    while time.time() < deadline and alive(workers):
        time.sleep(0.05)
    assert alive(workers) == []


@needs_fork
def test_ctrl_c_during_generation_exits_130_and_leaves_no_temporary_file(tmp_path) -> None:
    """Ctrl-C (SIGINT) while a shard is written: the command says ``interrupted``, exits 130
    and leaves no temporary file."""
    out = tmp_path / "d"
    r = sandreg_forked(
        "data",
        "generate",
        "--out",
        out,
        "--n",
        "4",
        "--size",
        "64",
        "--families",
        "blocks",
        "--shard-size",
        "2",
        "--workers",
        "1",
        env={"SANDREG_TEST_KILL_AT": "shard-temp:INT"},
    )
    assert r.returncode == 130, r.stderr[-2000:]
    assert r.stderr.strip().splitlines()[-1] == "interrupted"
    # no temporary file, and no manifest of a run that finished no shard
    assert list(out.iterdir()) == []
