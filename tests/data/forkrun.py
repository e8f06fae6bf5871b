"""A function, or the ``sandreg`` command line's ``main``, run in a forked copy of the test
process: a real process that a kill point (``SANDREG_TEST_KILL_AT``) or a signal may stop,
without the cost of starting an interpreter and importing sandreg.  Linux (``fork``) only."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import pytest

from clirun import Completed

needs_fork = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")


def forked(fn: Callable[[], int | None], *, timeout: float = 60.0) -> int:
    """Run ``fn`` in a forked child; its exit status as ``Popen.returncode`` gives it: the
    code ``fn`` returned, or ``-N`` for a child ended by signal N."""
    pid = os.fork()
    if pid == 0:  # the child: never back into pytest
        code = 70
        try:
            code = int(fn() or 0)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            traceback.print_exc()
        finally:
            os._exit(code)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise TimeoutError(f"the forked child ran past {timeout} s")
        time.sleep(0.01)


def sandreg_forked(
    *args: str | os.PathLike[str], env: dict[str, str] | None = None, timeout: float = 60.0
) -> Completed:
    """``sandreg ARGS`` run by ``main`` in a forked child with ``env`` added to its
    environment: its exit status (``-9`` when a kill point killed it), stdout and stderr."""
    argv = [os.fspath(a) for a in args]
    with tempfile.TemporaryDirectory() as tmp:
        out, err = Path(tmp) / "out", Path(tmp) / "err"

        def child() -> int:
            os.environ.update(env or {})
            # line-buffered: what was written before a SIGKILL is in the files
            with (
                open(out, "w", buffering=1) as o,
                open(err, "w", buffering=1) as e,
                contextlib.redirect_stdout(o),
                contextlib.redirect_stderr(e),
            ):
                from sandreg.cli.main import main

                try:
                    return main(argv)
                except SystemExit as exc:
                    return exc.code if isinstance(exc.code, int) else 1
                except BaseException:
                    traceback.print_exc()
                    return 70

        code = forked(child, timeout=timeout)
        return Completed(
            code,
            out.read_text() if out.exists() else "",
            err.read_text() if err.exists() else "",
            argv,
        )
