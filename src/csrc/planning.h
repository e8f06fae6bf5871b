/* Helpers shared by the path and planner kernels (paths.c, rrt.c, sff.c).
 *
 * The kernels reproduce sandreg's reference arithmetic exactly: doubles only, operations in
 * the written order, no contraction into fused multiply-adds, and rounding to the fixed-point
 * grid half to even (rint, under the default rounding mode), as NumPy's rint and Python's
 * round do.
 */
#ifndef SANDREG_PLANNING_H
#define SANDREG_PLANNING_H

#include "native.h"

/* clang and MSVC may contract a * b + c into a fused multiply-add; GCC does not in ISO C
 * mode (-std=c99). */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(_MSC_VER)
#pragma fp_contract(off)
#endif

/* round(v * scale) as an integer (half to even). */
static inline i64 fx_round(double v, i64 scale) { return (i64)rint(v * (double)scale); }

/* v rounded to the fixed-point grid, as a double: round(v * scale) / scale. */
static inline double fx_snap(double v, i64 scale) {
    return (double)fx_round(v, scale) / (double)scale;
}

/* The exact segment test on float end points, rounded to the fixed-point grid of scale. */
static inline bool fx_segment_free(const Grid *g, double ax, double ay, double bx, double by,
                                   i64 scale) {
    return sr_segment_free(g, fx_round(ax, scale), fx_round(ay, scale), fx_round(bx, scale),
                           fx_round(by, scale));
}

#endif
