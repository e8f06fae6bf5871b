/* The octant sweep of the exact oracle (sweep.c), shared with its A* (oracle.c). */
#ifndef SANDREG_SWEEP_H
#define SANDREG_SWEEP_H

#include "native.h"

/* The jump tables of build_tables: the next occupied pixel and the next corner along every
 * grid line, the corner id of every lattice point, a summed-area table of occupied pixels.
 * cid, cdown, cup, cright, cleft, area: (h + 1, w + 1); pdown, pup, pright, pleft: (h, w). */
typedef struct {
    const i32 *cid, *pdown, *pup, *pright, *pleft, *cdown, *cup, *cright, *cleft, *area;
} Tables;

/* Ellipses (rows of 5 doubles: focus a x, y, focus b x, y, bound on the sum of distances)
 * and the ones that clip a sweep (idx[0..n)). */
typedef struct {
    const double *ell;
    const i64 *idx;
    i64 n;
} Clip;

/* Growable scratch of a sweep: a stack of intervals and the pieces of one column (rows of
 * 5 i64), and the output (rows of 2 i64: corner i, corner j). */
typedef struct {
    i64 *stack, *nxt, *out;
    i64 stack_cap, nxt_cap, out_cap, n_out;
} SweepBuf;

void sweep_buf_free(SweepBuf *b);

/* The 10 arrays of build_tables, in order, as a Tables. */
void sr_tables_from(i32 *const *tabs, Tables *tb);

/* Every corner j that corner i sees along a taut edge, in both taut quadrants, clipped to
 * the ellipses of clip when clip->n > 0: appended to b->out as (i, j).  false: no memory. */
bool sr_corner_successors(const Grid *g, const Tables *tb, const i64 *corners, const i64 *quad,
                          i64 i, const Clip *clip, SweepBuf *b);

/* Every corner that the lattice point (ux, uy) sees (taut at the corner), in all directions:
 * appended to b->out as (-1, j), each once.  false: no memory. */
bool sr_lattice_successors(const Grid *g, const Tables *tb, const i64 *corners, const i64 *quad,
                           i64 ux, i64 uy, SweepBuf *b);

#endif
