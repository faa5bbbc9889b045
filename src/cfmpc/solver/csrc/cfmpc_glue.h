/* Shared declarations of the cfmpc acados glue (acados v0.2.2, ctypes-facing C API).
 *
 * Every list that Python must mirror (options, data fields, statistics, stage dimensions) is
 * written ONCE here as an X-macro; the library exports the names (cfmpc_enum_name) and
 * cfmpc/solver/_native.py builds its index tables from them, so the two sides cannot drift.
 */
#ifndef CFMPC_GLUE_H
#define CFMPC_GLUE_H

#include <stdbool.h>

#include "acados/ocp_nlp/ocp_nlp_common.h"
#include "acados/utils/external_function_generic.h"
#include "acados_c/ocp_nlp_interface.h"

#define CFMPC_GLUE_ABI_VERSION 10
#define CFMPC_ERRLEN 512

/* Integer options (Python: SolverOptions -> iopt). */
#define CFMPC_INT_OPTIONS(X)                                                                   \
    X(nlp_solver)          /* 0 SQP, 1 SQP_RTI */                                              \
    X(driven)              /* 1: the glue drives the iterations (RTI phases) */                \
    X(max_iter)                                                                                \
    X(hpipm_mode)          /* 0 BALANCE, 1 SPEED, 2 ROBUST, 3 SPEED_ABS */                     \
    X(qp_cond_n)                                                                               \
    X(qp_warm_start)       /* 0, 1, 2 */                                                       \
    X(first_qp_warm_start) /* at most this for the first QP of a solve */                     \
    X(warm_start_first_qp)                                                                     \
    X(adaptive_lm)                                                                             \
    X(regularize)          /* 0 none, 1 acados PROJECT, 2 cfmpc block projection (driven) */  \
    X(globalization)       /* 0 fixed_step, 1 merit_backtracking */                            \
    X(adaptive_qp_tol)                                                                         \
    X(qp_iter_max)                                                                             \
    X(print_level)                                                                             \
    X(suppress_stdout)                                                                         \
    X(mask_bounds)         /* 1: infinite sides are masked out of the QP; 0: stand-ins only */ \
    X(cost_external)       /* 1: EXTERNAL cost, yref and w in the parameters; 0: NLS */   \
    X(qp_itref)            /* HPIPM itref_corr_max; -1: the hpipm_mode's own */            \
    X(cost_scaling)        /* 1: stage i < N's cost times its Ts (acados "scaling"); 0: 1 */

/* Floating-point options (Python: SolverOptions -> dopt). */
#define CFMPC_DBL_OPTIONS(X)                                                                   \
    X(lm) X(lm_mu0) X(lm_mu_min) X(lm_lam) X(lm_obj_scalar) X(reg_eps)                         \
    X(qptol_red) X(qptol_safety) X(qptol_max)                                                  \
    X(tol_stat) X(tol_eq) X(tol_ineq) X(tol_comp)                                              \
    X(qp_tol_stat) X(qp_tol_eq) X(qp_tol_ineq) X(qp_tol_comp)                                  \
    X(qp_mu0)              /* HPIPM initial barrier parameter */                               \
    X(stand_in)            /* distance of the finite stand-in of an infinite (masked) bound */ \
    X(qp_ws_floor)         /* dual warm start: lam, t raised to this, first QP of a solve */   \
    X(qp_ws_floor_sqp)     /* the same for the later QPs of a solve */

/* Per-stage dimensions, in the order of the dims array given to cfmpc_solver_create. */
#define CFMPC_DIMS(X) X(nx) X(nu) X(np) X(ny) X(nbx) X(nbu) X(ng) X(nh) X(nsbx) X(nsbu) X(nsg) X(nsh)

/* Data fields (set / get), concatenated over the stages. The bound fields hold the bounds
 * of the constraint EXPRESSIONS and may hold +-inf: the glue subtracts the expressions'
 * parameter-dependent offsets (bnd_fun) and masks the infinite side of a row out of the QP
 * (HPIPM d_mask). The linear rows' C and D come from bnd_fun too. */
#define CFMPC_FIELDS(X)                                                                        \
    X(p) X(yref) X(W) X(w)                                                                     \
    X(lbx) X(ubx) X(lbu) X(ubu) X(lg) X(ug) X(lh) X(uh)                                        \
    X(zl) X(zu) X(Zl) X(Zu) X(x0)                                                              \
    X(x) X(u) X(pi) X(sl) X(su) X(lam) X(t)

/* Statistics of one solve (cfmpc_solve's stats array). */
#define CFMPC_STATS(X)                                                                         \
    X(status) X(sqp_iter) X(qp_iter) X(cost)                                                   \
    X(res_stat) X(res_eq) X(res_ineq) X(res_comp)                                              \
    X(time_tot) X(time_lin) X(time_qp) X(time_qp_solver) X(time_reg) X(time_glue)              \
    X(lm) X(qp_tol) X(qp_status) X(rows) X(reg_lifted)

/* Columns of the per-iteration statistics rows. */
#define CFMPC_ITER_COLS(X)                                                                     \
    X(res_stat) X(res_eq) X(res_ineq) X(res_comp) X(qp_status) X(qp_iter) X(lm) X(qp_tol)      \
    X(qp_warm_start) X(reg_lifted)

#define X_IO(n) IO_##n,
#define X_DO(n) DO_##n,
#define X_DIM(n) DIM_##n,
#define X_F(n) F_##n,
#define X_S(n) S_##n,
#define X_IC(n) IC_##n,
enum { CFMPC_INT_OPTIONS(X_IO) IO_COUNT };
enum { CFMPC_DBL_OPTIONS(X_DO) DO_COUNT };
enum { CFMPC_DIMS(X_DIM) DIM_COUNT };
enum { CFMPC_FIELDS(X_F) F_COUNT };
enum { CFMPC_STATS(X_S) S_COUNT };
enum { CFMPC_ITER_COLS(X_IC) IC_COUNT };
#undef X_IO
#undef X_DO
#undef X_DIM
#undef X_F
#undef X_S
#undef X_IC

/* Generated functions of a stage model; FUN_BND (p) -> (bx0, bu0, g0, C, D) is called by
 * the glue itself, the others by acados. */
enum { FUN_DYN = 0, FUN_DYN_JAC, FUN_Y, FUN_Y_JAC, FUN_H, FUN_H_JAC, FUN_BND, FUN_COUNT };

/* A generated casadi function called directly (not through acados). */
typedef struct cfmpc_cfun {
    int (*fn)(const double **, double **, int *, double *, int);
    int n_out;
    int rows[5];
} cfmpc_cfun;

/* The pairs of bound fields, in the order of the QP's constraint vector d. */
enum { B_BU = 0, B_BX, B_G, B_H, B_COUNT };

typedef int (*casadi_fun_t)(const double **, double **, int *, double *, void *);
typedef int (*casadi_work_t)(int *, int *, int *, int *);
typedef const int *(*casadi_sparsity_t)(int);
typedef int (*casadi_n_t)(void);

typedef struct cfmpc_solver {
    int N;
    int *dim[DIM_COUNT]; /* N+1 each */
    int *idxbx, *idxbu, *idxs; /* concatenated per stage; idxs: idxsbu, idxsbx, idxsg, idxsh */
    int *off_idxbx, *off_idxbu, *off_idxs;                /* N+2 offsets */
    double *Ts;                                           /* N+1 (terminal: 1) */
    void *dl;
    ocp_nlp_plan_t *plan;
    ocp_nlp_config *config;
    ocp_nlp_dims *dims;
    ocp_nlp_in *in;
    ocp_nlp_out *out;
    void *opts;
    ocp_nlp_solver *solver;
    external_function_param_casadi **fun; /* (N+1) * FUN_COUNT, NULL where absent */
    int iopt[IO_COUNT];
    double dopt[DO_COUNT];
    int devnull;
    double *iter_stats; /* max_iter * IC_COUNT */
    int iter_rows;
    double *scratch;    /* max over stages of max(ny^2, (nu+nx)^2, ng*(nx+nu)) */
    /* raw bounds (+-inf kept) of each pair, concatenated over the stages, and dirty flags;
     * off: the expressions' offsets at x = 0, u = 0 (bnd_fun), same layout */
    double *raw_lo[B_COUNT], *raw_up[B_COUNT], *off[B_COUNT];
    bool bounds_dirty[B_COUNT];
    /* parameters (copy), bnd_fun per stage and its work buffers */
    double *p_copy;
    long *off_p;
    bool p_dirty;
    cfmpc_cfun *bnd; /* N+1 */
    const double **bnd_arg;
    double **bnd_res;
    int *bnd_iw;
    double *bnd_w, *bnd_out; /* bnd_out: max over stages of the outputs' total size */
    double *stand_lo, *stand_up; /* scratch: finite stand-ins of one stage */
    bool duals_valid;            /* false after creation, a reset or a failed QP */
    void *proj_work;             /* workspace of the cfmpc projection (regularize = 2) */
    double *proj_mat;            /* one stage's Hessian block, column-major */
    int sqp_iter;                /* the driven SQP's iteration (acados' memory points here) */
    bool qp_uncondensed;         /* condensing horizon N: HPIPM on the reduced QP directly */
    char err[CFMPC_ERRLEN];
} cfmpc_solver;

#define DIM(s, name, i) ((s)->dim[DIM_##name][i])
/* The partial condensing horizon (qp_cond_n; 0 = N). */
#define COND_N(s) ((s)->iopt[IO_qp_cond_n] > 0 ? (s)->iopt[IO_qp_cond_n] : (s)->N)
/* Parameter size of stage i's generated functions: p, and with the external cost form
 * (cost_external) yref and the diagonal of W after it. */
#define FUN_NP(s, i) (DIM(s, np, i) + ((s)->iopt[IO_cost_external] ? 2 * DIM(s, ny, i) : 0))

/* cfmpc_create.c */
void cfmpc_solver_destroy(cfmpc_solver *s);
double *cfmpc_stage_params(cfmpc_solver *s, int i);
void cfmpc_set_err(char *err, int len, const char *fmt, ...);
/* cfmpc_functions.c: every stage's generated functions loaded and checked (0, or -1 with err). */
int cfmpc_load_functions(cfmpc_solver *s, const int *stage_model, int n_models,
                         const char **fun_names, char *err, int errlen);
void *cfmpc_nlp_opts(cfmpc_solver *s);
ocp_nlp_memory *cfmpc_nlp_mem(cfmpc_solver *s);

/* cfmpc_data.c */
long cfmpc_field_len(const cfmpc_solver *s, int field);
int cfmpc_set(cfmpc_solver *s, int field, const double *data, long n);
int cfmpc_set_w_diag(cfmpc_solver *s, const double *w, long n);
int cfmpc_get(cfmpc_solver *s, int field, double *out, long n);
int cfmpc_flush(cfmpc_solver *s);
int cfmpc_set_many(cfmpc_solver *s, int n, const int *fields, const double *const *data,
                   const long *lens, int *bad);
int cfmpc_results(cfmpc_solver *s, double *x, long nx, double *u, long nu, double *iter,
                  int rows);

/* HPIPM v0.2.2's own floor of the dual warm start (x_ocp_qp_ipm.c, init_var: thr0) */
#define HPIPM_WS_FLOOR 0.1
/* cfmpc_solve's status when a QP with a dual warm start did not start through
 * cfmpc_init_var.c (another libhpipm resolved d_ocp_qp_init_var), so a floor other than
 * HPIPM's was not applied */
#define CFMPC_INIT_VAR_BYPASSED (-6)

/* cfmpc_init_var.c: HPIPM's QP start (d_ocp_qp_init_var) with the dual warm start's floor */
void cfmpc_set_warm_start_floor(double floor);   /* this thread; <= 0: HPIPM's 0.1 */
int cfmpc_init_var_ready(void);                  /* 1 if HPIPM's own function was found */
long cfmpc_init_var_calls(void);                 /* calls that reached this library's one */
void cfmpc_init_var_delegate(int on);            /* tests: warm start 2 by HPIPM's own code */

/* cfmpc_solve.c */
int cfmpc_solve(cfmpc_solver *s, double *stats);
double cfmpc_now_s(void); /* monotonic wall clock (s) of the glue's timers */
int cfmpc_iter_stats(cfmpc_solver *s, double *out, int rows);

/* cfmpc_program.c: one step of a tick program (Python: cfmpc.solver.program._Op).
 * CALL: fn(a = arg, b = res, c = iw, d = w, 0) of a generated function, nonzero fails;
 * COPY: rows rows of n doubles, a + r dst_stride <- b + r src_stride (strides in doubles);
 * CHECK: the n doubles at a are finite, else fails. */
enum { CFMPC_OP_CALL = 0, CFMPC_OP_COPY = 1, CFMPC_OP_CHECK = 2 };
typedef struct cfmpc_op {
    long op, n, rows, dst_stride, src_stride;
    void *fn, *a, *b, *c, *d;
} cfmpc_op;
int cfmpc_tick(cfmpc_solver *s, const cfmpc_op *ops, int n_ops, double *op_s, int n_fields,
               const int *fields, const double *const *data, const long *lens, double *stats,
               double *x, long nx, double *u, long nu, double *iter, int *where);

#endif
