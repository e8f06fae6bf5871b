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
