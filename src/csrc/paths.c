/* Path shortening on the exact fixed-point geometry (sandreg.geometry.paths).
 *
 * Polylines are (n, 2) row-major doubles.  Kernels with a variable-length result malloc it
 * and hand it back through *out (free it with sr_free); they return its number of points,
 * or -1 when memory ran out.  window is paths.SHORTCUT_WINDOW.
 */
#include "planning.h"

typedef struct {
    double *p; /* n x 2, malloc'd (NULL when n == 0) */
    i64 n;
} Path;

/* Scratch buffers of the shortcut pass, grown as needed. */
typedef struct {
    i64 *fx, *keep;
    i64 cap;
} Scratch;

static bool scratch_fit(Scratch *s, i64 n) {
    if (n <= s->cap) return true;
    i64 cap = imax(n, 2 * s->cap);
    i64 *fx = (i64 *)realloc(s->fx, (size_t)(2 * cap) * sizeof(i64));
    if (!fx) return false;
    s->fx = fx;
    i64 *keep = (i64 *)realloc(s->keep, (size_t)cap * sizeof(i64));
    if (!keep) return false;
    s->keep = keep;
    s->cap = cap;
    return true;
}

static void scratch_free(Scratch *s) {
    free(s->fx);
    free(s->keep);
}

static double *alloc_pts(i64 n) { return (double *)malloc((size_t)(n > 0 ? 2 * n : 1) * sizeof(double)); }

static double path_length(const double *p, i64 n) {
    double total = 0.0;
    for (i64 i = 0; i < n - 1; i++)
        total += hypot(p[2 * i + 2] - p[2 * i], p[2 * i + 3] - p[2 * i + 1]);
    return total;
}

static void to_fixed(const double *p, i64 n_values, i64 *out) {
    for (i64 i = 0; i < n_values; i++) out[i] = (i64)rint(p[i] * (double)FIXED_SCALE);
}

/* Indices of the greedy shortcut of the fixed-point polyline fx into keep; their number, 0
 * when some point sees no later point. */
static i64 farthest_visible(const Grid *g, const i64 *fx, i64 n, i64 window, i64 *keep) {
    if (n <= 0) return 0;
    keep[0] = 0;
    i64 k = 1, i = 0;
    while (i < n - 1) {
        i64 nxt = -1;
        for (i64 j = imin(n - 1, i + window); j > i; j--) {
            if (sr_segment_free(g, fx[2 * i], fx[2 * i + 1], fx[2 * j], fx[2 * j + 1])) {
                nxt = j;
                break;
            }
        }
        if (nxt < 0) return 0;
        keep[k++] = nxt;
        i = nxt;
    }
    return k;
}

/* The farthest-visible shortcut of p into *out (n = 0: some point saw nothing later). */
static bool cut(const Grid *g, const double *p, i64 n, i64 window, Scratch *s, Path *out) {
    out->p = NULL;
    out->n = 0;
    if (!scratch_fit(s, n)) return false;
    to_fixed(p, 2 * n, s->fx);
    i64 k = farthest_visible(g, s->fx, n, window, s->keep);
    if (k == 0) return true;
    out->p = alloc_pts(k);
    if (!out->p) return false;
    for (i64 j = 0; j < k; j++) {
        out->p[2 * j] = p[2 * s->keep[j]];
        out->p[2 * j + 1] = p[2 * s->keep[j] + 1];
    }
    out->n = k;
    return true;
}

static i64 pieces(double ax, double ay, double bx, double by, double spacing) {
    return imax(1, (i64)ceil(hypot(bx - ax, by - ay) / spacing));
}

/* densify, then every point but the two ends rounded to the fixed-point grid. */
static bool densify_snapped(const double *p, i64 n, double spacing, Path *out) {
    out->p = NULL;
    out->n = 0;
    if (n <= 0) return true;
    i64 n_out = 1;
    for (i64 i = 0; i < n - 1; i++)
        n_out += pieces(p[2 * i], p[2 * i + 1], p[2 * i + 2], p[2 * i + 3], spacing);
    double *o = alloc_pts(n_out);
    if (!o) return false;
    o[0] = p[0];
    o[1] = p[1];
    i64 k = 1;
    for (i64 i = 0; i < n - 1; i++) {
        double ax = p[2 * i], ay = p[2 * i + 1], bx = p[2 * i + 2], by = p[2 * i + 3];
        i64 m = pieces(ax, ay, bx, by, spacing);
        for (i64 j = 1; j < m; j++) {
            double t = (double)j / (double)m;
            o[2 * k] = ax + t * (bx - ax);
            o[2 * k + 1] = ay + t * (by - ay);
            k++;
        }
        o[2 * k] = bx;
        o[2 * k + 1] = by;
        k++;
    }
    for (i64 i = 1; i < n_out - 1; i++) {
        o[2 * i] = rint(o[2 * i] * (double)FIXED_SCALE) / (double)FIXED_SCALE;
        o[2 * i + 1] = rint(o[2 * i + 1] * (double)FIXED_SCALE) / (double)FIXED_SCALE;
    }
    out->p = o;
    out->n = n_out;
    return true;
}

static inline bool seg_free(const Grid *g, double ax, double ay, double bx, double by) {
    return fx_segment_free(g, ax, ay, bx, by, FIXED_SCALE);
}

/* NumPy's float order for sorting: NaN last. */
static inline bool lt_float(double a, double b) { return a < b || (isnan(b) && !isnan(a)); }

/* Each bend moved onto a nearby grid point where that is shorter and stays free, then the
 * bends that became unnecessary dropped.  *out takes a copy of path, or of its shortcut. */
static bool snap_bends(const Grid *g, const double *path, i64 n, i64 window, Scratch *s,
                       Path *out) {
    out->n = 0;
    out->p = alloc_pts(n);
    if (!out->p) return false;
    if (n > 0) memcpy(out->p, path, (size_t)(2 * n) * sizeof(double));
    out->n = n;
    double cand[16][2], gain[16], key[16];
    int order[16];
    for (int round_ = 0; round_ < 2; round_++) {
        bool moved = false;
        double *pts = out->p;
        for (i64 i = 1; i < out->n - 1; i++) {
            double ux = pts[2 * i - 2], uy = pts[2 * i - 1];
            double vx = pts[2 * i], vy = pts[2 * i + 1];
            double wx = pts[2 * i + 2], wy = pts[2 * i + 3];
            double here = hypot(vx - ux, vy - uy) + hypot(wx - vx, wy - vy);
            int m = 0;
            i64 fvx = (i64)floor(vx), fvy = (i64)floor(vy);
            for (i64 dx = -1; dx < 3; dx++) {
                for (i64 dy = -1; dy < 3; dy++) {
                    double cx = (double)(fvx + dx), cy = (double)(fvy + dy);
                    if (hypot(cx - vx, cy - vy) <= 1.5) {
                        cand[m][0] = cx;
                        cand[m][1] = cy;
                        gain[m] = here - (hypot(cx - ux, cy - uy) + hypot(wx - cx, wy - cy));
                        m++;
                    }
                }
            }
            /* a stable sort by decreasing gain (argsort of -gain, NumPy's float order) */
            for (int k = 0; k < m; k++) {
                key[k] = -gain[k];
                order[k] = k;
            }
            for (int a = 1; a < m; a++)
                for (int j = a; j > 0 && lt_float(key[order[j]], key[order[j - 1]]); j--) {
                    int t = order[j];
                    order[j] = order[j - 1];
                    order[j - 1] = t;
                }
            for (int q = 0; q < m; q++) {
                int k = order[q];
                if (gain[k] <= 1e-9) break;
                double cx = cand[k][0], cy = cand[k][1];
                if (seg_free(g, ux, uy, cx, cy) && seg_free(g, cx, cy, wx, wy)) {
                    pts[2 * i] = cx;
                    pts[2 * i + 1] = cy;
                    moved = true;
                    break;
                }
            }
        }
        if (!moved) break;
        Path c;
        if (!cut(g, out->p, out->n, window, s, &c)) {
            free(out->p);
            out->p = NULL;
            out->n = 0;
            return false;
        }
        if (c.n > 0) {
            free(out->p);
            *out = c;
        }
    }
    return true;
}

static bool reversed(const double *p, i64 n, Path *out) {
    out->n = 0;
    out->p = alloc_pts(n);
    if (!out->p) return false;
    for (i64 i = 0; i < n; i++) {
        out->p[2 * i] = p[2 * (n - 1 - i)];
        out->p[2 * i + 1] = p[2 * (n - 1 - i) + 1];
    }
    out->n = n;
    return true;
}

/* The shortened polyline (sandreg.geometry.paths.shorten_path) into *out. */
static bool shorten(const Grid *g, const double *pts, i64 n, double spacing, double min_spacing,
                    i64 rounds, i64 window, Scratch *s, Path *out) {
    /* best is pts itself (best_own == NULL) or the owned path best_own */
    const double *best = pts;
    i64 best_n = n;
    double *best_own = NULL;
    Path c, src, d;
    bool ok = false;
    if (!cut(g, pts, n, window, s, &c)) goto done;
    if (c.n > 0 && path_length(c.p, c.n) <= path_length(best, best_n)) {
        best = best_own = c.p;
        best_n = c.n;
    } else {
        free(c.p);
    }
    double best_len = path_length(best, best_n);
    int stalled = 0;
    double step = spacing;
    for (i64 k = 0; k < rounds; k++) {
        /* alternate directions: a bend left past a corner by the forward pass is pulled
         * back onto the corner by the backward pass (a one-way greedy stalls there) */
        bool back = k % 2 == 1;
        src.p = NULL;
        if (back && !reversed(best, best_n, &src)) goto done;
        bool dok = back ? densify_snapped(src.p, src.n, step, &d)
                        : densify_snapped(best, best_n, step, &d);
        free(src.p);
        if (!dok) goto done;
        bool cok = cut(g, d.p, d.n, window, s, &c);
        free(d.p);
        if (!cok) goto done;
        if (c.n > 0 && back) {
            Path r;
            bool rok = reversed(c.p, c.n, &r);
            free(c.p);
            if (!rok) goto done;
            c = r;
        }
        if (c.n == 0 || path_length(c.p, c.n) >= best_len - 1e-9) {
            free(c.p);
            stalled++;
            if (stalled == 2) { /* neither direction improves: look closer, or stop */
                if (step <= min_spacing) break;
                double half = step / 2;
                step = half > min_spacing ? half : min_spacing;
                stalled = 0;
            }
            continue;
        }
        stalled = 0;
        free(best_own);
        best = best_own = c.p;
        best_n = c.n;
        best_len = path_length(best, best_n);
    }
    ok = snap_bends(g, best, best_n, window, s, out);
done:
    free(best_own);
    return ok;
}

/* ---- exports ------------------------------------------------------------------------- */

static i64 hand_back(bool ok, Path *p, double **out) {
    if (!ok) {
        free(p->p);
        *out = NULL;
        return -1;
    }
    *out = p->p;
    return p->n;
}

/* keep: n slots; returns how many are used (0: the polyline was not free). */
SR_EXPORT i64 sr_paths_farthest_visible(const u8 *occ, i64 h, i64 w, const i64 *fx, i64 n,
                                        i64 window, i64 *keep) {
    Grid g = {occ, h, w};
    return farthest_visible(&g, fx, n, window, keep);
}

SR_EXPORT double sr_paths_length(const double *pts, i64 n) { return path_length(pts, n); }

SR_EXPORT void sr_paths_fixed(const double *values, i64 n_values, i64 *out) {
    to_fixed(values, n_values, out);
}

SR_EXPORT int sr_paths_seg_free(const u8 *occ, i64 h, i64 w, double ax, double ay, double bx,
                                double by) {
    Grid g = {occ, h, w};
    return seg_free(&g, ax, ay, bx, by);
}

SR_EXPORT i64 sr_paths_cut(const u8 *occ, i64 h, i64 w, const double *pts, i64 n, i64 window,
                           double **out) {
    Grid g = {occ, h, w};
    Scratch s = {NULL, NULL, 0};
    Path p;
    bool ok = cut(&g, pts, n, window, &s, &p);
    scratch_free(&s);
    return hand_back(ok, &p, out);
}

SR_EXPORT i64 sr_paths_densify_snapped(const double *pts, i64 n, double spacing, double **out) {
    Path p;
    bool ok = densify_snapped(pts, n, spacing, &p);
    return hand_back(ok, &p, out);
}

SR_EXPORT i64 sr_paths_snap_bends(const u8 *occ, i64 h, i64 w, const double *pts, i64 n,
                                  i64 window, double **out) {
    Grid g = {occ, h, w};
    Scratch s = {NULL, NULL, 0};
    Path p;
    bool ok = snap_bends(&g, pts, n, window, &s, &p);
    scratch_free(&s);
    return hand_back(ok, &p, out);
}

SR_EXPORT i64 sr_paths_shorten(const u8 *occ, i64 h, i64 w, const double *pts, i64 n,
                               double spacing, double min_spacing, i64 rounds, i64 window,
                               double **out) {
    Grid g = {occ, h, w};
    Scratch s = {NULL, NULL, 0};
    Path p = {NULL, 0};
    bool ok = shorten(&g, pts, n, spacing, min_spacing, rounds, window, &s, &p);
    scratch_free(&s);
    return hand_back(ok, &p, out);
}
