/* Eigenvalues of one unreduced symmetric tridiagonal block (values scaled to ||T|| ~ 1;
 * cfmpc_project_internal.h): vectorised Sturm counts, multisection of a group of
 * eigenvalues, the first probes and the count below a shift. */
#include "cfmpc_project.h"
#include "cfmpc_project_internal.h"

#include <math.h>

/* Sturm counts: cnt[l] = number of eigenvalues of the n x n unreduced tridiagonal (d,
 * e2 = squared off-diagonals) below x[l], for NLANE shifts at once, as the number of sign
 * changes of p_{-1} = 1, p_0 = d_0 - x, p_i = (d_i - x) p_{i-1} - e2_{i-1} p_{i-2} (the
 * leading principal minors of T - x I; p_i = 0 counts as positive). Division-free (a
 * chain of one FMA per step, the lanes vectorise); backward stable like the ratio form.
 * With ||T|| <= 1 and |x| <= 2 the pair (p_{i-1}, p_i) grows at most ~3.3x per step and,
 * as e2 >= (ULP/2)^2 inside an unreduced block, shrinks at most ~1e-33x per step, so an
 * exact power-of-two rescaling every RESCALE steps keeps it in range. */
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
void bisect_group(int n, const double *d, const double *e2, int first, int g, double a,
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
int make_probes(int mode, double a, double b, double eps_s, double tn, double atol,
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
int count_below(int n, const double *d, const double *e2, double x)
{
    double xs[NLANE];
    int cnt[NLANE];
    for (int l = 0; l < NLANE; l++) xs[l] = x;
    sturm_counts(n, d, e2, xs, cnt);
    return cnt[0];
}
