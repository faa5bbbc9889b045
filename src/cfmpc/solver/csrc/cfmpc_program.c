/* A tick in one crossing: a fixed list of steps (generated functions, strided copies,
 * finiteness checks), then the sends, the solve and the results (cfmpc/solver/program.py
 * builds the list once; every pointer in it stays valid while it exists). */
#include <string.h>

#include "cfmpc_glue.h"

static int run_op(const cfmpc_op *op)
{
    switch (op->op) {
        case CFMPC_OP_CALL: {
            int (*fn)(const double **, double **, int *, double *, int) = op->fn;
            return fn((const double **)op->a, (double **)op->b, (int *)op->c, (double *)op->d,
                      0) == 0 ? 0 : -1;
        }
        case CFMPC_OP_COPY: {
            double *dst = op->a;
            const double *src = op->b;
            size_t bytes = (size_t)op->n * sizeof(double);
            for (long r = 0; r < op->rows; r++)
                memcpy(dst + r * op->dst_stride, src + r * op->src_stride, bytes);
            return 0;
        }
        case CFMPC_OP_CHECK: {
            const double *p = op->a;
            /* x - x is 0 for a finite x and NaN otherwise */
            double acc = 0.0;
            for (long k = 0; k < op->n; k++) acc += p[k] - p[k];
            return acc == 0.0 ? 0 : -1;
        }
        default:
            return -2;
    }
}

/* Runs ops[0 .. n_ops) (op_s[k]: its wall time, s), then cfmpc_set_many of the n_fields
 * fields, cfmpc_solve into stats and cfmpc_results into x, u and iter (stats' rows rows).
 * where[0]: 0 a step failed, 1 a send failed, 2 the solve ran (its status is returned);
 * where[1]: the failed step's or field's index. A failed step or send returns its code
 * (< 0) and solves nothing. */
int cfmpc_tick(cfmpc_solver *s, const cfmpc_op *ops, int n_ops, double *op_s, int n_fields,
               const int *fields, const double *const *data, const long *lens, double *stats,
               double *x, long nx, double *u, long nu, double *iter, int *where)
{
    if (!s || (n_ops > 0 && (!ops || !op_s)) || !stats || !where) return -1;
    where[0] = 0;
    where[1] = -1;
    for (int k = 0; k < n_ops; k++) {
        double t0 = cfmpc_now_s();
        int rc = run_op(ops + k);
        op_s[k] = cfmpc_now_s() - t0;
        if (rc != 0) {
            where[1] = k;
            return rc;
        }
    }
    where[0] = 1;
    int bad = -1;
    int rc = cfmpc_set_many(s, n_fields, fields, data, lens, &bad);
    if (rc != 0) {
        where[1] = bad;
        return rc;
    }
    where[0] = 2;
    int status = cfmpc_solve(s, stats);
    int rows = (int)stats[S_rows];
    if (cfmpc_results(s, x, nx, u, nu, iter, rows) != 0) stats[S_rows] = 0.0;
    return status;
}
