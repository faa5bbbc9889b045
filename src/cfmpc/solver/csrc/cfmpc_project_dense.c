/* Dense kernels of the projection (cfmpc_project_internal.h) on an m x m column-major lower
 * triangle (leading dimension m): gathering a component, the shifted Cholesky test,
 * Householder tridiagonalization B = Q T Q^T and the product with Q. */
#include "cfmpc_project.h"
#include "cfmpc_project_internal.h"

#include <math.h>

void gather_lower(int m, const int *idx, const double *A, int lda, double *B)
{
    for (int b = 0; b < m; b++) {
        const double *col = A + (size_t)idx[b] * lda;
        double *out = B + (size_t)b * m;
        for (int a = b; a < m; a++) out[a] = col[idx[a]];
    }
}

/* Cholesky factorization of B - shift I in place (left-looking). Returns 1 if every
 * pivot is positive, i.e. B - shift I is positive definite up to round-off. */
int cholesky_shifted(int m, double *restrict B, double shift)
{
    for (int j = 0; j < m; j++) {
        double *restrict cj = B + (size_t)j * m;
        cj[j] -= shift;
        int k = 0;
        for (; k + 4 <= j; k += 4) { /* four previous columns per sweep over cj */
            const double *restrict c0 = B + (size_t)k * m, *restrict c1 = c0 + m;
            const double *restrict c2 = c1 + m, *restrict c3 = c2 + m;
            const double l0 = c0[j], l1 = c1[j], l2 = c2[j], l3 = c3[j];
            for (int i = j; i < m; i++)
                cj[i] -= (l0 * c0[i] + l1 * c1[i]) + (l2 * c2[i] + l3 * c3[i]);
        }
        for (; k < j; k++) {
            const double *restrict ck = B + (size_t)k * m;
            const double ljk = ck[j];
            for (int i = j; i < m; i++) cj[i] -= ljk * ck[i];
        }
        const double pivot = cj[j];
        if (!(pivot > 0.0)) return 0;
        const double r = sqrt(pivot), inv = 1.0 / r;
        cj[j] = r;
        for (int i = j + 1; i < m; i++) cj[i] *= inv;
    }
    return 1;
}

/* Householder reflector H = I - tau v v^T, v[0] = 1, with H x = beta e_1 (x of length
 * len >= 2). v[1:] overwrites x[1:], x[0] is set to 1. Returns tau, stores beta. */
static double make_reflector(int len, double *x, double *beta_out)
{
    double alpha = x[0], sigma = 0.0;
    SIMD_SUM(sigma)
    for (int t = 1; t < len; t++) sigma += x[t] * x[t];
    double s2 = alpha * alpha + sigma;
    double scale = 1.0;
    if (!(s2 > 1e-290 && s2 < 1e290)) {
        /* Rare: entries near under- or overflow; redo the norms on a scaled copy. */
        double mx = 0.0;
        for (int t = 0; t < len; t++) mx = MAX(mx, fabs(x[t]));
        if (mx == 0.0) {
            *beta_out = 0.0;
            x[0] = 1.0;
            return 0.0;
        }
        scale = mx;
        double inv = 1.0 / mx;
        alpha *= inv;
        sigma = 0.0;
        for (int t = 1; t < len; t++) {
            double y = x[t] * inv;
            sigma += y * y;
        }
        s2 = alpha * alpha + sigma;
    }
    if (sigma == 0.0) {
        /* Already a multiple of e_1 (entries below are zero or negligible). */
        *beta_out = x[0];
        for (int t = 1; t < len; t++) x[t] = 0.0;
        x[0] = 1.0;
        return 0.0;
    }
    const double norm = sqrt(s2);
    const double beta = alpha >= 0.0 ? -norm : norm; /* in scaled units */
    const double tau = (beta - alpha) / beta;
    const double f = 1.0 / ((alpha - beta) * scale);
    for (int t = 1; t < len; t++) x[t] *= f;
    x[0] = 1.0;
    *beta_out = beta * scale;
    return tau;
}

/* p = A v for the len x len symmetric matrix whose lower triangle is A (leading dim. lda). */
static void symv_lower(int len, const double *restrict A, int lda, const double *restrict v,
                       double *restrict p)
{
    for (int r = 0; r < len; r++) p[r] = 0.0;
    for (int c = 0; c < len; c++) {
        const double *restrict col = A + (size_t)c * lda;
        const double vc = v[c];
        double acc = 0.0;
        SIMD_SUM(acc)
        for (int r = c + 1; r < len; r++) {
            p[r] += col[r] * vc;
            acc += col[r] * v[r];
        }
        p[c] += col[c] * vc + acc;
    }
}

/* Reduces the lower triangle of B (m x m) to tridiagonal T = Q^T B Q: diagonal d,
 * off-diagonal e (e[i] couples i and i+1), reflectors stored below the subdiagonal with
 * their unit first entry explicit: v_i = B[i+1:, i], H_i = I - tau[i] v_i v_i^T,
 * Q = H_0 H_1 ... H_{m-3}. p and pn are scratch of length m.
 * Step i's rank-2 update of the trailing matrix and step i+1's product of it with the next
 * reflector are done in one pass over the trailing matrix. */
void tridiagonalize(int m, double *restrict B, double *restrict d, double *restrict e,
                           double *restrict tau, double *p, double *pn)
{
    if (m > 2) {
        double beta;
        d[0] = B[0];
        tau[0] = make_reflector(m - 1, B + 1, &beta);
        e[0] = beta;
        if (tau[0] != 0.0) symv_lower(m - 1, B + m + 1, m, B + 1, p);
    }
    for (int i = 0; i + 2 < m; i++) {
        const int len = m - i - 1;
        const double *restrict v = B + (size_t)i * m + i + 1;
        double *restrict A22 = B + (size_t)(i + 1) * m + (i + 1);
        const double t = tau[i];
        const int more = i + 3 < m; /* another reflector follows (from A22's column 0) */
        if (t == 0.0) {
            if (more) {
                double beta;
                tau[i + 1] = make_reflector(len - 1, A22 + 1, &beta);
                e[i + 1] = beta;
                if (tau[i + 1] != 0.0) symv_lower(len - 1, A22 + m + 1, m, A22 + 1, p);
            }
            continue;
        }
        /* w = t p - (t^2 / 2)(p.v) v, kept in p */
        double pv = 0.0;
        SIMD_SUM(pv)
        for (int r = 0; r < len; r++) {
            p[r] *= t;
            pv += p[r] * v[r];
        }
        const double k = -0.5 * t * pv;
        for (int r = 0; r < len; r++) p[r] += k * v[r];
        const double *restrict w = p;
        /* column 0 of A22, then the next reflector from it */
        {
            const double v0 = v[0], w0 = w[0];
            for (int r = 0; r < len; r++) A22[r] -= v[r] * w0 + w[r] * v0;
        }
        double tn = 0.0;
        if (more) {
            double beta;
            tn = make_reflector(len - 1, A22 + 1, &beta);
            e[i + 1] = beta;
            tau[i + 1] = tn;
        }
        if (tn != 0.0) {
            /* columns 1.. of A22: rank-2 update, and pn = A22(1:, 1:) vn on the fly */
            const double *restrict vs = A22; /* vs[r] = vn[r - 1] */
            double *restrict ps = pn - 1;    /* ps[r] = pn[r - 1] */
            for (int r = 1; r < len; r++) ps[r] = 0.0;
            int c = 1;
            for (; c + 1 < len; c += 2) { /* two columns per sweep: shared loads of v, w, vn */
                double *restrict ca = A22 + (size_t)c * m, *restrict cb = ca + m;
                const double va = v[c], wa = w[c], vna = vs[c];
                const double vb = v[c + 1], wb = w[c + 1], vnb = vs[c + 1];
                const double da = ca[c] - (v[c] * wa + w[c] * va);
                ca[c] = da;
                const double oa = ca[c + 1] - (v[c + 1] * wa + w[c + 1] * va);
                ca[c + 1] = oa;
                const double db = cb[c + 1] - (v[c + 1] * wb + w[c + 1] * vb);
                cb[c + 1] = db;
                ps[c + 1] += oa * vna;
                double acca = da * vna + oa * vs[c + 1], accb = db * vnb;
                SIMD_SUM2(acca, accb)
                for (int r = c + 2; r < len; r++) {
                    const double vr = v[r], wr = w[r], vsr = vs[r];
                    const double xa = ca[r] - (vr * wa + wr * va);
                    const double xb = cb[r] - (vr * wb + wr * vb);
                    ca[r] = xa;
                    cb[r] = xb;
                    ps[r] += xa * vna + xb * vnb;
                    acca += xa * vsr;
                    accb += xb * vsr;
                }
                ps[c] += acca;
                ps[c + 1] += accb;
            }
            for (; c < len; c++) {
                double *restrict col = A22 + (size_t)c * m;
                const double vc = v[c], wc = w[c], vnc = vs[c];
                const double diag = col[c] - (v[c] * wc + w[c] * vc);
                col[c] = diag;
                double acc = diag * vnc;
                SIMD_SUM(acc)
                for (int r = c + 1; r < len; r++) {
                    const double val = col[r] - (v[r] * wc + w[r] * vc);
                    col[r] = val;
                    ps[r] += val * vnc;
                    acc += val * vs[r];
                }
                ps[c] += acc;
            }
            double *tmp = p; /* the next step's product is in pn */
            p = pn;
            pn = tmp;
        } else {
            for (int c = 1; c < len; c++) {
                double *restrict col = A22 + (size_t)c * m;
                const double vc = v[c], wc = w[c];
                for (int r = c; r < len; r++) col[r] -= v[r] * wc + w[r] * vc;
            }
        }
    }
    for (int i = 0; i + 2 < m; i++) d[i] = B[(size_t)i * (m + 1)];
    if (m >= 2) {
        d[m - 2] = B[(size_t)(m - 2) * (m + 1)];
        e[m - 2] = B[(size_t)(m - 2) * m + (m - 1)];
        tau[m - 2] = 0.0;
    }
    d[m - 1] = B[(size_t)(m - 1) * (m + 1)];
    e[m - 1] = 0.0;
    tau[m - 1] = 0.0;
}

/* Z (m x k, leading dimension m) <- Q Z with the reflectors left by tridiagonalize. */
void apply_q(int m, const double *B, const double *tau, int k, double *Z)
{
    for (int i = m - 3; i >= 0; i--) {
        const double t = tau[i];
        if (t == 0.0) continue;
        const int len = m - i - 1;
        const double *v = B + (size_t)i * m + i + 1;
        for (int j = 0; j < k; j++) {
            double *z = Z + (size_t)j * m + i + 1;
            double s = 0.0;
            SIMD_SUM(s)
            for (int r = 0; r < len; r++) s += v[r] * z[r];
            s *= t;
            for (int r = 0; r < len; r++) z[r] -= s * v[r];
        }
    }
}
