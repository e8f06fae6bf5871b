"""Committing one epoch's outputs (``last.pt``, ``best.pt``, ``metrics.csv``) as one unit.

A kill at any instant leaves the run folder in a state that :func:`recover` turns into a
consistent one (``metrics.csv`` has one row per epoch of ``last.pt``; ``best.pt`` is the best
of those epochs), by a redo journal:

1. each new file is written to ``.<name>.pending`` and fsynced (a kill here loses only the
   epoch being committed: :func:`recover` deletes the pending files, and the previous epoch's
   files are untouched);
2. ``commit.json``, naming the pending files and their SHA-256, is written atomically and
   fsynced: the commit point;
3. the pending files are renamed onto their names, ``last.pt`` last, and the folder fsynced;
4. ``commit.json`` is removed.

After a kill between 2 and 4, :func:`recover` finishes the renames (it rolls the epoch
forward).  SIGINT and SIGTERM are held back from step 2 to step 4, so Ctrl-C and ``kill``
stop the run before or after a commit, never inside one.  The environment variable
``SANDREG_TEST_KILL_AT`` (see :mod:`sandreg._killpoint`) kills the process at each named step:
``write-best.pt``, ``write-metrics.csv``, ``write-last.pt``, ``journal``,
``rename-best.pt``, ``rename-metrics.csv``, ``rename-last.pt``, ``done``
(``<step>@<epoch>`` for one epoch).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path

from sandreg._atomic import atomic_path, fsync_dir, fsync_file, signals_deferred
from sandreg._files import sha256_file
from sandreg._killpoint import kill_point
from sandreg.errors import SandregError

log = logging.getLogger(__name__)

JOURNAL = "commit.json"
# the order of the renames: last.pt, which resume reads, goes last
ORDER = ("best.pt", "metrics.csv", "last.pt")
STEPS = (
    "write-best.pt",
    "write-metrics.csv",
    "write-last.pt",
    "journal",
    "rename-best.pt",
    "rename-metrics.csv",
    "rename-last.pt",
    "done",
)


class CommitError(SandregError):
    """A run folder's interrupted commit cannot be completed."""


def pending_path(out: Path, name: str) -> Path:
    return out / f".{name}.pending"


def commit(out: Path, writers: dict[str, Callable[[Path], object]], *, epoch: int) -> None:
    """Write every file of ``writers`` (name -> function writing that file's content to the
    path it is given) into ``out`` as one unit (see the module docstring)."""
    names = sorted(writers, key=lambda n: ORDER.index(n) if n in ORDER else len(ORDER))
    pending: dict[str, str] = {}
    committed = False
    try:
        for name in names:
            tmp = pending_path(out, name)
            writers[name](tmp)
            fsync_file(tmp)
            pending[name] = sha256_file(tmp)
            kill_point(f"write-{name}", epoch)
        fsync_dir(out)
        with signals_deferred():
            with atomic_path(out / JOURNAL, suffix=".json") as tmp:
                tmp.write_text(json.dumps({"epoch": epoch, "files": pending}) + "\n")
                fsync_file(tmp)
            committed = True
            fsync_dir(out)
            kill_point("journal", epoch)
            for name in names:
                os.replace(pending_path(out, name), out / name)
                kill_point(f"rename-{name}", epoch)
            fsync_dir(out)
            (out / JOURNAL).unlink()
            fsync_dir(out)
            kill_point("done", epoch)
    finally:
        if not committed:
            for name in names:
                pending_path(out, name).unlink(missing_ok=True)


def recover(out: Path, names: tuple[str, ...] = ORDER) -> int | None:
    """Bring a run folder left by a kill to a consistent state; returns the epoch of a commit
    that was completed (rolled forward), None when there was none to complete.  Pending and
    temporary files of an epoch that was not committed are deleted (rolled back)."""
    journal = out / JOURNAL
    done: int | None = None
    if journal.is_file():
        try:
            doc = json.loads(journal.read_text())
            epoch, files = int(doc["epoch"]), dict(doc["files"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CommitError(f"cannot read {journal} ({type(exc).__name__}: {exc})") from None
        with signals_deferred():
            for name, digest in files.items():
                tmp, final = pending_path(out, name), out / name
                if tmp.is_file():
                    if sha256_file(tmp) != digest:
                        raise CommitError(
                            f"{tmp} does not match {journal} (checksum mismatch); "
                            "the run folder was damaged"
                        )
                    os.replace(tmp, final)
                elif not final.is_file() or sha256_file(final) != digest:
                    raise CommitError(
                        f"{final} does not match {journal} (missing or checksum mismatch); "
                        "the run folder was damaged"
                    )
            fsync_dir(out)
            journal.unlink()
            fsync_dir(out)
        log.warning("%s: completed the commit of epoch %d that a kill interrupted", out, epoch)
        done = epoch
    for name in names:  # pending files of an uncommitted epoch, atomic writes' temporaries
        for stale in out.glob(f".{name}.*"):
            stale.unlink(missing_ok=True)
    for stale in out.glob(f".{JOURNAL}.*"):
        stale.unlink(missing_ok=True)
    return done
