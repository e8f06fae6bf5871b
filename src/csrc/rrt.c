/* RRT and RRT* tree growth (sandreg.planners.rrt).
 *
 * The tree lives in arrays the caller owns: nodes (cap, 2) doubles, parent / cost /
 * first_child / next_sib (cap,) with children as linked lists of siblings, near and stack
 * (cap,) scratch, meta_i = [n_nodes, goal_parent, first_solution_sample, rewires, done] and
 * meta_f = [first_solution_cost].  scale is the fixed-point scale every node is snapped to.
 */
#include "planning.h"

enum { M_N, M_GOAL_PARENT, M_FIRST_IT, M_REWIRES, M_DONE };

static inline double sq(double x) { return x * x; }

static inline void link_(i64 *parent, i64 *first_child, i64 *next_sib, i64 child, i64 par) {
    parent[child] = par;
    next_sib[child] = first_child[par];
    first_child[par] = child;
}

static inline void unlink_(const i64 *parent, i64 *first_child, i64 *next_sib, i64 child) {
    i64 par = parent[child];
    if (first_child[par] == child) {
        first_child[par] = next_sib[child];
    } else {
        i64 k = first_child[par];
        while (next_sib[k] != child) k = next_sib[k];
        next_sib[k] = next_sib[child];
    }
    next_sib[child] = -1;
}

/* The node nearest to (sx, sy) and its squared distance *bd (INFINITY, node 0 when none is
 * finite): the first node of the least distance, which a scan keeping d < bd finds.  Two
 * interleaved scans (even and odd nodes), merged at the end, give the same node without one
 * long chain of dependent comparisons. */
static inline i64 nearest(const double *nodes, i64 n, double sx, double sy, double *bd) {
    i64 b0 = 0, b1 = 0, j = 0;
    double d0 = INFINITY, d1 = INFINITY;
    for (; j + 1 < n; j += 2) {
        double e0 = sq(nodes[2 * j] - sx) + sq(nodes[2 * j + 1] - sy);
        double e1 = sq(nodes[2 * j + 2] - sx) + sq(nodes[2 * j + 3] - sy);
        if (e0 < d0) {
            b0 = j;
            d0 = e0;
        }
        if (e1 < d1) {
            b1 = j + 1;
            d1 = e1;
        }
    }
    if (j < n) {
        double e0 = sq(nodes[2 * j] - sx) + sq(nodes[2 * j + 1] - sy);
        if (e0 < d0) {
            b0 = j;
            d0 = e0;
        }
    }
    if (d1 < d0 || (d1 == d0 && b1 < b0)) {
        *bd = d1;
        return b1;
    }
    *bd = d0;
    return b0;
}

/* The nodes within squared distance r2 of (nx, ny), in order, into near; their number. */
static inline i64 near_nodes(const double *nodes, i64 n, double nx, double ny, double r2,
                             i64 *near) {
    i64 k = 0, j = 0;
    for (; j + 1 < n; j += 2) { /* two a step: the loop's own work halves */
        double e0 = sq(nodes[2 * j] - nx) + sq(nodes[2 * j + 1] - ny);
        double e1 = sq(nodes[2 * j + 2] - nx) + sq(nodes[2 * j + 3] - ny);
        if (e0 <= r2) near[k++] = j;
        if (e1 <= r2) near[k++] = j + 1;
    }
    if (j < n && sq(nodes[2 * j] - nx) + sq(nodes[2 * j + 1] - ny) <= r2) near[k++] = j;
    return k;
}

/* RRT*: the cheapest collision-free parent among the near nodes, starting from (par, *pc). */
static i64 choose_parent(const Grid *g, const double *nodes, const double *cost, const i64 *near,
                         i64 n_near, double nx, double ny, i64 par, double *pc, i64 scale) {
    double best = *pc;
    for (i64 k = 0; k < n_near; k++) {
        i64 j = near[k];
        if (j == par) continue;
        double c = cost[j] + hypot(nodes[2 * j] - nx, nodes[2 * j + 1] - ny);
        if (c < best - 1e-12 && fx_segment_free(g, nodes[2 * j], nodes[2 * j + 1], nx, ny, scale)) {
            par = j;
            best = c;
        }
    }
    *pc = best;
    return par;
}

/* RRT*: near nodes routed through new where that is cheaper; returns the rewires done. */
static i64 rewire(const Grid *g, const double *nodes, i64 *parent, double *cost, i64 *first_child,
                  i64 *next_sib, const i64 *near, i64 n_near, i64 new_, i64 *stack, i64 scale) {
    i64 done = 0;
    double nx = nodes[2 * new_], ny = nodes[2 * new_ + 1];
    for (i64 k = 0; k < n_near; k++) {
        i64 j = near[k];
        if (j == parent[new_]) continue;
        double c = cost[new_] + hypot(nodes[2 * j] - nx, nodes[2 * j + 1] - ny);
        if (c < cost[j] - 1e-12 && fx_segment_free(g, nx, ny, nodes[2 * j], nodes[2 * j + 1], scale)) {
            unlink_(parent, first_child, next_sib, j);
            link_(parent, first_child, next_sib, j, new_);
            double delta = c - cost[j];
            stack[0] = j;
            i64 top = 1;
            while (top > 0) { /* the whole subtree of j gets cheaper by delta */
                top -= 1;
                i64 u = stack[top];
                cost[u] += delta;
                for (i64 ch = first_child[u]; ch >= 0; ch = next_sib[ch]) stack[top++] = ch;
            }
            done += 1;
        }
    }
    return done;
}

/* Consume samples[i0:i1]; returns the index of the next unused sample. */
static i64 grow(const Grid *g, const double *samples, i64 i0, i64 i1, double *nodes, i64 *parent,
                double *cost, i64 *first_child, i64 *next_sib, i64 *near, i64 *stack,
                i64 *meta_i, double *meta_f, double gx, double gy, double step, double gamma,
                bool star, i64 scale) {
    for (i64 it = i0; it < i1; it++) {
        if (meta_i[M_DONE]) return it;
        double sx = samples[2 * it], sy = samples[2 * it + 1];
        i64 n = meta_i[M_N];
        double bd;
        i64 best = nearest(nodes, n, sx, sy, &bd);
        double d = sqrt(bd);
        if (d == 0.0) continue;
        double qx = nodes[2 * best], qy = nodes[2 * best + 1];
        if (d > step) {
            sx = qx + (sx - qx) * step / d;
            sy = qy + (sy - qy) * step / d;
        }
        double nx = fx_snap(sx, scale), ny = fx_snap(sy, scale); /* exact checks agree */
        if (!fx_segment_free(g, qx, qy, nx, ny, scale)) continue;
        i64 par = best;
        double pc = cost[best] + hypot(nx - qx, ny - qy);
        i64 n_near = 0;
        if (star) {
            double r = gamma * sqrt(log((double)(n + 1)) / (double)(n + 1));
            if (step < r) r = step;
            double r2 = r * r;
            n_near = near_nodes(nodes, n, nx, ny, r2, near);
            par = choose_parent(g, nodes, cost, near, n_near, nx, ny, par, &pc, scale);
        }
        nodes[2 * n] = nx;
        nodes[2 * n + 1] = ny;
        cost[n] = pc;
        first_child[n] = -1;
        link_(parent, first_child, next_sib, n, par);
        meta_i[M_N] = n + 1;
        if (star)
            meta_i[M_REWIRES] +=
                rewire(g, nodes, parent, cost, first_child, next_sib, near, n_near, n, stack, scale);
        double dg = hypot(nx - gx, ny - gy);
        if (dg <= step) {
            i64 gp = meta_i[M_GOAL_PARENT];
            double current = INFINITY;
            if (gp >= 0) current = cost[gp] + hypot(nodes[2 * gp] - gx, nodes[2 * gp + 1] - gy);
            if (pc + dg < current - 1e-12 && fx_segment_free(g, nx, ny, gx, gy, scale)) {
                meta_i[M_GOAL_PARENT] = n;
                if (meta_i[M_FIRST_IT] < 0) {
                    meta_i[M_FIRST_IT] = it + 1;
                    meta_f[0] = pc + dg;
                }
                if (!star) {
                    meta_i[M_DONE] = 1;
                    return it + 1;
                }
            }
        }
    }
    return i1;
}

/* ---- exports ------------------------------------------------------------------------- */

SR_EXPORT i64 sr_rrt_fx(double v, i64 scale) { return fx_round(v, scale); }

SR_EXPORT int sr_rrt_free(const u8 *occ, i64 h, i64 w, double ax, double ay, double bx, double by,
                          i64 scale) {
    Grid g = {occ, h, w};
    return fx_segment_free(&g, ax, ay, bx, by, scale);
}

SR_EXPORT void sr_rrt_link(i64 *parent, i64 *first_child, i64 *next_sib, i64 child, i64 par) {
    link_(parent, first_child, next_sib, child, par);
}

SR_EXPORT void sr_rrt_unlink(const i64 *parent, i64 *first_child, i64 *next_sib, i64 child) {
    unlink_(parent, first_child, next_sib, child);
}

/* Returns the parent; *pc: in, the cost through par; out, the cost through the result. */
SR_EXPORT i64 sr_rrt_choose_parent(const u8 *occ, i64 h, i64 w, const double *nodes,
                                   const double *cost, const i64 *near, i64 n_near, double nx,
                                   double ny, i64 par, double *pc, i64 scale) {
    Grid g = {occ, h, w};
    return choose_parent(&g, nodes, cost, near, n_near, nx, ny, par, pc, scale);
}

SR_EXPORT i64 sr_rrt_rewire(const u8 *occ, i64 h, i64 w, const double *nodes, i64 *parent,
                            double *cost, i64 *first_child, i64 *next_sib, const i64 *near,
                            i64 n_near, i64 new_, i64 *stack, i64 scale) {
    Grid g = {occ, h, w};
    return rewire(&g, nodes, parent, cost, first_child, next_sib, near, n_near, new_, stack, scale);
}

SR_EXPORT i64 sr_rrt_grow(const u8 *occ, i64 h, i64 w, const double *samples, i64 i0, i64 i1,
                          double *nodes, i64 *parent, double *cost, i64 *first_child,
                          i64 *next_sib, i64 *near, i64 *stack, i64 *meta_i, double *meta_f,
                          double gx, double gy, double step, double gamma, int star, i64 scale) {
    Grid g = {occ, h, w};
    return grow(&g, samples, i0, i1, nodes, parent, cost, first_child, next_sib, near, stack,
                meta_i, meta_f, gx, gy, step, gamma, star != 0, scale);
}
