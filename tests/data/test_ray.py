"""`data generate --executor ray`: a killed (SIGKILL) or terminated (SIGTERM) run leaves no
Ray process behind (Ray itself leaves its dashboard and runtime-env agents running)."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

# a Ray cluster per case (about 15 s each): CI runs them; the reaper that makes them pass is
# tested fast in test_reaper.py, the ray executor's logic in test_store.py
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed"),
    pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc"),
]


def _table() -> dict[int, tuple[int, str, str]]:
    """pid -> (parent pid, state, command line) of every process."""
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            out[int(d.name)] = (int(fields[1]), fields[0], cmd.strip())
    return out


def _descendants(pid: int, table: dict[int, tuple[int, str, str]]) -> set[int]:
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, (ppid, _, _) in table.items() if ppid in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> dict[int, str]:
    table = _table()
    return {p: table[p][2] for p in pids if p in table and table[p][1] != "Z"}


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_stopped_ray_run_leaves_no_ray_process(sig, tmp_path) -> None:
    out = tmp_path / "d"
    env = {**os.environ, "RAY_ADDRESS": ""}
    env.pop("RAY_ADDRESS")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sandreg",
            "data",
            "generate",
            "--out",
            str(out),
            "--n",
            "5000",
            "--size",
            "64",
            "--families",
            "blocks",
            "--shard-size",
            "10",
            "--workers",
            "1",
            "--executor",
            "ray",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    seen: set[int] = set()
    try:
        deadline = time.time() + 90
        agents = False
        while time.time() < deadline:
            table = _table()
            seen |= _descendants(proc.pid, table)
            agents = any("Agent" in table[p][2] for p in seen if p in table)
            if agents and len(list(out.glob("shard-*.npz"))) >= 2:
                break
            assert proc.poll() is None, "the run ended before it could be stopped"
            time.sleep(0.2)
        assert agents, "Ray's agents did not start"
        seen |= _descendants(proc.pid, _table())
        proc.send_signal(sig)
        proc.wait(timeout=30)
        deadline = time.time() + 15
        while time.time() < deadline and _alive(seen):
            time.sleep(0.2)
        assert _alive(seen) == {}
        if sig == signal.SIGTERM:
            assert proc.returncode == 143
    finally:
        proc.kill()
        for p in _alive(seen):  # a failing run must not leave them either
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:
                pass
