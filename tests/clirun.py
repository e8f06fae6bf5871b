"""Running the ``sandreg`` command line in the test process (fast) or in a fresh one.

``sandreg(*args)`` calls :func:`sandreg.cli.main.main` here, with stdout and stderr
captured, and returns what a finished process would: its exit code and both streams.  Tests
of what only a real process shows (signals, kills, imports of a fresh interpreter, a
read-only install, whole-process timing) use ``sandreg_process``.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Completed:
    """What a finished command gave: like :class:`subprocess.CompletedProcess`."""

    returncode: int
    stdout: str
    stderr: str
    args: list[str] = field(default_factory=list)


def sandreg(
    *args: str | os.PathLike[str],
    cwd: str | os.PathLike[str] | None = None,
    env: dict[str, str] | None = None,
) -> Completed:
    """``sandreg ARGS`` run by ``main`` in this process: its exit code, stdout and stderr."""
    from sandreg.cli.main import main

    argv = [os.fspath(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    here = Path.cwd()
    saved = dict(os.environ)
    try:
        if cwd is not None:
            os.chdir(cwd)
        if env is not None:
            os.environ.update(env)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse: usage errors, --help, --version
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        os.chdir(here)
        os.environ.clear()
        os.environ.update(saved)
    return Completed(int(code), out.getvalue(), err.getvalue(), argv)


def sandreg_process(
    *args: str | os.PathLike[str],
    cwd: str | os.PathLike[str] | None = None,
    env: dict[str, str] | None = None,
    timeout: float = 600,
) -> subprocess.CompletedProcess[str]:
    """``python -m sandreg ARGS`` in a fresh process, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "sandreg", *(os.fspath(a) for a in args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
    )
