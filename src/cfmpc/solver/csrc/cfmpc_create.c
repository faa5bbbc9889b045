/* Creation and destruction of a cfmpc multi-phase acados solver.
 *
 * One cfmpc_solver owns everything it creates: the dlopen handle of the problem's generated
 * shared object, the acados plan/config/dims/in/out/opts/solver, one set of external
 * functions PER STAGE (each keeps its own parameter copy), scratch buffers. No globals.
 * Python validates every option and array size before calling in; this file checks the
 * generated functions against the declared sizes once, checks every allocation and acados
 * *_create result, and never calls exit().
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <fcntl.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "acados/ocp_qp/ocp_qp_hpipm.h"
#include "acados/ocp_qp/ocp_qp_xcond_solver.h"
#include "acados_c/external_function_interface.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "cfmpc_glue.h"
#include "cfmpc_project.h"

void cfmpc_set_err(char *err, int len, const char *fmt, ...)
{
    if (!err || len <= 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, (size_t)len, fmt, ap);
    va_end(ap);
}

/* HPIPM's argument behind the solver's QP solver options (PARTIAL_CONDENSING_HPIPM). */
static struct d_ocp_qp_ipm_arg *hpipm_arg(cfmpc_solver *s)
{
    ocp_nlp_opts *nlp = cfmpc_nlp_opts(s);
    ocp_qp_xcond_solver_opts *xo = nlp->qp_solver_opts;
    ocp_qp_hpipm_opts *ho = xo->qp_solver_opts;
    return ho->hpipm_opts;
}

/* HPIPM's itref_corr_max as the solver's QPs use it (tests; -1 for a NULL solver). */
int cfmpc_hpipm_itref(cfmpc_solver *s)
{
    return s ? hpipm_arg(s)->itref_corr_max : -1;
}

void *cfmpc_nlp_opts(cfmpc_solver *s)
{
    void *nlp_opts = NULL;
    s->config->opts_get(s->config, s->dims, s->opts, "nlp_opts", &nlp_opts);
    return nlp_opts;
}

ocp_nlp_memory *cfmpc_nlp_mem(cfmpc_solver *s)
{
    ocp_nlp_memory *m = NULL;
    ocp_nlp_get(s->config, s->solver, "nlp_mem", &m);
    return m;
}


static const char *hpipm_mode_name(int m)
{
    switch (m) {
        case 1: return "SPEED";
        case 2: return "ROBUST";
        case 3: return "SPEED_ABS";
        default: return "BALANCE";
    }
}

/* Options in a safe order (trap 3): hpipm mode, then NLP tolerances, then QP settings. */
static void apply_options(cfmpc_solver *s)
{
    ocp_nlp_config *c = s->config;
    void *o = s->opts;
    const int *io = s->iopt;
    const double *d = s->dopt;
    int cond_n = COND_N(s);
    ocp_nlp_solver_opts_set(c, o, "qp_cond_N", &cond_n);
    /* no condensing: the driven SQP skips partial condensing's copies (cfmpc_solve.c) */
    s->qp_uncondensed = cond_n == s->N;
    ocp_nlp_solver_opts_set(c, o, "qp_hpipm_mode", (void *)hpipm_mode_name(io[IO_hpipm_mode]));
    ocp_nlp_solver_opts_set(c, o, "globalization",
                            (void *)(io[IO_globalization] ? "merit_backtracking" : "fixed_step"));
    double lm = (io[IO_adaptive_lm]) ? 0.0 : d[DO_lm];
    /* driven mode adds the (fixed or adaptive) LM term itself, before the projection */
    if (io[IO_driven]) lm = 0.0;
    ocp_nlp_solver_opts_set(c, o, "levenberg_marquardt", &lm);
    if (!io[IO_driven]) {
        /* acados SQP: iteration budget and NLP tolerances (these also overwrite qp tol_*) */
        int max_iter = io[IO_max_iter];
        ocp_nlp_solver_opts_set(c, o, "max_iter", &max_iter);
        ocp_nlp_solver_opts_set(c, o, "tol_stat", (void *)&d[DO_tol_stat]);
        ocp_nlp_solver_opts_set(c, o, "tol_eq", (void *)&d[DO_tol_eq]);
        ocp_nlp_solver_opts_set(c, o, "tol_ineq", (void *)&d[DO_tol_ineq]);
        ocp_nlp_solver_opts_set(c, o, "tol_comp", (void *)&d[DO_tol_comp]);
    }
    int ws = io[IO_qp_warm_start];
    ocp_nlp_solver_opts_set(c, o, "qp_warm_start", &ws);
    /* driven mode controls the first-QP warm start itself (acados' RTI would reset it) */
    bool wsf = io[IO_driven] ? true : (bool)io[IO_warm_start_first_qp];
    ocp_nlp_solver_opts_set(c, o, "warm_start_first_qp", &wsf);
    int qp_iter_max = io[IO_qp_iter_max];
    ocp_nlp_solver_opts_set(c, o, "qp_iter_max", &qp_iter_max);
    ocp_nlp_solver_opts_set(c, o, "qp_mu0", (void *)&d[DO_qp_mu0]);
    ocp_nlp_solver_opts_set(c, o, "qp_tol_stat", (void *)&d[DO_qp_tol_stat]);
    ocp_nlp_solver_opts_set(c, o, "qp_tol_eq", (void *)&d[DO_qp_tol_eq]);
    ocp_nlp_solver_opts_set(c, o, "qp_tol_ineq", (void *)&d[DO_qp_tol_ineq]);
    ocp_nlp_solver_opts_set(c, o, "qp_tol_comp", (void *)&d[DO_qp_tol_comp]);
    int pl = io[IO_print_level];
    ocp_nlp_solver_opts_set(c, o, "print_level", &pl);
    if (io[IO_qp_itref] >= 0) {
        /* iterative refinement of HPIPM's corrector step, which its arg_set does not expose:
         * the mode's preset (BALANCE: 2) is overwritten in the argument itself */
        hpipm_arg(s)->itref_corr_max = io[IO_qp_itref];
    }
    if (io[IO_regularize] == 1) {
        ocp_nlp_opts *nlp_opts = cfmpc_nlp_opts(s);
        double eps = d[DO_reg_eps];
        char field[] = "epsilon";
        c->regularize->opts_set(c->regularize, s->dims->regularize, nlp_opts->regularize, field,
                                &eps);
    }
}

/* Index-set copies and offsets: per stage idxbx (nbx), idxbu (nbu), then the soft index sets
 * in acados' slack order idxsbu (nsbu), idxsbx (nsbx), idxsg (nsg), idxsh (nsh). */
static int copy_index_sets(cfmpc_solver *s, const int *idx)
{
    int n1 = s->N + 1;
    long nbx = 0, nbu = 0, ns = 0;
    for (int i = 0; i < n1; i++) {
        nbx += DIM(s, nbx, i);
        nbu += DIM(s, nbu, i);
        ns += DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
    }
    s->idxbx = malloc(sizeof(int) * (size_t)(nbx + 1));
    s->idxbu = malloc(sizeof(int) * (size_t)(nbu + 1));
    s->idxs = malloc(sizeof(int) * (size_t)(ns + 1)); /* all soft index sets in one block */
    s->off_idxbx = calloc((size_t)n1 + 1, sizeof(int));
    s->off_idxbu = calloc((size_t)n1 + 1, sizeof(int));
    s->off_idxs = calloc((size_t)n1 + 1, sizeof(int));
    if (!s->idxbx || !s->idxbu || !s->idxs || !s->off_idxbx || !s->off_idxbu || !s->off_idxs)
        return -1;
    const int *ip = idx;
    int *sp = s->idxs;
    for (int i = 0; i < n1; i++) {
        int a = DIM(s, nbx, i), b = DIM(s, nbu, i);
        int ss = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
        memcpy(s->idxbx + s->off_idxbx[i], ip, sizeof(int) * (size_t)a);
        ip += a;
        memcpy(s->idxbu + s->off_idxbu[i], ip, sizeof(int) * (size_t)b);
        ip += b;
        memcpy(sp + s->off_idxs[i], ip, sizeof(int) * (size_t)ss);
        ip += ss;
        s->off_idxbx[i + 1] = s->off_idxbx[i] + a;
        s->off_idxbu[i + 1] = s->off_idxbu[i] + b;
        s->off_idxs[i + 1] = s->off_idxs[i] + ss;
    }
    return 0;
}

/* Raw (unmasked) bound storage: one lower/upper array per pair, concatenated over stages. */
static int alloc_bounds(cfmpc_solver *s)
{
    static const int pair_dim[B_COUNT] = {DIM_nbu, DIM_nbx, DIM_ng, DIM_nh};
    int nmax = 1;
    for (int b = 0; b < B_COUNT; b++) {
        long n = 0;
        for (int i = 0; i <= s->N; i++) {
            n += s->dim[pair_dim[b]][i];
            if (s->dim[pair_dim[b]][i] > nmax) nmax = s->dim[pair_dim[b]][i];
        }
        s->raw_lo[b] = calloc((size_t)n + 1, sizeof(double));
        s->raw_up[b] = calloc((size_t)n + 1, sizeof(double));
        s->off[b] = calloc((size_t)n + 1, sizeof(double));
        if (!s->raw_lo[b] || !s->raw_up[b] || !s->off[b]) return -1;
        s->bounds_dirty[b] = false;
    }
    s->stand_lo = calloc((size_t)nmax, sizeof(double));
    s->stand_up = calloc((size_t)nmax, sizeof(double));
    s->off_p = calloc((size_t)s->N + 2, sizeof(long));
    if (!s->off_p) return -1;
    for (int i = 0; i <= s->N; i++) s->off_p[i + 1] = s->off_p[i] + DIM(s, np, i);
    s->p_copy = calloc((size_t)s->off_p[s->N + 1] + 1, sizeof(double));
    s->p_dirty = true;
    return (s->stand_lo && s->stand_up && s->p_copy) ? 0 : -1;
}

static int create_plan_and_dims(cfmpc_solver *s)
{
    int N = s->N, n1 = N + 1;
    s->plan = ocp_nlp_plan_create(N);
    if (!s->plan) return -1;
    s->plan->nlp_solver = s->iopt[IO_driven] ? SQP_RTI : SQP;
    s->plan->ocp_qp_solver_plan.qp_solver = PARTIAL_CONDENSING_HPIPM;
    s->plan->regularization = s->iopt[IO_regularize] == 1 ? PROJECT : NO_REGULARIZE;
    for (int i = 0; i <= N; i++) {
        s->plan->nlp_cost[i] = s->iopt[IO_cost_external] ? EXTERNAL : NONLINEAR_LS;
        s->plan->nlp_constraints[i] = BGH;
    }
    for (int i = 0; i < N; i++) {
        s->plan->nlp_dynamics[i] = DISCRETE_MODEL;
        s->plan->sim_solver_plan[i].sim_solver = INVALID_SIM_SOLVER;
    }
    s->config = ocp_nlp_config_create(*s->plan);
    if (!s->config) return -1;
    s->dims = ocp_nlp_dims_create(s->config);
    if (!s->dims) return -1;
    int *zeros = calloc((size_t)n1, sizeof(int));
    int *ns = calloc((size_t)n1, sizeof(int));
    if (!zeros || !ns) {
        free(zeros);
        free(ns);
        return -1;
    }
    for (int i = 0; i < n1; i++)
        ns[i] = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
    ocp_nlp_dims_set_opt_vars(s->config, s->dims, "nx", s->dim[DIM_nx]);
    ocp_nlp_dims_set_opt_vars(s->config, s->dims, "nu", s->dim[DIM_nu]);
    ocp_nlp_dims_set_opt_vars(s->config, s->dims, "nz", zeros);
    ocp_nlp_dims_set_opt_vars(s->config, s->dims, "ns", ns);
    free(zeros);
    free(ns);
    static const char *const cnames[] = {"nbx", "nbu", "ng", "nh", "nsbx", "nsbu", "nsg", "nsh"};
    static const int cdims[] = {DIM_nbx, DIM_nbu, DIM_ng, DIM_nh,
                                DIM_nsbx, DIM_nsbu, DIM_nsg, DIM_nsh};
    for (int i = 0; i <= N; i++) {
        if (!s->iopt[IO_cost_external])
            ocp_nlp_dims_set_cost(s->config, s->dims, i, "ny", &DIM(s, ny, i));
        for (int k = 0; k < 8; k++)
            ocp_nlp_dims_set_constraints(s->config, s->dims, i, cnames[k], &s->dim[cdims[k]][i]);
    }
    ocp_nlp_dims_set_constraints(s->config, s->dims, 0, "nbxe", &DIM(s, nx, 0));
    return 0;
}


/* Model functions, index sets, default W (identity until Python sets the real one). */
static int set_model(cfmpc_solver *s)
{
    int N = s->N;
    for (int i = 0; i < N; i++) ocp_nlp_in_set(s->config, s->dims, s->in, i, "Ts", &s->Ts[i]);
    /* cost_scaling: stage i < N's cost times Ts_i, as acados' Python interface does by
     * default; the terminal stage keeps the cost module's default 1. acados v0.2.2 applies
     * it (NONLINEAR_LS and EXTERNAL alike) to the cost value, its gradient (slack part
     * included: z and Z s), the Gauss-Newton / external Hessian and the QP's slack Hessian
     * Z, so everything the glue reads from acados (the cost of iterate_cost and of the
     * stats, the residuals, the QP Hessians it projects) is scaled with it. */
    if (s->iopt[IO_cost_scaling])
        for (int i = 0; i < N; i++)
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "scaling", &s->Ts[i]);
    for (int i = 0; i <= N; i++) {
        external_function_param_casadi **f = s->fun + i * FUN_COUNT;
        if (i < N) {
            ocp_nlp_dynamics_model_set(s->config, s->dims, s->in, i, "disc_dyn_fun", f[FUN_DYN]);
            ocp_nlp_dynamics_model_set(s->config, s->dims, s->in, i, "disc_dyn_fun_jac",
                                       f[FUN_DYN_JAC]);
        }
        if (s->iopt[IO_cost_external]) {
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "ext_cost_fun", f[FUN_Y]);
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "ext_cost_fun_jac_hess",
                                   f[FUN_Y_JAC]);
        } else {
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "nls_y_fun", f[FUN_Y]);
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "nls_y_fun_jac", f[FUN_Y_JAC]);
        }
        if (DIM(s, nh, i) > 0) {
            ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, "nl_constr_h_fun",
                                          f[FUN_H]);
            ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, "nl_constr_h_fun_jac",
                                          f[FUN_H_JAC]);
        }
        int ny = DIM(s, ny, i);
        if (s->iopt[IO_cost_external]) {
            /* yref = 0, w = 1 in the parameter tail (shared by the stage's functions) */
            double *pe = cfmpc_stage_params(s, i);
            if (pe) {
                for (int j = 0; j < ny; j++) pe[DIM(s, np, i) + j] = 0.0;
                for (int j = 0; j < ny; j++) pe[DIM(s, np, i) + ny + j] = 1.0;
            }
        } else if (ny > 0) {
            memset(s->scratch, 0, sizeof(double) * (size_t)(ny * ny));
            for (int j = 0; j < ny; j++) s->scratch[j * ny + j] = 1.0;
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "W", s->scratch);
        }
        if (DIM(s, nbx, i) > 0)
            ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, "idxbx",
                                          s->idxbx + s->off_idxbx[i]);
        if (DIM(s, nbu, i) > 0)
            ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, "idxbu",
                                          s->idxbu + s->off_idxbu[i]);
        int *sp = s->idxs + s->off_idxs[i];
        static const char *const snames[] = {"idxsbu", "idxsbx", "idxsg", "idxsh"};
        static const int sdims[] = {DIM_nsbu, DIM_nsbx, DIM_nsg, DIM_nsh};
        for (int k = 0; k < 4; k++) {
            int n = s->dim[sdims[k]][i];
            if (n > 0) ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, snames[k], sp);
            sp += n;
        }
    }
    int *idxbxe = malloc(sizeof(int) * (size_t)(DIM(s, nx, 0) > 0 ? DIM(s, nx, 0) : 1));
    if (!idxbxe) return -1;
    for (int j = 0; j < DIM(s, nx, 0); j++) idxbxe[j] = j;
    ocp_nlp_constraints_model_set(s->config, s->dims, s->in, 0, "idxbxe", idxbxe);
    free(idxbxe);
    return 0;
}

/* Creates a solver. dims: (N+1) x DIM_COUNT row-major (CFMPC_DIMS order); idx: per stage
 * idxbx, idxbu, idxsbu, idxsbx, idxsg, idxsh concatenated (the slack order); Ts: N+1 (last ignored);
 * stage_model: N+1 indices into fun_names, which holds n_models * FUN_COUNT symbol names
 * ("" where a function is absent). Returns NULL and a message in err on failure. */
cfmpc_solver *cfmpc_solver_create(const char *lib_path, int N, const int *dims, const int *idx,
                                  const double *Ts, const int *stage_model, int n_models,
                                  const char **fun_names, const int *iopt, const double *dopt,
                                  char *err, int errlen)
{
    if (N < 1 || !lib_path || !dims || !idx || !Ts || !stage_model || !fun_names || !iopt ||
        !dopt) {
        cfmpc_set_err(err, errlen, "invalid arguments");
        return NULL;
    }
    cfmpc_solver *s = calloc(1, sizeof *s);
    if (!s) {
        cfmpc_set_err(err, errlen, "out of memory");
        return NULL;
    }
    s->devnull = -1;
    s->N = N;
    memcpy(s->iopt, iopt, sizeof s->iopt);
    memcpy(s->dopt, dopt, sizeof s->dopt);
    int n1 = N + 1;
#define FAIL(...)                                       \
    do {                                                \
        cfmpc_set_err(err, errlen, __VA_ARGS__);        \
        cfmpc_solver_destroy(s);                        \
        return NULL;                                    \
    } while (0)
    for (int j = 0; j < DIM_COUNT; j++) {
        s->dim[j] = malloc(sizeof(int) * (size_t)n1);
        if (!s->dim[j]) FAIL("out of memory");
        for (int i = 0; i < n1; i++) s->dim[j][i] = dims[DIM_COUNT * i + j];
    }
    if (DIM(s, nu, N) != 0) FAIL("terminal stage must have nu = 0");
    if (!cfmpc_init_var_ready())
        FAIL("HPIPM's d_ocp_qp_init_var not found in the loaded libhpipm.so (cfmpc_init_var.c)");
    s->Ts = malloc(sizeof(double) * (size_t)n1);
    s->fun = calloc((size_t)n1 * FUN_COUNT, sizeof *s->fun);
    s->bnd = calloc((size_t)n1, sizeof *s->bnd);
    size_t scratch = 1;
    int nux_max = 1;
    for (int i = 0; i < n1; i++) {
        size_t ny = (size_t)DIM(s, ny, i), nux = (size_t)(DIM(s, nu, i) + DIM(s, nx, i));
        size_t ng = (size_t)DIM(s, ng, i);
        if (ny * ny > scratch) scratch = ny * ny;
        if (nux * nux > scratch) scratch = nux * nux;
        if (ng * nux > scratch) scratch = ng * nux;
        if ((int)nux > nux_max) nux_max = (int)nux;
    }
    s->scratch = calloc(scratch, sizeof(double));
    s->iter_rows = iopt[IO_max_iter] > 0 ? iopt[IO_max_iter] : 1;
    s->iter_stats = calloc((size_t)s->iter_rows * IC_COUNT, sizeof(double));
    if (iopt[IO_regularize] == 2) {
        s->proj_work = calloc(1, cfmpc_project_work_size(nux_max) + 8);
        s->proj_mat = calloc((size_t)nux_max * (size_t)nux_max, sizeof(double));
        if (!s->proj_work || !s->proj_mat) FAIL("out of memory");
    }
    if (!s->Ts || !s->fun || !s->bnd || !s->scratch || !s->iter_stats)
        FAIL("out of memory");
    if (copy_index_sets(s, idx) != 0 || alloc_bounds(s) != 0) FAIL("out of memory");
    for (int i = 0; i < n1; i++) s->Ts[i] = (i < N) ? Ts[i] : 1.0;

    s->dl = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (!s->dl) {
        const char *e = dlerror();
        FAIL("cannot load '%s': %s", lib_path, e ? e : "?");
    }
    if (cfmpc_load_functions(s, stage_model, n_models, fun_names, err, errlen) != 0) {
        cfmpc_solver_destroy(s);
        return NULL;
    }
    if (create_plan_and_dims(s) != 0) FAIL("creating the acados plan/config/dims failed");
    s->in = ocp_nlp_in_create(s->config, s->dims);
    if (!s->in) FAIL("ocp_nlp_in_create failed");
    if (set_model(s) != 0) FAIL("out of memory");
    s->opts = ocp_nlp_solver_opts_create(s->config, s->dims);
    if (!s->opts) FAIL("ocp_nlp_solver_opts_create failed");
    apply_options(s);
    s->out = ocp_nlp_out_create(s->config, s->dims);
    if (!s->out) FAIL("ocp_nlp_out_create failed");
    s->solver = ocp_nlp_solver_create(s->config, s->dims, s->opts);
    if (!s->solver) FAIL("ocp_nlp_solver_create failed");
    int st = ocp_nlp_precompute(s->solver, s->in, s->out);
    if (st != 0) FAIL("ocp_nlp_precompute failed with status %d", st);
    s->devnull = open("/dev/null", O_WRONLY | O_CLOEXEC);
    s->duals_valid = false;
#undef FAIL
    return s;
}

void cfmpc_solver_destroy(cfmpc_solver *s)
{
    if (!s) return;
    if (s->solver) ocp_nlp_solver_destroy(s->solver);
    if (s->opts) ocp_nlp_solver_opts_destroy(s->opts);
    if (s->out) ocp_nlp_out_destroy(s->out);
    if (s->in) ocp_nlp_in_destroy(s->in);
    if (s->dims) ocp_nlp_dims_destroy(s->dims);
    if (s->config) ocp_nlp_config_destroy(s->config);
    if (s->plan) ocp_nlp_plan_destroy(s->plan);
    if (s->fun) {
        for (int i = 0; i < (s->N + 1) * FUN_COUNT; i++) {
            if (s->fun[i]) {
                external_function_param_casadi_free(s->fun[i]);
                free(s->fun[i]);
            }
        }
        free(s->fun);
    }
    if (s->dl) dlclose(s->dl);
    if (s->devnull >= 0) close(s->devnull);
    for (int j = 0; j < DIM_COUNT; j++) free(s->dim[j]);
    for (int b = 0; b < B_COUNT; b++) {
        free(s->raw_lo[b]);
        free(s->raw_up[b]);
        free(s->off[b]);
    }
    free(s->p_copy);
    free(s->off_p);
    free(s->bnd);
    free(s->bnd_arg);
    free(s->bnd_res);
    free(s->bnd_iw);
    free(s->bnd_w);
    free(s->bnd_out);
    free(s->stand_lo);
    free(s->stand_up);
    free(s->idxbx);
    free(s->idxbu);
    free(s->idxs);
    free(s->off_idxbx);
    free(s->off_idxbu);
    free(s->off_idxs);
    free(s->Ts);
    free(s->scratch);
    free(s->iter_stats);
    free(s->proj_work);
    free(s->proj_mat);
    free(s);
}
