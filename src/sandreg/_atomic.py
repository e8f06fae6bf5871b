"""Atomic file writes: write to a temporary file in the same folder, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from sandreg.errors import OutputError


def check_writable(path: str | os.PathLike[str]) -> Path:
    """Return the file to write for ``path`` after checking that its folder exists and is
    writable.  A symbolic link is written through (its target is returned); anything that
    exists and is not a regular file (a device, a pipe, a folder) is refused."""
    given = Path(path)
    p = given.resolve() if given.is_symlink() else given
    if p.exists() and not p.is_dir() and not p.is_file():
        raise OutputError(f"cannot write {given}: it is not a regular file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write {p}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise OutputError(f"cannot write {p}: folder {parent} is not writable")
    if p.is_dir():
        raise OutputError(f"cannot write {given}: it is a folder")
    return p


def check_writable_folder(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Return ``path`` after checking that it is a folder that can be written, or that it
    can be made: the nearest existing folder above it is writable, and nothing on the way
    is a file.  Nothing is created here."""
    p = Path(path)
    if not str(path).strip():
        raise OutputError(f"{what}: empty path")
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {p} exists and is not a folder")
    probe = p if p.is_dir() else p.absolute().parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{what} {p}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {p}: folder {probe} is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    On an exception the temporary file is removed and ``path`` is left untouched.
    """
    target = check_writable(path)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=suffix or target.suffix, dir=target.parent or "."
    )
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)  # mkstemp makes 0600 files; give the result the usual permissions
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file for writing that replaces ``path`` only when closed cleanly."""
    with atomic_path(path) as tmp, open(tmp, mode) as fh:
        yield fh


def fsync_file(path: str | os.PathLike[str]) -> None:
    """Flush a written file's data to the disk."""
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """Flush a folder's entries (renames, creations) to the disk, where the OS allows."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows cannot open folders
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while the block runs (a short critical section, such as
    a series of renames) and act on them after it, as their handlers then in place would.

    The Python-level handlers are swapped (a signal mask would not do: the kernel delivers
    a process-directed signal to any thread that does not block it, torch's included).
    Outside the main thread, where handlers cannot be set, the block runs as it is."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: object) -> None:
        held.append(signum)

    wanted = [signal.SIGINT, signal.SIGTERM]
    old: dict[int, Any] = {}
    for sig in wanted:
        handler = signal.getsignal(sig)
        if handler is signal.SIG_IGN or handler is None:
            continue
        old[sig] = signal.signal(sig, hold)
    try:
        yield
    finally:
        for signum, previous in old.items():
            signal.signal(signum, previous)
        for signum in dict.fromkeys(held):
            signal.raise_signal(signum)
