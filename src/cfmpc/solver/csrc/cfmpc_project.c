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

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#ifdef __AVX__
#include <immintrin.h>
#endif

#define ULP DBL_EPSILON            /* 2^-52 */
#define DEFAULT_SWEEPS 30          /* QL iterations allowed per eigenvalue */
#define INVIT_MAX_ITS 5            /* inverse iteration solves per vector */
#define INVIT_EXTRA 2              /* solves after the residual test first passes */
#define TINY_PIVOT 1e-280          /* inverse iteration: pivot floor relative to max|U| */
#define RESID_TOL 4.0              /* accepted residual: RESID_TOL * n * ULP * ||T||_1 */
#define CLUSTER_RTOL 1e-3          /* eigenvalues closer than this * ||T||_1: one cluster */
#define BISECT_MAX 32              /* more eigenpairs wanted in a block: QL with vectors */

/* Vectorisable reductions: with -fopenmp-simd (the build defines CFMPC_OMP_SIMD then) the
 * compiler may reassociate these sums; otherwise they stay scalar. */
#ifdef CFMPC_OMP_SIMD
#define PRAGMA_(x) _Pragma(#x)
#define SIMD_SUM(v) PRAGMA_(omp simd reduction(+ : v))
#define SIMD_SUM2(u, v) PRAGMA_(omp simd reduction(+ : u, v))
#define SIMD_MAX(v) PRAGMA_(omp simd reduction(max : v))
#else
#define SIMD_SUM(v)
#define SIMD_SUM2(u, v)
#define SIMD_MAX(v)
#endif
#define MAX(a, b) ((a) > (b) ? (a) : (b))
#define MIN(a, b) ((a) < (b) ? (a) : (b))

enum { MODE_LIFT = 0, MODE_COMPLEMENT = 1 };

/* Workspace views for problem size n (the layout depends on n only, not on n_max). */
typedef struct {
    double *W;     /* n*n: copy of one component (Cholesky test, then reflectors) */
    double *U;     /* n*n: staged update columns of all components */
    double *Zf;    /* n*n: eigenvectors of one tridiagonal block (QL path) */
    double *d;     /* n: diagonal of T (scaled) */
    double *e;     /* n: off-diagonal of T (scaled), e[i] couples i and i+1 */
    double *tau;   /* n: reflector factors */
    double *p;     /* n: symv result, column weights, scratch */
    double *lam;   /* n: eigenvalues of T (per unreduced block) */
    double *escr;  /* n: QL scratch; best inverse iteration iterate */
    double *sel;   /* n: selected eigenvalues of one block, ascending */
    double *e2;    /* n: squared off-diagonal of T (Sturm counts) */
    double *x;     /* n: inverse iteration vector; tridiagonalization scratch */
    double *u0, *u1, *u2, *lm; /* n each: LU factors of T - sigma I */
    uint64_t *nbr; /* n*nw: bit set of the lower-triangle nonzeros of each column */
    uint64_t *cm;  /* (n+2)*nw: vertex sets of the components found so far */
    int nw;        /* 64-bit words per bit set */
    int *members;  /* n: indices sorted by component, ascending inside each */
    int *start;    /* n+1: component c is members[start[c] .. start[c+1]) */
    int *piv;      /* n: row interchanges of the tridiagonal LU */
    int *st_comp;  /* n: staged components: component index, */
    int *st_off;   /* n:   offset of its columns in U, */
    int *st_kv;    /* n:   number of columns, */
    int *st_mode;  /* n:   MODE_LIFT or MODE_COMPLEMENT */
} work_t;

enum { N_DOUBLE_VECS = 13, N_INT_VECS = 7 };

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

/* ---------------------------------------------------------------------------------- */
/* Pattern: connected components of the graph with an edge i-j for every a_ij != 0.     */

/* Reads the lower triangle once: nbr[j] = {i > j : a_ij != 0}. Returns 0 if an entry is
 * not finite. */
static int scan_lower(int n, const double *A, int lda, work_t *w)
{
    const int nw = w->nw;
    double probe = 0.0; /* becomes NaN if any entry is inf or NaN */
    for (int j = 0; j < n; j++) {
        const double *col = A + (size_t)j * lda;
        uint64_t *bits = w->nbr + (size_t)j * nw;
        for (int q = 0; q < nw; q++) bits[q] = 0;
        SIMD_SUM(probe)
        for (int i = j; i < n; i++) probe += col[i] * 0.0;
        for (int q = (j + 1) >> 6; q < nw; q++) {
            const int i0 = q * 64 > j + 1 ? q * 64 : j + 1, i1 = MIN(n, q * 64 + 64);
            uint64_t word = 0;
            int i = i0;
#ifdef __AVX__
            const __m256d zero = _mm256_setzero_pd();
            for (; i + 4 <= i1; i += 4) {
                const __m256d nz = _mm256_cmp_pd(_mm256_loadu_pd(col + i), zero, _CMP_NEQ_UQ);
                word |= (uint64_t)_mm256_movemask_pd(nz) << (i & 63);
            }
#endif
            for (; i < i1; i++) word |= (uint64_t)(col[i] != 0.0) << (i & 63);
            bits[q] = word;
        }
    }
    return probe == 0.0;
}

static int lowest_bit(uint64_t word) /* word != 0 */
{
#if defined(__GNUC__)
    return __builtin_ctzll(word);
#else
    int b = 0;
    while (!(word & 1)) {
        word >>= 1;
        b++;
    }
    return b;
#endif
}

/* Connected components of the graph with an edge i-j for every a_ij != 0 (i > j), from
 * nbr: each closed neighbourhood {j} + nbr[j] is merged with the components it meets
 * (shortcuts: it meets none, or it lies inside the last component touched). Fills
 * members/start (indices ascending inside each component); returns the count. */
static int find_components(int n, work_t *w)
{
    const int nw = w->nw;
    uint64_t *cm = w->cm;
    uint64_t *covered = w->cm + (size_t)n * nw; /* union of all sets; room left by layout */
    for (int q = 0; q < nw; q++) covered[q] = 0;
    int nc = 0, last = -1;
    for (int j = 0; j < n; j++) {
        uint64_t *cur = cm + (size_t)nc * nw; /* the new set, at the end of the list */
        uint64_t meet = 0, outside = 0;
        for (int q = 0; q < nw; q++) {
            cur[q] = w->nbr[(size_t)j * nw + q];
            if (q == (j >> 6)) cur[q] |= (uint64_t)1 << (j & 63);
            meet |= cur[q] & covered[q];
            covered[q] |= cur[q];
        }
        if (!meet) { /* a new component */
            last = nc++;
            continue;
        }
        if (last >= 0) {
            const uint64_t *set = cm + (size_t)last * nw;
            for (int q = 0; q < nw; q++) outside |= cur[q] & ~set[q];
            if (!outside) continue; /* nothing new */
        }
        int kept = 0;
        for (int c = 0; c < nc; c++) {
            uint64_t *set = cm + (size_t)c * nw;
            uint64_t hit = 0;
            for (int q = 0; q < nw; q++) hit |= set[q] & cur[q];
            if (hit) {
                for (int q = 0; q < nw; q++) cur[q] |= set[q];
            } else {
                if (kept != c)
                    for (int q = 0; q < nw; q++) cm[(size_t)kept * nw + q] = set[q];
                kept++;
            }
        }
        for (int q = 0; q < nw; q++) cm[(size_t)kept * nw + q] = cur[q];
        last = kept;
        nc = kept + 1;
    }
    int at = 0;
    for (int c = 0; c < nc; c++) {
        w->start[c] = at;
        const uint64_t *set = cm + (size_t)c * nw;
        for (int q = 0; q < nw; q++) {
            uint64_t word = set[q];
            while (word) {
                w->members[at++] = q * 64 + lowest_bit(word);
                word &= word - 1;
            }
        }
    }
    w->start[nc] = at;
    return nc;
}

/* Upper triangle <- mirror of the lower one, in 4-column tiles (contiguous stores). */
static void mirror_lower(int n, double *A, int lda)
{
    int j0 = 0;
    for (; j0 + 4 <= n; j0 += 4) {
        const double *c0 = A + (size_t)j0 * lda, *c1 = c0 + lda, *c2 = c1 + lda, *c3 = c2 + lda;
        for (int i = j0 + 1; i < j0 + 4; i++) /* inside the 4x4 diagonal tile */
            for (int j = j0; j < i; j++) A[(size_t)i * lda + j] = A[(size_t)j * lda + i];
        for (int i = j0 + 4; i < n; i++) {
            double *row = A + (size_t)i * lda + j0;
            row[0] = c0[i];
            row[1] = c1[i];
            row[2] = c2[i];
            row[3] = c3[i];
        }
    }
    for (int j = j0; j < n; j++)
        for (int i = j + 1; i < n; i++) A[(size_t)i * lda + j] = A[(size_t)j * lda + i];
}

/* ---------------------------------------------------------------------------------- */
/* Dense kernels on an m x m column-major lower triangle (leading dimension m).         */

static void gather_lower(int m, const int *idx, const double *A, int lda, double *B)
{
    for (int b = 0; b < m; b++) {
        const double *col = A + (size_t)idx[b] * lda;
        double *out = B + (size_t)b * m;
        for (int a = b; a < m; a++) out[a] = col[idx[a]];
    }
}

/* Cholesky factorization of B - shift I in place (left-looking). Returns 1 if every
 * pivot is positive, i.e. B - shift I is positive definite up to round-off. */
static int cholesky_shifted(int m, double *restrict B, double shift)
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
static void tridiagonalize(int m, double *restrict B, double *restrict d, double *restrict e,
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
static void apply_q(int m, const double *B, const double *tau, int k, double *Z)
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

/* ---------------------------------------------------------------------------------- */
/* Symmetric tridiagonal kernels (one unreduced block, values scaled to ||T|| ~ 1).      */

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
static int block_by_ql(int n, const double *d, const double *e, int mode, double eps_s,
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
static int inverse_iteration(int n, const double *d, const double *e, double onenrm, int k,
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

/* Sturm counts: cnt[l] = number of eigenvalues of the n x n unreduced tridiagonal (d,
 * e2 = squared off-diagonals) below x[l], for NLANE shifts at once, as the number of sign
 * changes of p_{-1} = 1, p_0 = d_0 - x, p_i = (d_i - x) p_{i-1} - e2_{i-1} p_{i-2} (the
 * leading principal minors of T - x I; p_i = 0 counts as positive). Division-free (a
 * chain of one FMA per step, the lanes vectorise); backward stable like the ratio form.
 * With ||T|| <= 1 and |x| <= 2 the pair (p_{i-1}, p_i) grows at most ~3.3x per step and,
 * as e2 >= (ULP/2)^2 inside an unreduced block, shrinks at most ~1e-33x per step, so an
 * exact power-of-two rescaling every RESCALE steps keeps it in range. */
#define NLANE 12
#define RESCALE 8

/* Shifts outside [-2, 2] count like +-2 (all eigenvalues lie in [-1, 1]); clamping keeps
 * the growth bound above. */
static double clamp_shift(double x) { return x < -2.0 ? -2.0 : (x > 2.0 ? 2.0 : x); }
#if defined(__GNUC__)
/* Four lanes per vector (GCC/Clang vector extension: AVX when enabled, else SSE2 pairs). */
typedef double v4d __attribute__((vector_size(32)));
typedef long long v4i __attribute__((vector_size(32)));
static void sturm_counts(int n, const double *d, const double *e2, const double *x, int *cnt)
{
    enum { NV = 3 }; /* vectors per chunk: more would spill registers */
    const v4i expo = {0x7ff, 0x7ff, 0x7ff, 0x7ff}, two = {2046, 2046, 2046, 2046};
    const v4i one = {1, 1, 1, 1};
    const v4i absmask = {INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX};
    for (int chunk = 0; chunk < NLANE; chunk += 4 * NV) {
        v4d pm[NV], pc[NV], xs[NV];
        v4i c[NV];
        for (int v = 0; v < NV; v++) {
            for (int l = 0; l < 4; l++) xs[v][l] = clamp_shift(x[chunk + 4 * v + l]);
            pm[v] = (v4d){1.0, 1.0, 1.0, 1.0};
            pc[v] = d[0] - xs[v];
            c[v] = -(v4i)(pc[v] < 0.0);
        }
        for (int i = 1; i < n; i++) {
            const double di = d[i], ei = e2[i - 1];
            for (int v = 0; v < NV; v++) {
                const v4d pn = (di - xs[v]) * pc[v] - ei * pm[v];
                c[v] -= (v4i)(pn < 0.0) ^ (v4i)(pc[v] < 0.0);
                pm[v] = pc[v];
                pc[v] = pn;
            }
            if (i % RESCALE == 0) {
                for (int v = 0; v < NV; v++) {
                    /* |p| as integers order like the doubles; take the larger's exponent */
                    const v4i a = (v4i)pm[v] & absmask, b = (v4i)pc[v] & absmask;
                    const v4i gt = a > b;
                    v4i ex = (((a & gt) | (b & ~gt)) >> 52) & expo;
                    const v4i low = ex < 1;
                    ex = (ex & ~low) | (one & low);
                    const v4d scale = (v4d)((two - ex) << 52); /* 2^(1023 - ex) */
                    pm[v] *= scale;
                    pc[v] *= scale;
                }
            }
        }
        for (int v = 0; v < NV; v++)
            for (int l = 0; l < 4; l++) cnt[chunk + 4 * v + l] = (int)c[v][l];
    }
}
#else
static void sturm_counts(int n, const double *d, const double *e2, const double *x, int *cnt)
{
    for (int l = 0; l < NLANE; l++) {
        const double xl = clamp_shift(x[l]);
        double pm = 1.0, pc = d[0] - xl;
        int c = pc < 0.0;
        for (int i = 1; i < n; i++) {
            const double pn = (d[i] - xl) * pc - e2[i - 1] * pm;
            c += (pn < 0.0) != (pc < 0.0);
            pm = pc;
            pc = pn;
            if (i % RESCALE == 0) {
                int ex;
                frexp(fabs(pm) > fabs(pc) ? pm : pc, &ex);
                pm = ldexp(pm, -ex);
                pc = ldexp(pc, -ex);
            }
        }
        cnt[l] = c;
    }
}
#endif

/* Eigenvalues number first .. first+g-1 (0-based, ascending; g <= NLANE) of the n x n
 * tridiagonal (d, e2), all known to lie in [a, b], by multisection: one Sturm pass at the
 * np (<= NLANE) ascending probes inside (a, b) brackets them all, then each eigenvalue
 * gets NLANE / g lanes per pass. Each result is within atol (+ relative round-off) of an
 * exact eigenvalue of a slightly perturbed T. */
static void bisect_group(int n, const double *d, const double *e2, int first, int g, double a,
                         double b, const double *probe, int np, double atol, double *out)
{
    const int s = NLANE / g;
    double lo[NLANE], hi[NLANE], x[NLANE];
    int cnt[NLANE], act[NLANE];
    for (int l = 0; l < NLANE; l++) x[l] = l < np ? probe[l] : b;
    sturm_counts(n, d, e2, x, cnt);
    for (int j = 0; j < g; j++) {
        const int target = first + j + 1;
        int t = 0;
        while (t < np && cnt[t] < target) t++;
        lo[j] = t > 0 ? x[t - 1] : a;
        hi[j] = t < np ? x[t] : b;
    }
    for (int pass = 0; pass < 200; pass++) {
        int active = 0;
        for (int l = 0; l < NLANE; l++) x[l] = a;
        for (int j = 0; j < g; j++) {
            const double w = hi[j] - lo[j];
            act[j] = w > atol + 2.0 * ULP * MAX(fabs(lo[j]), fabs(hi[j]));
            if (!act[j]) continue;
            active = 1;
            for (int t = 0; t < s; t++) x[j * s + t] = lo[j] + w * (double)(t + 1) / (s + 1);
        }
        if (!active) break;
        sturm_counts(n, d, e2, x, cnt);
        for (int j = 0; j < g; j++) {
            if (!act[j]) continue;
            const int target = first + j + 1; /* lambda_{first+j} < x  <=>  count(x) >= target */
            int t = 0;
            while (t < s && cnt[j * s + t] < target) t++;
            const double nlo = t > 0 ? x[j * s + t - 1] : lo[j];
            const double nhi = t < s ? x[j * s + t] : hi[j];
            lo[j] = nlo;
            hi[j] = nhi;
        }
    }
    for (int j = 0; j < g; j++) out[j] = 0.5 * (lo[j] + hi[j]);
}

static void sort_ascending(int k, double *v)
{
    for (int i = 1; i < k; i++) {
        const double t = v[i];
        int j = i - 1;
        while (j >= 0 && v[j] > t) {
            v[j + 1] = v[j];
            j--;
        }
        v[j + 1] = t;
    }
}

/* First Sturm probes (ascending, inside (a, b)) where the wanted eigenvalues are expected:
 * below eps (MODE_LIFT) they are mostly round-off around 0 or tiny weights, so the probes
 * are log-spaced on both sides of 0; above eps they are log-spaced up to b. */
static int make_probes(int mode, double a, double b, double eps_s, double tn, double atol,
                       double *probe)
{
    double p[NLANE];
    int np = 0;
    if (mode == MODE_LIFT) {
        static const double neg[] = {1.0 / 8, 1e-4, 1e-8, 1e-12};
        static const double pos[] = {0.5, 1e-1, 1e-2, 1e-3, 1e-5, 1e-8};
        for (int i = 0; i < 4; i++) p[np++] = -neg[i] * tn;
        p[np++] = -4.0 * atol;
        p[np++] = 4.0 * atol;
        for (int i = 0; i < 6; i++) p[np++] = pos[i] * eps_s;
    } else if (eps_s > 0.0 && b > eps_s) {
        const double r = pow(b / eps_s, 1.0 / (NLANE + 1));
        double v = eps_s;
        for (int i = 0; i < NLANE; i++) p[np++] = (v *= r);
    } else {
        for (int i = 0; i < NLANE; i++) p[np++] = a + (b - a) * (i + 1) / (NLANE + 1);
    }
    sort_ascending(np, p);
    int k = 0;
    for (int i = 0; i < np; i++) {
        if (p[i] > a && p[i] < b && (k == 0 || p[i] > probe[k - 1])) probe[k++] = p[i];
    }
    return k;
}

/* Number of eigenvalues of the tridiagonal (d, e2) below x. */
static int count_below(int n, const double *d, const double *e2, double x)
{
    double xs[NLANE];
    int cnt[NLANE];
    for (int l = 0; l < NLANE; l++) xs[l] = x;
    sturm_counts(n, d, e2, xs, cnt);
    return cnt[0];
}

/* ---------------------------------------------------------------------------------- */
/* One component of size m >= 2.                                                         */

/* Decides whether the component idx[0..m) needs an update and, if so, computes its columns
 * Ucols (m x kv, leading dimension m): the projection is B + Ucols Ucols^T (MODE_LIFT) or
 * eps I + Ucols Ucols^T (MODE_COMPLEMENT). Returns the number of lifted eigenvalues (0: B
 * stays) or a negative code. */
static int project_component(int m, const int *idx, const double *A, int lda, double eps,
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
