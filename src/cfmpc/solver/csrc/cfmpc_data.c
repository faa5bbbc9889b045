/* Run-time data of a cfmpc solver: fields set and read as arrays concatenated over stages.
 *
 * Bounds may be infinite. acados v0.2.2 does not mask infinite bounds (huge finite stand-ins
 * stall HPIPM), so the glue keeps the raw bounds and, before each solve, sends acados a finite
 * stand-in for every infinite side (the other side -/+ stand_in, or +-stand_in when both are
 * infinite) and, with mask_bounds, zeroes that side in the QP's constraint mask (HPIPM
 * d_mask): HPIPM then ignores it. Both sides infinite = a row that is inactive this tick
 * (e.g. a swing foot's no-slip row).
 */
#include <math.h>
#include <string.h>

#include "acados/ocp_qp/ocp_qp_common.h"
#include "blasfeo_d_aux.h"
#include "cfmpc_glue.h"

/* Expected total length of a data field (sum over stages), -1 for an unknown field. */
long cfmpc_field_len(const cfmpc_solver *s, int field)
{
    if (!s) return -1;
    long n = 0;
    for (int i = 0; i <= s->N; i++) {
        long nx = DIM(s, nx, i), nu = DIM(s, nu, i), ng = DIM(s, ng, i);
        (void)nx;
        long nb = DIM(s, nbx, i) + DIM(s, nbu, i), nh = DIM(s, nh, i);
        long ns = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
        switch (field) {
            case F_p: n += DIM(s, np, i); break;
            case F_yref: n += DIM(s, ny, i); break;
            case F_W: n += (long)DIM(s, ny, i) * DIM(s, ny, i); break;
            case F_w: n += DIM(s, ny, i); break;
            case F_lbx: case F_ubx: n += DIM(s, nbx, i); break;
            case F_lbu: case F_ubu: n += DIM(s, nbu, i); break;
            case F_lg: case F_ug: n += ng; break;
            case F_lh: case F_uh: n += nh; break;
            case F_zl: case F_zu: case F_Zl: case F_Zu: case F_sl: case F_su: n += ns; break;
            case F_x0: n += i == 0 ? DIM(s, nbx, 0) : 0; break; /* stage 0: x boxes = all x */
            case F_x: n += nx; break;
            case F_u: n += nu; break;
            case F_pi: n += (i < s->N) ? DIM(s, nx, i + 1) : 0; break;
            case F_lam: case F_t: n += 2 * (nb + ng + nh + ns); break;
            default: return -1;
        }
    }
    return n;
}

static int pair_of(int field, bool *upper)
{
    *upper = (field == F_ubu || field == F_ubx || field == F_ug || field == F_uh);
    switch (field) {
        case F_lbu: case F_ubu: return B_BU;
        case F_lbx: case F_ubx: return B_BX;
        case F_lg: case F_ug: return B_G;
        case F_lh: case F_uh: return B_H;
        default: return -1;
    }
}

static int pair_len(const cfmpc_solver *s, int pair, int i)
{
    switch (pair) {
        case B_BU: return DIM(s, nbu, i);
        case B_BX: return DIM(s, nbx, i);
        case B_G: return DIM(s, ng, i);
        default: return DIM(s, nh, i);
    }
}

/* Sets one field on every stage from a concatenated array.
 * Field w: the diagonal of W (cfmpc_set_w_diag). Field x0: stage 0's x (its x-box bounds,
 * both sides; the rest of lbx / ubx is kept).
 * Returns 0, or -1 (unknown field / bad pointer) / -2 (wrong length) / -5 (a full W with the
 * external cost form). */
int cfmpc_set(cfmpc_solver *s, int field, const double *data, long n)
{
    if (!s || !data) return -1;
    long want = cfmpc_field_len(s, field);
    if (want < 0 || field == F_sl || field == F_su || field == F_lam || field == F_t) return -1;
    if (n != want) return -2;
    if (field == F_w) return cfmpc_set_w_diag(s, data, n);
    if (field == F_x0) {
        memcpy(s->raw_lo[B_BX], data, sizeof(double) * (size_t)n);
        memcpy(s->raw_up[B_BX], data, sizeof(double) * (size_t)n);
        s->bounds_dirty[B_BX] = true;
        return 0;
    }
    bool upper;
    int pair = pair_of(field, &upper);
    if (pair >= 0) {
        memcpy(upper ? s->raw_up[pair] : s->raw_lo[pair], data, sizeof(double) * (size_t)n);
        s->bounds_dirty[pair] = true;
        return 0;
    }
    if (field == F_p) {
        memcpy(s->p_copy, data, sizeof(double) * (size_t)n);
        s->p_dirty = true;
    }
    ocp_nlp_config *c = s->config;
    ocp_nlp_dims *d = s->dims;
    const double *ptr = data;
    for (int i = 0; i <= s->N; i++) {
        void *v = (void *)ptr;
        int nx = DIM(s, nx, i), nu = DIM(s, nu, i), ny = DIM(s, ny, i);
        int ns = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
        switch (field) {
            case F_p: {
                int np = DIM(s, np, i);
                /* the stage's functions share one buffer (share_params), which with the
                 * external cost form holds yref and w after p: copy p only */
                double *pe = np > 0 ? cfmpc_stage_params(s, i) : NULL;
                if (pe) memcpy(pe, ptr, sizeof(double) * (size_t)np);
                ptr += np;
                break;
            }
            case F_yref:
                if (ny && s->iopt[IO_cost_external]) {
                    double *pe = cfmpc_stage_params(s, i);
                    if (pe) memcpy(pe + DIM(s, np, i), ptr, sizeof(double) * (size_t)ny);
                } else if (ny) {
                    ocp_nlp_cost_model_set(c, d, s->in, i, "yref", v);
                }
                ptr += ny;
                break;
            case F_W:
                if (s->iopt[IO_cost_external]) return -5; /* a full W needs the NLS cost */
                if (ny) ocp_nlp_cost_model_set(c, d, s->in, i, "W", v);
                ptr += (long)ny * ny;
                break;
            case F_zl: case F_zu: case F_Zl: case F_Zu: {
                static const char *names[4] = {"zl", "zu", "Zl", "Zu"};
                if (ns) ocp_nlp_cost_model_set(c, d, s->in, i, names[field - F_zl], v);
                ptr += ns;
                break;
            }
            case F_x:
                ocp_nlp_out_set(c, d, s->out, i, "x", v);
                ptr += nx;
                break;
            case F_u:
                if (nu) ocp_nlp_out_set(c, d, s->out, i, "u", v);
                ptr += nu;
                break;
            case F_pi:
                if (i < s->N) {
                    ocp_nlp_out_set(c, d, s->out, i, "pi", v);
                    ptr += DIM(s, nx, i + 1);
                }
                break;
            default:
                return -1;
        }
    }
    return 0;
}

/* Sets W = diag(w) on every stage (w concatenated, ny per stage). */
int cfmpc_set_w_diag(cfmpc_solver *s, const double *w, long n)
{
    if (!s || !w) return -1;
    if (n != cfmpc_field_len(s, F_yref)) return -2;
    const double *ptr = w;
    for (int i = 0; i <= s->N; i++) {
        int ny = DIM(s, ny, i);
        if (ny && s->iopt[IO_cost_external]) {
            double *pe = cfmpc_stage_params(s, i);
            if (pe) memcpy(pe + DIM(s, np, i) + ny, ptr, sizeof(double) * (size_t)ny);
        } else if (ny) {
            memset(s->scratch, 0, sizeof(double) * (size_t)(ny * ny));
            for (int j = 0; j < ny; j++) s->scratch[j * ny + j] = ptr[j];
            ocp_nlp_cost_model_set(s->config, s->dims, s->in, i, "W", s->scratch);
        }
        ptr += ny;
    }
    return 0;
}

/* Offset of pair `pair` in the lower half of a stage's QP constraint vector d:
 * d = [lbu, lbx, lg, lh, ubu, ubx, ug, uh, ls, us] (acados BGH: nb = nbu + nbx first, then
 * the QP's general rows ng + nh). */
static int d_offset(const cfmpc_solver *s, int pair, int i)
{
    switch (pair) {
        case B_BU: return 0;
        case B_BX: return DIM(s, nbu, i);
        case B_G: return DIM(s, nbu, i) + DIM(s, nbx, i);
        default: return DIM(s, nbu, i) + DIM(s, nbx, i) + DIM(s, ng, i);
    }
}

/* After new parameters: evaluates every stage's bnd_fun, sets the linear rows' C and D and
 * keeps the expressions' offsets (stage 0 has no x-box offsets: x0 fixes x). */
static int update_offsets(cfmpc_solver *s)
{
    long o[B_COUNT] = {0, 0, 0, 0};
    for (int i = 0; i <= s->N; i++) {
        cfmpc_cfun *b = &s->bnd[i];
        double *res = s->bnd_out;
        for (int k = 0; k < 5; k++) {
            s->bnd_res[k] = res;
            res += b->rows[k];
        }
        s->bnd_arg[0] = s->p_copy + s->off_p[i];
        if (b->fn(s->bnd_arg, s->bnd_res, s->bnd_iw, s->bnd_w, 0) != 0) return -4;
        int nbx = DIM(s, nbx, i), nbu = DIM(s, nbu, i), ng = DIM(s, ng, i);
        if (i > 0) memcpy(s->off[B_BX] + o[B_BX], s->bnd_res[0], sizeof(double) * (size_t)nbx);
        else memset(s->off[B_BX] + o[B_BX], 0, sizeof(double) * (size_t)nbx);
        memcpy(s->off[B_BU] + o[B_BU], s->bnd_res[1], sizeof(double) * (size_t)nbu);
        memcpy(s->off[B_G] + o[B_G], s->bnd_res[2], sizeof(double) * (size_t)ng);
        if (ng > 0) {
            if (DIM(s, nx, i) > 0)
                ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, "C", s->bnd_res[3]);
            if (DIM(s, nu, i) > 0)
                ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, "D", s->bnd_res[4]);
        }
        o[B_BX] += nbx;
        o[B_BU] += nbu;
        o[B_G] += ng;
    }
    return 0;
}

/* Before a solve: new parameters update the offsets and C, D; changed bounds (or offsets) go
 * to acados as bound - offset with finite stand-ins for infinite sides, and into the QP
 * masks. Returns 0, -3 when a finite lower bound exceeds its upper bound, -4 when a bnd_fun
 * evaluation failed. */
int cfmpc_flush(cfmpc_solver *s)
{
    static const char *const lo_name[B_COUNT] = {"lbu", "lbx", "lg", "lh"};
    static const char *const up_name[B_COUNT] = {"ubu", "ubx", "ug", "uh"};
    if (s->p_dirty) {
        if (update_offsets(s) != 0) return -4;
        s->p_dirty = false;
        s->bounds_dirty[B_BU] = s->bounds_dirty[B_BX] = s->bounds_dirty[B_G] = true;
    }
    bool any = false;
    for (int b = 0; b < B_COUNT; b++) any = any || s->bounds_dirty[b];
    if (!any) return 0;
    ocp_nlp_memory *mem = cfmpc_nlp_mem(s);
    ocp_qp_in *qp = mem->qp_in;
    const double m = s->dopt[DO_stand_in];
    const bool masking = s->iopt[IO_mask_bounds] != 0;
    for (int b = 0; b < B_COUNT; b++) {
        if (!s->bounds_dirty[b]) continue;
        long off = 0;
        for (int i = 0; i <= s->N; i++) {
            int n = pair_len(s, b, i);
            const double *lo = s->raw_lo[b] + off, *up = s->raw_up[b] + off;
            const double *ofs = s->off[b] + off;
            off += n;
            if (n == 0) continue;
            int nb = DIM(s, nbu, i) + DIM(s, nbx, i), ngq = DIM(s, ng, i) + DIM(s, nh, i);
            double *mask = qp->d_mask[i].pa;
            int lo0 = d_offset(s, b, i), up0 = nb + ngq + lo0;
            for (int j = 0; j < n; j++) {
                bool fl = isfinite(lo[j]), fu = isfinite(up[j]);
                if (fl && fu && lo[j] > up[j]) return -3;
                double l = lo[j] - ofs[j], u = up[j] - ofs[j];
                s->stand_lo[j] = fl ? l : (fu ? u - m : -m);
                s->stand_up[j] = fu ? u : (fl ? l + m : m);
                mask[lo0 + j] = (fl || !masking) ? 1.0 : 0.0;
                mask[up0 + j] = (fu || !masking) ? 1.0 : 0.0;
            }
            ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, lo_name[b], s->stand_lo);
            ocp_nlp_constraints_model_set(s->config, s->dims, s->in, i, up_name[b], s->stand_up);
        }
        s->bounds_dirty[b] = false;
    }
    /* the slacks' own bounds (s >= 0) stay in the QP even when the side they soften is
     * masked: a frozen slack would keep its L1 gradient and acados' NLP stationarity residual
     * would never vanish; free, it goes to 0 with its multiplier at the L1 weight */
    return 0;
}

/* Sends n fields at once (one crossing per tick): cfmpc_set of fields[k] with data[k] of
 * lens[k] entries, in order. Returns 0, or the first failure's code with its index in *bad. */
int cfmpc_set_many(cfmpc_solver *s, int n, const int *fields, const double *const *data,
                   const long *lens, int *bad)
{
    if (!s || n < 0 || (n > 0 && (!fields || !data || !lens)) || !bad) return -1;
    for (int k = 0; k < n; k++) {
        int rc = cfmpc_set(s, fields[k], data[k], lens[k]);
        if (rc != 0) {
            *bad = k;
            return rc;
        }
    }
    *bad = -1;
    return 0;
}

/* The results of a solve in one crossing: x and u (cfmpc_get) and min(rows, max_iter) rows
 * of iteration statistics (cfmpc_iter_stats). Returns 0, or cfmpc_get's code. */
int cfmpc_results(cfmpc_solver *s, double *x, long nx, double *u, long nu, double *iter,
                  int rows)
{
    int rc = cfmpc_get(s, F_x, x, nx);
    if (rc == 0) rc = cfmpc_get(s, F_u, u, nu);
    if (rc == 0 && rows > 0) rc = cfmpc_iter_stats(s, iter, rows) < 0 ? -1 : 0;
    return rc;
}

/* Copies one field of the current iterate (x, u, pi, sl, su, lam, t) out, concatenated. */
int cfmpc_get(cfmpc_solver *s, int field, double *out, long n)
{
    if (!s || !out) return -1;
    long want = cfmpc_field_len(s, field);
    if (want < 0 || field < F_x) return -1;
    if (n != want) return -2;
    double *ptr = out;
    for (int i = 0; i <= s->N; i++) {
        int ns = DIM(s, nsbx, i) + DIM(s, nsbu, i) + DIM(s, nsg, i) + DIM(s, nsh, i);
        int ni = 2 * (DIM(s, nbx, i) + DIM(s, nbu, i) + DIM(s, ng, i) + DIM(s, nh, i) + ns);
        int len = 0;
        const char *name = NULL;
        switch (field) {
            case F_x: len = DIM(s, nx, i); name = "x"; break;
            case F_u: len = DIM(s, nu, i); name = "u"; break;
            case F_pi: len = (i < s->N) ? DIM(s, nx, i + 1) : 0; name = "pi"; break;
            case F_sl: len = ns; name = "sl"; break;
            case F_su: len = ns; name = "su"; break;
            case F_lam: len = ni; name = "lam"; break;
            case F_t: len = ni; name = "t"; break;
            default: return -1;
        }
        if (len > 0) ocp_nlp_out_get(s->config, s->dims, s->out, i, name, ptr);
        ptr += len;
    }
    return 0;
}

/* Copies stage i's QP Hessian block (nu + nx square, column-major, symmetric from its lower
 * triangle) as the last QP saw it: after the Levenberg-Marquardt term and the
 * regularization. Returns 0, or -1 for a bad stage or pointer. */
int cfmpc_qp_hessian(cfmpc_solver *s, int i, double *out)
{
    if (!s || !out || i < 0 || i > s->N) return -1;
    int n = DIM(s, nu, i) + DIM(s, nx, i);
    ocp_nlp_memory *mem = cfmpc_nlp_mem(s);
    blasfeo_unpack_dmat(n, n, mem->qp_in->RSQrq + i, 0, 0, out, n);
    for (int c = 0; c < n; c++)
        for (int r = 0; r < c; r++) out[r + c * n] = out[c + r * n];
    return 0;
}
