"""A read-only install used by a non-root user whose HOME cannot be written (a container, a
service account): every command works and nothing is written anywhere but the outputs
asked for (the kernels are compiled into the package; nothing is cached at run time).  As
root (CI) the commands run as ``nobody`` (see ``conftest.unprivileged``); never skipped for
being root."""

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
    shutil.copytree(SOURCE, top / "site" / "sandreg", ignore=shutil.ignore_patterns("__pycache__"))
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


def _run(install: Path, *args: str) -> subprocess.CompletedProcess:
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "HOME": str(install / "home"),
        "PYTHONPATH": str(install / "site"),
        "TMPDIR": str(install / "tmp"),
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


def test_version_and_plans_as_a_user_of_a_read_only_install(install: Path) -> None:
    """Every planner family runs (the exact oracle, a sampling planner, the learned one), and
    nothing is written: not in the package, HOME or the temporary folder."""
    r = _run(install, "--version")
    assert r.returncode == 0 and r.stdout.strip() == f"sandreg {sandreg.__version__}", r.stderr
    for planner in ("oracle", "sff", "sreg"):
        r = _run(install, "plan", "--scenario", "simple", "--planner", planner)
        assert r.returncode == 0, (planner, r.stderr[-2000:])
        assert "order" in r.stdout and "Traceback" not in r.stderr
    assert list((install / "tmp").iterdir()) == []
    assert list((install / "home").iterdir()) == []
