/* A vectorised blasfeo_dvecnrm_inf that takes the place of BLASFEO's own.
 *
 * HPIPM in BALANCE mode takes the infinity norms of its residual vectors several times per
 * interior-point iteration (stopping test, iterative-refinement test). The BLASFEO build in
 * the comma-deps-acados wheel computes each norm with one call to libm's fmax per element;
 * on the walk's QPs (about 5000 residual entries) that was 12 % of HPIPM's time.
 *
 * This library defines the same exported symbol. The dynamic linker resolves HPIPM's and
 * acados' references to the first definition in their lookup scope, and this library comes
 * before libblasfeo.so there (it is loaded first and lists libblasfeo.so as a dependency),
 * so every call lands here (were a libblasfeo loaded earlier with RTLD_GLOBAL, it would come
 * first and BLASFEO's own loop would run: same results, slower). The result is
 * bit-identical to BLASFEO's: max_i |x_i| (exact in floating point, whatever the order), 0
 * for m <= 0, and the canonical quiet NaN when any element is NaN (BLASFEO's fmax loop skips
 * NaNs and flags them, then returns NaN).
 * tests/solver/test_vecnrm.py compares the two on random, signed-zero, infinite and NaN
 * inputs, and checks that HPIPM's calls resolve here. */
#include <math.h>

#include "blasfeo_d_aux.h"

#ifdef __AVX__
#include <immintrin.h>
#endif

/* The loaded libraries resolve blasfeo_dvecnrm_inf to this function; the tests read
 * cfmpc_vecnrm_calls to see that HPIPM's and acados' calls do. */
static long cfmpc_vecnrm_ncalls = 0;

long cfmpc_vecnrm_calls(void) { return __atomic_load_n(&cfmpc_vecnrm_ncalls, __ATOMIC_RELAXED); }

void blasfeo_dvecnrm_inf(int m, struct blasfeo_dvec *sx, int xi, double *ptr_norm) {
    __atomic_fetch_add(&cfmpc_vecnrm_ncalls, 1, __ATOMIC_RELAXED);
    const double *x = sx->pa + xi;
    double norm = 0.0;
    int bad = 0;
    int i = 0;
#ifdef __AVX__
    const __m256d abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    __m256d acc0 = _mm256_setzero_pd(), acc1 = _mm256_setzero_pd();
    __m256d nan0 = _mm256_setzero_pd(), nan1 = _mm256_setzero_pd();
    for (; i + 8 <= m; i += 8) {
        __m256d v0 = _mm256_loadu_pd(x + i), v1 = _mm256_loadu_pd(x + i + 4);
        /* max_pd(acc, |v|) returns |v| when it is NaN: the flags below catch those */
        acc0 = _mm256_max_pd(acc0, _mm256_and_pd(v0, abs_mask));
        acc1 = _mm256_max_pd(acc1, _mm256_and_pd(v1, abs_mask));
        nan0 = _mm256_or_pd(nan0, _mm256_cmp_pd(v0, v0, _CMP_UNORD_Q));
        nan1 = _mm256_or_pd(nan1, _mm256_cmp_pd(v1, v1, _CMP_UNORD_Q));
    }
    for (; i + 4 <= m; i += 4) {
        __m256d v0 = _mm256_loadu_pd(x + i);
        acc0 = _mm256_max_pd(acc0, _mm256_and_pd(v0, abs_mask));
        nan0 = _mm256_or_pd(nan0, _mm256_cmp_pd(v0, v0, _CMP_UNORD_Q));
    }
    bad = _mm256_movemask_pd(_mm256_or_pd(nan0, nan1)) != 0;
    if (!bad) {
        double lanes[4];
        _mm256_storeu_pd(lanes, _mm256_max_pd(acc0, acc1));
        for (int k = 0; k < 4; k++)
            norm = lanes[k] > norm ? lanes[k] : norm;
    }
#endif
    for (; i < m; i++) {
        double a = fabs(x[i]);
        bad |= isnan(x[i]);
        norm = a > norm ? a : norm;
    }
    *ptr_norm = bad ? (double)NAN : norm;
}
