/* Solving with a cfmpc solver.
 *
 * Modes of cfmpc_solve:
 *  - native: acados SQP (nlp_solver SQP without adaptive strategies or cfmpc projection);
 *  - driven: the glue runs the SQP of an acados SQP_RTI solver itself, one iteration per
 *    (preparation, feedback) pair of acados' NLP functions (the steps of its SQP_RTI, called
 *    directly: acados' own entry point re-casts its workspace and zeroes a temporary QP of
 *    the full size on every call, ~0.1 ms per tick here): after the preparation
 *    (linearisation at the current iterate) the NLP residuals are exact, so the glue checks
 *    the stopping tolerances, adds the (fixed or adaptive) Levenberg-Marquardt term, projects
 *    the Hessian blocks (cfmpc projection), sets the adaptive QP tolerances, then runs the
 *    feedback (QP + full step).
 *
 * QP warm start: with qp_warm_start = 2 HPIPM starts from the previous QP's duals and slacks
 * (each clipped to >= 0.1 by HPIPM). After creation, a dual reset or a failed QP those are no
 * valid interior point, so the next QP is warm-started from the primal only (1): HPIPM then
 * initialises every slack and dual strictly positive from the constraints (its own
 * initialisation); 2 resumes after it. A QP that fails from a dual warm start (min-step) is
 * solved again at once from the primal warm start (driven mode). The first QP of a solve
 * uses at most first_qp_warm_start: its duals come from the previous solve's last QP, whose
 * constraints have moved with the new state and linearization point.
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "acados/ocp_nlp/ocp_nlp_sqp_rti.h"
#include "acados/ocp_qp/ocp_qp_hpipm.h"
#include "acados/ocp_qp/ocp_qp_partial_condensing.h"
#include "acados/ocp_qp/ocp_qp_xcond_solver.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_red.h"
#include "blasfeo_d_aux.h"
#include "cfmpc_glue.h"
#include "cfmpc_project.h"

double cfmpc_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Zeros all multipliers and slacks, the soft constraints' slack values (sl, su: the tail
 * of each stage's primal ux = [u, x, sl, su], which no iterate setter writes) included, and
 * resets the QP solver memory (cold start): after it a solve starts as on a new solver. */
void cfmpc_reset_duals(cfmpc_solver *s)
{
    if (!s) return;
    for (int i = 0; i <= s->N; i++) {
        if (i < s->N) blasfeo_dvecse(DIM(s, nx, i + 1), 0.0, s->out->pi + i, 0);
        int ns = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
        int ni = 2 * (DIM(s, nbx, i) + DIM(s, nbu, i) + DIM(s, ng, i) + DIM(s, nh, i) + ns);
        blasfeo_dvecse(ni, 0.0, s->out->lam + i, 0);
        blasfeo_dvecse(ni, 0.0, s->out->t + i, 0);
        if (ns) blasfeo_dvecse(2 * ns, 0.0, s->out->ux + i, DIM(s, nu, i) + DIM(s, nx, i));
    }
    ocp_nlp_solver_reset_qp_memory(s->solver, s->in, s->out);
    s->duals_valid = false;
}

static void add_stats_times(cfmpc_solver *s, double *st, bool lin, bool qp)
{
    double t = 0.0;
    ocp_nlp_get(s->config, s->solver, "time_tot", &t);
    st[S_time_tot] += t;
    if (lin) {
        ocp_nlp_get(s->config, s->solver, "time_lin", &t);
        st[S_time_lin] += t;
    }
    if (qp) {
        ocp_nlp_get(s->config, s->solver, "time_qp_sol", &t);
        st[S_time_qp] += t;
        ocp_nlp_get(s->config, s->solver, "time_qp_solver_call", &t);
        st[S_time_qp_solver] += t;
        ocp_nlp_get(s->config, s->solver, "time_reg", &t);
        st[S_time_reg] += t;
    }
}

static void set_qp_tol(cfmpc_solver *s, const double tol[4])
{
    ocp_nlp_solver_opts_set(s->config, s->opts, "qp_tol_stat", (void *)&tol[0]);
    ocp_nlp_solver_opts_set(s->config, s->opts, "qp_tol_eq", (void *)&tol[1]);
    ocp_nlp_solver_opts_set(s->config, s->opts, "qp_tol_ineq", (void *)&tol[2]);
    ocp_nlp_solver_opts_set(s->config, s->opts, "qp_tol_comp", (void *)&tol[3]);
}

/* The QP warm start of the next QP (see the file comment). */
static int qp_warm_start_now(const cfmpc_solver *s, int k)
{
    int ws = s->iopt[IO_qp_warm_start];
    if (k == 0 && !s->iopt[IO_warm_start_first_qp]) return 0;
    if (ws == 2 && !s->duals_valid) return 1;
    if (k == 0 && s->iopt[IO_first_qp_warm_start] < ws) return s->iopt[IO_first_qp_warm_start];
    return ws;
}

/* acados' inequality residual is |ineq_fun + t| per entry; a masked entry's t is HPIPM's
 * frozen initial value, not a slack of the constraint: leave the masked entries out. */
static double masked_res_ineq(cfmpc_solver *s, ocp_nlp_memory *mem)
{
    double r = 0.0;
    for (int i = 0; i <= s->N; i++) {
        int ns = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
        int ni = 2 * (DIM(s, nbx, i) + DIM(s, nbu, i) + DIM(s, ng, i) + DIM(s, nh, i) + ns);
        const double *res = mem->nlp_res->res_ineq[i].pa, *mask = mem->qp_in->d_mask[i].pa;
        for (int j = 0; j < ni; j++)
            if (mask[j] != 0.0 && fabs(res[j]) > r) r = fabs(res[j]);
    }
    return r;
}

/* The paper's projection regularization (PROJECT: every stage's Hessian block gets its
 * eigenvalues below reg_eps lifted to reg_eps), computed by cfmpc_project_psd on the QP
 * Hessians after the Levenberg-Marquardt term. Returns the number of eigenvalues lifted, or
 * a negative value when a block could not be projected (it is left symmetrised). */
static int project_hessians(cfmpc_solver *s, ocp_nlp_memory *mem)
{
    const double eps = s->dopt[DO_reg_eps];
    int lifted = 0, failed = 0;
    for (int i = 0; i <= s->N; i++) {
        int n = DIM(s, nu, i) + DIM(s, nx, i);
        struct blasfeo_dmat *H = mem->qp_in->RSQrq + i;
        blasfeo_unpack_dmat(n, n, H, 0, 0, s->proj_mat, n);
        int k = cfmpc_project_psd(n, s->proj_mat, n, eps, s->proj_work);
        if (k < 0) {
            failed = 1;
            continue;
        }
        if (k > 0) blasfeo_pack_dmat(n, n, s->proj_mat, n, H, 0, 0);
        lifted += k;
    }
    return failed ? -1 : lifted;
}

/* The driven SQP's steps: the order of acados v0.2.2's SQP_RTI preparation and feedback
 * (ocp_nlp_sqp_rti.c), through acados' public NLP functions. */
typedef struct {
    ocp_nlp_config *config;
    ocp_nlp_dims *dims;
    ocp_nlp_opts *opts;
    ocp_nlp_memory *mem;
    ocp_nlp_workspace *work;
} nlp_parts;

static nlp_parts nlp_parts_of(cfmpc_solver *s)
{
    nlp_parts n = {s->config, s->dims, cfmpc_nlp_opts(s), cfmpc_nlp_mem(s), NULL};
    /* the NLP workspace sits after acados' SQP_RTI workspace header (as its own cast puts it);
     * assigning it only lays out pointers in that memory */
    char *raw = (char *)s->solver->work + sizeof(ocp_nlp_sqp_rti_workspace);
    n.work = ocp_nlp_workspace_assign(n.config, n.dims, n.opts, n.mem, raw);
    ((ocp_nlp_sqp_rti_workspace *)s->solver->work)->nlp_work = n.work;
    return n;
}

/* Once per solve: alias the memory to the submodules and initialise them from the data (what
 * acados' SQP does at the start of a solve). */
static void driven_begin(cfmpc_solver *s, const nlp_parts *n)
{
    ocp_nlp_alias_memory_to_submodules(n->config, n->dims, s->in, s->out, n->opts, n->mem,
                                       n->work);
    ocp_nlp_initialize_submodules(n->config, n->dims, s->in, s->out, n->opts, n->mem, n->work);
    n->mem->sqp_iter = &s->sqp_iter;
}

/* Linearisation at the current iterate: the QP matrices. */
static void driven_prepare(cfmpc_solver *s, const nlp_parts *n, double *st)
{
    double t0 = cfmpc_now_s();
    ocp_nlp_approximate_qp_matrices(n->config, n->dims, s->in, s->out, n->opts, n->mem,
                                    n->work);
    double t = cfmpc_now_s() - t0;
    st[S_time_lin] += t;
    st[S_time_tot] += t;
}

/* The QP without partial condensing's copies. With a condensing horizon of N, acados'
 * partial condensing copies every stage's QP matrices into a block QP of the same shape
 * (and the solution back): ~0.09 ms per QP here. This runs its other steps on the same
 * data: the reduction of the x0 equalities, HPIPM on the reduced QP (the xcond memory's
 * red_qp / red_sol, where the expansion would have put HPIPM's solution, so the dual warm
 * start sees the same values), the restoration into the NLP's QP solution. Returns what
 * acados' HPIPM interface returns; *t_call: HPIPM's time (s). */
static int qp_uncondensed(const nlp_parts *n, double *t_call)
{
    ocp_nlp_memory *mem = n->mem;
    ocp_qp_xcond_solver_memory *xm = mem->qp_solver_mem;
    ocp_qp_xcond_solver_opts *xo = n->opts->qp_solver_opts;
    ocp_qp_partial_condensing_memory *pm = xm->xcond_memory;
    ocp_qp_partial_condensing_opts *po = xo->xcond_opts;
    ocp_qp_hpipm_memory *hm = xm->solver_memory;
    ocp_qp_hpipm_opts *ho = xo->qp_solver_opts;
    ocp_qp_in *red = pm->red_qp;
    ocp_qp_out *sol = pm->red_sol;
    d_ocp_qp_reduce_eq_dof(mem->qp_in, red, po->hpipm_red_opts, pm->hpipm_red_work);
    /* as acados' HPIPM interface: the primal start is the zero step */
    for (int i = 0; i <= red->dim->N; i++)
        blasfeo_dvecse(red->dim->nu[i] + red->dim->nx[i] + 2 * red->dim->ns[i], 0.0,
                       sol->ux + i, 0);
    double t0 = cfmpc_now_s();
    d_ocp_qp_ipm_solve(red, sol, ho->hpipm_opts, hm->hpipm_workspace);
    *t_call = cfmpc_now_s() - t0;
    int hs = 0;
    d_ocp_qp_ipm_get_status(hm->hpipm_workspace, &hs);
    hm->status = hs;
    hm->iter = hm->hpipm_workspace->iter;
    d_ocp_qp_restore_eq_dof(mem->qp_in, sol, mem->qp_out, po->hpipm_red_opts,
                            pm->hpipm_red_work);
    qp_info *info = (qp_info *)mem->qp_out->misc;
    info->num_iter = hm->iter;
    info->solve_QP_time = *t_call;
    info->t_computed = 1;
    return hs == 0 ? ACADOS_SUCCESS : hs == 1 ? ACADOS_MAXITER : hs == 2 ? ACADOS_MINSTEP : hs;
}

/* The QP at the current linearisation and, if it was solved, the full step; returns
 * ACADOS_SUCCESS or ACADOS_QP_FAILURE, the QP solver's own status in *qp_status and its
 * iterations in *qp_iter. */
static int driven_feedback(cfmpc_solver *s, const nlp_parts *n, double *st, int *qp_status,
                           int *qp_iter)
{
    ocp_nlp_config *c = n->config;
    ocp_nlp_memory *mem = n->mem;
    ocp_qp_xcond_solver_config *qp = c->qp_solver;
    double t0 = cfmpc_now_s();
    ocp_nlp_embed_initial_value(c, n->dims, s->in, s->out, n->opts, mem, n->work);
    ocp_nlp_approximate_qp_vectors_sqp(c, n->dims, s->in, s->out, n->opts, mem, n->work);
    double t1 = cfmpc_now_s();
    c->regularize->regularize_hessian(c->regularize, n->dims->regularize, n->opts->regularize,
                                      mem->regularize_mem);
    double t2 = cfmpc_now_s();
    double t_call = 0.0;
    int status;
    if (s->qp_uncondensed) {
        status = qp_uncondensed(n, &t_call);
    } else {
        status = qp->evaluate(qp, n->dims->qp_solver, mem->qp_in, mem->qp_out,
                              n->opts->qp_solver_opts, mem->qp_solver_mem, n->work->qp_work);
        qp->memory_get(qp, mem->qp_solver_mem, "time_qp_solver_call", &t_call);
    }
    double t3 = cfmpc_now_s();
    c->regularize->correct_dual_sol(c->regularize, n->dims->regularize, n->opts->regularize,
                                    mem->regularize_mem);
    double t4 = cfmpc_now_s();
    qp_info *info = NULL;
    ocp_qp_out_get(mem->qp_out, "qp_info", &info);
    *qp_iter = info ? info->num_iter : 0;
    *qp_status = status;
    if (status == ACADOS_SUCCESS || status == ACADOS_MAXITER) {
        double alpha = ocp_nlp_line_search(c, n->dims, s->in, s->out, n->opts, mem, n->work, 0);
        ocp_nlp_update_variables_sqp(c, n->dims, s->in, s->out, n->opts, mem, n->work, alpha);
        status = ACADOS_SUCCESS;
    } else {
        status = ACADOS_QP_FAILURE;
    }
    double t5 = cfmpc_now_s();
    st[S_time_qp] += t3 - t2;
    st[S_time_qp_solver] += t_call;
    st[S_time_reg] += (t2 - t1) + (t4 - t3);
    st[S_time_tot] += t5 - t0;
    return status;
}

/* The NLP cost at the current iterate (for the adaptive LM term). With the external cost form
 * the linearisation just before (driven_prepare) evaluated every stage's cost at this iterate
 * together with its gradient and Hessian, and acados keeps that value, slack terms included,
 * in the stage's cost memory: it is summed, not evaluated again. Otherwise acados' own cost
 * evaluation. */
static double iterate_cost(cfmpc_solver *s, const nlp_parts *n)
{
    if (!s->iopt[IO_cost_external]) {
        ocp_nlp_cost_compute(n->config, n->dims, s->in, s->out, n->opts, n->mem, n->work);
        return n->mem->cost_value;
    }
    double c = 0.0;
    for (int i = 0; i <= s->N; i++)
        c += *n->config->cost[i]->memory_get_fun_ptr(n->mem->cost[i]);
    return c;
}

static int solve_driven(cfmpc_solver *s, double *st)
{
    nlp_parts parts = nlp_parts_of(s);
    ocp_nlp_memory *mem = parts.mem;
    driven_begin(s, &parts);
    const int *io = s->iopt;
    const double *d = s->dopt;
    const bool rti = io[IO_nlp_solver] == 1;
    const int max_iter = rti ? 1 : io[IO_max_iter];
    int status = ACADOS_MAXITER, k = 0, qp_total = 0, qp_status = 0, n_rows = 0;
    double mu = d[DO_lm_mu0], mu_bar = d[DO_lm_mu0];
    double lm = io[IO_adaptive_lm] ? 0.0 : d[DO_lm];
    double qp_tol = d[DO_qp_tol_stat];
    for (k = 0; k < max_iter; k++) {
        s->sqp_iter = k;
        driven_prepare(s, &parts, st);
        ocp_nlp_res_compute(s->dims, s->in, s->out, mem->nlp_res, mem);
        ocp_nlp_res *r = mem->nlp_res;
        if (io[IO_mask_bounds]) r->inf_norm_res_ineq = masked_res_ineq(s, mem);
        double res[4] = {r->inf_norm_res_stat, r->inf_norm_res_eq, r->inf_norm_res_ineq,
                         r->inf_norm_res_comp};
        double *row = s->iter_stats + (size_t)k * IC_COUNT;
        for (int j = 0; j < IC_COUNT; j++) row[j] = 0.0;
        for (int j = 0; j < 4; j++) row[j] = res[j];
        n_rows = k + 1;
        st[S_res_stat] = res[0];
        st[S_res_eq] = res[1];
        st[S_res_ineq] = res[2];
        st[S_res_comp] = res[3];
        if (isnan(res[0]) || isnan(res[1]) || isnan(res[2]) || isnan(res[3])) {
            status = ACADOS_NAN_DETECTED;
            break;
        }
        if (!rti && res[0] < d[DO_tol_stat] && res[1] < d[DO_tol_eq] &&
            res[2] < d[DO_tol_ineq] && res[3] < d[DO_tol_comp]) {
            status = ACADOS_SUCCESS;
            break;
        }
        if (io[IO_adaptive_lm]) {
            /* acados-master rule; the step is always full (fixed_step globalization) */
            if (k > 0) {
                double tmp = mu;
                mu = fmax(d[DO_lm_mu_min], mu_bar / d[DO_lm_lam]);
                mu_bar = tmp;
            }
            lm = d[DO_lm_obj_scalar] * iterate_cost(s, &parts) * mu;
        }
        if (lm > 0.0) {
            for (int i = 0; i <= s->N; i++)
                blasfeo_ddiare(DIM(s, nu, i) + DIM(s, nx, i), lm * s->Ts[i],
                               mem->qp_in->RSQrq + i, 0, 0);
        }
        if (io[IO_regularize] == 2) {
            double t_reg = cfmpc_now_s();
            int lifted = project_hessians(s, mem);
            t_reg = cfmpc_now_s() - t_reg; /* counted as solver time, like acados' own PROJECT */
            st[S_time_reg] += t_reg;
            st[S_time_tot] += t_reg;
            row[IC_reg_lifted] = lifted;
            if (lifted < 0) {
                status = ACADOS_NAN_DETECTED;
                break;
            }
            st[S_reg_lifted] += lifted;
        }
        if (io[IO_adaptive_qp_tol]) {
            double joint = 0.0;
            for (int j = 0; j < 4; j++)
                joint = fmax(joint, fmin(d[DO_qptol_red] * res[j], d[DO_qptol_max]));
            double tol[4] = {fmax(joint, d[DO_qptol_safety] * d[DO_tol_stat]),
                             fmax(joint, d[DO_qptol_safety] * d[DO_tol_eq]),
                             fmax(joint, d[DO_qptol_safety] * d[DO_tol_ineq]),
                             fmax(joint, d[DO_qptol_safety] * d[DO_tol_comp])};
            set_qp_tol(s, tol);
            qp_tol = tol[0];
        }
        int ws = qp_warm_start_now(s, k);
        ocp_nlp_solver_opts_set(s->config, s->opts, "qp_warm_start", &ws);
        int qp_iter = 0, qp_iter_sum = 0;
        const double floor = k == 0 ? d[DO_qp_ws_floor] : d[DO_qp_ws_floor_sqp];
        cfmpc_set_warm_start_floor(floor);
        const long init_calls = cfmpc_init_var_calls();
        int fb = driven_feedback(s, &parts, st, &qp_status, &qp_iter);
        cfmpc_set_warm_start_floor(0.0);
        if (ws == 2 && floor != HPIPM_WS_FLOOR && cfmpc_init_var_calls() == init_calls) {
            /* HPIPM did not start through cfmpc_init_var.c: the floor had no effect */
            status = CFMPC_INIT_VAR_BYPASSED;
            k++;
            break;
        }
        qp_iter_sum += qp_iter;
        if (fb == ACADOS_QP_FAILURE && ws == 2) {
            /* the warm-start duals / slacks were no valid start (HPIPM min-step): the same QP
             * again from the primal warm start (a failed QP leaves the iterate as it was) */
            ws = 1;
            ocp_nlp_solver_opts_set(s->config, s->opts, "qp_warm_start", &ws);
            fb = driven_feedback(s, &parts, st, &qp_status, &qp_iter);
            qp_iter_sum += qp_iter;
        }
        qp_total += qp_iter_sum;
        row[IC_qp_status] = qp_status;
        row[IC_qp_iter] = qp_iter_sum; /* with a retry: both solves */
        row[IC_lm] = lm;
        row[IC_qp_tol] = qp_tol;
        row[IC_qp_warm_start] = ws;
        if (fb == ACADOS_QP_FAILURE) {
            s->duals_valid = false;
            status = ACADOS_QP_FAILURE;
            k++;
            break;
        }
        s->duals_valid = true;
        if (rti) status = ACADOS_SUCCESS;
    }
    st[S_sqp_iter] = k;
    st[S_qp_iter] = qp_total;
    st[S_lm] = lm;
    st[S_qp_tol] = qp_tol;
    st[S_qp_status] = qp_status;
    st[S_rows] = n_rows;
    return status;
}

static int solve_native(cfmpc_solver *s, double *st)
{
    int ws = qp_warm_start_now(s, 1);
    ocp_nlp_solver_opts_set(s->config, s->opts, "qp_warm_start", &ws);
    int status = ocp_nlp_solve(s->solver, s->in, s->out);
    add_stats_times(s, st, true, true);
    s->duals_valid = status != ACADOS_QP_FAILURE;
    int sqp_iter = 0, stat_n = 0;
    double *stat = NULL;
    ocp_nlp_get(s->config, s->solver, "sqp_iter", &sqp_iter);
    ocp_nlp_get(s->config, s->solver, "stat_n", &stat_n);
    ocp_nlp_get(s->config, s->solver, "stat", &stat);
    /* stat row k: residuals of iterate k (cols 0-3); row k+1: status/iterations of QP k */
    int n_res = (status == ACADOS_SUCCESS || status == ACADOS_NAN_DETECTED) ? sqp_iter + 1
                                                                            : sqp_iter;
    int rows = n_res > sqp_iter ? n_res : sqp_iter;
    if (rows > s->iter_rows) rows = s->iter_rows;
    int qp_total = 0;
    for (int k = 0; k < rows; k++) {
        double *row = s->iter_stats + (size_t)k * IC_COUNT;
        for (int j = 0; j < IC_COUNT; j++) row[j] = 0.0;
        if (k < n_res)
            for (int j = 0; j < 4; j++) row[j] = stat[k * stat_n + j];
        if (k < sqp_iter) {
            row[IC_qp_status] = stat[(k + 1) * stat_n + 4];
            row[IC_qp_iter] = stat[(k + 1) * stat_n + 5];
            qp_total += (int)row[IC_qp_iter];
            st[S_qp_status] = row[IC_qp_status];
        }
        row[IC_lm] = s->dopt[DO_lm];
        row[IC_qp_tol] = s->dopt[DO_qp_tol_stat];
        row[IC_qp_warm_start] = ws;
    }
    if (n_res > 0) {
        int k = n_res - 1;
        st[S_res_stat] = stat[k * stat_n + 0];
        st[S_res_eq] = stat[k * stat_n + 1];
        st[S_res_ineq] = stat[k * stat_n + 2];
        st[S_res_comp] = stat[k * stat_n + 3];
    }
    st[S_sqp_iter] = sqp_iter;
    st[S_qp_iter] = qp_total;
    st[S_lm] = s->dopt[DO_lm];
    st[S_qp_tol] = s->dopt[DO_qp_tol_stat];
    st[S_rows] = rows;
    return status;
}

/* Runs one solve; fills stats[S_COUNT]. Returns the acados status, or (nothing solved) -3
 * when a bound pair is inconsistent (finite lower > upper), -4 when bnd_fun failed. */
int cfmpc_solve(cfmpc_solver *s, double *stats)
{
    if (!s || !stats) return -1;
    double t0 = cfmpc_now_s();
    for (int j = 0; j < S_COUNT; j++) stats[j] = 0.0;
    stats[S_res_stat] = stats[S_res_eq] = stats[S_res_ineq] = stats[S_res_comp] = NAN;
    int rc = cfmpc_flush(s);
    if (rc != 0) {
        stats[S_status] = rc;
        return rc;
    }
    /* acados' own SQP prints (e.g. on every max-iteration exit); the driven SQP calls none of
     * acados' printing functions, so only the native one is redirected (4 system calls) */
    int saved = -1;
    if (s->iopt[IO_suppress_stdout] && !s->iopt[IO_driven] && s->devnull >= 0) {
        fflush(stdout);
        saved = dup(STDOUT_FILENO);
        if (saved >= 0) dup2(s->devnull, STDOUT_FILENO);
    }
    int status = s->iopt[IO_driven] ? solve_driven(s, stats) : solve_native(s, stats);
    ocp_nlp_eval_cost(s->solver, s->in, s->out);
    ocp_nlp_memory *mem = cfmpc_nlp_mem(s);
    stats[S_cost] = mem ? mem->cost_value : NAN;
    if (saved >= 0) {
        fflush(stdout);
        dup2(saved, STDOUT_FILENO);
        close(saved);
    }
    stats[S_status] = status;
    stats[S_time_glue] = cfmpc_now_s() - t0;
    return status;
}

/* Per-iteration statistics of the last solve: min(rows, max_iter) rows of IC_COUNT. */
int cfmpc_iter_stats(cfmpc_solver *s, double *out, int rows)
{
    if (!s || !out) return -1;
    int n = rows < s->iter_rows ? rows : s->iter_rows;
    memcpy(out, s->iter_stats, sizeof(double) * (size_t)n * IC_COUNT);
    return n;
}

/* Diagnostics: 0 sends the driven SQP's QPs through acados' partial condensing even with a
 * condensing horizon of N (the path qp_uncondensed replaces), 1 back. Returns 0, -2 for 1
 * with a shorter condensing horizon, -1 for no solver. */
int cfmpc_set_qp_uncondensed(cfmpc_solver *s, int on)
{
    if (!s) return -1;
    if (on && COND_N(s) != s->N) return -2;
    s->qp_uncondensed = on != 0;
    return 0;
}

/* Changes the SQP iteration budget (1 .. the value at creation). */
int cfmpc_set_max_iter(cfmpc_solver *s, int max_iter)
{
    if (!s || max_iter < 1 || max_iter > s->iter_rows) return -1;
    s->iopt[IO_max_iter] = max_iter;
    if (!s->iopt[IO_driven]) ocp_nlp_solver_opts_set(s->config, s->opts, "max_iter", &max_iter);
    return 0;
}
