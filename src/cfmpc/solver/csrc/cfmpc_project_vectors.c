/* Eigenvectors of one unreduced symmetric tridiagonal block (values scaled to ||T|| ~ 1;
 * cfmpc_project_internal.h): inverse iteration for given eigenvalues (orthogonalised inside
 * clusters), and the full implicit QL decomposition for the blocks inverse iteration does
 * not take. */
#include "cfmpc_project.h"
#include "cfmpc_project_internal.h"

#include <math.h>
#include <string.h>

#define INVIT_MAX_ITS 5            /* inverse iteration solves per vector */
#define INVIT_EXTRA 2              /* solves after the residual test first passes */
#define TINY_PIVOT 1e-280          /* inverse iteration: pivot floor relative to max|U| */
#define RESID_TOL 4.0              /* accepted residual: RESID_TOL * n * ULP * ||T||_1 */
#define CLUSTER_RTOL 1e-3          /* eigenvalues closer than this * ||T||_1: one cluster */

/* Eigen-decomposition of the n x n tridiagonal (d, e) by implicit QL with Wilkinson
 * shifts: d is overwritten by the eigenvalues (unordered), the columns of Z (n x n, leading
 * dimension ldz, identity on entry) by the eigenvectors; e (length n, e[n-1] scratch) is
 * destroyed. Off-diagonals below tol count as zero. Returns 0, or -1 if the budget of
 * max_sweeps * n QL iterations is exhausted. */
static int ql_vectors(int n, double *d, double *e, double *Z, int ldz, double tol,
                      int max_sweeps)
{
    long budget = (long)max_sweeps * n;
    e[n - 1] = 0.0;
    for (int l = 0; l < n; l++) {
        for (;;) {
            int m = l;
            while (m < n - 1 && fabs(e[m]) > tol) m++;
            if (m == l) break;
            if (budget-- <= 0) return -1;
            /* Wilkinson shift from the leading 2x2 block; g = d[m] - shift */
            double g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            double r = sqrt(g * g + 1.0);
            g = d[m] - d[l] + e[l] / (g + copysign(r, g));
            double s = 1.0, c = 1.0, p = 0.0;
            int i;
            for (i = m - 1; i >= l; i--) {
                const double f = s * e[i], b = c * e[i];
                r = sqrt(f * f + g * g);
                e[i + 1] = r;
                if (r == 0.0) { /* underflow: the chase is over, deflate at i+1 */
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                double *restrict zi = Z + (size_t)i * ldz, *restrict zn = zi + ldz;
                for (int k = 0; k < n; k++) { /* columns i, i+1 <- their rotation */
                    const double t = zn[k];
                    zn[k] = s * zi[k] + c * t;
                    zi[k] = c * zi[k] - s * t;
                }
            }
            if (i >= l) continue;
            d[l] -= p;
            e[l] = g;
            e[m] = 0.0;
        }
    }
    return 0;
}

/* The wanted eigenpairs of one unreduced block (d, e) of size n from its full QL
 * eigen-decomposition (Zf: n x n scratch): their eigenvalues go to sel, their vectors to the
 * columns of Z (leading dimension ldz, m rows zeroed by the caller beyond the block).
 * Returns the number of pairs, or CFMPC_PROJECT_EQL. */
int block_by_ql(int n, const double *d, const double *e, int mode, double eps_s,
                       double tol, int max_sweeps, double *Z, int ldz, double *sel, work_t *w)
{
    double *lam = w->lam, *escr = w->escr, *Zf = w->Zf;
    memcpy(lam, d, (size_t)n * sizeof(double));
    memcpy(escr, e, (size_t)n * sizeof(double));
    memset(Zf, 0, (size_t)n * n * sizeof(double));
    for (int i = 0; i < n; i++) Zf[(size_t)i * (n + 1)] = 1.0;
    if (ql_vectors(n, lam, escr, Zf, n, tol, max_sweeps) != 0) return CFMPC_PROJECT_EQL;
    int t = 0;
    for (int i = 0; i < n; i++) {
        if ((lam[i] < eps_s) != (mode == MODE_LIFT)) continue;
        sel[t] = lam[i];
        memcpy(Z + (size_t)t * ldz, Zf + (size_t)i * n, (size_t)n * sizeof(double));
        t++;
    }
    return t;
}

/* LU factorization with partial pivoting of T - sigma I (n x n tridiagonal, n >= 2):
 * U has diagonals u0, u1, u2; multipliers lm, interchanges piv. Pivots below
 * ULP * max|U| are replaced by that size (keeps the solves finite near singularity). */
static void tri_lu(int n, const double *d, const double *e, double sigma, double floor_rel,
                   double *u0, double *u1, double *u2, double *lm, int *piv)
{
    double b = d[0] - sigma, c = e[0], umax = 0.0;
    for (int i = 0; i + 1 < n; i++) {
        const double a = e[i], bn = d[i + 1] - sigma, cn = (i + 2 < n) ? e[i + 1] : 0.0;
        if (fabs(b) >= fabs(a)) {
            piv[i] = 0;
            u0[i] = b;
            u1[i] = c;
            u2[i] = 0.0;
            const double mult = (b != 0.0) ? a / b : 0.0;
            lm[i] = mult;
            b = bn - mult * c;
            c = cn;
        } else {
            piv[i] = 1;
            u0[i] = a;
            u1[i] = bn;
            u2[i] = cn;
            const double mult = b / a;
            lm[i] = mult;
            b = c - mult * bn;
            c = -mult * cn;
        }
        umax = MAX(umax, MAX(fabs(u0[i]), MAX(fabs(u1[i]), fabs(u2[i]))));
    }
    u0[n - 1] = b;
    u1[n - 1] = 0.0;
    u2[n - 1] = 0.0;
    umax = MAX(umax, fabs(b));
    const double floor_ = floor_rel * (umax > 0.0 ? umax : 1.0);
    for (int i = 0; i < n; i++) {
        if (fabs(u0[i]) < floor_) u0[i] = u0[i] < 0.0 ? -floor_ : floor_;
        u0[i] = 1.0 / u0[i]; /* stored inverted for the solves */
    }
}

/* Solves (T - sigma I) y = x in place with the factors of tri_lu (u0 holds 1/pivots). */
static void tri_solve(int n, const double *u0, const double *u1, const double *u2,
                      const double *lm, const int *piv, double *x)
{
    double cur = x[0]; /* row i of the partially eliminated right-hand side */
    for (int i = 0; i + 1 < n; i++) {
        const double nxt = x[i + 1];
        const double top = piv[i] ? nxt : cur, bot = piv[i] ? cur : nxt; /* branch-free */
        x[i] = top;
        cur = bot - lm[i] * top;
    }
    x[n - 1] = cur;
    x[n - 1] *= u0[n - 1];
    x[n - 2] = (x[n - 2] - u1[n - 2] * x[n - 1]) * u0[n - 2];
    for (int i = n - 3; i >= 0; i--) x[i] = (x[i] - u1[i] * x[i + 1] - u2[i] * x[i + 2]) * u0[i];
}

/* ||(T - sigma I) x||_2 for the n x n tridiagonal (d, e), n >= 2. */
static double tri_residual(int n, const double *d, const double *e, double sigma,
                           const double *x)
{
    double r0 = (d[0] - sigma) * x[0] + e[0] * x[1];
    double s = r0 * r0;
    for (int i = 1; i + 1 < n; i++) {
        const double r = e[i - 1] * x[i - 1] + (d[i] - sigma) * x[i] + e[i] * x[i + 1];
        s += r * r;
    }
    const double rn = e[n - 2] * x[n - 2] + (d[n - 1] - sigma) * x[n - 1];
    return sqrt(s + rn * rn);
}

static double next_uniform(uint64_t *state) /* in (-1, 1) */
{
    uint64_t s = *state;
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    *state = s;
    return ((double)(s >> 11) * (1.0 / 9007199254740992.0)) * 2.0 - 1.0;
}

/* x -= Z (Z^T x) by modified Gram-Schmidt against the q orthonormal columns of Z. */
static void orthogonalize(int n, int q, const double *Z, int ldz, double *x)
{
    for (int c = 0; c < q; c++) {
        const double *z = Z + (size_t)c * ldz;
        double s = 0.0;
        SIMD_SUM(s)
        for (int i = 0; i < n; i++) s += z[i] * x[i];
        for (int i = 0; i < n; i++) x[i] -= s * z[i];
    }
}

/* Eigenvectors of the unreduced n x n tridiagonal block (d, e) for the k eigenvalues lam
 * (ascending) by inverse iteration; vector j goes to Z[j*ldz .. +n). onenrm is the 1-norm
 * of the whole tridiagonal matrix the block belongs to: accuracy is absolute w.r.t. it.
 * Vectors of one cluster (consecutive eigenvalues closer than CLUSTER_RTOL * onenrm) are
 * orthogonalised against each other. Returns 0, or -1 if a vector failed to converge. */
int inverse_iteration(int n, const double *d, const double *e, double onenrm, int k,
                             const double *lam, double *Z, int ldz, work_t *w, uint64_t *rng)
{
    if (n == 1) {
        for (int j = 0; j < k; j++) Z[(size_t)j * ldz] = 1.0;
        return 0;
    }
    const double ortol = CLUSTER_RTOL * onenrm;
    const double res_tol = RESID_TOL * n * ULP * onenrm; /* accepted ||(T - sigma) z||_2 */
    const double rhs_norm = n * onenrm * ULP;
    double *x = w->x;
    int cluster_start = 0;
    for (int j = 0; j < k; j++) {
        const double sigma = lam[j];
        if (j > 0 && sigma - lam[j - 1] > ortol) cluster_start = j;
        /* Pivots are floored far below round-off first, so that eigenvalues closer than
         * round-off still get their own directions; should that overflow, again with the
         * conventional floor of ULP * max|U|. */
        /* The iterate with the smallest residual is kept: inside a cluster that is
         * degenerate at round-off level, further solves can bring the directions of the
         * earlier members back faster than the orthogonalisation removes them. */
        double *best = w->escr, best_res = INFINITY;
        int converged = 0;
        for (int attempt = 0; attempt < 2 && !converged && !(best_res <= res_tol); attempt++) {
            tri_lu(n, d, e, sigma, attempt == 0 ? TINY_PIVOT : ULP, w->u0, w->u1, w->u2, w->lm,
                   w->piv);
            for (int i = 0; i < n; i++) x[i] = next_uniform(rng);
            int passes = 0;
            for (int its = 0; its < INVIT_MAX_ITS; its++) {
                double l1 = 0.0;
                SIMD_SUM(l1)
                for (int i = 0; i < n; i++) l1 += fabs(x[i]);
                const double f = rhs_norm / l1;
                for (int i = 0; i < n; i++) x[i] *= f;
                tri_solve(n, w->u0, w->u1, w->u2, w->lm, w->piv, x);
                double amax = 0.0;
                SIMD_MAX(amax)
                for (int i = 0; i < n; i++) amax = MAX(amax, fabs(x[i]));
                if (!(amax <= DBL_MAX) || amax == 0.0) break; /* overflow or NaN */
                const double inv = 1.0 / amax;
                for (int i = 0; i < n; i++) x[i] *= inv;
                orthogonalize(n, j - cluster_start, Z + (size_t)cluster_start * ldz, ldz, x);
                double s2 = 0.0;
                SIMD_SUM(s2)
                for (int i = 0; i < n; i++) s2 += x[i] * x[i];
                if (s2 == 0.0) { /* annihilated by the orthogonalisation */
                    x[j % n] = 1.0;
                    continue;
                }
                /* converged when z = x / ||x|| has a residual at round-off level: then the
                 * error it brings into the projection is of that size too */
                const double res = tri_residual(n, d, e, sigma, x) / sqrt(s2);
                if (res < best_res) {
                    best_res = res;
                    memcpy(best, x, (size_t)n * sizeof(double));
                }
                if (res <= res_tol && ++passes > INVIT_EXTRA) {
                    converged = 1;
                    break;
                }
            }
        }
        if (!(best_res <= res_tol)) return -1;
        orthogonalize(n, j - cluster_start, Z + (size_t)cluster_start * ldz, ldz, best);
        double s2 = 0.0;
        SIMD_SUM(s2)
        for (int i = 0; i < n; i++) s2 += best[i] * best[i];
        const double inv = 1.0 / sqrt(s2);
        double *zj = Z + (size_t)j * ldz;
        for (int i = 0; i < n; i++) zj[i] = best[i] * inv;
    }
    return 0;
}
