/* Space-filling forest growth (sandreg.planners.sff).
 *
 * The forest lives in arrays the caller owns: nodes (cap, 2) doubles, tree / parent / fails /
 * open_list (cap,) and cost (cap,) doubles, meta = [n_nodes, n_open, reopenings], and the
 * goal graph edge_cost (m, m) doubles with edge_a / edge_b (m, m), the node pair of each
 * recorded edge.  rand is (n_rand, 2) in [0, 1).
 */
#include "planning.h"

#define SR_PI 3.141592653589793 /* math.pi */

static inline double sq(double x) { return x * x; }

/* Whether a node other than u lies within squared distance sp2 of (cx, cy). */
static inline bool crowded(const double *nodes, i64 n, i64 u, double cx, double cy, double sp2) {
    i64 j = 0;
    for (; j + 1 < n; j += 2) { /* two a step: the loop's own work halves */
        double e0 = sq(nodes[2 * j] - cx) + sq(nodes[2 * j + 1] - cy);
        double e1 = sq(nodes[2 * j + 2] - cx) + sq(nodes[2 * j + 3] - cy);
        if ((e0 < sp2 && j != u) || (e1 < sp2 && j + 1 != u)) return true;
    }
    return j < n && j != u && sq(nodes[2 * j] - cx) + sq(nodes[2 * j + 1] - cy) < sp2;
}

/* Returns the samples used (all of them; a forest without nodes does not grow). */
static i64 sff_grow(const Grid *g, const double *rand_, i64 n_rand, double *nodes, i64 *tree,
                    i64 *parent, double *cost, i64 *fails, i64 *open_list, i64 *meta,
                    double *edge_cost, i64 *edge_a, i64 *edge_b, i64 m, double step,
                    double spacing, double connect, i64 max_failures, i64 scale) {
    double sp2 = spacing * spacing, cn2 = connect * connect;
    if (meta[0] <= 0) return n_rand; /* no node to grow from */
    for (i64 it = 0; it < n_rand; it++) {
        i64 n = meta[0], n_open = meta[1];
        if (n_open == 0) { /* every node closed: reopen the whole frontier */
            for (i64 j = 0; j < n; j++) {
                open_list[j] = j;
                fails[j] = 0;
            }
            n_open = n;
            meta[1] = n;
            meta[2] += 1;
        }
        i64 k = imin((i64)(rand_[2 * it] * (double)n_open), n_open - 1);
        i64 u = open_list[k];
        double ang = rand_[2 * it + 1] * 2.0 * SR_PI;
        double ux = nodes[2 * u], uy = nodes[2 * u + 1];
        double cx = fx_snap(ux + step * cos(ang), scale);
        double cy = fx_snap(uy + step * sin(ang), scale);
        bool ok = 0.0 <= cx && cx < (double)g->w && 0.0 <= cy && cy < (double)g->h;
        if (ok) ok = !crowded(nodes, n, u, cx, cy, sp2);
        if (ok) ok = fx_segment_free(g, ux, uy, cx, cy, scale);
        if (!ok) {
            fails[u] += 1;
            if (fails[u] >= max_failures) { /* close u: swap-remove from the frontier */
                open_list[k] = open_list[n_open - 1];
                meta[1] = n_open - 1;
            }
            continue;
        }
        nodes[2 * n] = cx;
        nodes[2 * n + 1] = cy;
        tree[n] = tree[u];
        parent[n] = u;
        cost[n] = cost[u] + hypot(cx - ux, cy - uy);
        open_list[n_open] = n;
        meta[0] = n + 1;
        meta[1] = n_open + 1;
        i64 ta = tree[n];
        for (i64 j = 0; j < n; j++) {
            i64 tb = tree[j];
            if (tb == ta) continue;
            double d2 = sq(nodes[2 * j] - cx) + sq(nodes[2 * j + 1] - cy);
            if (d2 > cn2) continue;
            double c = cost[n] + sqrt(d2) + cost[j];
            i64 ab = ta * m + tb, ba = tb * m + ta;
            if (c < edge_cost[ab] &&
                fx_segment_free(g, cx, cy, nodes[2 * j], nodes[2 * j + 1], scale)) {
                edge_cost[ab] = edge_cost[ba] = c;
                edge_a[ab] = n;
                edge_b[ab] = j;
                edge_a[ba] = j;
                edge_b[ba] = n;
            }
        }
    }
    return n_rand;
}

SR_EXPORT i64 sr_sff_grow(const u8 *occ, i64 h, i64 w, const double *rand_, i64 n_rand,
                          double *nodes, i64 *tree, i64 *parent, double *cost, i64 *fails,
                          i64 *open_list, i64 *meta, double *edge_cost, i64 *edge_a, i64 *edge_b,
                          i64 m, double step, double spacing, double connect, i64 max_failures,
                          i64 scale) {
    Grid g = {occ, h, w};
    return sff_grow(&g, rand_, n_rand, nodes, tree, parent, cost, fails, open_list, meta,
                    edge_cost, edge_a, edge_b, m, step, spacing, connect, max_failures, scale);
}
