/* One connected component of size m >= 2 of a projection's input
 * (cfmpc_project_internal.h): the Cholesky test of B - eps I, the scaled tridiagonal form,
 * the number of eigenvalues below eps, the wanted eigenpairs per unreduced block and the
 * update columns of the projection. */
#include "cfmpc_project.h"
#include "cfmpc_project_internal.h"

#include <math.h>
#include <string.h>

/* Decides whether the component idx[0..m) needs an update and, if so, computes its columns
 * Ucols (m x kv, leading dimension m): the projection is B + Ucols Ucols^T (MODE_LIFT) or
 * eps I + Ucols Ucols^T (MODE_COMPLEMENT). Returns the number of lifted eigenvalues (0: B
 * stays) or a negative code. */
int project_component(int m, const int *idx, const double *A, int lda, double eps,
                             int max_sweeps, double *Ucols, int *kv_out, int *mode_out,
                             work_t *w)
{
    double *B = w->W;
    *kv_out = 0;
    *mode_out = MODE_LIFT;
    gather_lower(m, idx, A, lda, B);
    int diag_ok = 1;
    for (int a = 0; a < m; a++) {
        if (!(B[(size_t)a * m + a] >= eps)) {
            diag_ok = 0;
            break;
        }
    }
    if (diag_ok) {
        if (cholesky_shifted(m, B, eps)) return 0;
        gather_lower(m, idx, A, lda, B);
    }

    double *d = w->d, *e = w->e;
    tridiagonalize(m, B, d, e, w->tau, w->p, w->x);

    /* Scale T by a power of two to ||T||_1 in [0.5, 1): exact, keeps squares in range. */
    double tnorm = 0.0;
    for (int i = 0; i < m; i++) {
        const double row = fabs(d[i]) + (i > 0 ? fabs(e[i - 1]) : 0.0) + fabs(e[i]);
        tnorm = MAX(tnorm, row);
    }
    int ex = 0;
    if (tnorm > 0.0) frexp(tnorm, &ex);
    const double f = ldexp(1.0, -ex), inv_f = ldexp(1.0, ex);
    for (int i = 0; i < m; i++) {
        d[i] *= f;
        e[i] *= f;
    }
    const double eps_s = eps * f;
    const double tol = ULP * tnorm * f;
    for (int i = 0; i + 1 < m; i++) {
        if (fabs(e[i]) <= tol) e[i] = 0.0; /* split into unreduced blocks */
    }
    e[m - 1] = 0.0;

    /* k = number of eigenvalues below eps, from Sturm counts on every unreduced block. */
    double *e2 = w->e2;
    for (int i = 0; i < m; i++) e2[i] = e[i] * e[i];
    int k = 0;
    for (int lo = 0; lo < m;) {
        int hi = lo;
        while (e[hi] != 0.0) hi++;
        k += count_below(hi - lo + 1, d + lo, e2 + lo, eps_s);
        lo = hi + 1;
    }
    if (k == 0) return 0;
    const int mode = (k <= m - k) ? MODE_LIFT : MODE_COMPLEMENT;

    /* Per block: the selected eigenvalues (ascending), then their eigenvectors into Ucols. */
    uint64_t rng = 0x9E3779B97F4A7C15ull;
    double *sel = w->sel;
    int kv = 0;
    for (int lo = 0; lo < m;) {
        int hi = lo;
        while (e[hi] != 0.0) hi++;
        const int bs = hi - lo + 1;
        const int kb = count_below(bs, d + lo, e2 + lo, eps_s);
        const int first = mode == MODE_LIFT ? 0 : kb;
        const int ks = mode == MODE_LIFT ? kb : bs - kb;
        if (ks == 0) {
            lo = hi + 1;
            continue;
        }
        double *Zb = Ucols + (size_t)kv * m;
        int got = ks; /* pairs found: ks, or what QL puts on the wanted side of eps */
        if (bs == 1) {
            sel[0] = d[lo];
            memset(Zb, 0, (size_t)m * sizeof(double));
            Zb[lo] = 1.0;
        } else if (ks <= BISECT_MAX) {
            double gl = d[lo], gu = d[lo];
            for (int i = lo; i <= hi; i++) {
                const double r = (i > lo ? fabs(e[i - 1]) : 0.0) + (i < hi ? fabs(e[i]) : 0.0);
                gl = MIN(gl, d[i] - r);
                gu = MAX(gu, d[i] + r);
            }
            const double slack = 4.0 * ULP * tnorm * f, atol = 2.0 * ULP * tnorm * f;
            const double a = mode == MODE_LIFT ? gl - slack : MAX(eps_s, gl - slack);
            const double b = mode == MODE_LIFT ? MIN(eps_s, gu + slack) : gu + slack;
            double probe[NLANE];
            const int np = make_probes(mode, a, b, eps_s, tnorm * f, atol, probe);
            for (int j0 = 0; j0 < ks; j0 += NLANE) {
                const int g = ks - j0 < NLANE ? ks - j0 : NLANE;
                bisect_group(bs, d + lo, e2 + lo, first + j0, g, a, b, probe, np, atol,
                             sel + j0);
            }
            memset(Zb, 0, (size_t)ks * m * sizeof(double));
            if (inverse_iteration(bs, d + lo, e + lo, tnorm * f, ks, sel, Zb + lo, m, w,
                                  &rng) != 0)
                got = -1; /* a cluster inverse iteration cannot resolve: QL below */
        } else {
            got = -1; /* many wanted pairs: one QL with vectors is cheaper */
        }
        if (got < 0) {
            memset(Zb, 0, (size_t)bs * m * sizeof(double));
            got = block_by_ql(bs, d + lo, e + lo, mode, eps_s, tol, max_sweeps, Zb + lo, m,
                              sel, w);
            if (got < 0) return got;
        }
        /* column weights: sqrt(|l - eps|) in unscaled units */
        for (int j = 0; j < got; j++) w->p[kv + j] = sqrt(fabs(sel[j] - eps_s) * inv_f);
        kv += got;
        lo = hi + 1;
    }
    apply_q(m, B, w->tau, kv, Ucols);
    for (int j = 0; j < kv; j++) {
        double *col = Ucols + (size_t)j * m;
        const double s = w->p[j];
        for (int a = 0; a < m; a++) col[a] *= s;
    }
    *kv_out = kv;
    *mode_out = mode;
    return k;
}
