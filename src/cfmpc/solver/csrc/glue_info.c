/* Build facts of the cfmpc acados glue, read by cfmpc.solver._native to check that the
 * installed shared object matches the Python side and to build its index tables. */
#include <stddef.h>

#include "cfmpc_glue.h"

int cfmpc_glue_abi_version(void) { return CFMPC_GLUE_ABI_VERSION; }

#define X_NAME(n) #n,
static const char *const int_options[] = {CFMPC_INT_OPTIONS(X_NAME) NULL};
static const char *const dbl_options[] = {CFMPC_DBL_OPTIONS(X_NAME) NULL};
static const char *const dims[] = {CFMPC_DIMS(X_NAME) NULL};
static const char *const fields[] = {CFMPC_FIELDS(X_NAME) NULL};
static const char *const stats[] = {CFMPC_STATS(X_NAME) NULL};
static const char *const iter_cols[] = {CFMPC_ITER_COLS(X_NAME) NULL};
#undef X_NAME

/* Name of entry i of list `kind` (0 int options, 1 double options, 2 stage dimensions,
 * 3 data fields, 4 statistics, 5 iteration columns); NULL past the end or for a bad kind. */
const char *cfmpc_enum_name(int kind, int i)
{
    static const char *const *const lists[] = {int_options, dbl_options, dims,
                                                fields,      stats,       iter_cols};
    static const int counts[] = {IO_COUNT, DO_COUNT, DIM_COUNT, F_COUNT, S_COUNT, IC_COUNT};
    if (kind < 0 || kind >= (int)(sizeof counts / sizeof counts[0])) return NULL;
    if (i < 0 || i >= counts[kind]) return NULL;
    return lists[kind][i];
}
