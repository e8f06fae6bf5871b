/* Shared helpers of sandreg's native kernels (C99).
 *
 * The kernels are plain C functions called through ctypes (sandreg/_kernels.py), which
 * releases the GIL for the length of each call.  Arrays arrive as pointers to C-contiguous
 * NumPy buffers with their shapes; booleans are one byte each.  Integer division follows
 * Python's floor semantics (fdiv, fmod_), as the exact fixed-point geometry needs.
 */
#ifndef SANDREG_NATIVE_H
#define SANDREG_NATIVE_H

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int64_t i64;
typedef int32_t i32;
typedef uint8_t u8;

#define FIXED_SCALE ((i64)65536)

#if defined(_WIN32)
#define SR_EXPORT __declspec(dllexport)
#else
#define SR_EXPORT __attribute__((visibility("default")))
#endif

static inline i64 fdiv(i64 a, i64 b) { /* floor(a / b), b != 0 */
    i64 q = a / b;
    if ((a % b != 0) && ((a < 0) != (b < 0))) q -= 1;
    return q;
}
static inline i64 cdiv(i64 a, i64 b) { return -fdiv(-a, b); } /* ceil(a / b) */
static inline i64 fmod_(i64 a, i64 b) { return a - fdiv(a, b) * b; }
static inline i64 imin(i64 a, i64 b) { return a < b ? a : b; }
static inline i64 imax(i64 a, i64 b) { return a > b ? a : b; }
static inline i64 iabs_(i64 a) { return a < 0 ? -a : a; }

/* A grid of h x w bytes, row-major; outside counts as occupied. */
typedef struct {
    const u8 *a;
    i64 h, w;
} Grid;

static inline bool occ_at(const Grid *g, i64 r, i64 c) {
    if (r < 0 || c < 0 || r >= g->h || c >= g->w) return true;
    return g->a[r * g->w + c] != 0;
}

/* A growable array of i64 (the kernels' variable-length outputs). */
typedef struct {
    i64 *data;
    i64 n, cap;
} Vec;

static inline bool vec_push(Vec *v, i64 x) {
    if (v->n == v->cap) {
        i64 cap = v->cap ? 2 * v->cap : 64;
        i64 *d = (i64 *)realloc(v->data, (size_t)cap * sizeof(i64));
        if (!d) return false;
        v->data = d;
        v->cap = cap;
    }
    v->data[v->n++] = x;
    return true;
}

/* segments.c */
bool sr_point_free(const Grid *g, i64 x, i64 y);
bool sr_segment_free(const Grid *g, i64 x0, i64 y0, i64 x1, i64 y1);

#endif
