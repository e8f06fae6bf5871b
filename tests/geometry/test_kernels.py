"""The ahead-of-time kernels (``sandreg._aot``) against numba's, and the numba-free start."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from sandreg._kernels import NAMES, aot_kernels, kernels
from sandreg.geometry.oracle import convex_corners
from sandreg.geometry.segments import to_fixed

AOT = aot_kernels()
needs_aot = pytest.mark.skipif(
    AOT is None and os.environ.get("SANDREG_REQUIRE_AOT") != "1",
    reason="no ahead-of-time kernels in this install (python -m sandreg._aot_build)",
)


def test_the_build_has_every_kernel() -> None:
    if os.environ.get("SANDREG_REQUIRE_AOT") == "1":
        assert AOT is not None, "the package build did not make sandreg._aot"
    if AOT is None:
        pytest.skip("no ahead-of-time kernels in this install")
    assert all(callable(getattr(AOT, n)) for n in NAMES)


@needs_aot
@pytest.mark.parametrize("seed", range(8))
def test_aot_and_numba_kernels_agree(seed: int) -> None:
    assert AOT is not None
    jit = kernels(parallel=True)
    assert jit.source == "jit" and AOT.source == "aot"
    rng = np.random.default_rng(seed)
    occ = np.ascontiguousarray(rng.random((40, 50)) < rng.uniform(0.05, 0.5))
    pts = to_fixed(rng.random((200, 2)) * [50, 40])
    ends = to_fixed(rng.random((200, 2)) * [50, 40])
    for k in (jit, AOT):
        assert k.point_free_fixed(occ, int(pts[0, 0]), int(pts[0, 1])) in (True, False)
    np.testing.assert_array_equal(AOT.points_free_fixed(occ, pts), jit.points_free_fixed(occ, pts))
    np.testing.assert_array_equal(
        AOT.segments_free_fixed(occ, pts, ends), jit.segments_free_fixed(occ, pts, ends)
    )
    corners, quad = convex_corners(occ)
    ta, tj = AOT.build_tables(occ, corners), jit.build_tables(occ, corners)
    for a, b in zip(ta, tj, strict=True):
        np.testing.assert_array_equal(a, b)
    order = np.arange(len(corners), dtype=np.int64)
    none = (np.zeros((0, 5)), np.zeros(len(corners) + 1, dtype=np.int64), np.zeros(0, np.int64))
    np.testing.assert_array_equal(
        AOT.corner_edges_sweep(occ, ta, corners, quad, order, *none),
        jit.corner_edges_sweep(occ, tj, corners, quad, order, *none),
    )
    np.testing.assert_array_equal(AOT.free_components(occ), jit.free_components(occ))
    np.testing.assert_array_equal(
        AOT.query_edges(occ, corners, quad, pts[0], order),
        jit.query_edges(occ, corners, quad, pts[0], order),
    )
    a, b = pts[0], pts[1]
    ell = np.array([[a[0] / 65536, a[1] / 65536, b[0] / 65536, b[1] / 65536, 1e9]])
    la, pa, _ = AOT.astar(occ, ta, corners, quad, a, b, ell, 10**6)
    lj, pj, _ = jit.astar(occ, tj, corners, quad, a, b, ell, 10**6)
    assert la == lj or (np.isinf(la) and np.isinf(lj))
    np.testing.assert_array_equal(pa, pj)


@needs_aot
def test_a_small_oracle_plan_imports_neither_numba_nor_scipy() -> None:
    """`sandreg plan --planner oracle` on a bundled scenario runs on the AOT kernels."""
    code = (
        "import sys, io, contextlib\n"
        "from sandreg.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    rc = main(['plan', '--scenario', 'complex', '--planner', 'oracle'])\n"
        "print(rc, 'numba' in sys.modules, 'scipy' in sys.modules, 'matplotlib' in sys.modules)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "SANDREG_KERNELS"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.split() == ["0", "False", "False", "False"], out.stderr
