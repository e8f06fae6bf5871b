"""A read-only install used by a non-root user whose HOME cannot be written (a container, a
service account): every command works, numba's cache goes to a private temporary folder,
and without any writable folder the kernels compile uncached.  As root (CI) the commands
run as ``nobody`` (see ``conftest.unprivileged``); never skipped for being root."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

import sandreg
from conftest import unprivileged

SOURCE = Path(sandreg.__file__).resolve().parent


@pytest.fixture(scope="module")
def install() -> Iterator[Path]:
    """A copy of the package in a folder that nobody can write, and a HOME likewise."""
    top = Path(tempfile.mkdtemp(prefix="sandreg-ro-"))
    (top / "site").mkdir()
    shutil.copytree(SOURCE, top / "site" / "sandreg", ignore=shutil.ignore_patterns("*.nb?"))
    (top / "home").mkdir()
    (top / "tmp").mkdir()
    (top / "tmp").chmod(0o1777)  # the users' temporary folder: writable by all
    for root, _dirs, files in os.walk(top / "site"):
        for name in files:
            os.chmod(os.path.join(root, name), 0o444)
        os.chmod(root, 0o555)
    (top / "home").chmod(0o555)
    top.chmod(0o755)
    yield top
    for root, _dirs, _files in os.walk(top):
        os.chmod(root, 0o755)
    shutil.rmtree(top, ignore_errors=True)


def _run(install: Path, *args: str, tmpdir: Path | None = None) -> subprocess.CompletedProcess:
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "HOME": str(install / "home"),
        "PYTHONPATH": str(install / "site"),
        "TMPDIR": str(tmpdir or install / "tmp"),
        "PYTHONDONTWRITEBYTECODE": "1",
    }
    return subprocess.run(
        unprivileged([sys.executable, "-m", "sandreg", *args]),
        capture_output=True,
        text=True,
        env=env,
        cwd=install / "home",
        timeout=300,
    )


def test_the_install_is_really_unwritable(install: Path) -> None:
    """The premise: the user cannot write the package or HOME (else the test proves nothing)."""
    for target in (install / "site" / "sandreg" / "geometry", install / "home"):
        r = subprocess.run(
            unprivileged(["touch", str(target / "probe")]), capture_output=True, text=True
        )
        assert r.returncode != 0 and not (target / "probe").exists()


def test_version_and_plan_as_a_user_of_a_read_only_install(install: Path) -> None:
    r = _run(install, "--version")
    assert r.returncode == 0 and r.stdout.strip() == f"sandreg {sandreg.__version__}", r.stderr
    r = _run(install, "plan", "--scenario", "simple", "--planner", "oracle")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "order" in r.stdout and "Traceback" not in r.stderr
    # a planner that runs numba's kernels (the oracle on a small map may need none of them)
    r = _run(install, "plan", "--scenario", "simple", "--planner", "sff")
    assert r.returncode == 0 and "order" in r.stdout, r.stderr[-2000:]
    caches = list((install / "tmp").glob("sandreg-numba-*"))
    assert len(caches) == 1 and any(caches[0].rglob("*.nbi"))  # the kernels were cached
    assert (caches[0].stat().st_mode & 0o777) == 0o700  # private to the user


def test_no_writable_folder_at_all_compiles_uncached(install: Path) -> None:
    """The private cache name taken by someone else's file and no other place: no cache,
    no crash."""
    tmpdir = Path(tempfile.mkdtemp(prefix="sandreg-tmp-"))
    try:
        tmpdir.chmod(0o1777)
        uid = int(
            subprocess.run(
                unprivileged(["id", "-u"]), capture_output=True, text=True, check=True
            ).stdout
        )
        (tmpdir / f"sandreg-numba-{uid}").write_text("not a folder")  # owned by another user
        for planner in ("oracle", "sff"):  # the AOT kernels, then numba's
            r = _run(install, "plan", "--scenario", "simple", "--planner", planner, tmpdir=tmpdir)
            assert r.returncode == 0 and "order" in r.stdout, r.stderr[-2000:]
        assert sorted(p.name for p in tmpdir.iterdir()) == [f"sandreg-numba-{uid}"]
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
