/* The fuzzy lambda of Table 2 with the centroid defuzzification in C
 * (toolkit/tracking/fuzzy.py: FuzzyLambda.__call__ of a centroid engine), for n input pairs.
 * (The weighted average, the paper's, stays in numpy and in the I-Gauss kernel.)
 *
 * The same operations in the same order as the numpy code of FuzzyLambda: the activations
 * (clip, the trapezoids' lines, min over lines, max with 0, the rules' min, max per output
 * term), then the exact centroid of the aggregate (the fixed knots
 * and the cuts' intersections with the triangles' edges, sorted; the aggregate at each knot;
 * the exact area and first moment of the piecewise-linear aggregate). Elementwise results are
 * bit for bit numpy's; the two sums run in order without FMA (-ffp-contract=off), where
 * numpy's dot products may sum otherwise: equal to rounding (tests/tracking/test_fuzzy_kernel.py).
 *
 * cst: slope (2 inputs * 3 lines * 5 terms) | offset (same) | consequent (25, as doubles) |
 *      fallback, nfixed |
 *      inv_s (10) | t_over_s (10) | s_edges (2 * 5) | t_edges (2 * 5) | fixed (nfixed).
 * a, r, out: n doubles each. Returns 0, or 1 if nfixed is out of range.
 */
#include <math.h>

typedef long idx;

#define MAXPTS 128

static int lambda_one(const double *cst, double a, double r, double *out)
{
    const double *slope = cst, *offset = cst + 30, *cons = cst + 60;
    const double fallback = cst[85];
    const idx nfixed = (idx)cst[86];
    if (a != a || r != r) { /* numpy: every activation NaN, so the fallback */
        *out = fallback;
        return 0;
    }
    double x[2] = {a, r}, mu[2][5];
    for (idx i = 0; i < 2; i++) {
        double v = x[i] > 0.0 ? x[i] : 0.0; /* min(max(x, 0), 1) of a number */
        v = v < 1.0 ? v : 1.0;
        for (idx t = 0; t < 5; t++) {
            double lo = v * slope[(i * 3 + 0) * 5 + t] + offset[(i * 3 + 0) * 5 + t];
            for (idx g = 1; g < 3; g++) {
                double l = v * slope[(i * 3 + g) * 5 + t] + offset[(i * 3 + g) * 5 + t];
                lo = lo <= l ? lo : l;
            }
            mu[i][t] = lo >= 0.0 ? lo : 0.0;
        }
    }
    double w[5] = {0.0, 0.0, 0.0, 0.0, 0.0}; /* every activation is >= 0 */
    for (idx i = 0; i < 5; i++)
        for (idx j = 0; j < 5; j++) {
            double v = mu[0][i] <= mu[1][j] ? mu[0][i] : mu[1][j];
            idx c = (idx)cons[i * 5 + j];
            if (v > w[c]) w[c] = v;
        }
    const double *inv_s = cst + 87, *t_over_s = cst + 97, *s_edges = cst + 107;
    const double *t_edges = cst + 117, *fixed = cst + 127;
    if (nfixed < 0 || nfixed + 50 > MAXPTS) return 1;
    double pts[MAXPTS], f[MAXPTS];
    idx np_ = 0;
    for (idx k = 0; k < nfixed; k++) pts[np_++] = fixed[k];
    for (idx c = 0; c < 5; c++)
        for (idx e = 0; e < 10; e++) {
            double v = w[c] * inv_s[e];
            pts[np_++] = v - t_over_s[e];
        }
    for (idx k = 1; k < np_; k++) { /* insertion sort: ~60-100 numbers, no NaN */
        double v = pts[k];
        idx m = k - 1;
        while (m >= 0 && pts[m] > v) {
            pts[m + 1] = pts[m];
            m--;
        }
        pts[m + 1] = v;
    }
    for (idx k = 0; k < np_; k++) {
        const double p = pts[k];
        double best = 0.0;
        for (idx c = 0; c < 5; c++) {
            double up = p * s_edges[c] + t_edges[c];
            double down = p * s_edges[5 + c] + t_edges[5 + c];
            double tri = up <= down ? up : down;
            tri = tri <= w[c] ? tri : w[c];
            if (c == 0 || tri > best) best = tri;
        }
        f[k] = best >= 0.0 ? best : 0.0;
    }
    double area2 = 0.0, moment6 = 0.0;
    for (idx k = 0; k + 1 < np_; k++) {
        const double dx = pts[k + 1] - pts[k];
        const double ysum = f[k + 1] + f[k];
        double mom = (pts[k + 1] + pts[k]) * ysum;
        mom += pts[k + 1] * f[k + 1] + pts[k] * f[k];
        area2 += dx * ysum;
        moment6 += dx * mom;
    }
    *out = area2 > 0.0 ? moment6 / (3.0 * area2) : fallback;
    return 0;
}

int auvoa_fuzzy_centroid(idx n, const double *cst, const double *a, const double *r, double *out)
{
    for (idx q = 0; q < n; q++)
        if (lambda_one(cst, a[q], r[q], out + q)) return 1;
    return 0;
}
