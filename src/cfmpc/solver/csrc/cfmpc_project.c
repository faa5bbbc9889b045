/* Exact eigenvalue-clipping projection A -> V max(L, eps) V^T, see cfmpc_project.h.
 *
 * Steps, per connected component of the nonzero pattern of A (the projection of a
 * block-diagonal matrix is the block-diagonal of the projections):
 *   1x1 block: a = max(a, eps);
 *   some diagonal >= eps and a Cholesky factorization of B - eps I succeeds: B >= eps I,
 *     nothing to do;
 *   otherwise: Householder tridiagonalization B = Q T Q^T (T split where an off-diagonal is
 *     below round-off) and k = #{l < eps} from Sturm counts. Then either the k eigenpairs
 *     of the small eigenvalues (B' = B + sum (eps - l) v v^T) or, when k > m / 2, the
 *     m - k others (B' = eps I + sum (l - eps) v v^T) are computed: the eigenvalues by
 *     multisection with vectorised Sturm counts, the vectors by inverse iteration on T
 *     (orthogonalised inside clusters); a block of T that wants more than BISECT_MAX pairs,
 *     or a cluster inverse iteration cannot resolve, is instead decomposed fully by
 *     implicit QL with vectors. The vectors are transformed back with the reflectors.
 * All results are staged in the workspace and written to A only after every component has
 * succeeded, so a failure leaves A symmetrised but otherwise as it was. */
#include "cfmpc_project.h"
#include "cfmpc_project_internal.h"

#include <math.h>
#include <stddef.h>

#define DEFAULT_SWEEPS 30          /* QL iterations allowed per eigenvalue */

static size_t bitset_words(int n) { return ((size_t)n + 63) / 64; }

static size_t work_bytes(int n)
{
    size_t nn = (size_t)n;
    return (3 * nn * nn + N_DOUBLE_VECS * nn) * sizeof(double) +
           (2 * nn + 2) * bitset_words(n) * sizeof(uint64_t) +
           (N_INT_VECS * nn + 1) * sizeof(int);
}

size_t cfmpc_project_work_size(int n_max)
{
    if (n_max < 0) return 0;
    return work_bytes(n_max) + 16;
}

static void work_layout(int n, void *raw, work_t *w)
{
    double *dp = (double *)raw;
    size_t nn = (size_t)n;
    w->W = dp;
    dp += nn * nn;
    w->U = dp;
    dp += nn * nn;
    w->Zf = dp;
    dp += nn * nn;
    double **vecs[N_DOUBLE_VECS] = {&w->d,  &w->e,  &w->tau, &w->p,  &w->lam,
                                    &w->escr, &w->sel, &w->x, &w->u0, &w->u1,
                                    &w->u2, &w->lm, &w->e2};
    for (int i = 0; i < N_DOUBLE_VECS; i++) {
        *vecs[i] = dp;
        dp += nn;
    }
    uint64_t *up = (uint64_t *)dp;
    w->nw = (int)bitset_words(n);
    w->nbr = up;
    up += nn * (size_t)w->nw;
    w->cm = up; /* n sets, one being built, and the union of all */
    up += (nn + 2) * (size_t)w->nw;
    int *ip = (int *)up;
    int **ivecs[N_INT_VECS] = {&w->members, &w->piv,   &w->st_comp, &w->st_off,
                               &w->st_kv,   &w->st_mode, &w->start};
    for (int i = 0; i < N_INT_VECS; i++) {
        *ivecs[i] = ip;
        ip += nn;
    }
}


/* A[idx, idx] <- (base) + Ucols Ucols^T, lower triangle; base is A itself (MODE_LIFT) or
 * eps I (MODE_COMPLEMENT). idx ascending; acc is scratch of length m. */
static void write_component(int m, const int *idx, double *A, int lda, double eps, int mode,
                            int kv, const double *Ucols, double *acc)
{
    for (int b = 0; b < m; b++) {
        for (int a = b; a < m; a++) acc[a] = 0.0;
        for (int j = 0; j < kv; j++) {
            const double *col = Ucols + (size_t)j * m;
            const double ub = col[b];
            for (int a = b; a < m; a++) acc[a] += col[a] * ub;
        }
        const int ib = idx[b];
        for (int a = b; a < m; a++) {
            const int ia = idx[a];
            double base;
            if (mode == MODE_LIFT)
                base = A[(size_t)ib * lda + ia];
            else
                base = (a == b) ? eps : 0.0;
            A[(size_t)ib * lda + ia] = base + acc[a]; /* ia >= ib: lower triangle */
        }
    }
}

/* ---------------------------------------------------------------------------------- */

int cfmpc_project_psd_ex(int n, double *A, int lda, double eps, int max_sweeps, void *work)
{
    if (n < 0 || lda < (n > 1 ? n : 1) || !isfinite(eps) || max_sweeps < 0)
        return CFMPC_PROJECT_EINVAL;
    if (n == 0) return 0;
    if (!A || !work) return CFMPC_PROJECT_EINVAL;

    /* Only the lower triangle is read and written until the final mirror_lower. */
    work_t w;
    work_layout(n, work, &w);
    if (!scan_lower(n, A, lda, &w)) {
        mirror_lower(n, A, lda);
        return CFMPC_PROJECT_ENONFINITE;
    }
    const int nc = find_components(n, &w);

    int lifted = 0, nstaged = 0, used = 0;
    for (int c = 0; c < nc; c++) {
        const int m = w.start[c + 1] - w.start[c];
        const int *idx = w.members + w.start[c];
        if (m == 1) {
            lifted += A[(size_t)idx[0] * lda + idx[0]] < eps;
            continue;
        }
        int kv, mode;
        const int k = project_component(m, idx, A, lda, eps, max_sweeps, w.U + used, &kv,
                                        &mode, &w);
        if (k < 0) {
            mirror_lower(n, A, lda);
            return k;
        }
        if (k == 0) continue;
        lifted += k;
        w.st_comp[nstaged] = c;
        w.st_off[nstaged] = used;
        w.st_kv[nstaged] = kv;
        w.st_mode[nstaged] = mode;
        nstaged++;
        used += m * kv;
    }

    /* Every component succeeded: write the results. */
    for (int c = 0; c < nc; c++) {
        if (w.start[c + 1] - w.start[c] != 1) continue;
        double *a = A + (size_t)w.members[w.start[c]] * (lda + 1);
        if (*a < eps) *a = eps;
    }
    for (int s = 0; s < nstaged; s++) {
        const int c = w.st_comp[s];
        const int m = w.start[c + 1] - w.start[c];
        write_component(m, w.members + w.start[c], A, lda, eps, w.st_mode[s], w.st_kv[s],
                        w.U + w.st_off[s], w.p);
    }
    mirror_lower(n, A, lda);
    return lifted;
}

int cfmpc_project_psd(int n, double *A, int lda, double eps, void *work)
{
    return cfmpc_project_psd_ex(n, A, lda, eps, DEFAULT_SWEEPS, work);
}
