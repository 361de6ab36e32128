/* The IMM of Section 3.2.1 in C: the Eq. (16) horizon and the measurement update.
 *
 * The same formulation as toolkit/tracking/imm.py (its module docstring), object by object:
 * mixing, mode-matched prediction Phi x0 + U a_bar and Phi P0 Phi^T + Q, moment-matched
 * combination; Joseph-form update with the closed-form 2x2 (or 1x1) inverse and the
 * log-domain mode probabilities. Arrays are C-contiguous doubles; sizes are checked by the
 * Python side (toolkit/tracking/_imm_kernel.py), which compiles this file (with N, R and MM
 * defined) through the
 * toolkit's private, signed kernel cache. No contraction into FMA (-ffp-contract=off).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

/* N (state size), R (modes) and MM (measurement size, 1 or 2) are defined by the Python
 * side before this text: one build per (N, R, MM). */

typedef long idx;

/* cst: T (R*R, T[i*R+j] = p_ij) | phi (R*N*N) | u (R*N) | acc_of (N, -1: no drift term).
 * out: xs (M*K*R*N) | mus (M*K*R) | covs (M*K*R*N*N) | mean (M*K*N) | cov (M*K*N*N).
 * Covariances are computed on and above the diagonal and mirrored (exactly symmetric). */
int auvoa_imm_horizon(idx M, idx K, idx q_stride, const double *cst, int drift,
                      const double *x, const double *P, const double *mu, const double *q,
                      double *out)
{
    if (K < 1 || M < 0) return 1;
    const double *T = cst, *phi = T + R * R, *u = phi + R * N * N, *accd = u + R * N;
    idx acc_of[N];
    for (idx a = 0; a < N; a++) acc_of[a] = (idx)accd[a];
    /* Phi's nonzero entries per mode, row by row (the current-statistical Phi is two
     * upper-triangular 3x3 blocks: 12 of 36 entries). */
    idx nz_c[R][N][N], nz_n[R][N];
    double nz_v[R][N][N];
    for (idx j = 0; j < R; j++)
        for (idx a = 0; a < N; a++) {
            idx cnt = 0;
            for (idx c = 0; c < N; c++) {
                double v = phi[(j * N + a) * N + c];
                if (v != 0.0) {
                    nz_c[j][a][cnt] = c;
                    nz_v[j][a][cnt] = v;
                    cnt++;
                }
            }
            nz_n[j][a] = cnt;
        }
    enum { RN = R * N, NN = N * N, RNN = R * N * N };
    double *xs = out, *mus = xs + M * K * RN, *covs = mus + M * K * R;
    double *mean = covs + M * K * RNN, *cov = mean + M * K * N;
    for (idx o = 0; o < M; o++) {
        double *xo = xs + o * K * RN, *mo = mus + o * K * R, *po = covs + o * K * RNN;
        const double *qo = q + o * q_stride;
        memcpy(xo, x + o * RN, sizeof(double) * RN);
        memcpy(mo, mu + o * R, sizeof(double) * R);
        memcpy(po, P + o * RNN, sizeof(double) * RNN);
        for (idx k = 1; k < K; k++) {
            const double *xp = xo + (k - 1) * RN, *pp = po + (k - 1) * RNN, *mp = mo + (k - 1) * R;
            double *xk = xo + k * RN, *pk = po + k * RNN, *mk = mo + k * R;
            double w[R][R];
            for (idx j = 0; j < R; j++) {
                double c = 0.0;
                for (idx i = 0; i < R; i++) c += mp[i] * T[i * R + j];
                mk[j] = c;
                double safe = c > 0.0 ? c : 1.0;
                for (idx i = 0; i < R; i++) w[j][i] = (mp[i] * T[i * R + j]) / safe;
            }
            for (idx j = 0; j < R; j++) {
                double x0[N], p0[N][N], tmp[N][N];
                for (idx a = 0; a < N; a++) {
                    double s = 0.0;
                    for (idx i = 0; i < R; i++) s += w[j][i] * xp[i * N + a];
                    x0[a] = s;
                }
                for (idx a = 0; a < N; a++)
                    for (idx b = 0; b < N; b++) p0[a][b] = 0.0;
                for (idx i = 0; i < R; i++) {
                    double d[N];
                    const double *pi = pp + i * NN, wi = w[j][i];
                    for (idx a = 0; a < N; a++) d[a] = xp[i * N + a] - x0[a];
                    for (idx a = 0; a < N; a++)
                        for (idx b = a; b < N; b++)
                            p0[a][b] += wi * (pi[a * N + b] + d[a] * d[b]);
                }
                for (idx a = 0; a < N; a++)
                    for (idx b = 0; b < a; b++) p0[a][b] = p0[b][a];
                for (idx a = 0; a < N; a++) {
                    double s = 0.0;
                    for (idx t = 0; t < nz_n[j][a]; t++) s += nz_v[j][a][t] * x0[nz_c[j][a][t]];
                    if (drift && acc_of[a] >= 0) s += u[j * N + a] * x0[acc_of[a]];
                    xk[j * N + a] = s;
                }
                for (idx a = 0; a < N; a++) {  /* tmp = Phi P0 */
                    for (idx b = 0; b < N; b++) tmp[a][b] = 0.0;
                    for (idx t = 0; t < nz_n[j][a]; t++) {
                        const double v = nz_v[j][a][t];
                        const double *row = p0[nz_c[j][a][t]];
                        for (idx b = 0; b < N; b++) tmp[a][b] += v * row[b];
                    }
                }
                const double *qj = qo + j * NN;
                double *pkj = pk + j * NN;
                for (idx b = 0; b < N; b++)  /* (Phi P0 Phi^T)[a][b] = sum_c tmp[a][c] Phi[b][c] */
                    for (idx a = 0; a <= b; a++) {
                        double s = 0.0;
                        for (idx t = 0; t < nz_n[j][b]; t++) s += tmp[a][nz_c[j][b][t]] * nz_v[j][b][t];
                        pkj[a * N + b] = s + qj[a * N + b];
                    }
                for (idx a = 0; a < N; a++)  /* the symmetric lower triangle */
                    for (idx b = 0; b < a; b++) pkj[a * N + b] = pkj[b * N + a];
            }
        }
        for (idx k = 0; k < K; k++) {  /* step 5 at every step */
            const double *xk = xo + k * RN, *pk = po + k * RNN, *mk = mo + k * R;
            double *mean_k = mean + (o * K + k) * N, *cov_k = cov + (o * K + k) * NN;
            for (idx a = 0; a < N; a++) {
                double s = 0.0;
                for (idx j = 0; j < R; j++) s += mk[j] * xk[j * N + a];
                mean_k[a] = s;
            }
            for (idx a = 0; a < NN; a++) cov_k[a] = 0.0;
            for (idx j = 0; j < R; j++) {
                double d[N];
                for (idx a = 0; a < N; a++) d[a] = xk[j * N + a] - mean_k[a];
                for (idx a = 0; a < N; a++)
                    for (idx b = a; b < N; b++)
                        cov_k[a * N + b] += mk[j] * (pk[j * NN + a * N + b] + d[a] * d[b]);
            }
            for (idx a = 0; a < N; a++)
                for (idx b = 0; b < a; b++) cov_k[a * N + b] = cov_k[b * N + a];
        }
    }
    return 0;
}

/* Steps 3-4 for M objects and R modes, measurement size MM = 1 or 2.
 * H (MM*N), R (MM*MM per object, r_stride 0: shared), prior x (M*R*N), P (M*R*N*N),
 * c (M*R, the predicted probabilities), z (M*MM).
 * out: x (M*R*N) | P (M*R*N*N) | post (M*R) | innov (M*R*MM) | S (M*R*MM*MM) | loglik (M*R).
 * The Joseph form A P A^T + K R K^T with A = I - K H, computed as
 * A P = P - K (H P), then (A P) A^T = A P - (A P H^T) K^T (the same product, fewer terms). */
int auvoa_imm_update(idx M, idx r_stride, const double *H, const double *Rm, const double *x,
                     const double *P, const double *c, const double *z, double *out)
{
    if (M < 0) return 1;
    enum { RN = R * N, NN = N * N, RNN = R * N * N, M2 = MM * MM };
    double *xo = out, *po = xo + M * RN, *post = po + M * RNN, *inn = post + M * R;
    double *so = inn + M * R * MM, *ll = so + M * R * M2;
    const double log2pi = log(2.0 * 3.14159265358979323846);
    for (idx o = 0; o < M; o++) {
        const double *Ro = Rm + o * r_stride, *zo = z + o * MM;
        double lp[R], top = -INFINITY;
        for (idx j = 0; j < R; j++) {
            const idx oj = o * R + j;
            const double *xj = x + oj * N, *pj = P + oj * NN;
            double *xn = xo + oj * N, *pn = po + oj * NN, *nu = inn + oj * MM, *s = so + oj * M2;
            double hp[MM][N], si[M2], kg[N][MM], ap[N][N], aph[N][MM], kr[N][MM];
            for (idx i = 0; i < MM; i++) {
                double hx = 0.0;
                for (idx b = 0; b < N; b++) hx += H[i * N + b] * xj[b];
                nu[i] = zo[i] - hx;
            }
            for (idx i = 0; i < MM; i++)  /* H P (= (P H^T)^T, P symmetric) */
                for (idx b = 0; b < N; b++) {
                    double t = 0.0;
                    for (idx l = 0; l < N; l++) t += H[i * N + l] * pj[l * N + b];
                    hp[i][b] = t;
                }
            for (idx i = 0; i < MM; i++)  /* S = H P H^T + R */
                for (idx l = 0; l < MM; l++) {
                    double t = 0.0;
                    for (idx b = 0; b < N; b++) t += hp[i][b] * H[l * N + b];
                    s[i * MM + l] = t + Ro[i * MM + l];
                }
            double logdet;
#if MM == 2
            {
                double det = s[0] * s[3] - s[1] * s[2], inv = 1.0 / det;
                si[0] = s[3] * inv;
                si[1] = s[1] * -inv;
                si[2] = s[2] * -inv;
                si[3] = s[0] * inv;
                logdet = log(det);
            }
#else
            si[0] = 1.0 / s[0];
            logdet = log(s[0]);
#endif
            for (idx a = 0; a < N; a++)  /* K = P H^T S^-1 */
                for (idx l = 0; l < MM; l++) {
                    double t = 0.0;
                    for (idx i = 0; i < MM; i++) t += hp[i][a] * si[i * MM + l];
                    kg[a][l] = t;
                }
            for (idx a = 0; a < N; a++) {
                double t = 0.0;
                for (idx i = 0; i < MM; i++) t += kg[a][i] * nu[i];
                xn[a] = xj[a] + t;
            }
            for (idx a = 0; a < N; a++)  /* A P = P - K (H P) */
                for (idx b = 0; b < N; b++) {
                    double t = 0.0;
                    for (idx i = 0; i < MM; i++) t += kg[a][i] * hp[i][b];
                    ap[a][b] = pj[a * N + b] - t;
                }
            for (idx a = 0; a < N; a++)  /* A P H^T, K R */
                for (idx l = 0; l < MM; l++) {
                    double t = 0.0, v = 0.0;
                    for (idx b = 0; b < N; b++) t += ap[a][b] * H[l * N + b];
                    for (idx i = 0; i < MM; i++) v += kg[a][i] * Ro[i * MM + l];
                    aph[a][l] = t;
                    kr[a][l] = v;
                }
            for (idx a = 0; a < N; a++)  /* A P A^T + K R K^T, symmetrised */
                for (idx b = a; b < N; b++) {
                    double t1 = 0.0, t2 = 0.0, u1 = 0.0, u2 = 0.0;
                    for (idx l = 0; l < MM; l++) {
                        t1 += aph[a][l] * kg[b][l];
                        t2 += aph[b][l] * kg[a][l];
                        u1 += kr[a][l] * kg[b][l];
                        u2 += kr[b][l] * kg[a][l];
                    }
                    double v1 = (ap[a][b] - t1) + u1, v2 = (ap[b][a] - t2) + u2;
                    pn[a * N + b] = pn[b * N + a] = (v1 + v2) * 0.5;
                }
            double nis = 0.0;
            for (idx i = 0; i < MM; i++) {
                double t = 0.0;
                for (idx l = 0; l < MM; l++) t += si[i * MM + l] * nu[l];
                nis += nu[i] * t;
            }
            const double lik = -0.5 * (nis + logdet + (double)MM * log2pi);
            ll[oj] = lik;
            lp[j] = (c[oj] > 0.0 ? log(c[oj]) : -INFINITY) + lik;
            if (lp[j] > top) top = lp[j];
        }
        double total = 0.0;
        for (idx j = 0; j < R; j++) {
            lp[j] = exp(lp[j] - top);
            total += lp[j];
        }
        for (idx j = 0; j < R; j++) post[o * R + j] = lp[j] / total;
    }
    return 0;
}
