"""Shared fixtures: the shared data folder and small maps."""

from __future__ import annotations

import functools
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SANDREG_SHARED", REPO.parent / "shared"))
CEMP = SHARED / "datasets" / "cemp"


def require_shared(path: Path) -> Path:
    """Skip when ``path`` is absent, unless SANDREG_REQUIRE_SHARED=1 (CI), then fail."""
    if path.exists():
        return path
    if os.environ.get("SANDREG_REQUIRE_SHARED") == "1":
        pytest.fail(f"shared data {path} is required (SANDREG_REQUIRE_SHARED=1) but absent")
    pytest.skip(f"shared data {path} not available")


@pytest.fixture(scope="session")
def cemp_root() -> Path:
    return require_shared(CEMP)


@pytest.fixture(scope="session")
def tiny_field_onnx(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small untrained distance-field network (seed 0) exported as sandreg exports one:
    for tests of the machinery around a field network, not of its accuracy."""
    import torch

    from sandreg.models.checkpoint import save_checkpoint
    from sandreg.models.export import export_onnx
    from sandreg.models.field import FieldConfig, FieldNet

    root = tmp_path_factory.mktemp("field")
    torch.manual_seed(0)
    save_checkpoint(root / "f.pt", FieldNet(FieldConfig(encoder_channels=(4, 8, 8, 8, 8))))
    return export_onnx(root / "f.onnx", root / "f.pt", precision="fp32")


def some_slow(values, fast: int) -> list:
    """Parameters for ``pytest.mark.parametrize``: the first ``fast`` of ``values`` run by
    default, the rest only in the slow set (``-m slow``)."""
    return [
        v if k < fast else pytest.param(v, marks=pytest.mark.slow) for k, v in enumerate(values)
    ]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_grid(rng: np.random.Generator, h: int, w: int, density: float) -> np.ndarray:
    return rng.random((h, w)) < density


@functools.cache
def _unprivileged_prefix() -> tuple[str, ...] | None:
    if os.geteuid() != 0:
        return ()
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        return None
    try:
        user = pwd.getpwnam("nobody")
        uid, gid = user.pw_uid, user.pw_gid
    except KeyError:
        uid = gid = 65534
    # CAP_DAC_READ_SEARCH alone: it may read the interpreter and the sources wherever they
    # are (e.g. under a 0700 /root), but writes only where any user may
    prefix = (
        setpriv,
        f"--reuid={uid}",
        f"--regid={gid}",
        "--clear-groups",
        "--inh-caps=+dac_read_search",
        "--ambient-caps=+dac_read_search",
    )
    probe = tempfile.mkdtemp()  # root's, 0700: an unprivileged user cannot write into it
    try:
        code = (
            "import numpy, sys\n"
            "try:\n    open(sys.argv[1] + '/x', 'w')\n"
            "except PermissionError:\n    sys.exit(0)\n"
            "sys.exit(1)"
        )
        r = subprocess.run([*prefix, sys.executable, "-c", code, probe], capture_output=True)
        if r.returncode != 0:
            return None
    except OSError:
        return None
    finally:
        shutil.rmtree(probe, ignore_errors=True)
    return prefix


def unprivileged(argv: list[str]) -> list[str]:
    """``argv`` run as an unprivileged user: as is when we are not root; as root (CI), as
    ``nobody`` through ``setpriv``.  Skips the test only when no unprivileged user can be had."""
    prefix = _unprivileged_prefix()
    if prefix is None:
        pytest.skip("no unprivileged user to run as (needs setpriv and user nobody)")
    return [*prefix, *argv]
