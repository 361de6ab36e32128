/* Algorithm 1's arithmetic after the AUV prediction, in C (toolkit/collision/scd.py detect):
 * the risk radii of Eq. (17) ("trace" and "sqrt"; "literal" radii come computed), the risk
 * test, the detection zones of Eq. (18), the line geometry and the Eq. (19) repulsion.
 *
 * Elementwise, in numpy's order of operations, without contraction into FMA
 * (-ffp-contract=off): bit for bit the numbers of the numpy path
 * (tests/collision/test_scd_kernel.py holds them equal, not close). The cosine and sine of the
 * line heading come from Python (math.cos, math.sin), so no libm difference enters.
 */
#include <math.h>
#include <stdint.h>

typedef long idx;

/* variant: 0 trace, 1 sqrt, 2 radii given (in `radii` on entry).
 * flt: sqrt_scale, hx, hy, sx, sy, p0x, p0y, tol, neg_tol, tie, d_min.
 * auv: (K, 2); pos: (M, K, 2); cov: (M, K, 2, 2); r_safe: (M).
 * Outputs: radii (M, K), risk (M, n) bytes, flagged (M) bytes, first (M) int64,
 * zc (M, n, 2), zr (M, n), dist (M, n), side (M, n), unit (M, n, 2), mag (M, n), rep (M, 2). */
int auvoa_scd_detect(idx M, idx K, int variant, int zone_first, int rep_zone, const double *flt,
                     const double *auv, const double *pos, const double *cov,
                     const double *r_safe, double *radii, uint8_t *risk, uint8_t *flagged,
                     int64_t *first, double *zc, double *zr, double *dist, double *side,
                     double *unit, double *mag, double *rep)
{
    if (K < 2 || M < 0) return 1;
    const idx n = K - 1;
    const double sqrt_scale = flt[0], hx = flt[1], hy = flt[2], sx = flt[3], sy = flt[4];
    const double p0x = flt[5], p0y = flt[6], tol = flt[7], neg_tol = flt[8], tie = flt[9];
    const double d_min = flt[10];
    for (idx o = 0; o < M; o++) {
        const double *po = pos + o * K * 2;
        double *ro = radii + o * K;
        if (variant != 2) {
            for (idx k = 0; k < K; k++) {
                const double *c = cov + (o * K + k) * 4;
                double tr = c[0] + c[3];
                if (variant == 0) {
                    ro[k] = r_safe[o] + tr;
                } else {
                    double t = (tr >= 0.0 || tr != tr) ? tr : 0.0; /* np.maximum(tr, 0) */
                    ro[k] = r_safe[o] + sqrt_scale * sqrt(t);
                }
            }
        }
        int64_t fst = 0;
        for (idx j = 0; j < n; j++) { /* step j + 1 */
            double gx = auv[(j + 1) * 2] - po[(j + 1) * 2];
            double gy = auv[(j + 1) * 2 + 1] - po[(j + 1) * 2 + 1];
            int hit = sqrt(gx * gx + gy * gy) <= ro[j + 1];
            risk[o * n + j] = (uint8_t)hit;
            if (hit && !fst) fst = j + 1;
        }
        flagged[o] = (uint8_t)(fst != 0);
        first[o] = fst;
        double rx = 0.0, ry = 0.0;
        for (idx j = 0; j < n; j++) {
            const idx oj = o * n + j;
            const double ax = po[j * 2], ay = po[j * 2 + 1];
            const double bx = po[(j + 1) * 2], by = po[(j + 1) * 2 + 1];
            const double ra = ro[j], rb = ro[j + 1];
            const double dx = bx - ax, dy = by - ay;
            const double d = sqrt(dx * dx + dy * dy);
            const double d_ra = d + ra, d_rb = d + rb;
            const double safe = d > 0.0 ? d : 1.0;
            const double shift = 0.5 * (d_rb - ra) / safe;
            double cx = ax + shift * dx, cy = ay + shift * dy, rad = 0.5 * (d_ra + rb);
            if (d_rb <= ra) { /* b inside a: the larger circle, a */
                cx = ax;
                cy = ay;
                rad = ra;
            }
            if (d_ra <= rb) { /* a inside b (wins when both: equal circles) */
                cx = bx;
                cy = by;
                rad = rb;
            }
            zc[oj * 2] = cx;
            zc[oj * 2 + 1] = cy;
            zr[oj] = rad;
            const double cross = hx * (cy - p0y) - hy * (cx - p0x);
            const double dd = fabs(cross);
            dist[oj] = dd;
            const double sd = cross > tol ? 1.0 : (cross < neg_tol ? -1.0 : tie);
            side[oj] = sd;
            const double ux = sd * sx, uy = sd * sy;
            unit[oj * 2] = ux;
            unit[oj * 2 + 1] = uy;
            const double rr = rep_zone ? rad : ro[j + 1];
            const double de = (dd >= d_min || dd != dd) ? dd : d_min; /* np.maximum(d, d_min) */
            double v = 1.0 / de - 1.0 / rr;
            v = (v >= 0.0 || v != v) ? v : 0.0;
            const double mg = v / (de * de);
            mag[oj] = mg;
            const double use = zone_first ? (fst == j + 1 ? 1.0 : 0.0) : (double)risk[oj];
            const double w = mg * use;
            rx += w * ux; /* numpy's sum over the steps: from 0.0, in step order */
            ry += w * uy;
        }
        rep[o * 2] = rx;
        rep[o * 2 + 1] = ry;
    }
    return 0;
}
