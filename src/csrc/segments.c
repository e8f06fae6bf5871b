/* Exact point and segment tests on fixed-point coordinates (sandreg.geometry.segments). */
#include "native.h"

#define S FIXED_SCALE

/* Lattice point (x=c, y=r) joins exactly two diagonal occupied pixels. */
static inline bool pinch(const Grid *g, i64 r, i64 c) {
    bool a = occ_at(g, r - 1, c - 1), b = occ_at(g, r - 1, c);
    bool d = occ_at(g, r, c - 1), e = occ_at(g, r, c);
    return (a && e && !b && !d) || (b && d && !a && !e);
}

bool sr_point_free(const Grid *g, i64 x, i64 y) {
    bool on_x = fmod_(x, S) == 0, on_y = fmod_(y, S) == 0;
    i64 c = fdiv(x, S), r = fdiv(y, S);
    if (!on_x && !on_y) return !occ_at(g, r, c);
    if (on_x && !on_y) return !(occ_at(g, r, c - 1) && occ_at(g, r, c));
    if (on_y && !on_x) return !(occ_at(g, r - 1, c) && occ_at(g, r, c));
    bool a = occ_at(g, r - 1, c - 1), b = occ_at(g, r - 1, c);
    bool d = occ_at(g, r, c - 1), e = occ_at(g, r, c);
    if (a && b && d && e) return false;
    return !((a && e && !b && !d) || (b && d && !a && !e));
}

bool sr_segment_free(const Grid *g, i64 x0, i64 y0, i64 x1, i64 y1) {
    if (!sr_point_free(g, x0, y0) || !sr_point_free(g, x1, y1)) return false;
    if (x0 == x1 && y0 == y1) return true;
    if (x0 > x1) {
        i64 t;
        t = x0, x0 = x1, x1 = t;
        t = y0, y0 = y1, y1 = t;
    }
    i64 dx = x1 - x0, dy = y1 - y0;
    if (dx == 0) {
        i64 ylo = imin(y0, y1), yhi = imax(y0, y1);
        i64 c = fdiv(x0, S), r0 = fdiv(ylo, S), r1 = cdiv(yhi, S) - 1;
        if (fmod_(x0, S) != 0) {
            for (i64 r = r0; r <= r1; r++)
                if (occ_at(g, r, c)) return false;
        } else {
            for (i64 r = r0; r <= r1; r++)
                if (occ_at(g, r, c - 1) && occ_at(g, r, c)) return false;
            for (i64 k = cdiv(ylo, S); k <= fdiv(yhi, S); k++)
                if (pinch(g, k, c)) return false;
        }
        return true;
    }
    i64 den = dx * S, base = y0 * dx;
    i64 c0 = fdiv(x0, S), c1 = cdiv(x1, S) - 1;
    for (i64 c = c0; c <= c1; c++) {
        i64 xa = imax(c * S, x0), xb = imin((c + 1) * S, x1);
        if (dy == 0) {
            if (fmod_(y0, S) != 0) {
                if (occ_at(g, fdiv(y0, S), c)) return false;
            } else if (occ_at(g, fdiv(y0, S) - 1, c) && occ_at(g, fdiv(y0, S), c)) {
                return false;
            }
        } else {
            i64 na = base + (xa - x0) * dy, nb = base + (xb - x0) * dy;
            i64 lo = imin(na, nb), hi = imax(na, nb);
            for (i64 r = fdiv(lo, den); r < cdiv(hi, den); r++)
                if (occ_at(g, r, c)) return false;
        }
    }
    /* lattice points on the closed segment lie on column boundaries x = k * S */
    for (i64 k = cdiv(x0, S); k <= fdiv(x1, S); k++) {
        i64 n = base + (k * S - x0) * dy;
        if (fmod_(n, den) == 0 && pinch(g, fdiv(n, den), k)) return false;
    }
    return true;
}

SR_EXPORT int sr_point_free_fixed(const u8 *occ, i64 h, i64 w, i64 x, i64 y) {
    Grid g = {occ, h, w};
    return sr_point_free(&g, x, y);
}

SR_EXPORT int sr_segment_free_fixed(const u8 *occ, i64 h, i64 w, i64 x0, i64 y0, i64 x1,
                                    i64 y1) {
    Grid g = {occ, h, w};
    return sr_segment_free(&g, x0, y0, x1, y1);
}

/* p, q: (n, 2) fixed-point points; out: n bytes. */
SR_EXPORT void sr_segments_free_fixed(const u8 *occ, i64 h, i64 w, const i64 *p, const i64 *q,
                                      i64 n, u8 *out) {
    Grid g = {occ, h, w};
    for (i64 i = 0; i < n; i++)
        out[i] = sr_segment_free(&g, p[2 * i], p[2 * i + 1], q[2 * i], q[2 * i + 1]);
}

SR_EXPORT void sr_points_free_fixed(const u8 *occ, i64 h, i64 w, const i64 *p, i64 n, u8 *out) {
    Grid g = {occ, h, w};
    for (i64 i = 0; i < n; i++) out[i] = sr_point_free(&g, p[2 * i], p[2 * i + 1]);
}
