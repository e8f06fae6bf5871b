/* The geodesic distance field's pixel pass (sandreg.geometry.fields.geodesic_field; Python
 * side: sandreg/geometry/_fieldjit.py): each free pixel centre's least distance through a
 * source that sees it, with exact (fixed-point) sight tests. */
#include "native.h"

/* Rows r0:r1 of out and winner (h x w); src_fx (n, 2) fixed-point sources sorted by src_d;
 * upper (h x w) an upper bound on each pixel's value.  0, or -1 when memory ran out. */
SR_EXPORT int sr_field_from_sources(const u8 *occ, i64 h, i64 w, const i64 *src_fx,
                                    const double *src_d, i64 n, const double *upper,
                                    double *out, i64 *winner, i64 r0, i64 r1) {
    const Grid grid = {occ, h, w};
    const i64 S = FIXED_SCALE;
    double *sx = (double *)malloc((size_t)(n > 0 ? 2 * n : 1) * sizeof(double));
    if (!sx) return -1;
    double *sy = sx + n;
    for (i64 k = 0; k < n; k++) {
        sx[k] = (double)src_fx[2 * k] / (double)S;
        sy[k] = (double)src_fx[2 * k + 1] / (double)S;
    }
    i64 hints[4];
    for (i64 r = r0; r < r1; r++) {
        double *orow = out + r * w;
        i64 *wrow = winner + r * w;
        const i64 *wprev = winner + (r - 1) * w; /* read only when r > r0 */
        for (i64 c = 0; c < w; c++) {
            orow[c] = INFINITY;
            wrow[c] = -1;
            const double up = upper[r * w + c];
            if (occ[r * w + c] || !isfinite(up)) continue;
            const double x = (double)c + 0.5, y = (double)r + 0.5;
            const i64 xf = c * S + S / 2, yf = r * S + S / 2;
            double best = up * (1.0 + 1e-12) + 1e-9;
            double found = INFINITY;
            i64 won = -1;
            hints[0] = c > 0 ? wrow[c - 1] : -1;
            hints[1] = r > r0 ? wprev[c] : -1;
            hints[2] = r > r0 && c > 0 ? wprev[c - 1] : -1;
            hints[3] = r > r0 && c + 1 < w ? wprev[c + 1] : -1;
            for (int j = 0; j < 4; j++) {
                const i64 k = hints[j];
                if (k < 0) continue;
                const double val = src_d[k] + hypot(x - sx[k], y - sy[k]);
                if (val < best && sr_segment_free(&grid, src_fx[2 * k], src_fx[2 * k + 1], xf, yf)) {
                    best = val;
                    found = val;
                    won = k;
                }
            }
            for (i64 k = 0; k < n; k++) {
                const double d = src_d[k];
                if (d >= best) break;
                const double val = d + hypot(x - sx[k], y - sy[k]);
                if (val < best && sr_segment_free(&grid, src_fx[2 * k], src_fx[2 * k + 1], xf, yf)) {
                    best = val;
                    found = val;
                    won = k;
                }
            }
            orow[c] = found;
            wrow[c] = won;
        }
    }
    free(sx);
    return 0;
}
