"""The native kernels' Python side: the library loads, arrays are checked, and the guard that
keeps a thread's alternate signal stack."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys

import numpy as np
import pytest

from sandreg import _native


def test_outputs_handed_back_by_a_kernel_are_copied_and_sized() -> None:
    occ = np.zeros((6, 8), dtype=bool)
    occ[2:4, 3:5] = True
    from sandreg.geometry.oracle import convex_corners

    corners, quad = convex_corners(occ)
    tables = _native.build_tables(occ, corners)
    assert [t.shape for t in tables] == [(7, 9), *[(6, 8)] * 4, *[(7, 9)] * 5]
    v = len(corners)
    edges = _native.corner_edges_sweep(
        occ, tables, corners, quad, np.arange(v), np.zeros((0, 5)), np.zeros(v + 1, int), []
    )
    assert edges.dtype == np.int64 and edges.shape[1] == 2 and len(edges) > 0
    assert (edges[:, 0] < edges[:, 1]).all()
    with pytest.raises(ValueError, match="10 int32 arrays"):
        _native.corner_edges_sweep(
            occ, tables[:9], corners, quad, np.arange(v), np.zeros((0, 5)), np.zeros(v + 1, int), []
        )
    with pytest.raises(ValueError, match="one more entry"):
        _native.corner_edges_sweep(
            occ, tables, corners, quad, np.arange(v), np.zeros((0, 5)), np.zeros(v, int), []
        )


def test_any_array_layout_gives_the_same_answer() -> None:
    rng = np.random.default_rng(3)
    occ = rng.random((40, 50)) < 0.3
    p = np.rint(rng.uniform(0, 40, (200, 2)) * 65536).astype(np.int64)
    q = np.rint(rng.uniform(0, 40, (200, 2)) * 65536).astype(np.int64)
    want = _native.segments_free_fixed(occ, p, q)
    assert want.dtype == np.bool_ and 0 < want.sum() < len(want)
    fortran = np.asfortranarray(occ)
    strided = np.zeros((40, 100), dtype=bool)[:, ::2]
    strided[...] = occ
    for grid in (fortran, strided, occ.astype(np.uint8).astype(bool)):
        assert np.array_equal(_native.segments_free_fixed(grid, p, q), want)
    assert np.array_equal(_native.segments_free_fixed(occ, p.astype(np.int32), q), want)


class _Stack(ctypes.Structure):
    _fields_ = [
        ("ss_sp", ctypes.c_void_p),
        ("ss_flags", ctypes.c_int),
        ("ss_size", ctypes.c_size_t),
    ]


@pytest.mark.skipif(os.name != "posix", reason="sigaltstack is POSIX")
def test_keep_signal_stack_puts_back_what_a_library_changed() -> None:
    libc = ctypes.CDLL(None)
    libc.sigaltstack.argtypes = (ctypes.c_void_p, ctypes.c_void_p)

    def current() -> tuple[int, int]:
        s = _Stack()
        assert libc.sigaltstack(None, ctypes.byref(s)) == 0
        return (s.ss_sp or 0, s.ss_size)

    before = current()
    memory = ctypes.create_string_buffer(65536)
    with _native.keep_signal_stack():  # a library installs its own stack in the block
        mine = _Stack(ctypes.addressof(memory), 0, 65536)
        assert libc.sigaltstack(ctypes.byref(mine), None) == 0
        assert current() == (ctypes.addressof(memory), 65536)
    assert current() == before


@pytest.mark.slow
@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_sigterm_after_a_bench_with_openvino_networks_stops_cleanly(tmp_path) -> None:
    """OpenVINO's CPU plugin left the main thread an alternate signal stack whose memory it
    freed: after ``bench sreg --field`` a SIGTERM killed the process with SIGSEGV instead of
    running its handler."""
    pytest.importorskip("openvino")
    code = (
        "import io, os, signal, sys, contextlib\n"
        "from sandreg.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    rc = main(['bench', 'sreg', '--scenarios', 'simple', '--seeds', '1', '--field',\n"
        "              '--many-goals', '0', '--json', sys.argv[1]])\n"
        "assert rc == 0, rc\n"
        "signal.signal(signal.SIGTERM, lambda s, f: os._exit(43))\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "signal.pause()\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "b.json")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 43, (r.returncode, r.stderr[-2000:])
