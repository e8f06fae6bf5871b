"""File checksums."""

from __future__ import annotations

import hashlib
import os
from typing import BinaryIO

CHUNK = 1 << 20
"""Bytes read at a time (a checksum never holds the whole file)."""


def sha256_file(file: str | os.PathLike[str] | BinaryIO, limit: int | None = None) -> str:
    """The SHA-256 hex digest of a file's bytes, or of its first ``limit`` bytes (fewer when
    the file is shorter), read in chunks of :data:`CHUNK`.

    ``file`` is a path, or a file opened for binary reading: that one is read from its start
    and left open (at the end of what was read).
    """
    if isinstance(file, (str, os.PathLike)):
        with open(file, "rb") as fh:
            return _digest(fh, limit)
    file.seek(0)
    return _digest(file, limit)


def _digest(fh: BinaryIO, limit: int | None) -> str:
    h = hashlib.sha256()
    left = -1 if limit is None else max(0, int(limit))
    while left != 0:
        chunk = fh.read(CHUNK if left < 0 else min(CHUNK, left))
        if not chunk:
            break
        h.update(chunk)
        if left > 0:
            left -= len(chunk)
    return h.hexdigest()
