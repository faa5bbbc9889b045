/* HPIPM's QP start with a configurable floor for the dual warm start.
 *
 * With warm_start = 2 (primal and dual), HPIPM v0.2.2's d_ocp_qp_init_var keeps the given
 * multipliers lam and slacks t but raises every one below 0.1 to 0.1, a constant of its
 * source. Within one SQP solve the QPs of iterations 2, 3, ... differ little from the one
 * before, whose solution has most products lam t near the last barrier parameter: lifting
 * them to at least 0.01 throws that away (on the walk's QPs 2 and 3, 2.9 and 2.5 HPIPM
 * iterations with 0.1, 1.6 and 1.3 with 1e-4; docs/results/speed/README.md).
 *
 * This library defines the same exported symbol. HPIPM calls d_ocp_qp_init_var from
 * d_ocp_qp_ipm_solve through its PLT, and the dynamic linker resolves that reference to the
 * first definition in libhpipm's lookup scope, which is this library (loaded first, with
 * libhpipm.so as a dependency; the same mechanism as cfmpc_vecnrm.c). For warm_start = 2 it
 * does what HPIPM's own code does (tests/solver/test_warm_start_floor.py checks the two bit
 * for bit), with the floor the glue's driven SQP set for the current QP; any other warm start
 * goes to HPIPM's own function. */
#include <dlfcn.h>
#include <stddef.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"

#include "cfmpc_glue.h"


typedef void (*init_var_fn)(struct d_ocp_qp *, struct d_ocp_qp_sol *, struct d_ocp_qp_ipm_arg *,
                            struct d_ocp_qp_ipm_ws *);

static _Thread_local double ws_floor = HPIPM_WS_FLOOR;
static _Thread_local int ws_delegate = 0;
static long n_calls = 0;

/* HPIPM's own d_ocp_qp_init_var (found through libhpipm's handle, so not this one). */
static init_var_fn hpipm_init_var(void)
{
    static init_var_fn fn = NULL;
    if (!fn) {
        void *h = dlopen("libhpipm.so", RTLD_NOLOAD | RTLD_LAZY);
        init_var_fn f = h ? (init_var_fn)dlsym(h, "d_ocp_qp_init_var") : NULL;
        if (h) dlclose(h);
        if (f != d_ocp_qp_init_var) fn = f;
    }
    return fn;
}

void d_ocp_qp_init_var(struct d_ocp_qp *qp, struct d_ocp_qp_sol *qp_sol,
                       struct d_ocp_qp_ipm_arg *arg, struct d_ocp_qp_ipm_ws *ws)
{
    __atomic_fetch_add(&n_calls, 1, __ATOMIC_RELAXED);
    if (arg->warm_start != 2 || ws_delegate) {
        init_var_fn own = hpipm_init_var();
        if (own) {
            own(qp, qp_sol, arg, ws);
            return;
        }
        /* unreachable once cfmpc_init_var_ready() held (checked at solver creation) */
    }
    const double floor = ws_floor;
    const int N = qp->dim->N;
    for (int i = 0; i <= N; i++) {
        const int n = 2 * qp->dim->nb[i] + 2 * qp->dim->ng[i] + 2 * qp->dim->ns[i];
        double *lam = qp_sol->lam[i].pa, *t = qp_sol->t[i].pa;
        for (int j = 0; j < n; j++) {
            if (lam[j] < floor) lam[j] = floor;
            if (t[j] < floor) t[j] = floor;
        }
    }
}

void cfmpc_set_warm_start_floor(double floor)
{
    ws_floor = floor > 0.0 ? floor : HPIPM_WS_FLOOR;
}

int cfmpc_init_var_ready(void) { return hpipm_init_var() != NULL; }

long cfmpc_init_var_calls(void) { return __atomic_load_n(&n_calls, __ATOMIC_RELAXED); }

void cfmpc_init_var_delegate(int on) { ws_delegate = on != 0; }
