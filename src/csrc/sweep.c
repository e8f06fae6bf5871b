/* Which corners a corner can see: the exact octant sweep (sandreg.geometry.sweep).
 *
 * Each corner sweeps the two quadrants its taut edges may leave through, octant by octant,
 * column by column, keeping the slopes still open as closed intervals of exact rationals
 * (numerator, denominator) compared by cross-multiplication (denominator 0 is +inf).  An
 * occupied run of rows ta..tb in column k blocks the open interval (ta / k, (tb + 1) / (k - 1)).
 * Every candidate corner met is confirmed exactly, so the edges are those of testing every
 * pair.  See the Python module's docstring for the local octant frame.
 */
#include "sweep.h"

/* the eight octants as (major x, major y, minor x, minor y) unit vectors */
static const i64 OCTANTS[8][4] = {
    {1, 0, 0, 1},   {0, 1, 1, 0},   {0, 1, -1, 0}, {-1, 0, 0, 1},
    {-1, 0, 0, -1}, {0, -1, -1, 0}, {0, -1, 1, 0}, {1, 0, 0, -1},
};

static inline bool slope_lt(i64 an, i64 ad, i64 bn, i64 bd) { return an * bd < bn * ad; }

/* Global (row, col) of the local pixel (column k, row t) of octant o. */
static inline void local_pixel(i64 ux, i64 uy, const i64 *o, i64 k, i64 t, i64 *row, i64 *col) {
    *col = ux + imin(o[0] * (k - 1), o[0] * k) + imin(o[2] * t, o[2] * (t + 1));
    *row = uy + imin(o[1] * (k - 1), o[1] * k) + imin(o[3] * t, o[3] * (t + 1));
}

static inline bool local_occ(const Grid *g, i64 ux, i64 uy, const i64 *o, i64 k, i64 t) {
    i64 row, col;
    local_pixel(ux, uy, o, k, t, &row, &col);
    return occ_at(g, row, col);
}

/* The lattice point (k, t) joins exactly two diagonal occupied pixels. */
static inline bool pinch_local(const Grid *g, i64 ux, i64 uy, const i64 *o, i64 k, i64 t) {
    i64 x = ux + o[0] * k + o[2] * t, y = uy + o[1] * k + o[3] * t;
    bool a = occ_at(g, y - 1, x - 1), b = occ_at(g, y - 1, x);
    bool d = occ_at(g, y, x - 1), e = occ_at(g, y, x);
    return (a && e && !b && !d) || (b && d && !a && !e);
}

static inline i64 gcd(i64 a, i64 b) {
    while (b) {
        i64 t = fmod_(a, b);
        a = b;
        b = t;
    }
    return a;
}

/* rows of `width` i64; make room for row n */
static bool reserve_rows(i64 **buf, i64 *cap, i64 n, i64 width) {
    if (n < *cap) return true;
    i64 c = *cap ? *cap : 16;
    while (c <= n) c *= 2;
    i64 *p = (i64 *)realloc(*buf, (size_t)(c * width) * sizeof(i64));
    if (!p) return false;
    *buf = p;
    *cap = c;
    return true;
}

void sweep_buf_free(SweepBuf *b) {
    free(b->stack);
    free(b->nxt);
    free(b->out);
    b->stack = b->nxt = b->out = NULL;
    b->stack_cap = b->nxt_cap = b->out_cap = b->n_out = 0;
}

/* For every cell the first True cell at or after it along its column (down; h when none),
 * the last at or before it (up; -1), and the same along its row (right: w; left: -1). */
static void jumps(const u8 *mask, i64 h, i64 w, i32 *down, i32 *up, i32 *right, i32 *left) {
    for (i64 c = 0; c < w; c++) {
        i32 nxt = (i32)h;
        for (i64 r = h - 1; r >= 0; r--) {
            if (mask[r * w + c]) nxt = (i32)r;
            down[r * w + c] = nxt;
        }
        i32 prv = -1;
        for (i64 r = 0; r < h; r++) {
            if (mask[r * w + c]) prv = (i32)r;
            up[r * w + c] = prv;
        }
    }
    for (i64 r = 0; r < h; r++) {
        i32 nxt = (i32)w;
        for (i64 c = w - 1; c >= 0; c--) {
            if (mask[r * w + c]) nxt = (i32)c;
            right[r * w + c] = nxt;
        }
        i32 prv = -1;
        for (i64 c = 0; c < w; c++) {
            if (mask[r * w + c]) prv = (i32)c;
            left[r * w + c] = prv;
        }
    }
}

/* tabs: cid, pdown, pup, pright, pleft, cdown, cup, cright, cleft, area (see Tables).
 * Returns false when out of memory. */
SR_EXPORT int sr_build_tables(const u8 *occ, i64 h, i64 w, const i64 *corners, i64 v,
                              i32 **tabs) {
    i64 hp = h + 1, wp = w + 1;
    i32 *cid = tabs[0], *area = tabs[9];
    jumps(occ, h, w, tabs[1], tabs[2], tabs[3], tabs[4]);
    for (i64 k = 0; k < hp * wp; k++) cid[k] = -1;
    for (i64 j = 0; j < v; j++) cid[corners[2 * j + 1] * wp + corners[2 * j]] = (i32)j;
    u8 *mask = (u8 *)malloc((size_t)(hp * wp));
    if (!mask) return 0;
    for (i64 k = 0; k < hp * wp; k++) mask[k] = cid[k] >= 0;
    jumps(mask, hp, wp, tabs[5], tabs[6], tabs[7], tabs[8]);
    free(mask);
    /* summed-area table of occupied pixels: any rectangle's emptiness in O(1) */
    for (i64 c = 0; c < wp; c++) area[c] = 0;
    for (i64 r = 0; r < h; r++) {
        i32 run = 0;
        area[(r + 1) * wp] = 0;
        for (i64 c = 0; c < w; c++) {
            run += occ[r * w + c] ? 1 : 0;
            area[(r + 1) * wp + c + 1] = area[r * wp + c + 1] + run;
        }
    }
    return 1;
}

/* The local pixels (columns k0..k1, rows t0..t1) are all inside the map and free. */
static inline bool local_empty(const Tables *tb, i64 h, i64 w, i64 ux, i64 uy, const i64 *o,
                               i64 k0, i64 k1, i64 t0, i64 t1) {
    i64 r0, c0, r1, c1;
    local_pixel(ux, uy, o, k0, t0, &r0, &c0);
    local_pixel(ux, uy, o, k1, t1, &r1, &c1);
    if (r0 > r1) {
        i64 t = r0;
        r0 = r1;
        r1 = t;
    }
    if (c0 > c1) {
        i64 t = c0;
        c0 = c1;
        c1 = t;
    }
    if (r0 < 0 || c0 < 0 || r1 >= h || c1 >= w) return false;
    i64 wp = w + 1;
    const i32 *a = tb->area;
    return (i64)a[(r1 + 1) * wp + c1 + 1] - a[r0 * wp + c1 + 1] - a[(r1 + 1) * wp + c0] +
               a[r0 * wp + c0] ==
           0;
}

/* The first local row >= t of pixel column k that is occupied (outside the map counts). */
static inline i64 next_occ(const Tables *tb, i64 h, i64 w, i64 ux, i64 uy, const i64 *o, i64 k,
                           i64 t) {
    if (o[0] != 0) {
        i64 col = o[0] == 1 ? ux + k - 1 : ux - k;
        if (col < 0 || col >= w) return t;
        if (o[3] == 1) {
            i64 row = uy + t;
            if (row >= h) return t;
            return tb->pdown[row * w + col] - uy;
        }
        i64 row = uy - t - 1;
        if (row < 0) return t;
        return uy - 1 - tb->pup[row * w + col];
    }
    i64 row = o[1] == 1 ? uy + k - 1 : uy - k;
    if (row < 0 || row >= h) return t;
    if (o[2] == 1) {
        i64 col = ux + t;
        if (col >= w) return t;
        return tb->pright[row * w + col] - ux;
    }
    i64 col = ux - t - 1;
    if (col < 0) return t;
    return ux - 1 - tb->pleft[row * w + col];
}

/* The first local t' >= t with a corner on lattice line k (a big number when none). */
static inline i64 next_corner(const Tables *tb, i64 h, i64 w, i64 ux, i64 uy, const i64 *o,
                              i64 k, i64 t) {
    i64 hp = h + 1, wp = w + 1;
    const i64 big = (i64)1 << 40;
    if (o[0] != 0) {
        i64 x = ux + o[0] * k;
        if (x < 0 || x >= wp) return big;
        if (o[3] == 1) {
            i64 y = uy + t;
            if (y >= hp) return big;
            return tb->cdown[y * wp + x] - uy;
        }
        i64 y = uy - t;
        if (y < 0) return big;
        i64 y2 = tb->cup[y * wp + x];
        return y2 < 0 ? big : uy - y2;
    }
    i64 y = uy + o[1] * k;
    if (y < 0 || y >= hp) return big;
    if (o[2] == 1) {
        i64 x = ux + t;
        if (x >= wp) return big;
        return tb->cright[y * wp + x] - ux;
    }
    i64 x = ux - t;
    if (x < 0) return big;
    i64 x2 = tb->cleft[y * wp + x];
    return x2 < 0 ? big : ux - x2;
}

static inline double focal_sum(const double *e, double x, double y) {
    return hypot(x - e[0], y - e[1]) + hypot(x - e[2], y - e[3]);
}

static bool inside_any(const Clip *clip, double x, double y) {
    for (i64 m = 0; m < clip->n; m++) {
        const double *e = clip->ell + 5 * clip->idx[m];
        if (focal_sum(e, x, y) <= e[4]) return true;
    }
    return false;
}

/* The chord t in [tl, th] of lattice line k meets one of the ellipses.  The sum of distances
 * to the foci is convex along the chord's line; its minimum on the line is where the segment
 * from one focus to the other (reflected across the line when both are on one side) crosses
 * it, so the minimum on the chord is at that point clamped. */
static bool chord_meets(const Clip *clip, i64 ux, i64 uy, const i64 *o, i64 k, double tl,
                        double th) {
    i64 px = ux + o[0] * k, py = uy + o[1] * k;
    double bx = (double)o[2], by = (double)o[3];
    double nx = -by, ny = bx;
    for (i64 m = 0; m < clip->n; m++) {
        const double *e = clip->ell + 5 * clip->idx[m];
        double ax_ = e[0] - (double)px, ay_ = e[1] - (double)py;
        double cx_ = e[2] - (double)px, cy_ = e[3] - (double)py;
        double da = fabs(ax_ * nx + ay_ * ny), dc = fabs(cx_ * nx + cy_ * ny);
        double ta = ax_ * bx + ay_ * by, tc = cx_ * bx + cy_ * by;
        double tm = da + dc == 0.0 ? ta : ta + (tc - ta) * da / (da + dc);
        tm = tm > tl ? tm : tl;
        tm = tm < th ? tm : th;
        if (focal_sum(e, (double)px + bx * tm, (double)py + by * tm) <= e[4]) return true;
    }
    return false;
}

#define ROW5(buf, r) ((buf) + 5 * (r))

/* Append to b->out the corners visible from the lattice point (ux, uy) within octant o, as
 * rows (i, j); i is the corner at (ux, uy), or -1 for a point that is none (j > i only when
 * only_later).  axis_only sweeps only the octant's axis ray; with clip->n > 0 the sweep is
 * clipped to the union of the ellipses: an interval dies once its column chord misses them
 * all, and only corners inside one of them are returned. */
static bool sweep_octant(const Grid *g, const Tables *tb, const i64 *quad, i64 ux, i64 uy,
                         i64 i, const i64 *o, bool skip_diagonal, bool axis_only,
                         bool only_later, i64 kmax, const Clip *clip, SweepBuf *b) {
    const i64 h = g->h, w = g->w, s = FIXED_SCALE;
    const bool clipped = clip->n > 0;
    if (!reserve_rows(&b->stack, &b->stack_cap, 0, 5)) return false;
    if (!reserve_rows(&b->nxt, &b->nxt_cap, 0, 5)) return false;
    i64 *st = ROW5(b->stack, 0);
    st[0] = 0, st[1] = 1, st[2] = axis_only ? 0 : 1, st[3] = 1, st[4] = 1;
    i64 n_stack = 1;
    while (n_stack > 0) {
        n_stack -= 1;
        st = ROW5(b->stack, n_stack);
        i64 ln = st[0], ld = st[1], hn = st[2], hd = st[3], k = st[4];
        i64 jump = 8;
        while (k <= kmax) {
            if (clipped && !chord_meets(clip, ux, uy, o, k, (double)ln / (double)ld * (double)k,
                                        (double)hn / (double)hd * (double)k))
                break;
            /* skip columns whose wedge (with a pixel of margin) is empty: nothing there can
             * block a ray, and no lattice point there is a corner */
            while (jump >= 2 && k + jump - 1 <= kmax) {
                i64 ke = k + jump - 1;
                i64 ta = fdiv(ln * (k - 1), ld) - 1;
                i64 tbb = cdiv(hn * ke, hd);
                if (local_empty(tb, h, w, ux, uy, o, k - 1, ke + 1, ta, tbb)) break;
                jump = fdiv(jump, 2);
            }
            if (jump >= 2 && k + jump - 1 <= kmax) {
                k += jump;
                jump = imin(jump * 2, 1024);
                continue;
            }
            jump = imax(jump, 2);
            i64 n_pieces = 0;
            if (ln * hd == hn * ld) {
                /* one exact ray: blocked by a pixel interior, a seam (slope 0) or a pinch */
                bool blocked = false;
                if (ln == 0) {
                    blocked = local_occ(g, ux, uy, o, k, 0) && local_occ(g, ux, uy, o, k, -1);
                } else {
                    i64 t0 = fdiv(ln * (k - 1), ld), t1 = cdiv(ln * k, ld) - 1;
                    for (i64 t = t0; t <= t1; t++) {
                        /* the ray meets the open pixel interior iff t < s k, t + 1 > s (k - 1) */
                        if (t * ld < ln * k && (t + 1) * ld > ln * (k - 1)) {
                            if (local_occ(g, ux, uy, o, k, t)) {
                                blocked = true;
                                break;
                            }
                        }
                    }
                }
                if (!blocked && fmod_(ln * k, ld) == 0) {
                    if (pinch_local(g, ux, uy, o, k, fdiv(ln * k, ld))) blocked = true;
                }
                if (!blocked) {
                    i64 *p = ROW5(b->nxt, 0);
                    p[0] = ln, p[1] = ld, p[2] = hn, p[3] = hd;
                    n_pieces = 1;
                }
            } else {
                /* rows of column k that the wedge [lo, hi] passes through */
                i64 t0 = fdiv(ln * (k - 1), ld), t1 = cdiv(hn * k, hd) - 1;
                i64 cl_n = ln, cl_d = ld; /* start of the piece still open */
                bool alive = true;
                i64 t = t0;
                while (alive) {
                    t = next_occ(tb, h, w, ux, uy, o, k, t);
                    if (t > t1) break;
                    i64 ta = t;
                    while (t + 1 <= t1 && local_occ(g, ux, uy, o, k, t + 1)) t += 1;
                    i64 tbr = t;
                    t += 1;
                    i64 bl_n = ta, bl_d = k; /* the run blocks the open interval (bl, bh) */
                    i64 bh_n = tbr + 1, bh_d = k - 1;
                    if (!slope_lt(bl_n, bl_d, cl_n, cl_d)) { /* cl <= bl: [cl, min(bl, hi)] */
                        i64 en, ed;
                        if (slope_lt(bl_n, bl_d, hn, hd)) {
                            en = bl_n, ed = bl_d;
                        } else {
                            en = hn, ed = hd;
                        }
                        if (!reserve_rows(&b->nxt, &b->nxt_cap, n_pieces, 5)) return false;
                        i64 *p = ROW5(b->nxt, n_pieces);
                        p[0] = cl_n, p[1] = cl_d, p[2] = en, p[3] = ed;
                        n_pieces += 1;
                    }
                    if (slope_lt(cl_n, cl_d, bh_n, bh_d)) cl_n = bh_n, cl_d = bh_d;
                    if (slope_lt(hn, hd, cl_n, cl_d)) alive = false;
                }
                if (alive) {
                    if (!reserve_rows(&b->nxt, &b->nxt_cap, n_pieces, 5)) return false;
                    i64 *p = ROW5(b->nxt, n_pieces);
                    p[0] = cl_n, p[1] = cl_d, p[2] = hn, p[3] = hd;
                    n_pieces += 1;
                }
            }
            /* candidate corners on lattice line k inside the surviving pieces */
            for (i64 q = 0; q < n_pieces; q++) {
                const i64 *p = ROW5(b->nxt, q);
                i64 pl_n = p[0], pl_d = p[1], ph_n = p[2], ph_d = p[3];
                i64 ta = cdiv(pl_n * k, pl_d);
                i64 tbq = fdiv(ph_n * k, ph_d);
                if (tbq > k) tbq = k;
                if (skip_diagonal && tbq == k) tbq = k - 1;
                i64 t = ta;
                while (true) {
                    t = next_corner(tb, h, w, ux, uy, o, k, t);
                    if (t > tbq) break;
                    i64 x = ux + o[0] * k + o[2] * t, y = uy + o[1] * k + o[3] * t;
                    i64 j = tb->cid[y * (w + 1) + x];
                    i64 tt = t;
                    t += 1;
                    if (j == i || (only_later && j < i)) continue;
                    i64 dx = x - ux, dy = y - uy;
                    if (dx * dy * quad[2 * j] * quad[2 * j + 1] > 0) continue; /* not taut at j */
                    if (clipped && !inside_any(clip, (double)x, (double)y)) continue;
                    bool free_;
                    if (tt * pl_d == pl_n * k || tt * ph_d == ph_n * k) {
                        free_ = sr_segment_free(g, ux * s, uy * s, x * s, y * s);
                    } else {
                        /* strictly inside an open interval: no occupied interior, no seam on
                         * the way; only a pinch point at a lattice point between can block */
                        i64 gg = gcd(tt, k), sk = fdiv(k, gg), stt = fdiv(tt, gg);
                        free_ = true;
                        for (i64 m = 1; m < gg; m++) {
                            if (pinch_local(g, ux, uy, o, m * sk, m * stt)) {
                                free_ = false;
                                break;
                            }
                        }
                    }
                    if (free_) {
                        if (!reserve_rows(&b->out, &b->out_cap, b->n_out, 2)) return false;
                        b->out[2 * b->n_out] = i;
                        b->out[2 * b->n_out + 1] = j;
                        b->n_out += 1;
                    }
                }
            }
            if (n_pieces == 0) break;
            /* walk on with the first piece; the others wait on the stack */
            for (i64 q = 1; q < n_pieces; q++) {
                if (!reserve_rows(&b->stack, &b->stack_cap, n_stack, 5)) return false;
                i64 *sq = ROW5(b->stack, n_stack);
                const i64 *p = ROW5(b->nxt, q);
                sq[0] = p[0], sq[1] = p[1], sq[2] = p[2], sq[3] = p[3], sq[4] = k + 1;
                n_stack += 1;
            }
            const i64 *p0 = ROW5(b->nxt, 0);
            ln = p0[0], ld = p0[1], hn = p0[2], hd = p0[3];
            k += 1;
        }
    }
    return true;
}

static inline i64 octant_kmax(const i64 *o, i64 ux, i64 uy, i64 hgt, i64 wid) {
    if (o[0] == 1) return wid - 1 - ux;
    if (o[0] == -1) return ux;
    if (o[1] == 1) return hgt - 1 - uy;
    return uy;
}

static void tables_from(i32 *const *tabs, Tables *tb) {
    tb->cid = tabs[0], tb->pdown = tabs[1], tb->pup = tabs[2], tb->pright = tabs[3];
    tb->pleft = tabs[4], tb->cdown = tabs[5], tb->cup = tabs[6], tb->cright = tabs[7];
    tb->cleft = tabs[8], tb->area = tabs[9];
}

/* Taut visible edges (i, j), i < j, from the corners order[0..n_order): corners are indexed
 * in row-major order, so every j > i lies in the lower half-plane of i (or to its right on
 * its row); each corner sweeps only that half of its two taut quadrants and each edge is
 * found once, from its first corner.  Clipped to the ellipses e_idx[e_ptr[n]..e_ptr[n+1])
 * for order[n] (none when all e_ptr are 0).  *out: malloc'd (E, 2); returns E, or -1 when
 * out of memory. */
SR_EXPORT i64 sr_corner_edges_sweep(const u8 *occ, i64 h, i64 w, i32 *const *tabs,
                                    const i64 *corners, const i64 *quad, const i64 *order,
                                    i64 n_order, const double *ell, const i64 *e_ptr,
                                    const i64 *e_idx, i64 **out) {
    Grid g = {occ, h, w};
    Tables tb;
    tables_from(tabs, &tb);
    SweepBuf b = {0};
    const i64 hgt = h + 1, wid = w + 1;
    for (i64 n = 0; n < n_order; n++) {
        i64 i = order[n];
        Clip clip = {ell, e_idx + e_ptr[n], e_ptr[n + 1] - e_ptr[n]};
        i64 ux = corners[2 * i], uy = corners[2 * i + 1];
        i64 sx = quad[2 * i], sy = quad[2 * i + 1];
        i64 qx = sy == -1 ? sx : -sx; /* the taut quadrant that opens downwards: x sign */
        for (int oi = 0; oi < 8; oi++) {
            const i64 *o = OCTANTS[oi];
            i64 oqx = o[0] + o[2], oqy = o[1] + o[3];
            bool axis_only;
            if (oqy == 1 && oqx == qx) {
                axis_only = false;
            } else if (qx == -1 && o[0] == 1 && o[3] == -1) {
                axis_only = true; /* the +x ray lies in the other taut quadrant */
            } else {
                continue;
            }
            bool skip_diag = o[0] == 0; /* the second octant of a quadrant skips the diagonal */
            if (!sweep_octant(&g, &tb, quad, ux, uy, i, o, skip_diag, axis_only, true,
                              octant_kmax(o, ux, uy, hgt, wid), &clip, &b)) {
                sweep_buf_free(&b);
                *out = NULL;
                return -1;
            }
        }
    }
    i64 n_out = b.n_out;
    *out = b.out;
    b.out = NULL;
    sweep_buf_free(&b);
    return n_out;
}

bool sr_corner_successors(const Grid *g, const Tables *tb, const i64 *corners, const i64 *quad,
                          i64 i, const Clip *clip, SweepBuf *b) {
    const i64 hgt = g->h + 1, wid = g->w + 1;
    i64 ux = corners[2 * i], uy = corners[2 * i + 1];
    i64 sx = quad[2 * i], sy = quad[2 * i + 1];
    for (int oi = 0; oi < 8; oi++) {
        const i64 *o = OCTANTS[oi];
        if ((o[0] + o[2]) * (o[1] + o[3]) * sx * sy > 0) continue;
        if (!sweep_octant(g, tb, quad, ux, uy, i, o, o[0] == 0, false, false,
                          octant_kmax(o, ux, uy, hgt, wid), clip, b))
            return false;
    }
    return true;
}

void sr_tables_from(i32 *const *tabs, Tables *tb) { tables_from(tabs, tb); }

bool sr_lattice_successors(const Grid *g, const Tables *tb, const i64 *corners, const i64 *quad,
                           i64 ux, i64 uy, SweepBuf *b) {
    const i64 hgt = g->h + 1, wid = g->w + 1;
    const Clip none = {NULL, NULL, 0};
    for (int oi = 0; oi < 8; oi++) {
        const i64 *o = OCTANTS[oi];
        i64 n0 = b->n_out;
        /* the second octant of each quadrant skips the diagonal */
        if (!sweep_octant(g, tb, quad, ux, uy, -1, o, o[0] == 0, false, false,
                          octant_kmax(o, ux, uy, hgt, wid), &none, b))
            return false;
        /* octants 0 and 7, 1 and 2, 3 and 4, 5 and 6 share an axis ray: the later one of
         * each pair drops what lies on it */
        if (oi == 2 || oi == 4 || oi == 6 || oi == 7) {
            i64 m = n0;
            for (i64 k = n0; k < b->n_out; k++) {
                i64 j = b->out[2 * k + 1];
                i64 minor = (corners[2 * j] - ux) * o[2] + (corners[2 * j + 1] - uy) * o[3];
                if (minor == 0) continue;
                b->out[2 * m] = b->out[2 * k];
                b->out[2 * m + 1] = j;
                m += 1;
            }
            b->n_out = m;
        }
    }
    return true;
}
