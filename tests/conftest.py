"""Shared fixtures: the shared data folder and small maps."""

from __future__ import annotations

import os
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


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_grid(rng: np.random.Generator, h: int, w: int, density: float) -> np.ndarray:
    return rng.random((h, w)) < density
