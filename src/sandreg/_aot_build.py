"""Compile the kernels a small job needs ahead of time: ``python -m sandreg._aot_build DIR``.

Writes the extension ``_aot`` (``_aot.cpython-*.so``) into DIR (default: this package's
folder), from the same numba kernels the package runs (see :mod:`sandreg._kernels`).  The
package build runs it; when it cannot (no C compiler), everything still works on numba.
"""

from __future__ import annotations

import sys
from pathlib import Path


def build(out_dir: Path) -> None:
    from numba import types as t
    from numba.pycc import CC

    from sandreg.geometry import _oraclejit as orc
    from sandreg.geometry import _segjit as seg
    from sandreg.geometry import sweep as swp

    cc = CC("_aot")
    cc.output_dir = str(out_dir)
    cc.verbose = False
    grid = t.boolean[:, ::1]
    i2 = t.int64[:, ::1]
    i1 = t.int64[::1]
    f2 = t.float64[:, ::1]
    f1 = t.float64[::1]
    tables = t.UniTuple(t.int32[:, ::1], 10)

    @cc.export("point_free_fixed", t.boolean(grid, t.int64, t.int64))
    def point_free_fixed(occ, x, y):  # type: ignore[no-untyped-def]
        return seg.point_free_fixed(occ, x, y)

    @cc.export("points_free_fixed", t.boolean[::1](grid, i2))
    def points_free_fixed(occ, p):  # type: ignore[no-untyped-def]
        return seg.points_free_fixed(occ, p)

    @cc.export("segment_free_fixed", t.boolean(grid, t.int64, t.int64, t.int64, t.int64))
    def segment_free_fixed(occ, x0, y0, x1, y1):  # type: ignore[no-untyped-def]
        return seg.segment_free_fixed(occ, x0, y0, x1, y1)

    @cc.export("segments_free_fixed", t.boolean[::1](grid, i2, i2))
    def segments_free_fixed(occ, p, q):  # type: ignore[no-untyped-def]
        return seg.segments_free_fixed(occ, p, q)

    @cc.export("build_tables", tables(grid, i2))
    def build_tables(occ, corners):  # type: ignore[no-untyped-def]
        return swp.build_tables(occ, corners)

    @cc.export("corner_edges_sweep", i2(grid, tables, i2, i2, i1, f2, i1, i1))
    def corner_edges_sweep(occ, tab, corners, quad, order, ell, e_ptr, e_idx):  # type: ignore[no-untyped-def]
        return swp.corner_edges_sweep(occ, tab, corners, quad, order, ell, e_ptr, e_idx)

    @cc.export("query_edges", i1(grid, i2, i2, i1, i1))
    def query_edges(occ, corners, quad, pt, cand):  # type: ignore[no-untyped-def]
        return orc._query_edges(occ, corners, quad, pt, cand)

    @cc.export("dijkstra", t.Tuple((f1, i1))(i1, i1, f1, t.int64, i1))
    def dijkstra(indptr, indices, weights, source, targets):  # type: ignore[no-untyped-def]
        return orc._dijkstra(indptr, indices, weights, source, targets)

    @cc.export(
        "astar", t.Tuple((t.float64, i1, t.int64))(grid, tables, i2, i2, i1, i1, f2, t.int64)
    )
    def astar(occ, tab, corners, quad, a, b, ell, max_expansions):  # type: ignore[no-untyped-def]
        return orc._astar(occ, tab, corners, quad, a, b, ell, max_expansions)

    @cc.export("free_components", i2(grid))
    def free_components(occ):  # type: ignore[no-untyped-def]
        return orc._free_components(occ)

    cc.compile()


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent
    build(out)
    print(f"sandreg: ahead-of-time kernels written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
