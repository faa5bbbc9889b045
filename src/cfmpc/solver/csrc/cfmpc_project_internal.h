/* Internal declarations of the eigenvalue-clipping projection (cfmpc_project.h), shared by
 * its parts:
 *   cfmpc_project.c            entry points, workspace, staging and writing of the results
 *   cfmpc_project_pattern.c    connected components of the nonzero pattern, mirroring
 *   cfmpc_project_component.c  one component: Cholesky test, tridiagonal form, eigenpairs
 *   cfmpc_project_dense.c      dense kernels: shifted Cholesky, Householder
 *                              tridiagonalization and its back-transformation
 *   cfmpc_project_sturm.c      eigenvalues of a tridiagonal block: Sturm counts, multisection
 *   cfmpc_project_vectors.c    eigenvectors of a tridiagonal block: inverse iteration, QL
 * None of these functions is exported from the glue library. */
#ifndef CFMPC_PROJECT_INTERNAL_H
#define CFMPC_PROJECT_INTERNAL_H

#include <float.h>
#include <stdint.h>

#define CFMPC_PJ_INTERNAL __attribute__((visibility("hidden")))

#define ULP DBL_EPSILON            /* 2^-52 */
#define BISECT_MAX 32              /* more eigenpairs wanted in a block: QL with vectors */
#define NLANE 12                   /* Sturm counts per pass (cfmpc_project_sturm.c) */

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

/* cfmpc_project_pattern.c */
CFMPC_PJ_INTERNAL int scan_lower(int n, const double *A, int lda, work_t *w);
CFMPC_PJ_INTERNAL int find_components(int n, work_t *w);
CFMPC_PJ_INTERNAL void mirror_lower(int n, double *A, int lda);

/* cfmpc_project_dense.c */
CFMPC_PJ_INTERNAL void gather_lower(int m, const int *idx, const double *A, int lda,
                                    double *B);
CFMPC_PJ_INTERNAL int cholesky_shifted(int m, double *restrict B, double shift);
CFMPC_PJ_INTERNAL void tridiagonalize(int m, double *restrict B, double *restrict d,
                                      double *restrict e, double *restrict tau, double *p,
                                      double *pn);
CFMPC_PJ_INTERNAL void apply_q(int m, const double *B, const double *tau, int k, double *Z);

/* cfmpc_project_sturm.c */
CFMPC_PJ_INTERNAL void bisect_group(int n, const double *d, const double *e2, int first, int g,
                                    double a, double b, const double *probe, int np,
                                    double atol, double *out);
CFMPC_PJ_INTERNAL int make_probes(int mode, double a, double b, double eps_s, double tn,
                                  double atol, double *probe);
CFMPC_PJ_INTERNAL int count_below(int n, const double *d, const double *e2, double x);

/* cfmpc_project_vectors.c */
CFMPC_PJ_INTERNAL int block_by_ql(int n, const double *d, const double *e, int mode,
                                  double eps_s, double tol, int max_sweeps, double *Z, int ldz,
                                  double *sel, work_t *w);
CFMPC_PJ_INTERNAL int inverse_iteration(int n, const double *d, const double *e, double onenrm,
                                        int k, const double *lam, double *Z, int ldz,
                                        work_t *w, uint64_t *rng);

/* cfmpc_project_component.c */
CFMPC_PJ_INTERNAL int project_component(int m, const int *idx, const double *A, int lda,
                                        double eps, int max_sweeps, double *Ucols, int *kv_out,
                                        int *mode_out, work_t *w);

#endif /* CFMPC_PROJECT_INTERNAL_H */
