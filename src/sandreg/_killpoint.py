"""A test hook: stop the process by a signal at a named step of a commit sequence.

``SANDREG_TEST_KILL_AT=<step>`` sends SIGKILL to the process the first time it reaches
``<step>``; ``<step>@<n>`` only when the step is reached for item ``n`` (an epoch, a shard
index); a ``:TERM`` or ``:INT`` suffix sends that signal instead, ``:PARENT-TERM`` sends
SIGTERM to the parent process (a worker's) and waits to be stopped by it.  The kill tests use it to
stop the process at every step of writing checkpoints and datasets; it costs one look-up of
the environment when unset.
"""

from __future__ import annotations

import os
import signal
import time

ENV = "SANDREG_TEST_KILL_AT"
_SIGNALS = {"KILL": signal.SIGKILL, "TERM": signal.SIGTERM, "INT": signal.SIGINT}


def kill_point(step: str, item: int | None = None) -> None:
    spec = os.environ.get(ENV)
    if not spec:
        return
    where, _, sig = spec.partition(":")
    name, _, at = where.partition("@")
    if name != step or (at and (item is None or at != str(item))):
        return
    if sig == "PARENT-TERM":
        os.kill(os.getppid(), signal.SIGTERM)
        time.sleep(30)
        return
    os.kill(os.getpid(), _SIGNALS.get(sig or "KILL", signal.SIGKILL))
