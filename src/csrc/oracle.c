/* The exact oracle's searches (sandreg.geometry.oracle): the corners a query point sees,
 * Dijkstra over the visibility graph, A* inside an ellipse with successors from clipped
 * sweeps, and the 4-connected components of the free pixels. */
#include "sweep.h"

#define S FIXED_SCALE

/* A binary min-heap of (key, node); equal keys leave in the order of the heap's moves. */
typedef struct {
    double *d;
    i64 *v;
    i64 size, cap;
} Heap;

static bool heap_init(Heap *hp, i64 cap) {
    hp->d = (double *)malloc((size_t)cap * sizeof(double));
    hp->v = (i64 *)malloc((size_t)cap * sizeof(i64));
    hp->size = 0;
    hp->cap = cap;
    return hp->d && hp->v;
}

static void heap_free(Heap *hp) {
    free(hp->d);
    free(hp->v);
}

static bool heap_push(Heap *hp, double d, i64 v) {
    if (hp->size == hp->cap) {
        i64 cap = hp->cap * 2;
        double *nd = (double *)realloc(hp->d, (size_t)cap * sizeof(double));
        if (!nd) return false;
        hp->d = nd;
        i64 *nv = (i64 *)realloc(hp->v, (size_t)cap * sizeof(i64));
        if (!nv) return false;
        hp->v = nv;
        hp->cap = cap;
    }
    i64 pos = hp->size;
    while (pos > 0) {
        i64 par = (pos - 1) / 2;
        if (hp->d[par] <= d) break;
        hp->d[pos] = hp->d[par];
        hp->v[pos] = hp->v[par];
        pos = par;
    }
    hp->d[pos] = d;
    hp->v[pos] = v;
    hp->size += 1;
    return true;
}

static void heap_pop(Heap *hp, double *d, i64 *v) {
    *d = hp->d[0];
    *v = hp->v[0];
    hp->size -= 1;
    i64 size = hp->size;
    double ld = hp->d[size];
    i64 lv = hp->v[size];
    i64 pos = 0;
    while (true) {
        i64 c = 2 * pos + 1;
        if (c >= size) break;
        if (c + 1 < size && hp->d[c + 1] < hp->d[c]) c += 1;
        if (hp->d[c] < ld) {
            hp->d[pos] = hp->d[c];
            hp->v[pos] = hp->v[c];
            pos = c;
        } else {
            break;
        }
    }
    hp->d[pos] = ld;
    hp->v[pos] = lv;
}

/* The corners of cand[0..n) that the fixed-point point pt sees (taut at the corner), in
 * out[0..returned). */
SR_EXPORT i64 sr_query_edges(const u8 *occ, i64 h, i64 w, const i64 *corners, const i64 *quad,
                             const i64 *pt, const i64 *cand, i64 n, i64 *out) {
    Grid g = {occ, h, w};
    i64 m = 0;
    for (i64 k = 0; k < n; k++) {
        i64 j = cand[k];
        i64 dx = pt[0] - corners[2 * j] * S, dy = pt[1] - corners[2 * j + 1] * S;
        if (dx * dy * quad[2 * j] * quad[2 * j + 1] > 0) continue;
        if (sr_segment_free(&g, pt[0], pt[1], corners[2 * j] * S, corners[2 * j + 1] * S))
            out[m++] = j;
    }
    return m;
}

/* Dijkstra from source over the CSR graph (indptr: n + 1); stops once every target is
 * settled.  dist, pred: n each, written.  Returns false when out of memory. */
SR_EXPORT int sr_dijkstra(const i64 *indptr, i64 n, const i64 *indices, const double *weights,
                          i64 source, const i64 *targets, i64 n_targets, double *dist,
                          i64 *pred) {
    u8 *done = (u8 *)calloc((size_t)n + 1, 1);
    u8 *is_target = (u8 *)calloc((size_t)n + 1, 1);
    Heap hp;
    bool ok = done && is_target && heap_init(&hp, 64);
    if (!ok) {
        free(done);
        free(is_target);
        return 0;
    }
    for (i64 k = 0; k < n; k++) {
        dist[k] = INFINITY;
        pred[k] = -1;
    }
    i64 left = 0;
    for (i64 k = 0; k < n_targets; k++) {
        if (!is_target[targets[k]]) {
            is_target[targets[k]] = 1;
            left += 1;
        }
    }
    dist[source] = 0.0;
    ok = heap_push(&hp, 0.0, source);
    while (ok && hp.size > 0 && left > 0) {
        double d;
        i64 v;
        heap_pop(&hp, &d, &v);
        if (done[v]) continue;
        done[v] = 1;
        if (is_target[v]) left -= 1;
        for (i64 e = indptr[v]; e < indptr[v + 1]; e++) {
            i64 u = indices[e];
            double nd = d + weights[e];
            if (nd < dist[u]) {
                dist[u] = nd;
                pred[u] = v;
                if (!heap_push(&hp, nd, u)) {
                    ok = false;
                    break;
                }
            }
        }
    }
    heap_free(&hp);
    free(done);
    free(is_target);
    return ok;
}

/* A* from point a to point b over the corners inside the ellipse ell[0..5).  Successors come
 * from a clipped sweep of the corner being expanded.  *length: inf when b is not reached
 * inside the ellipse, nan when max_expansions ran out first; *path: malloc'd node ids
 * (corners; -1 for a, -2 for b), its size returned; -1 when out of memory. */
SR_EXPORT i64 sr_astar(const u8 *occ, i64 h, i64 w, i32 *const *tabs, const i64 *corners,
                       i64 v, const i64 *quad, const i64 *a_fx, const i64 *b_fx,
                       const double *ell, i64 max_expansions, double *length, i64 **path,
                       i64 *expanded_out) {
    Grid g = {occ, h, w};
    Tables tb;
    sr_tables_from(tabs, &tb);
    const i64 start = v, goal = v + 1;
    const double bx = (double)b_fx[0] / (double)S, by = (double)b_fx[1] / (double)S;
    const double *e0 = ell;
    const i64 zero = 0;
    Clip clip = {ell, &zero, 1};
    double *gs = (double *)malloc((size_t)(v + 2) * sizeof(double));
    i64 *pred = (i64 *)malloc((size_t)(v + 2) * sizeof(i64));
    u8 *closed = (u8 *)calloc((size_t)(v + 2), 1);
    SweepBuf b = {0};
    Heap hp;
    *path = NULL;
    *length = NAN;
    if (!gs || !pred || !closed || !heap_init(&hp, 256)) {
        free(gs);
        free(pred);
        free(closed);
        return -1;
    }
    for (i64 k = 0; k < v + 2; k++) {
        gs[k] = INFINITY;
        pred[k] = -1;
    }
    bool ok = true;
    gs[start] = 0.0;
    ok = heap_push(&hp, hypot((double)a_fx[0] / (double)S - bx, (double)a_fx[1] / (double)S - by),
                   start);
    i64 expanded = 0;
    bool ran_out = false;
    while (ok && hp.size > 0) {
        double key;
        i64 u;
        heap_pop(&hp, &key, &u);
        if (closed[u]) continue;
        closed[u] = 1;
        if (u == goal) break;
        expanded += 1;
        if (expanded > max_expansions) {
            ran_out = true;
            break;
        }
        double gu = gs[u];
        if (u == start) {
            double ux = (double)a_fx[0] / (double)S, uy = (double)a_fx[1] / (double)S;
            if (sr_segment_free(&g, a_fx[0], a_fx[1], b_fx[0], b_fx[1])) {
                double d = hypot(bx - ux, by - uy);
                if (d < gs[goal]) {
                    gs[goal] = d;
                    pred[goal] = start;
                    ok = ok && heap_push(&hp, d, goal);
                }
            }
            for (i64 j = 0; j < v && ok; j++) {
                double cx = (double)corners[2 * j], cy = (double)corners[2 * j + 1];
                if (hypot(cx - e0[0], cy - e0[1]) + hypot(cx - e0[2], cy - e0[3]) > e0[4]) continue;
                i64 dx = a_fx[0] - corners[2 * j] * S, dy = a_fx[1] - corners[2 * j + 1] * S;
                if (dx * dy * quad[2 * j] * quad[2 * j + 1] > 0) continue;
                if (sr_segment_free(&g, a_fx[0], a_fx[1], corners[2 * j] * S,
                                    corners[2 * j + 1] * S)) {
                    double d = hypot(cx - ux, cy - uy);
                    if (d < gs[j]) {
                        gs[j] = d;
                        pred[j] = start;
                        double f = d + hypot(cx - bx, cy - by);
                        ok = heap_push(&hp, f, j);
                    }
                }
            }
            continue;
        }
        double ux = (double)corners[2 * u], uy = (double)corners[2 * u + 1];
        i64 dxb = b_fx[0] - corners[2 * u] * S, dyb = b_fx[1] - corners[2 * u + 1] * S;
        if (dxb * dyb * quad[2 * u] * quad[2 * u + 1] <= 0) {
            if (sr_segment_free(&g, corners[2 * u] * S, corners[2 * u + 1] * S, b_fx[0],
                                b_fx[1])) {
                double d = gu + hypot(bx - ux, by - uy);
                if (d < gs[goal]) {
                    gs[goal] = d;
                    pred[goal] = u;
                    ok = heap_push(&hp, d, goal);
                }
            }
        }
        b.n_out = 0;
        if (!ok || !sr_corner_successors(&g, &tb, corners, quad, u, &clip, &b)) {
            ok = false;
            break;
        }
        for (i64 m = 0; m < b.n_out && ok; m++) {
            i64 wn = b.out[2 * m + 1];
            if (closed[wn]) continue;
            double cx = (double)corners[2 * wn], cy = (double)corners[2 * wn + 1];
            double d = gu + hypot(cx - ux, cy - uy);
            if (d < gs[wn]) {
                gs[wn] = d;
                pred[wn] = u;
                ok = heap_push(&hp, d + hypot(cx - bx, cy - by), wn);
            }
        }
    }
    i64 n_path = 0;
    if (ok && !ran_out) {
        if (!closed[goal]) {
            *length = INFINITY;
        } else {
            for (i64 node = goal;; node = pred[node]) {
                n_path += 1;
                if (node == start) break;
            }
            *path = (i64 *)malloc((size_t)n_path * sizeof(i64));
            if (!*path) {
                ok = false;
            } else {
                i64 k = n_path - 1;
                for (i64 node = goal;; node = pred[node]) {
                    (*path)[k--] = node == start ? -1 : (node == goal ? -2 : node);
                    if (node == start) break;
                }
                *length = gs[goal];
            }
        }
    }
    *expanded_out = expanded;
    heap_free(&hp);
    sweep_buf_free(&b);
    free(gs);
    free(pred);
    free(closed);
    return ok ? n_path : -1;
}

/* 4-connected labels of the free pixels (-1 on obstacles) into label (h, w).  Free space is
 * connected exactly as its pixels are 4-connected (two pixels that touch only at a corner
 * are joined through it only when a third free pixel joins them anyway; else it is a pinch
 * point, which is not free).  Returns false when out of memory. */
SR_EXPORT int sr_free_components(const u8 *occ, i64 h, i64 w, i64 *label) {
    i64 *stack = (i64 *)malloc((size_t)(h * w > 0 ? h * w : 1) * sizeof(i64));
    if (!stack) return 0;
    for (i64 k = 0; k < h * w; k++) label[k] = -1;
    static const int DR[4] = {1, -1, 0, 0}, DC[4] = {0, 0, 1, -1};
    i64 n = 0;
    for (i64 r0 = 0; r0 < h; r0++) {
        for (i64 c0 = 0; c0 < w; c0++) {
            if (occ[r0 * w + c0] || label[r0 * w + c0] >= 0) continue;
            label[r0 * w + c0] = n;
            stack[0] = r0 * w + c0;
            i64 top = 1;
            while (top > 0) {
                top -= 1;
                i64 r = stack[top] / w, c = stack[top] % w;
                for (int q = 0; q < 4; q++) {
                    i64 rr = r + DR[q], cc = c + DC[q];
                    if (0 <= rr && rr < h && 0 <= cc && cc < w && !occ[rr * w + cc] &&
                        label[rr * w + cc] < 0) {
                        label[rr * w + cc] = n;
                        stack[top++] = rr * w + cc;
                    }
                }
            }
            n += 1;
        }
    }
    free(stack);
    return 1;
}
