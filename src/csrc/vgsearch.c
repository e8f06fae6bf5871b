/* Searches of a built visibility graph (sandreg.geometry.oracle): the corners a lattice point
 * sees (an octant sweep from the point), the graph as CSR, and one search kernel that is A*
 * with the Euclidean heuristic for one target or Dijkstra for many, from a query point's
 * visible corners to the targets' visible corners.  A workspace per thread keeps the node
 * arrays between searches; generation stamps stand for clearing them. */
#include "sweep.h"

#define S FIXED_SCALE

typedef uint32_t u32;

/* The corners that the lattice point (x, y) sees (taut at the corner), each once: *out is
 * malloc'd, their count returned; -1 when out of memory. */
SR_EXPORT i64 sr_lattice_corners(const u8 *occ, i64 h, i64 w, i32 *const *tabs,
                                 const i64 *corners, const i64 *quad, i64 x, i64 y,
                                 i64 **out) {
    Grid g = {occ, h, w};
    Tables tb;
    sr_tables_from(tabs, &tb);
    SweepBuf b = {0};
    *out = NULL;
    if (!sr_lattice_successors(&g, &tb, corners, quad, x, y, &b)) {
        sweep_buf_free(&b);
        return -1;
    }
    i64 n = b.n_out;
    i64 *ids = (i64 *)malloc((size_t)(n > 0 ? n : 1) * sizeof(i64));
    if (!ids) {
        sweep_buf_free(&b);
        return -1;
    }
    for (i64 k = 0; k < n; k++) ids[k] = b.out[2 * k + 1];
    sweep_buf_free(&b);
    *out = ids;
    return n;
}

/* The undirected CSR adjacency of v corners from the edges (e, 2) by a counting sort (each
 * corner's neighbours in the order of the edge list); weights are the Euclidean lengths.
 * indptr: v + 1; indices, weights: 2 e.  Returns false when out of memory. */
SR_EXPORT int sr_graph_csr(const i64 *corners, i64 v, const i64 *edges, i64 e, i64 *indptr,
                            i64 *indices, double *weights) {
    for (i64 k = 0; k <= v; k++) indptr[k] = 0;
    for (i64 k = 0; k < e; k++) {
        indptr[edges[2 * k] + 1] += 1;
        indptr[edges[2 * k + 1] + 1] += 1;
    }
    for (i64 k = 0; k < v; k++) indptr[k + 1] += indptr[k];
    i64 *fill = (i64 *)malloc((size_t)(v > 0 ? v : 1) * sizeof(i64));
    if (!fill) return 0;
    for (i64 k = 0; k < v; k++) fill[k] = indptr[k];
    for (i64 k = 0; k < e; k++) {
        i64 a = edges[2 * k], b = edges[2 * k + 1];
        double d = hypot((double)(corners[2 * a] - corners[2 * b]),
                         (double)(corners[2 * a + 1] - corners[2 * b + 1]));
        indices[fill[a]] = b, weights[fill[a]++] = d;
        indices[fill[b]] = a, weights[fill[b]++] = d;
    }
    free(fill);
    return 1;
}

/* A binary min-heap of (key, node). */
typedef struct {
    double *d;
    i64 *v;
    i64 size, cap;
} Heap;

static bool heap_push(Heap *hp, double d, i64 v) {
    if (hp->size == hp->cap) {
        i64 cap = hp->cap ? hp->cap * 2 : 256;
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

/* Node arrays of one thread's searches over a graph of n corners.  A node's g, pred and
 * closed flag count only where its stamp is the current generation. */
typedef struct {
    i64 n;
    double *g;
    i64 *pred;
    u32 *seen, *closed, *tseen;
    i64 *thead;
    u32 gen;
    Heap heap;
    i64 *tnext, *tidx;
    double *tdist;
    i64 tcap;
} Workspace;

SR_EXPORT void sr_ws_free(Workspace *ws) {
    if (!ws) return;
    free(ws->g);
    free(ws->pred);
    free(ws->seen);
    free(ws->closed);
    free(ws->tseen);
    free(ws->thead);
    free(ws->heap.d);
    free(ws->heap.v);
    free(ws->tnext);
    free(ws->tidx);
    free(ws->tdist);
    free(ws);
}

SR_EXPORT Workspace *sr_ws_new(i64 n) {
    Workspace *ws = (Workspace *)calloc(1, sizeof(Workspace));
    if (!ws) return NULL;
    size_t m = (size_t)(n > 0 ? n : 1);
    ws->n = n;
    ws->g = (double *)malloc(m * sizeof(double));
    ws->pred = (i64 *)malloc(m * sizeof(i64));
    ws->seen = (u32 *)calloc(m, sizeof(u32));
    ws->closed = (u32 *)calloc(m, sizeof(u32));
    ws->tseen = (u32 *)calloc(m, sizeof(u32));
    ws->thead = (i64 *)malloc(m * sizeof(i64));
    if (!ws->g || !ws->pred || !ws->seen || !ws->closed || !ws->tseen || !ws->thead) {
        sr_ws_free(ws);
        return NULL;
    }
    return ws;
}

static void ws_next_generation(Workspace *ws) {
    ws->gen += 1;
    if (ws->gen == 0) { /* wrapped: clear the stamps once */
        memset(ws->seen, 0, (size_t)ws->n * sizeof(u32));
        memset(ws->closed, 0, (size_t)ws->n * sizeof(u32));
        memset(ws->tseen, 0, (size_t)ws->n * sizeof(u32));
        ws->gen = 1;
    }
    ws->heap.size = 0;
}

static bool ws_reserve_targets(Workspace *ws, i64 n) {
    if (n <= ws->tcap) return true;
    i64 cap = ws->tcap ? ws->tcap : 256;
    while (cap < n) cap *= 2;
    i64 *a = (i64 *)realloc(ws->tnext, (size_t)cap * sizeof(i64));
    if (!a) return false;
    ws->tnext = a;
    i64 *b = (i64 *)realloc(ws->tidx, (size_t)cap * sizeof(i64));
    if (!b) return false;
    ws->tidx = b;
    double *c = (double *)realloc(ws->tdist, (size_t)cap * sizeof(double));
    if (!c) return false;
    ws->tdist = c;
    ws->tcap = cap;
    return true;
}

/* Shortest paths from a query point to nt target points over the corner graph (CSR).
 *
 * The source sees the corners s_ids[0..ns) at distances s_d; target t sees the corners
 * t_ids[t_ptr[t]..t_ptr[t + 1]) at distances t_d, and direct[t] is the straight distance
 * from the source when the segment between them is free (else inf).  With nt == 1 and
 * goal_xy given, the search is A* with the Euclidean distance to goal_xy (consistent, as the
 * weights are Euclidean); else Dijkstra.  A target is final once the smallest key left is at
 * least its best length; the search stops when every target is, or after max_relax edge
 * relaxations (then *done is false and nothing is final that was not already).
 *
 * lengths[t]: inf when unreachable; last[t]: the corner the path leaves for the target (-1:
 * straight from the source).  *path: malloc'd, for each target its corners from the first
 * to last[t], prefixed by their count.  Returns the relaxations, -1 when out of memory. */
SR_EXPORT i64 sr_graph_search(Workspace *ws, const i64 *indptr, const i64 *indices,
                              const double *weights, const i64 *corners, const i64 *s_ids,
                              const double *s_d, i64 ns, const i64 *t_ptr, const i64 *t_ids,
                              const double *t_d, const double *direct, i64 nt,
                              const double *goal_xy, i64 max_relax, double *lengths,
                              i64 *last, i64 **path, i64 *path_len, int *done) {
    ws_next_generation(ws);
    const u32 gen = ws->gen;
    Heap *hp = &ws->heap;
    const bool astar = nt == 1 && goal_xy != NULL;
    const double gx = astar ? goal_xy[0] : 0.0, gy = astar ? goal_xy[1] : 0.0;
    *path = NULL;
    *path_len = 0;
    *done = 0;
    i64 n_entries = t_ptr[nt];
    if (!ws_reserve_targets(ws, n_entries)) return -1;
    /* corner -> the targets that see it: a linked list per corner */
    for (i64 t = 0; t < nt; t++) {
        lengths[t] = direct[t];
        last[t] = -1;
        for (i64 k = t_ptr[t]; k < t_ptr[t + 1]; k++) {
            i64 c = t_ids[k];
            if (ws->tseen[c] != gen) {
                ws->tseen[c] = gen;
                ws->thead[c] = -1;
            }
            ws->tidx[k] = t;
            ws->tdist[k] = t_d[k];
            ws->tnext[k] = ws->thead[c];
            ws->thead[c] = k;
        }
    }
#define H(c) \
    (astar ? hypot((double)corners[2 * (c)] - gx, (double)corners[2 * (c) + 1] - gy) : 0.0)
    for (i64 k = 0; k < ns; k++) {
        i64 c = s_ids[k];
        if (ws->seen[c] == gen && ws->g[c] <= s_d[k]) continue;
        ws->seen[c] = gen;
        ws->g[c] = s_d[k];
        ws->pred[c] = -1;
        if (!heap_push(hp, s_d[k] + H(c), c)) return -1;
    }
    i64 relax = 0;
    /* once the smallest key left reaches every target's best length, all are final */
    while (hp->size > 0) {
        double key;
        i64 u;
        bool all_final = true;
        key = hp->d[0];
        for (i64 t = 0; t < nt && all_final; t++)
            if (!(lengths[t] <= key)) all_final = false;
        if (all_final) break;
        if (relax > max_relax) return relax; /* *done stays 0 */
        heap_pop(hp, &key, &u);
        if (ws->closed[u] == gen) continue;
        ws->closed[u] = gen;
        double gu = ws->g[u];
        if (ws->tseen[u] == gen) {
            for (i64 k = ws->thead[u]; k >= 0; k = ws->tnext[k]) {
                i64 t = ws->tidx[k];
                double d = gu + ws->tdist[k];
                if (d < lengths[t]) {
                    lengths[t] = d;
                    last[t] = u;
                }
            }
        }
        for (i64 e = indptr[u]; e < indptr[u + 1]; e++) {
            i64 wn = indices[e];
            double d = gu + weights[e];
            relax += 1;
            if (ws->seen[wn] == gen && d >= ws->g[wn]) continue;
            if (ws->closed[wn] == gen) continue;
            ws->seen[wn] = gen;
            ws->g[wn] = d;
            ws->pred[wn] = u;
            if (!heap_push(hp, d + H(wn), wn)) return -1;
        }
    }
#undef H
    *done = 1;
    /* paths: for each target its corners from the first to last[t] */
    i64 total = 0;
    for (i64 t = 0; t < nt; t++) {
        total += 1;
        if (lengths[t] < INFINITY)
            for (i64 c = last[t]; c >= 0; c = ws->pred[c]) total += 1;
    }
    i64 *out = (i64 *)malloc((size_t)(total > 0 ? total : 1) * sizeof(i64));
    if (!out) return -1;
    i64 pos = 0;
    for (i64 t = 0; t < nt; t++) {
        i64 cnt = 0;
        if (lengths[t] < INFINITY)
            for (i64 c = last[t]; c >= 0; c = ws->pred[c]) cnt += 1;
        out[pos] = cnt;
        i64 k = pos + cnt;
        if (lengths[t] < INFINITY)
            for (i64 c = last[t]; c >= 0; c = ws->pred[c]) out[k--] = c;
        pos += cnt + 1;
    }
    *path = out;
    *path_len = total;
    return relax;
}
