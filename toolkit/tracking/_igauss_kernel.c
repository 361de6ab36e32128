/* The "imm-igauss" bank's adaptation after each update, in C: the fuzzy lambda of Table 2
 * (toolkit/tracking/fuzzy.py: normalise_inputs, FuzzyLambda with the weighted-average
 * defuzzification) and the I-Gauss variance of Eq. (15) (toolkit/tracking/adaptive.py:
 * igauss_unchecked), for every object, mode and axis.
 *
 * The same operations in the same order as numpy's elementwise code; the two sums of the
 * weighted average run in term order without FMA (-ffp-contract=off), where numpy's matmul
 * may sum otherwise: equal to rounding (tests/tracking/test_igauss_kernel.py).
 */
#include <math.h>

typedef long idx;

/* cst: slope (2 inputs * 3 edges * 5 terms) | offset (same) | consequent (25, as doubles) |
 *      levels (5) | fallback, inv_acceleration_scale, innovation_scale, dt2, dt, floor,
 *      vel index x, vel index y, acc index x, acc index y (of the n-vector state).
 * acc_pred (M*R*n: the prior mode means), innov (M*R*2), s (M*R*2*2),
 * post, post1, post2 (M*R*n: the posterior means at k, k-1, k-2; post1/post2 unused unless
 * with_sigma2). out: lambda (M*R*2) | sigma2 (M*R*2). */
int auvoa_igauss_step(idx MR, idx n, int with_sigma2, const double *cst, const double *prior,
                      const double *innov, const double *s, const double *post,
                      const double *post1, const double *post2, double *out)
{
    const double *slope = cst, *offset = cst + 30, *cons = cst + 60, *levels = cst + 85;
    const double *k = cst + 90;
    const double fallback = k[0], inv_as = k[1], is = k[2], dt2 = k[3], dt = k[4];
    const double floor_ = k[5];
    const idx vel[2] = {(idx)k[6], (idx)k[7]}, acc[2] = {(idx)k[8], (idx)k[9]};
    idx consequent[25];
    for (idx t = 0; t < 25; t++) consequent[t] = (idx)cons[t];
    double *lam_out = out, *sig_out = out + MR * 2;
    for (idx q = 0; q < MR; q++) {
        for (idx ax = 0; ax < 2; ax++) {
            const idx e = q * 2 + ax;
            double a = fabs(prior[q * n + acc[ax]]) * inv_as;
            double r = fabs(innov[e]) / (sqrt(s[q * 4 + ax * 3]) * is);
            a = (a <= 1.0 || a != a) ? a : 1.0; /* np.minimum(., 1.0) */
            r = (r <= 1.0 || r != r) ? r : 1.0;
            double x[2] = {a, r}, mu[2][5];
            for (idx i = 0; i < 2; i++) {
                double v = (x[i] >= 0.0 || x[i] != x[i]) ? x[i] : 0.0; /* clip to [0, 1] */
                v = (v <= 1.0 || v != v) ? v : 1.0;
                for (idx t = 0; t < 5; t++) {
                    double lo = v * slope[(i * 3 + 0) * 5 + t] + offset[(i * 3 + 0) * 5 + t];
                    for (idx g = 1; g < 3; g++) {
                        double l = v * slope[(i * 3 + g) * 5 + t] + offset[(i * 3 + g) * 5 + t];
                        lo = (lo <= l || lo != lo) ? lo : l; /* np.minimum */
                    }
                    mu[i][t] = (lo >= 0.0 || lo != lo) ? lo : 0.0; /* np.maximum(., 0) */
                }
            }
            double w[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
            for (idx i = 0; i < 5; i++)
                for (idx j = 0; j < 5; j++) {
                    double v = (mu[0][i] <= mu[1][j] || mu[0][i] != mu[0][i]) ? mu[0][i] : mu[1][j];
                    idx c = consequent[i * 5 + j];
                    if (v > w[c]) w[c] = v;
                }
            double total = 0.0, num = 0.0;
            for (idx c = 0; c < 5; c++) {
                total += w[c];
                num += w[c] * levels[c];
            }
            const double lam = total > 0.0 ? num / total : fallback;
            lam_out[e] = lam;
            if (with_sigma2) {
                const double v0 = post[q * n + vel[ax]], v1 = post1[q * n + vel[ax]];
                const double v2 = post2[q * n + vel[ax]];
                const double a0 = post[q * n + acc[ax]], a1 = post1[q * n + acc[ax]];
                const double jv = (v0 - 2.0 * v1 + v2) / dt2;
                const double ja = (a0 - a1) / dt;
                const double sg = 0.5 * lam * (jv * jv + ja * ja);
                sig_out[e] = (sg >= floor_ || sg != sg) ? sg : floor_;
            }
        }
    }
    return 0;
}
