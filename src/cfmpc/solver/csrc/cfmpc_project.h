/* Exact eigenvalue-clipping projection of a symmetric matrix onto {X : X >= eps I}.
 *
 * For symmetric A = V diag(l) V^T it computes A' = V diag(max(l, eps)) V^T, i.e. the same
 * result as acados' PROJECT regularization (acados_project), up to round-off, but works on
 * the connected components of A's nonzero pattern, skips components proven to be >= eps I
 * by a Cholesky factorization, and computes only the eigenpairs it needs (those below eps,
 * or those above when they are fewer).
 *
 * The caller provides the workspace; no call allocates memory or keeps state. */
#ifndef CFMPC_PROJECT_H
#define CFMPC_PROJECT_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Failure codes (negative return values of cfmpc_project_psd). */
#define CFMPC_PROJECT_EINVAL (-1)    /* n < 0, lda < max(1, n), NULL pointer or eps not finite */
#define CFMPC_PROJECT_ENONFINITE (-2) /* the lower triangle holds a NaN or an infinity */
#define CFMPC_PROJECT_EQL (-3)       /* the tridiagonal QL iteration did not converge */

/* Bytes of workspace needed by cfmpc_project_psd for every n <= n_max (0 if n_max < 0).
 * The workspace must be aligned to 8 bytes (any malloc'd or double[] buffer is). */
size_t cfmpc_project_work_size(int n_max);

/* Projects the symmetric n x n matrix A (column-major, leading dimension lda; only the
 * LOWER triangle is read) in place: both triangles receive the projected matrix.
 * Returns the number of eigenvalues that were below eps and were lifted to eps (0: the
 * lower triangle is unchanged bit for bit, the upper one is its mirror), or a negative
 * CFMPC_PROJECT_E* code; then A holds its symmetrised input (lower triangle mirrored),
 * except for CFMPC_PROJECT_EINVAL where A is not touched. */
int cfmpc_project_psd(int n, double *A, int lda, double eps, void *work);

/* As cfmpc_project_psd, with the QL iteration budget (sweeps per eigenvalue, default 30)
 * given explicitly. QL only runs for a block of the tridiagonal form that wants more than
 * 32 eigenpairs or has a cluster inverse iteration cannot resolve; max_sweeps = 0 makes
 * exactly those calls fail (for tests). */
int cfmpc_project_psd_ex(int n, double *A, int lda, double eps, int max_sweeps, void *work);

#ifdef __cplusplus
}
#endif

#endif /* CFMPC_PROJECT_H */
