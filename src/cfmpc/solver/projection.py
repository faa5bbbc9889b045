"""ctypes wrapper of the glue's exact eigenvalue-clipping projection (csrc/cfmpc_project.c).

``project_psd(H, eps)`` returns ``V max(L, eps) V^T`` for ``H = V L V^T`` (only the lower
triangle of ``H`` is read), the same result as acados' PROJECT regularization up to
round-off. The solver calls the same C function from the glue (SolverOptions.projection =
"cfmpc"); this wrapper is for tests and benchmarks.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache

import numpy as np

from cfmpc.errors import SolverError
from cfmpc.solver._native import glue

__all__ = [
    "DEFAULT_SWEEPS",
    "ProjectionError",
    "lib",
    "project_psd",
    "project_psd_inplace",
    "work_buffer",
]

#: QL iterations allowed per eigenvalue by cfmpc_project_psd
DEFAULT_SWEEPS = 30

_ERRORS = {
    -1: "invalid arguments",
    -2: "the lower triangle holds a NaN or an infinity",
    -3: "the tridiagonal QL iteration did not converge",
}


class ProjectionError(SolverError):
    """cfmpc_project_psd failed; ``code`` is its negative return value."""

    def __init__(self, code: int) -> None:
        super().__init__(f"cfmpc_project_psd failed ({code}): {_ERRORS.get(code, 'unknown')}")
        self.code = code


@lru_cache(maxsize=1)
def lib() -> ctypes.CDLL:
    """The glue library with the projection's argtypes declared."""
    so = glue()
    so.cfmpc_project_work_size.restype = ctypes.c_size_t
    so.cfmpc_project_work_size.argtypes = [ctypes.c_int]
    so.cfmpc_project_psd_ex.restype = ctypes.c_int
    so.cfmpc_project_psd_ex.argtypes = [
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_double,
        ctypes.c_int,
        ctypes.c_void_p,
    ]
    so.cfmpc_project_psd.restype = ctypes.c_int
    so.cfmpc_project_psd.argtypes = [
        ctypes.c_int,
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_double,
        ctypes.c_void_p,
    ]
    return so


def work_buffer(n_max: int) -> np.ndarray:
    """A workspace (8-byte aligned) for every problem size n <= n_max."""
    size = int(lib().cfmpc_project_work_size(n_max))
    return np.empty((size + 7) // 8, dtype=np.float64)


def project_psd_inplace(
    A: np.ndarray,
    eps: float,
    work: np.ndarray | None = None,
    max_sweeps: int = DEFAULT_SWEEPS,
) -> int:
    """Projects the Fortran-ordered float64 square ``A`` in place; returns the C result.

    Non-negative: number of lifted eigenvalues; negative: a failure code (``A`` is then its
    symmetrised input). ``eps`` is in the units of ``A``.
    """
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise SolverError(f"project_psd: need a square matrix, got shape {A.shape}")
    if A.dtype != np.float64 or not A.flags.f_contiguous or not A.flags.writeable:
        raise SolverError("project_psd_inplace: A must be a writeable Fortran-ordered float64")
    n = A.shape[0]
    if work is None:
        work = work_buffer(n)
    elif work.nbytes < int(lib().cfmpc_project_work_size(n)):
        raise SolverError(f"project_psd_inplace: workspace too small for n = {n}")
    return int(
        lib().cfmpc_project_psd_ex(
            n, A.ctypes.data, max(n, 1), float(eps), int(max_sweeps), work.ctypes.data
        )
    )


def project_psd(H: np.ndarray, eps: float) -> tuple[np.ndarray, int]:
    """Projection of symmetric ``H`` (lower triangle read) onto ``{X : X >= eps I}``.

    Returns the full symmetric result (a new array) and the number of eigenvalues lifted to
    ``eps``; raises ``ProjectionError`` on failure.
    """
    A = np.array(H, dtype=np.float64, order="F", copy=True)
    code = project_psd_inplace(A, eps)
    if code < 0:
        raise ProjectionError(code)
    return A, code
