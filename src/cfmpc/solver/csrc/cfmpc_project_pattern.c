/* The nonzero pattern of a projection's input (cfmpc_project_internal.h): one scan of the
 * lower triangle (finiteness, neighbour bit sets), the connected components of its graph,
 * and the final mirroring of the lower triangle into the upper one. */
#include "cfmpc_project.h"
#include "cfmpc_project_internal.h"

#ifdef __AVX__
#include <immintrin.h>
#endif

/* Reads the lower triangle once: nbr[j] = {i > j : a_ij != 0}. Returns 0 if an entry is
 * not finite. */
int scan_lower(int n, const double *A, int lda, work_t *w)
{
    const int nw = w->nw;
    double probe = 0.0; /* becomes NaN if any entry is inf or NaN */
    for (int j = 0; j < n; j++) {
        const double *col = A + (size_t)j * lda;
        uint64_t *bits = w->nbr + (size_t)j * nw;
        for (int q = 0; q < nw; q++) bits[q] = 0;
        SIMD_SUM(probe)
        for (int i = j; i < n; i++) probe += col[i] * 0.0;
        for (int q = (j + 1) >> 6; q < nw; q++) {
            const int i0 = q * 64 > j + 1 ? q * 64 : j + 1, i1 = MIN(n, q * 64 + 64);
            uint64_t word = 0;
            int i = i0;
#ifdef __AVX__
            const __m256d zero = _mm256_setzero_pd();
            for (; i + 4 <= i1; i += 4) {
                const __m256d nz = _mm256_cmp_pd(_mm256_loadu_pd(col + i), zero, _CMP_NEQ_UQ);
                word |= (uint64_t)_mm256_movemask_pd(nz) << (i & 63);
            }
#endif
            for (; i < i1; i++) word |= (uint64_t)(col[i] != 0.0) << (i & 63);
            bits[q] = word;
        }
    }
    return probe == 0.0;
}

static int lowest_bit(uint64_t word) /* word != 0 */
{
#if defined(__GNUC__)
    return __builtin_ctzll(word);
#else
    int b = 0;
    while (!(word & 1)) {
        word >>= 1;
        b++;
    }
    return b;
#endif
}

/* Connected components of the graph with an edge i-j for every a_ij != 0 (i > j), from
 * nbr: each closed neighbourhood {j} + nbr[j] is merged with the components it meets
 * (shortcuts: it meets none, or it lies inside the last component touched). Fills
 * members/start (indices ascending inside each component); returns the count. */
int find_components(int n, work_t *w)
{
    const int nw = w->nw;
    uint64_t *cm = w->cm;
    uint64_t *covered = w->cm + (size_t)n * nw; /* union of all sets; room left by layout */
    for (int q = 0; q < nw; q++) covered[q] = 0;
    int nc = 0, last = -1;
    for (int j = 0; j < n; j++) {
        uint64_t *cur = cm + (size_t)nc * nw; /* the new set, at the end of the list */
        uint64_t meet = 0, outside = 0;
        for (int q = 0; q < nw; q++) {
            cur[q] = w->nbr[(size_t)j * nw + q];
            if (q == (j >> 6)) cur[q] |= (uint64_t)1 << (j & 63);
            meet |= cur[q] & covered[q];
            covered[q] |= cur[q];
        }
        if (!meet) { /* a new component */
            last = nc++;
            continue;
        }
        if (last >= 0) {
            const uint64_t *set = cm + (size_t)last * nw;
            for (int q = 0; q < nw; q++) outside |= cur[q] & ~set[q];
            if (!outside) continue; /* nothing new */
        }
        int kept = 0;
        for (int c = 0; c < nc; c++) {
            uint64_t *set = cm + (size_t)c * nw;
            uint64_t hit = 0;
            for (int q = 0; q < nw; q++) hit |= set[q] & cur[q];
            if (hit) {
                for (int q = 0; q < nw; q++) cur[q] |= set[q];
            } else {
                if (kept != c)
                    for (int q = 0; q < nw; q++) cm[(size_t)kept * nw + q] = set[q];
                kept++;
            }
        }
        for (int q = 0; q < nw; q++) cm[(size_t)kept * nw + q] = cur[q];
        last = kept;
        nc = kept + 1;
    }
    int at = 0;
    for (int c = 0; c < nc; c++) {
        w->start[c] = at;
        const uint64_t *set = cm + (size_t)c * nw;
        for (int q = 0; q < nw; q++) {
            uint64_t word = set[q];
            while (word) {
                w->members[at++] = q * 64 + lowest_bit(word);
                word &= word - 1;
            }
        }
    }
    w->start[nc] = at;
    return nc;
}

/* Upper triangle <- mirror of the lower one, in 4-column tiles (contiguous stores). */
void mirror_lower(int n, double *A, int lda)
{
    int j0 = 0;
    for (; j0 + 4 <= n; j0 += 4) {
        const double *c0 = A + (size_t)j0 * lda, *c1 = c0 + lda, *c2 = c1 + lda, *c3 = c2 + lda;
        for (int i = j0 + 1; i < j0 + 4; i++) /* inside the 4x4 diagonal tile */
            for (int j = j0; j < i; j++) A[(size_t)i * lda + j] = A[(size_t)j * lda + i];
        for (int i = j0 + 4; i < n; i++) {
            double *row = A + (size_t)i * lda + j0;
            row[0] = c0[i];
            row[1] = c1[i];
            row[2] = c2[i];
            row[3] = c3[i];
        }
    }
    for (int j = j0; j < n; j++)
        for (int i = j + 1; i < n; i++) A[(size_t)i * lda + j] = A[(size_t)j * lda + i];
}
