"""The reaper of a local Ray cluster's processes, without Ray (fast; the Ray runs themselves
are in test_ray.py, marked slow): when the process that started it ends in any way, SIGKILL
included, every process it started is killed, however detached (Ray's agents start their
own sessions and outlive a killed driver)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from forkrun import needs_fork

from procs import alive
from sandreg.data._reaper import POLL_S, start_reaper

pytestmark = [needs_fork, pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")]


def _detached_sleeper() -> int:
    """A process in its own session, as Ray's agents are: no signal of the driver's group
    reaches it, and it is not a child that dies with its parent."""
    return subprocess.Popen(
        [sys.executable, "-S", "-c", "import time; time.sleep(60)"],
        start_new_session=True,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    ).pid


RECORDED_S = 2 * POLL_S
"""Long enough for a reaper just started to have looked at the processes once."""


def _driver(end: str, note: Path) -> int:
    """Fork a driver: it starts a detached process and the reaper, notes their pids, then
    (``stop``) stops the reaper as the ray executor does when it ends, or (``SIGKILL``)
    waits to be killed."""
    pid = os.fork()
    if pid == 0:  # never back into pytest
        try:
            sleeper = _detached_sleeper()
            reaper = start_reaper()
            tmp = note.with_suffix(".tmp")
            tmp.write_text(f"{reaper.proc.pid} {sleeper}")
            tmp.rename(note)  # whole, or not there yet
            time.sleep(RECORDED_S)
            if end == "stop":
                reaper.stop()
                os._exit(0)
            time.sleep(60)
        finally:
            os._exit(1)
    return pid


def test_the_reaper_kills_what_the_driver_started(tmp_path) -> None:
    """Two drivers (forked copies of this process), one killed by SIGKILL (no cleanup at
    all), one that stops its reaper: for each, the detached process and the reaper are
    gone."""
    drivers = {end: _driver(end, tmp_path / end) for end in ("SIGKILL", "stop")}
    pids: list[int] = []
    try:
        deadline = time.time() + 20
        while time.time() < deadline and not all((tmp_path / e).exists() for e in drivers):
            time.sleep(0.02)
        pids = [int(p) for e in drivers for p in (tmp_path / e).read_text().split()]
        assert len(alive(pids)) == 4
        time.sleep(RECORDED_S)
        os.kill(drivers["SIGKILL"], signal.SIGKILL)
        for end, driver in drivers.items():
            _, status = os.waitpid(driver, 0)
            assert os.waitstatus_to_exitcode(status) == (-signal.SIGKILL if end == "SIGKILL" else 0)
        deadline = time.time() + 10
        while time.time() < deadline and alive(pids):
            time.sleep(0.05)
        assert alive(pids) == []
    finally:
        for p in alive(pids):
            os.kill(p, signal.SIGKILL)
        for driver in drivers.values():
            try:
                os.kill(driver, signal.SIGKILL)
                os.waitpid(driver, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
