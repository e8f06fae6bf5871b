"""A reaper for the processes of a local Ray cluster: none outlives the process that started it.

Ray's raylet and GCS die with the driver that started them, but its dashboard and runtime-env
agents do not: after a SIGKILL of the driver they run on forever.  :func:`start_reaper`
starts a small watcher (this file, run by the same interpreter, standard library only) that
every 0.2 s records the driver's descendants (pid and start time) and, when the driver ends
in any way (its end of a pipe closes: a normal exit, an exception, SIGTERM, SIGKILL), kills
every recorded process still running, and their children.  Linux only (it reads ``/proc``);
elsewhere it does nothing.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

POLL_S = 0.2


def _stat(pid: int) -> tuple[int, str, int] | None:
    """(parent pid, state, start time) of a process, None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1]), fields[0], int(fields[19])


def _table() -> dict[int, tuple[int, str, int]]:
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            st = _stat(int(d.name))
            if st is not None:
                out[int(d.name)] = st
    return out


def _descendants(roots: set[int], table: dict[int, tuple[int, str, int]]) -> set[int]:
    found: set[int] = set()
    frontier = set(roots)
    while frontier:
        frontier = {p for p, (ppid, _, _) in table.items() if ppid in frontier} - found
        found |= frontier
    return found


def _watch(driver: int) -> None:
    me = os.getpid()
    seen: dict[int, int] = {}  # pid -> start time
    while True:
        table = _table()
        for pid in _descendants({driver}, table) - {me}:
            seen.setdefault(pid, table[pid][2])
        ready, _, _ = select.select([sys.stdin], [], [], POLL_S)
        if ready and not os.read(sys.stdin.fileno(), 1024):
            break  # the driver closed the pipe or died
    for _ in range(5):  # the recorded processes, and children they made meanwhile
        table = _table()
        alive = {p for p, st in seen.items() if p in table and table[p][2] == st}
        alive |= _descendants(alive, table) - {me}
        alive = {p for p in alive if table[p][1] != "Z"}
        if not alive:
            return
        for pid in alive:
            seen.setdefault(pid, table[pid][2])
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        time.sleep(0.1)


class Reaper:
    """The handle of a running reaper."""

    def __init__(self, proc: subprocess.Popen[bytes] | None) -> None:
        self.proc = proc

    def stop(self, timeout: float = 10.0) -> None:
        """Tell the reaper to kill what is left and wait until it has."""
        if self.proc is None:
            return
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout)
        except (OSError, subprocess.TimeoutExpired):  # pragma: no cover
            self.proc.kill()


def start_reaper() -> Reaper:
    """Start a reaper for this process's descendants (a no-op without ``/proc``)."""
    if not Path("/proc/self/stat").exists():  # pragma: no cover - not Linux
        return Reaper(None)
    proc = subprocess.Popen(
        [sys.executable, "-S", "-E", __file__, str(os.getpid())],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # Ctrl-C and the terminal's signals are not its business
        close_fds=True,
    )
    return Reaper(proc)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _watch(int(sys.argv[1]))
