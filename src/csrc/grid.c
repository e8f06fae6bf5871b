/* The grid kernels of sandreg.geometry.regions (Python side: sandreg/geometry/grid.py):
 * the A* of region paths over free pixel centres (8 neighbours, no corner cutting) with a
 * cost factor for pixels outside a preferred mask; grid distances (Dial's algorithm); and
 * the bands' joining levels (a bottleneck search on a bucket queue) and band masks.
 *
 * Grids are h x w bytes, row-major, flat index r * w + c.  Kernels that can fail return 0,
 * -1 when memory ran out or -2 when an index is out of range (the Python side raises
 * MemoryError, IndexError).  The arithmetic is plain double (float where the scores are
 * float32), in the order the formulas are written, with the same heap and bucket orders:
 * the results are the same bits on every build, which the planners' outputs rely on. */
#include "native.h"

#include <float.h>

#define SQRT2 1.4142135623730951 /* math.sqrt(2.0) */
#define MAX_BUCKETS ((i64)1 << 20)

/* ---- a binary min-heap of (key, value), growing by doubling ----------------------------- */

typedef struct {
    double *keys;
    i64 *vals;
    i64 size, cap;
} Heap;

static bool heap_init(Heap *q, i64 cap) {
    q->keys = (double *)malloc((size_t)cap * sizeof(double));
    q->vals = (i64 *)malloc((size_t)cap * sizeof(i64));
    q->size = 0;
    q->cap = cap;
    return q->keys && q->vals;
}

static void heap_free(Heap *q) {
    free(q->keys);
    free(q->vals);
}

static inline bool heap_push(Heap *q, double d, i64 v) {
    if (q->size == q->cap) {
        i64 cap = 2 * q->cap;
        double *k = (double *)realloc(q->keys, (size_t)cap * sizeof(double));
        if (!k) return false;
        q->keys = k;
        i64 *x = (i64 *)realloc(q->vals, (size_t)cap * sizeof(i64));
        if (!x) return false;
        q->vals = x;
        q->cap = cap;
    }
    double *hd = q->keys;
    i64 *hv = q->vals;
    i64 pos = q->size;
    while (pos > 0) {
        i64 par = (pos - 1) / 2;
        if (hd[par] <= d) break;
        hd[pos] = hd[par];
        hv[pos] = hv[par];
        pos = par;
    }
    hd[pos] = d;
    hv[pos] = v;
    q->size++;
    return true;
}

/* Pops the least key's value (the heap is not empty). */
static inline i64 heap_pop(Heap *q) {
    double *hd = q->keys;
    i64 *hv = q->vals;
    i64 v = hv[0];
    i64 size = --q->size;
    double ld = hd[size];
    i64 lv = hv[size];
    i64 pos = 0;
    for (;;) {
        i64 c = 2 * pos + 1;
        if (c >= size) break;
        if (c + 1 < size && hd[c + 1] < hd[c]) c += 1;
        if (hd[c] < ld) {
            hd[pos] = hd[c];
            hv[pos] = hv[c];
            pos = c;
        } else {
            break;
        }
    }
    hd[pos] = ld;
    hv[pos] = lv;
    return v;
}

/* ---- masked A* ------------------------------------------------------------------------- */

/* The move rule of the grid searches (sandreg.geometry.grid.moves, on whole arrays): from
 * pixel u to its neighbour v = u + dr * w + dc (inside the grid), v must be free and, for a
 * diagonal move, both pixels beside it too (no corner cutting). */
static inline bool move_ok(const u8 *free_, i64 u, i64 v, i64 dr, i64 dc) {
    return free_[v] && (dr == 0 || dc == 0 || (free_[v - dc] && free_[u + dc]));
}

/* The pixels from start to goal along parent links: *out (malloc'd), *n_out of them. */
static int chain(const i64 *parent, i64 start, i64 goal, i64 **out, i64 *n_out) {
    i64 count = 1;
    for (i64 node = goal; node != start; node = parent[node]) count++;
    i64 *o = (i64 *)malloc((size_t)count * sizeof(i64));
    if (!o) return -1;
    i64 node = goal;
    for (i64 k = count - 1; k >= 0; k--) {
        o[k] = node;
        node = parent[node];
    }
    *out = o;
    *n_out = count;
    return 0;
}

SR_EXPORT int sr_chain(const i64 *parent, i64 start, i64 goal, i64 **out, i64 *n_out) {
    *out = NULL;
    *n_out = 0;
    return chain(parent, start, goal, out, n_out);
}

/* free, inside: h x w bytes; g (h * w doubles, all inf), closed (h * w bytes, all 0) and
 * parent (h * w) are scratch, reset where touched on return; heuristic: n_heur doubles
 * (0: the octile distance).  The path (flat indices) in *out (malloc'd, NULL when none). */
SR_EXPORT int sr_masked_astar(const u8 *free_, const u8 *inside, i64 h, i64 w, double penalty,
                              i64 start, i64 goal, double greed, double *g, u8 *closed,
                              i64 *parent, const double *heuristic, i64 n_heur, i64 **out,
                              i64 *n_out) {
    *out = NULL;
    *n_out = 0;
    Heap q;
    Vec touched = {NULL, 0, 0};
    int status = 0;
    if (!heap_init(&q, 1024)) {
        heap_free(&q);
        return -1;
    }
    const i64 gr = fdiv(goal, w), gc = fmod_(goal, w);
    const bool use_field = n_heur > 0;
    bool found = false;
    g[start] = 0.0;
    if (!vec_push(&touched, start) || !heap_push(&q, 0.0, start)) {
        status = -1;
        goto done;
    }
    while (q.size > 0) {
        const i64 u = heap_pop(&q);
        if (closed[u]) continue;
        closed[u] = 1;
        if (u == goal) {
            found = true;
            break;
        }
        const i64 ur = u / w, uc = u % w;
        const double fu = inside[u] ? 1.0 : penalty;
        const double gu = g[u];
        for (i64 dr = -1; dr <= 1; dr++) {
            const i64 vr = ur + dr;
            if (vr < 0 || vr >= h) continue;
            for (i64 dc = -1; dc <= 1; dc++) {
                if (dr == 0 && dc == 0) continue;
                const i64 vc = uc + dc;
                if (vc < 0 || vc >= w) continue;
                const i64 v = vr * w + vc;
                if (!move_ok(free_, u, v, dr, dc)) continue;
                const bool diag = dr != 0 && dc != 0;
                if (closed[v]) continue;
                const double fv = inside[v] ? 1.0 : penalty;
                const double step = diag ? SQRT2 : 1.0;
                const double ng = gu + step * 0.5 * (fu + fv);
                if (ng < g[v]) {
                    double hv;
                    if (use_field) {
                        hv = heuristic[v];
                        if (hv == INFINITY) continue;
                    } else {
                        const i64 ddr = iabs_(vr - gr), ddc = iabs_(vc - gc);
                        const i64 lo = imin(ddr, ddc), hi = imax(ddr, ddc);
                        hv = (double)(hi - lo) + SQRT2 * (double)lo;
                    }
                    if (g[v] == INFINITY && !vec_push(&touched, v)) {
                        status = -1;
                        goto done;
                    }
                    g[v] = ng;
                    parent[v] = u;
                    if (!heap_push(&q, ng + greed * hv, v)) {
                        status = -1;
                        goto done;
                    }
                }
            }
        }
    }
    if (found) status = chain(parent, start, goal, out, n_out);
done:
    for (i64 k = 0; k < touched.n; k++) {
        g[touched.data[k]] = INFINITY;
        closed[touched.data[k]] = 0;
    }
    if (status != 0 && touched.n == 0) { /* (the start's push failed) */
        g[start] = INFINITY;
        closed[start] = 0;
    }
    free(touched.data);
    heap_free(&q);
    return status;
}

/* ---- grid distances (Dial's algorithm, buckets of width 1) ----------------------------- */

/* dist: h * w doubles, written: inf where unreachable. */
SR_EXPORT int sr_grid_distances(const u8 *free_, i64 h, i64 w, i64 source, double *dist) {
    const i64 n = h * w;
    for (i64 i = 0; i < n; i++) dist[i] = INFINITY;
    u8 *done = (u8 *)calloc((size_t)(n > 0 ? n : 1), 1);
    i64 *bk[3] = {NULL, NULL, NULL};
    i64 counts[3] = {0, 0, 0}, caps[3] = {1024, 1024, 1024};
    int status = 0;
    for (int b = 0; b < 3; b++) bk[b] = (i64 *)malloc((size_t)caps[b] * sizeof(i64));
    if (!done || !bk[0] || !bk[1] || !bk[2]) {
        status = -1;
        goto out;
    }
    dist[source] = 0.0;
    bk[0][0] = source;
    counts[0] = 1;
    i64 pending = 1;
    for (i64 k = 0; pending > 0; k++) {
        const int b = (int)(k % 3);
        for (i64 i = 0; i < counts[b]; i++) { /* (no move lands here: moves cost >= 1) */
            const i64 u = bk[b][i];
            if (done[u]) continue;
            done[u] = 1;
            const i64 ur = u / w, uc = u % w;
            const double du = dist[u];
            for (i64 dr = -1; dr <= 1; dr++) {
                const i64 vr = ur + dr;
                if (vr < 0 || vr >= h) continue;
                for (i64 dc = -1; dc <= 1; dc++) {
                    if (dr == 0 && dc == 0) continue;
                    const i64 vc = uc + dc;
                    if (vc < 0 || vc >= w) continue;
                    const i64 v = vr * w + vc;
                    if (!move_ok(free_, u, v, dr, dc)) continue;
                    const bool diag = dr != 0 && dc != 0;
                    if (done[v]) continue;
                    const double nd = du + (diag ? SQRT2 : 1.0);
                    if (nd < dist[v]) {
                        dist[v] = nd;
                        const int t = (int)((i64)nd % 3);
                        if (counts[t] == caps[t]) {
                            i64 *grown =
                                (i64 *)realloc(bk[t], (size_t)(2 * caps[t]) * sizeof(i64));
                            if (!grown) {
                                status = -1;
                                goto out;
                            }
                            bk[t] = grown;
                            caps[t] *= 2;
                        }
                        bk[t][counts[t]++] = v;
                        pending++;
                    }
                }
            }
        }
        pending -= counts[b];
        counts[b] = 0;
    }
out:
    free(done);
    for (int b = 0; b < 3; b++) free(bk[b]);
    return status;
}

/* ---- the bands' joining levels --------------------------------------------------------- */

#define SEEN 1 /* mark bits: seen (in a bucket or searched), searched, a through cell */
#define SEARCHED 2
#define THROUGH 4

/* ceil(x / step), at least 0; -2 for +inf, NaN and MAX_BUCKETS steps or more. */
static inline i64 bucket_of(double x, double step) {
    const double q = x / step;
    if (!(q < (double)MAX_BUCKETS)) return -2;
    if (!(q > 0)) return 0;
    const i64 t = (i64)q; /* ceil(q), exactly, for 0 < q < 2^20 */
    return (double)t < q ? t + 1 : t;
}

SR_EXPORT i64 sr_bucket(double x, double step) { return bucket_of(x, step); }

/* Cell v's bucket (w the grid's width, fw the fields'): -1 for a through cell, else its
 * float32 score's. */
static inline i64 cell_bucket(const float *fa, const float *fb, i64 factor, i64 fw,
                              const int8_t *mark, i64 v, i64 w, double step) {
    if (mark[v] & THROUGH) return -1;
    i64 i = v;
    if (factor != 1) i = (v / w / factor) * fw + (v % w) / factor; /* (v >= 0, w, factor > 0) */
    const float s = fa[i] + fb[i];
    return bucket_of((double)s, step);
}

SR_EXPORT i64 sr_cell_bucket(const float *fa, const float *fb, i64 factor, i64 fw,
                             const int8_t *mark, i64 v, i64 w, double step) {
    return cell_bucket(fa, fb, factor, fw, mark, v, w, step);
}

/* The cells waiting in each bucket, linked through nxt; the heads grow on demand. */
typedef struct {
    i64 *heads;
    i64 n;
} Buckets;

static inline bool into_bucket(Buckets *bs, i64 *nxt, i64 v, i64 k) {
    if (k >= bs->n) {
        i64 n = imax(2 * bs->n, k + 1);
        i64 *grown = (i64 *)realloc(bs->heads, (size_t)n * sizeof(i64));
        if (!grown) return false;
        for (i64 i = bs->n; i < n; i++) grown[i] = -1;
        bs->heads = grown;
        bs->n = n;
    }
    nxt[v] = bs->heads[k];
    bs->heads[k] = v;
    return true;
}

/* One pair's level (sandreg.geometry.grid.band_level documents it): free h x w
 * bytes; fa, fb float32 fields of width fw (a value per factor x factor cells); the
 * through cells ta, tb, the sources (flat indices); tg the targets (h x w bytes); mark
 * h * w int8 (0 on entry and on return); nxt, stack, touched h * w each. */
static int band_level(const u8 *free_, i64 h, i64 w, const float *fa, const float *fb, i64 fw,
                      i64 factor, const i64 *ta, i64 nta, const i64 *tb, i64 ntb,
                      const i64 *sources, i64 ns, const u8 *tg, i64 aim, double step,
                      double floor_, int8_t *mark, i64 *nxt, i64 *stack, i64 *touched,
                      double *res) {
    Buckets bs = {(i64 *)malloc(1024 * sizeof(i64)), 1024};
    if (!bs.heads) return -1;
    for (i64 i = 0; i < bs.n; i++) bs.heads[i] = -1;
    int status = 0;
    for (i64 i = 0; i < nta; i++) mark[ta[i]] = THROUGH;
    for (i64 i = 0; i < ntb; i++) mark[tb[i]] = THROUGH;
    const i64 gr = fdiv(aim, w), gc = fmod_(aim, w);
    i64 cap = -1; /* the buckets up to cap are one level: those of k * step <= floor */
    if (floor_ >= 0) {
        const double q = floor_ / step;
        cap = !(q < (double)MAX_BUCKETS) ? MAX_BUCKETS : (i64)floor(q);
        if (cap < MAX_BUCKETS && (double)(cap + 1) * step <= floor_) cap += 1;
    }
    /* the sources: the lowest open the search, the others wait in their buckets */
    const i64 none = (i64)1 << 62;
    i64 level = none;
    for (i64 i = 0; i < ns; i++) {
        const i64 ku = cell_bucket(fa, fb, factor, fw, mark, sources[i], w, step);
        if (ku != -2) level = imin(level, ku);
    }
    i64 top = 0, n_touched = 0;
    bool found = false;
    if (level != none) {
        level = imax(level, cap);
        for (i64 i = 0; i < ns; i++) {
            const i64 u = sources[i];
            if (mark[u] & SEEN) continue;
            const i64 ku = cell_bucket(fa, fb, factor, fw, mark, u, w, step);
            if (ku == -2) continue;
            touched[n_touched++] = u;
            if (ku <= level) {
                mark[u] |= SEEN | SEARCHED;
                stack[top++] = u;
                found = found || tg[u];
            } else {
                mark[u] |= SEEN;
                if (!into_bucket(&bs, nxt, u, ku)) {
                    status = -1;
                    goto done;
                }
            }
        }
    }
    while (level != none && !found) {
        while (top > 0 && !found) {
            const i64 u = stack[--top];
            const i64 ur = u / w, uc = u % w;
            /* the step towards the aim pushed last, so tried first */
            const i64 dr = gr - ur, dc = gc - uc;
            const i64 sr = dr >= 0 ? 1 : -1, sc = dc >= 0 ? 1 : -1;
            const bool rows_first = iabs_(dr) >= iabs_(dc);
            for (int k = 0; k < 4; k++) {
                i64 vr, vc;
                if (rows_first) {
                    vr = ur + (k == 1 ? -sr : k == 3 ? sr : 0);
                    vc = uc + (k == 0 ? -sc : k == 2 ? sc : 0);
                } else {
                    vr = ur + (k == 0 ? -sr : k == 2 ? sr : 0);
                    vc = uc + (k == 1 ? -sc : k == 3 ? sc : 0);
                }
                if (vr < 0 || vr >= h || vc < 0 || vc >= w) continue;
                const i64 v = vr * w + vc;
                const int8_t mv = mark[v];
                if ((mv & SEARCHED) || !free_[v]) continue;
                const i64 kv = cell_bucket(fa, fb, factor, fw, mark, v, w, step);
                if (kv == -2) continue;
                if (!(mv & SEEN)) touched[n_touched++] = v;
                if (kv <= level) {
                    mark[v] = (int8_t)(mv | SEEN | SEARCHED);
                    stack[top++] = v;
                    if (tg[v]) {
                        found = true;
                        break;
                    }
                } else if (!(mv & SEEN)) {
                    mark[v] = (int8_t)(mv | SEEN);
                    if (!into_bucket(&bs, nxt, v, kv)) {
                        status = -1;
                        goto done;
                    }
                }
            }
        }
        if (found) break;
        level += 1;
        while (level < bs.n && bs.heads[level] < 0) level++;
        if (level >= bs.n) break;
        i64 v = bs.heads[level];
        bs.heads[level] = -1;
        while (v >= 0) {
            if (!(mark[v] & SEARCHED)) {
                mark[v] |= SEARCHED;
                stack[top++] = v;
                found = found || tg[v];
            }
            v = nxt[v];
        }
    }
    *res = INFINITY;
    if (found) *res = level <= cap ? -INFINITY : (double)level * step;
done:
    for (i64 k = 0; k < n_touched; k++) mark[touched[k]] = 0;
    for (i64 i = 0; i < nta; i++) mark[ta[i]] = 0;
    for (i64 i = 0; i < ntb; i++) mark[tb[i]] = 0;
    free(bs.heads);
    return status;
}

static bool in_range(const i64 *a, i64 n, i64 hi) {
    for (i64 i = 0; i < n; i++)
        if (a[i] < 0 || a[i] >= hi) return false;
    return true;
}

/* work: 3 rows of work_n >= h * w (nxt, stack, touched).  -2 (nothing done) when a cell
 * index is outside the grid. */
SR_EXPORT int sr_band_level(const u8 *free_, i64 h, i64 w, const float *fa, const float *fb,
                            i64 fw, i64 factor, const i64 *ta, i64 nta, const i64 *tb, i64 ntb,
                            const i64 *sources, i64 ns, const u8 *targets, i64 aim,
                            double step, double floor_, int8_t *mark, i64 *work, i64 work_n,
                            double *res) {
    const i64 n = h * w;
    if (!in_range(ta, nta, n) || !in_range(tb, ntb, n) || !in_range(sources, ns, n)) return -2;
    return band_level(free_, h, w, fa, fb, fw, factor, ta, nta, tb, ntb, sources, ns, targets,
                      aim, step, floor_, mark, work, work + work_n, work + 2 * work_n, res);
}

/* List g of ptr/flat (ptr[g]:ptr[g + 1] of n_flat items) holds cells of an n-cell grid. */
static bool list_ok(const i64 *ptr, const i64 *flat, i64 n_flat, i64 g, i64 n) {
    const i64 a = ptr[g], b = ptr[g + 1];
    return 0 <= a && a <= b && b <= n_flat && in_range(flat + a, b - a, n);
}

/* fields: (G, fh, fw) float32; targets (G, h, w) bytes; out[p] for p = which[q],
 * lo <= q < hi; n_pairs bounds p (ia, ib, floors, out), n_goals the goals (fields,
 * targets, aims, thr_ptr and src_ptr less one).  -2 (nothing written) when an index is out
 * of range, -1 when memory ran out. */
SR_EXPORT int sr_pair_band_levels(const u8 *free_, i64 h, i64 w, const float *fields, i64 fh,
                                  i64 fw, i64 factor, const i64 *ia, const i64 *ib,
                                  i64 n_pairs, const i64 *thr_ptr, const i64 *thr, i64 n_thr,
                                  const u8 *targets, const i64 *src_ptr, const i64 *src,
                                  i64 n_src, const i64 *aims, i64 n_goals, double step,
                                  const double *floors, double *out, const i64 *which, i64 lo,
                                  i64 hi, int8_t *mark, i64 *work, i64 work_n) {
    const i64 fn = fh * fw, n = h * w;
    for (i64 q = lo; q < hi; q++) {
        const i64 p = which[q];
        if (p < 0 || p >= n_pairs) return -2;
        const i64 ends[2] = {ia[p], ib[p]};
        for (int e = 0; e < 2; e++) {
            const i64 g = ends[e];
            if (g < 0 || g >= n_goals || !list_ok(thr_ptr, thr, n_thr, g, n) ||
                !list_ok(src_ptr, src, n_src, g, n))
                return -2;
        }
    }
    for (i64 q = lo; q < hi; q++) {
        const i64 p = which[q];
        const i64 a = ia[p], b = ib[p];
        if (src_ptr[a] == src_ptr[a + 1] || src_ptr[b] == src_ptr[b + 1]) {
            out[p] = INFINITY;
            continue;
        }
        double res = INFINITY;
        if (band_level(free_, h, w, fields + a * fn, fields + b * fn, fw, factor,
                       thr + thr_ptr[a], thr_ptr[a + 1] - thr_ptr[a], thr + thr_ptr[b],
                       thr_ptr[b + 1] - thr_ptr[b], src + src_ptr[a], src_ptr[a + 1] - src_ptr[a],
                       targets + b * n, aims[b], step, floors[p], mark, work, work + work_n,
                       work + 2 * work_n, &res) != 0)
            return -1;
        out[p] = res;
    }
    return 0;
}

/* The largest float f with (double)f <= level (NaN when level is NaN): for every float s,
 * s <= band_threshold(level) exactly when (double)s <= level, so the bands compare in float
 * (and vectorise) with the double comparison's answers. */
static float band_threshold(double level) {
    if (level != level) return NAN;
    if (level >= (double)FLT_MAX) return level == INFINITY ? INFINITY : FLT_MAX;
    if (level < -(double)FLT_MAX) return -INFINITY;
    float f = (float)level;
    if ((double)f > level) f = nextafterf(f, -INFINITY);
    return f;
}

/* On x86-64 Linux (glibc's ifunc) an AVX2 build of this loop is picked at load time where
 * the CPU has it: the answers are the same, faster.  Elsewhere, the baseline one. */
#if defined(__GNUC__) && defined(__x86_64__) && defined(__linux__) && defined(__GLIBC__) && \
    defined(__has_attribute)
#if __has_attribute(target_clones)
#define SR_CLONES __attribute__((target_clones("avx2", "default")))
#endif
#endif
#ifndef SR_CLONES
#define SR_CLONES
#endif

SR_CLONES static void draw_band(const float *restrict fa, const float *restrict fb, float t,
                                u8 *restrict o, i64 n) {
    i64 i = 0;
    for (; i + 32 <= n; i += 32) /* (fixed-length blocks, which the compiler vectorises) */
        for (int k = 0; k < 32; k++) o[i + k] = (u8)-(fa[i + k] + fb[i + k] <= t);
    for (; i < n; i++) o[i] = fa[i] + fb[i] <= t ? 255 : 0;
}

/* out[p] (rows x cols bytes) = 255 where fields[ia[p]] + fields[ib[p]] (float32) is at
 * most levels[p], else 0, for lo <= p < hi; fields (G, rows, cols) float32.  -2 (nothing
 * written) when an index is not that of a field. */
SR_EXPORT int sr_draw_bands(const float *fields, i64 g, i64 rows, i64 cols, const i64 *ia,
                            const i64 *ib, const double *levels, u8 *out, i64 lo, i64 hi) {
    const i64 n = rows * cols;
    for (i64 p = lo; p < hi; p++)
        if (ia[p] < 0 || ia[p] >= g || ib[p] < 0 || ib[p] >= g) return -2;
    for (i64 p = lo; p < hi; p++)
        draw_band(fields + ia[p] * n, fields + ib[p] * n, band_threshold(levels[p]), out + p * n,
                  n);
    return 0;
}
