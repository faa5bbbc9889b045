/* The problem's generated functions, loaded into a cfmpc solver: the casadi-generated
 * dynamics, cost and constraint functions of every stage (each stage its own copy, checked
 * against the declared sizes once), and the bound functions the glue evaluates itself.
 * Part of the solver's creation (cfmpc_create.c calls cfmpc_load_functions).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "acados_c/external_function_interface.h"
#include "cfmpc_glue.h"

static int sp_rows(const int *sp) { return sp ? sp[0] : 0; }
static int sp_cols(const int *sp) { return sp ? sp[1] : 0; }

/* The symbols of one casadi-generated function `name` (its entry point `name``suffix`). */
typedef struct {
    void *fn;
    casadi_work_t work;
    casadi_sparsity_t spi, spo;
    casadi_n_t n_in, n_out;
} casadi_syms;

static int find_casadi(cfmpc_solver *s, const char *name, const char *suffix, int stage,
                       casadi_syms *c, char *err, int errlen)
{
    char sym[512];
    snprintf(sym, sizeof sym, "%s%s", name, suffix);
    c->fn = dlsym(s->dl, sym);
    snprintf(sym, sizeof sym, "%s_work", name);
    c->work = (casadi_work_t)dlsym(s->dl, sym);
    snprintf(sym, sizeof sym, "%s_sparsity_in", name);
    c->spi = (casadi_sparsity_t)dlsym(s->dl, sym);
    snprintf(sym, sizeof sym, "%s_sparsity_out", name);
    c->spo = (casadi_sparsity_t)dlsym(s->dl, sym);
    snprintf(sym, sizeof sym, "%s_n_in", name);
    c->n_in = (casadi_n_t)dlsym(s->dl, sym);
    snprintf(sym, sizeof sym, "%s_n_out", name);
    c->n_out = (casadi_n_t)dlsym(s->dl, sym);
    if (!c->fn || !c->work || !c->spi || !c->spo || !c->n_in || !c->n_out) {
        cfmpc_set_err(err, errlen, "stage %d: function '%s' not found in the generated library",
                      stage, name);
        return -1;
    }
    return 0;
}

/* Loads one generated casadi function (symbol `name`, wrapper `name`_cfmpc) for a stage and
 * checks its signature: inputs (x, u[, z], p), outputs rows/cols as expected. */
static external_function_param_casadi *load_fun(cfmpc_solver *s, const char *name, int kind,
                                                int stage, int nx1, char *err, int errlen)
{
    const int nx = DIM(s, nx, stage), nu = DIM(s, nu, stage), np = FUN_NP(s, stage);
    const bool ext = s->iopt[IO_cost_external] != 0;
    casadi_syms c;
    if (find_casadi(s, name, "_cfmpc", stage, &c, err, errlen)) return NULL;
    casadi_fun_t fn = (casadi_fun_t)c.fn;
    casadi_work_t work = c.work;
    casadi_sparsity_t spi = c.spi, spo = c.spo;
    casadi_n_t n_in = c.n_in, n_out = c.n_out;
    const bool dyn = (kind == FUN_DYN || kind == FUN_DYN_JAC);
    const int want_in = dyn ? 3 : 4;
    const int want_out = (kind == FUN_DYN || kind == FUN_Y || kind == FUN_H) ? 1
                         : (kind == FUN_DYN_JAC)                             ? 2
                         : (kind == FUN_Y_JAC && ext)                        ? 5
                                                                             : 3;
    if (n_in() != want_in || n_out() != want_out) {
        cfmpc_set_err(err, errlen,
                      "stage %d: function '%s' has %d inputs/%d outputs, expected %d/%d", stage,
                      name, n_in(), n_out(), want_in, want_out);
        return NULL;
    }
    const int *sx = spi(0), *su = spi(1), *sp = spi(want_in - 1);
    if (sp_rows(sx) * sp_cols(sx) != nx || sp_rows(su) * sp_cols(su) != nu ||
        sp_rows(sp) * sp_cols(sp) != np || (np > 0 && !sp[2])) {
        cfmpc_set_err(err, errlen,
                      "stage %d: function '%s' takes x/u/p of sizes %d/%d/%d, the stage has "
                      "%d/%d/%d",
                      stage, name, sp_rows(sx) * sp_cols(sx), sp_rows(su) * sp_cols(su),
                      sp_rows(sp) * sp_cols(sp), nx, nu, np);
        return NULL;
    }
    if (!dyn && sp_rows(spi(2)) * sp_cols(spi(2)) != 0) {
        cfmpc_set_err(err, errlen, "stage %d: function '%s' has a non-empty z input", stage,
                      name);
        return NULL;
    }
    /* external cost: f (1 x 1), its gradient ((nu + nx) x 1, checked as the "jacobian") and
     * the Hessian ((nu + nx) square) */
    int rows0 = dyn ? nx1 : (kind == FUN_Y || kind == FUN_Y_JAC) ? (ext ? 1 : DIM(s, ny, stage))
                                                                 : DIM(s, nh, stage);
    if (sp_rows(spo(0)) != rows0 || sp_cols(spo(0)) != 1) {
        cfmpc_set_err(err, errlen, "stage %d: function '%s' returns %dx%d, expected %dx1",
                      stage, name, sp_rows(spo(0)), sp_cols(spo(0)), rows0);
        return NULL;
    }
    if (want_out > 1 && (sp_rows(spo(1)) != nu + nx || sp_cols(spo(1)) != rows0)) {
        cfmpc_set_err(err, errlen, "stage %d: function '%s' jacobian is %dx%d, expected %dx%d",
                      stage, name, sp_rows(spo(1)), sp_cols(spo(1)), nu + nx, rows0);
        return NULL;
    }
    if (ext && kind == FUN_Y_JAC &&
        (sp_rows(spo(2)) != nu + nx || sp_cols(spo(2)) != nu + nx || sp_rows(spo(3)) != 0 ||
         sp_cols(spo(4)) != nu + nx)) {
        cfmpc_set_err(err, errlen, "stage %d: external cost '%s' has a Hessian of %dx%d, "
                      "expected %dx%d", stage, name, sp_rows(spo(2)), sp_cols(spo(2)),
                      nu + nx, nu + nx);
        return NULL;
    }
    external_function_param_casadi *f = calloc(1, sizeof *f);
    if (!f) {
        cfmpc_set_err(err, errlen, "out of memory");
        return NULL;
    }
    f->casadi_fun = fn;
    f->casadi_work = work;
    f->casadi_sparsity_in = spi;
    f->casadi_sparsity_out = spo;
    f->casadi_n_in = n_in;
    f->casadi_n_out = n_out;
    external_function_param_casadi_create(f, np);
    return f;
}

/* The parameter buffer the functions of stage i share (share_params): p, then with the
 * external cost yref and w (FUN_NP doubles); NULL when the stage has no parameters. */
double *cfmpc_stage_params(cfmpc_solver *s, int i)
{
    for (int k = 0; k < FUN_COUNT; k++) {
        external_function_param_casadi *f = s->fun[i * FUN_COUNT + k];
        if (f && f->np > 0) return f->args[f->in_num - 1];
    }
    return NULL;
}

/* Points the parameter input of every function of a stage at the first one's, so that one
 * copy sets them all (cfmpc_set "p", "yref", "w"): each function otherwise keeps its own copy
 * of the stage's parameters (acados v0.2.2). The functions of a stage take the same p
 * (load_fun checked each one's size against FUN_NP). */
static void share_params(external_function_param_casadi **f)
{
    external_function_param_casadi *first = NULL;
    for (int k = 0; k < FUN_COUNT; k++) {
        if (!f[k] || f[k]->np == 0) continue;
        if (!first)
            first = f[k];
        else
            f[k]->args[f[k]->in_num - 1] = first->args[first->in_num - 1];
    }
}

/* Loads the bnd_fun of a stage (called by the glue itself, casadi's own signature) and checks
 * it: input p, outputs bx0 (nbx at stages > 0), bu0 (nbu), g0 (ng), C (ng x nx), D (ng x nu),
 * all dense. Grows the shared work buffers. */
static int load_bnd(cfmpc_solver *s, const char *name, int stage, char *err, int errlen,
                    int sizes[4])
{
    casadi_syms c;
    if (find_casadi(s, name, "", stage, &c, err, errlen)) return -1;
    void *fn = c.fn;
    casadi_work_t work = c.work;
    casadi_sparsity_t spi = c.spi, spo = c.spo;
    casadi_n_t n_in = c.n_in, n_out = c.n_out;
    if (n_in() != 1 || n_out() != 5) {
        cfmpc_set_err(err, errlen, "stage %d: function '%s' has %d inputs/%d outputs, expected 1/5",
                      stage, name, n_in(), n_out());
        return -1;
    }
    const int nx = DIM(s, nx, stage), nu = DIM(s, nu, stage), ng = DIM(s, ng, stage);
    const int want[5][2] = {{-1, 1}, {DIM(s, nbu, stage), 1}, {ng, 1}, {ng, nx}, {ng, nu}};
    const int *sp = spi(0);
    if (sp_rows(sp) * sp_cols(sp) != DIM(s, np, stage)) {
        cfmpc_set_err(err, errlen, "stage %d: function '%s' takes p of size %d, the stage has %d",
                      stage, name, sp_rows(sp) * sp_cols(sp), DIM(s, np, stage));
        return -1;
    }
    cfmpc_cfun *b = &s->bnd[stage];
    for (int k = 0; k < 5; k++) {
        const int *so = spo(k);
        /* casadi's compact form of a dense pattern is {nrow, ncol, 1} (colind[0] is else 0) */
        int r = sp_rows(so), c = sp_cols(so);
        int nnz = !so ? 0 : (so[2] == 1) ? r * c : so[2 + c];
        bool ok = (want[k][0] < 0 || r == want[k][0]) && c == want[k][1] && nnz == r * c;
        if (k == 0 && stage > 0 && r != DIM(s, nbx, stage)) ok = false;
        if (!ok) {
            cfmpc_set_err(err, errlen, "stage %d: function '%s' output %d is %dx%d (%d nonzeros), "
                          "expected a dense %dx%d", stage, name, k, r, c, nnz,
                          k == 0 ? DIM(s, nbx, stage) : want[k][0], want[k][1]);
            return -1;
        }
        b->rows[k] = r * c;
    }
    b->fn = (int (*)(const double **, double **, int *, double *, int))fn;
    b->n_out = 5;
    int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0;
    work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > sizes[0]) sizes[0] = sz_arg;
    if (sz_res > sizes[1]) sizes[1] = sz_res;
    if (sz_iw > sizes[2]) sizes[2] = sz_iw;
    if (sz_w > sizes[3]) sizes[3] = sz_w;
    return 0;
}

int cfmpc_load_functions(cfmpc_solver *s, const int *stage_model, int n_models,
                          const char **fun_names, char *err, int errlen)
{
    int N = s->N;
    int work_sizes[4] = {1, 5, 1, 1};
    for (int i = 0; i <= N; i++) {
        int m = stage_model[i];
        if (m < 0 || m >= n_models) {
            cfmpc_set_err(err, errlen, "stage %d: model index %d out of range", i, m);
            return -1;
        }
        for (int k = 0; k < FUN_COUNT; k++) {
            const char *name = fun_names[m * FUN_COUNT + k];
            if (k == FUN_BND) {
                if (!name || !name[0]) {
                    cfmpc_set_err(err, errlen, "stage %d: missing function bnd_fun", i);
                    return -1;
                }
                if (load_bnd(s, name, i, err, errlen, work_sizes) != 0) return -1;
                continue;
            }
            bool need = (k <= FUN_DYN_JAC) ? (i < N) : (k <= FUN_Y_JAC) ? true
                                                                         : (DIM(s, nh, i) > 0);
            if (!need) continue;
            if (!name || !name[0]) {
                cfmpc_set_err(err, errlen, "stage %d: missing function %d", i, k);
                return -1;
            }
            int nx1 = (i < N) ? DIM(s, nx, i + 1) : 0;
            s->fun[i * FUN_COUNT + k] = load_fun(s, name, k, i, nx1, err, errlen);
            if (!s->fun[i * FUN_COUNT + k]) return -1;
        }
        share_params(s->fun + i * FUN_COUNT);
    }
    long out_max = 1;
    for (int i = 0; i <= N; i++) {
        long tot = 0;
        for (int k = 0; k < 5; k++) tot += s->bnd[i].rows[k];
        if (tot > out_max) out_max = tot;
    }
    s->bnd_arg = calloc((size_t)work_sizes[0], sizeof(double *));
    s->bnd_res = calloc((size_t)work_sizes[1], sizeof(double *));
    s->bnd_iw = calloc((size_t)work_sizes[2], sizeof(int));
    s->bnd_w = calloc((size_t)work_sizes[3], sizeof(double));
    s->bnd_out = calloc((size_t)out_max, sizeof(double));
    if (!s->bnd_arg || !s->bnd_res || !s->bnd_iw || !s->bnd_w || !s->bnd_out) {
        cfmpc_set_err(err, errlen, "out of memory");
        return -1;
    }
    return 0;
}
