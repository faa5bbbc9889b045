"""The glue's exact PSD projection (csrc/cfmpc_project.c) against an eigh-based reference."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from cfmpc.solver._native import lib_dir
from cfmpc.solver.projection import (
    ProjectionError,
    lib,
    project_psd,
    project_psd_inplace,
    work_buffer,
)

EPS = 1e-4
#: accuracy contract: max-norm error <= TOL * max(1, ||H||_max)
TOL = 1e-10


def reference(h: np.ndarray, eps: float = EPS) -> tuple[np.ndarray, np.ndarray]:
    """V max(L, eps) V^T of the symmetric matrix given by the lower triangle of h, and L."""
    low = np.tril(h)
    sym = low + low.T - np.diag(np.diag(h))
    lam, vec = np.linalg.eigh(sym)
    return (vec * np.maximum(lam, eps)) @ vec.T, lam


def check(h: np.ndarray, eps: float = EPS) -> tuple[np.ndarray, int]:
    """Projects h, compares with the reference and returns (result, lifted)."""
    out, lifted = project_psd(h, eps)
    ref, lam = reference(h, eps)
    scale = max(1.0, float(np.abs(np.tril(h)).max(initial=0.0)))
    err = float(np.abs(out - ref).max(initial=0.0))
    assert err <= TOL * scale, f"error {err:.3e} > {TOL:g} * {scale:.3g}"
    assert np.array_equal(out, out.T), "result not exactly symmetric"
    # The count is well defined unless an eigenvalue sits within round-off of eps.
    if not np.any(np.abs(lam - eps) <= 1e-12 * scale):
        assert lifted == int(np.sum(lam < eps))
    return out, lifted


def random_orthogonal(n: int, rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def planted(lam: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Symmetric matrix with eigenvalues lam and random eigenvectors."""
    q = random_orthogonal(len(lam), rng)
    h = (q * lam) @ q.T
    return 0.5 * (h + h.T)


def planted_spectrum(n: int, rng: np.random.Generator) -> np.ndarray:
    """Ordinary eigenvalues plus tiny, zero, slightly negative, clustered and near-eps ones."""
    lam = 10.0 ** rng.uniform(-3.0, 2.0, n)
    specials = [
        0.0,
        0.0,
        1e-14,
        -1e-14,
        1e-13,
        1e-8,
        1e-8 * (1 + 1e-12),
        1e-8 * (1 + 2e-12),
        EPS * (1 - 1e-9),
        EPS * (1 + 1e-9),
        0.5 * EPS,
        2.0 * EPS,
    ]
    k = int(rng.integers(0, n + 1))
    lam[:k] = rng.choice(specials, k)
    return rng.permutation(lam)


def block_diagonal(sizes: list[int], rng: np.random.Generator) -> np.ndarray:
    """Randomly permuted block-diagonal matrix of planted-spectrum blocks (1x1: tiny weights)."""
    n = sum(sizes)
    h = np.zeros((n, n))
    at = 0
    for m in sizes:
        if m == 1:
            h[at, at] = rng.choice([0.0, 1e-13, 1e-8, -1e-14, 0.5 * EPS, EPS, 1.0, 50.0])
        else:
            h[at : at + m, at : at + m] = planted(planted_spectrum(m, rng), rng)
        at += m
    perm = rng.permutation(n)
    return h[np.ix_(perm, perm)]


def gauss_newton(n: int, c: int, rng: np.random.Generator, lm: float = 1e-8) -> np.ndarray:
    """J^T W J + lm I: one c-variable component (sparse J, weights 1e-13 .. 1e2) and n - c
    variables with a single tiny or ordinary weight each, randomly permuted."""
    rows = c - int(rng.integers(1, 5))
    jac = rng.standard_normal((rows, c)) * (rng.uniform(size=(rows, c)) < 0.5)
    jac[:, 0] += 1.0  # keeps the pattern connected
    jac[0, :] += 1.0
    weights = np.where(
        rng.uniform(size=rows) < 0.8,
        10.0 ** rng.uniform(-2.0, 2.0, rows),
        10.0 ** rng.uniform(-13.0, -6.0, rows),
    )
    h = np.zeros((n, n))
    h[:c, :c] = jac.T @ (weights[:, None] * jac)
    h[c:, c:] = np.diag(rng.choice([1e-13, 1e-8, 1e-2, 1.0, 1e2], n - c))
    h += lm * np.eye(n)
    perm = rng.permutation(n)
    return h[np.ix_(perm, perm)]


@pytest.mark.parametrize("n", range(1, 61))
def test_planted_spectra_all_sizes(n: int) -> None:
    rng = np.random.default_rng(1000 + n)
    for _ in range(3):
        check(planted(planted_spectrum(n, rng), rng))


@pytest.mark.parametrize("seed", range(12))
def test_block_diagonal_permuted(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sizes: list[int] = []
    while sum(sizes) < 50:
        sizes.append(int(rng.choice([1, 1, 1, 2, 3, 5, 8, 13])))
    check(block_diagonal(sizes, rng))


@pytest.mark.parametrize("seed", range(8))
def test_repeated_and_clustered_small_eigenvalues(seed: int) -> None:
    rng = np.random.default_rng(50 + seed)
    n = int(rng.integers(8, 61))
    lam = 10.0 ** rng.uniform(-1.0, 1.0, n)
    k = int(rng.integers(1, n))
    lam[:k] = rng.choice([0.0, 1e-13, 1e-8], k) * (1.0 + 1e-13 * rng.standard_normal(k))
    check(planted(lam, rng))


@pytest.mark.parametrize("rank", [0, 1, 2, 5, 17])
def test_low_rank_uses_complement(rank: int) -> None:
    rng = np.random.default_rng(rank)
    n = 40
    g = rng.standard_normal((n, rank))
    _, lifted = check(g @ g.T)
    assert lifted >= n - rank


@pytest.mark.parametrize("seed", range(6))
def test_indefinite(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    n = int(rng.integers(2, 61))
    check(planted(rng.uniform(-10.0, 10.0, n), rng))
    s = rng.standard_normal((n, n))
    check(s + s.T)


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 1e3, 1e6])
def test_scaling(scale: float) -> None:
    rng = np.random.default_rng(7)
    check(scale * planted(planted_spectrum(30, rng), rng))


@pytest.mark.parametrize("n", [66, 80, 100])
def test_large_blocks_take_the_ql_path(n: int) -> None:
    """More than 32 wanted eigenvalues in one block: QL instead of multisection."""
    rng = np.random.default_rng(n)
    for k in (n // 2, n // 2 + 3):  # lift, then complement mode
        lam = 10.0 ** rng.uniform(-2.0, 2.0, n)
        lam[:k] = rng.uniform(-1.0, 0.0, k)  # spread: T does not split
        check(planted(lam, rng))
        lam[:k] = rng.choice([0.0, 1e-13, 1e-9, -1e-14], k)  # repeated: T splits
        check(planted(lam, rng))


@pytest.mark.parametrize("seed", range(10))
def test_gauss_newton_blocks(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    n, c = [(60, 18), (60, 24), (60, 30), (60, 36), (36, 30)][seed % 5]
    h = gauss_newton(n, c, rng)
    out, lifted = check(h)
    assert lifted > 0
    assert np.linalg.eigvalsh(out).min() >= EPS - 1e-12 * np.abs(h).max()


def test_already_positive_definite_is_untouched() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 36, 60):
        h = planted(10.0 ** rng.uniform(-3.0, 2.0, n), rng)
        h[np.triu_indices(n, 1)] = rng.standard_normal(n * (n - 1) // 2)  # garbage above
        a = np.asfortranarray(h.copy())
        assert project_psd_inplace(a, EPS) == 0
        low = np.tril(h)
        assert np.array_equal(np.tril(a), low)
        assert np.array_equal(a, np.tril(a) + np.tril(a, -1).T)
    d = np.diag(rng.uniform(2 * EPS, 1.0, 20))  # all 1x1 components
    a = np.asfortranarray(d.copy())
    assert project_psd_inplace(a, EPS) == 0
    assert np.array_equal(a, d)


def test_lower_triangle_only() -> None:
    rng = np.random.default_rng(11)
    for n in (2, 5, 30, 60):
        h = block_diagonal([n // 2, 1, n - n // 2 - 1] if n > 2 else [2], rng)
        clean, lifted = project_psd(np.tril(h) + np.tril(h, -1).T, EPS)
        for junk in (rng.standard_normal((n, n)), np.full((n, n), np.nan), np.full((n, n), 1e300)):
            dirty = np.tril(h) + np.triu(junk, 1)
            out, lifted_dirty = project_psd(dirty, EPS)
            assert np.array_equal(out, clean)
            assert lifted_dirty == lifted


def test_zero_and_diagonal_matrices() -> None:
    out, lifted = check(np.zeros((9, 9)))
    assert lifted == 9
    assert np.array_equal(out, EPS * np.eye(9))
    out, lifted = check(np.diag([1e-13, 1.0, -3.0, EPS, 2 * EPS]))
    assert lifted == 2
    assert np.array_equal(np.diag(out), [EPS, 1.0, EPS, EPS, 2 * EPS])
    assert project_psd(np.zeros((0, 0)), EPS)[1] == 0


def test_failure_leaves_the_input_symmetrised() -> None:
    rng = np.random.default_rng(5)
    n = 80  # > 64: the QL path, which max_sweeps = 0 makes fail
    lam = 10.0 ** rng.uniform(-2.0, 2.0, n)
    lam[: n // 2] = rng.uniform(-1.0, 0.0, n // 2)
    h = np.zeros((n + 2, n + 2))
    h[:n, :n] = planted(lam, rng)
    h[n, n] = 1e-13  # a 1x1 component that would be lifted
    h[n + 1, n + 1] = 3.0
    perm = rng.permutation(n + 2)
    h = h[np.ix_(perm, perm)]
    low = np.tril(h)
    sym = low + np.tril(h, -1).T
    dirty = low + np.triu(rng.standard_normal(h.shape), 1)
    a = np.asfortranarray(dirty.copy())
    assert project_psd_inplace(a, EPS, max_sweeps=0) == -3
    assert np.array_equal(a, sym)
    a = np.asfortranarray(dirty.copy())
    assert project_psd_inplace(a, EPS) == n // 2 + 1  # the default budget succeeds

    bad = sym.copy()
    bad[n + 1, 0] = np.nan
    a = np.asfortranarray(bad.copy())
    assert project_psd_inplace(a, EPS) == -2
    expect = np.tril(bad) + np.tril(bad, -1).T
    assert np.array_equal(a, expect, equal_nan=True)
    with pytest.raises(ProjectionError):
        project_psd(bad, EPS)


def test_invalid_arguments_leave_a_untouched() -> None:
    native = lib()
    work = work_buffer(4)
    a = np.asfortranarray(np.arange(16.0).reshape(4, 4))
    before = a.copy()
    assert native.cfmpc_project_psd(4, a.ctypes.data, 3, EPS, work.ctypes.data) == -1
    assert native.cfmpc_project_psd(-1, a.ctypes.data, 4, EPS, work.ctypes.data) == -1
    assert native.cfmpc_project_psd(4, a.ctypes.data, 4, float("nan"), work.ctypes.data) == -1
    assert native.cfmpc_project_psd(4, None, 4, EPS, work.ctypes.data) == -1
    assert np.array_equal(a, before)
    assert native.cfmpc_project_work_size(-1) == 0
    sizes = [native.cfmpc_project_work_size(n) for n in range(0, 70)]
    assert sizes == sorted(sizes)


def test_leading_dimension_larger_than_n() -> None:
    rng = np.random.default_rng(9)
    n, lda = 20, 27
    h = block_diagonal([12, 1, 1, 6], rng)
    big = np.full((lda, n), 123.0, order="F")
    big[:n, :] = h
    work = work_buffer(n)
    got = lib().cfmpc_project_psd(n, big.ctypes.data, lda, EPS, work.ctypes.data)
    ref, lam = reference(h)
    assert got == int(np.sum(lam < EPS))
    assert np.abs(big[:n] - ref).max() <= TOL * max(1.0, np.abs(h).max())
    assert np.all(big[n:] == 123.0)


def test_agrees_with_acados_project() -> None:
    acados = ctypes.CDLL(str(lib_dir() / "libacados.so"))
    acados.acados_project.restype = None
    vp = ctypes.c_void_p
    acados.acados_project.argtypes = [ctypes.c_int, vp, vp, vp, vp, ctypes.c_double]
    rng = np.random.default_rng(21)
    for n, c in ((36, 30), (60, 24)):
        h = gauss_newton(n, c, rng)
        ours, _ = project_psd(h, EPS)
        a = np.array(h, order="F")
        v, d, e = np.empty(n * n), np.empty(n), np.empty(n)
        acados.acados_project(n, a.ctypes.data, v.ctypes.data, d.ctypes.data, e.ctypes.data, EPS)
        assert np.abs(ours - a).max() <= TOL * max(1.0, np.abs(h).max())


@pytest.mark.parametrize("eps", [0.0, -0.5, 1e-10, 1e-2, 1e3])
def test_other_eps(eps: float) -> None:
    rng = np.random.default_rng(13)
    for n in (7, 40):
        h = planted(planted_spectrum(n, rng) - 0.25 * (eps < 0), rng)
        out, _ = check(h, eps)
        if eps > 10.0:
            assert np.allclose(out, eps * np.eye(n), rtol=0.0, atol=TOL * eps)


@pytest.mark.parametrize("scale", [1e-150, 1e150])
def test_extreme_magnitudes(scale: float) -> None:
    rng = np.random.default_rng(17)
    h = planted(planted_spectrum(25, rng), rng)
    check(scale * h, EPS * scale)
    check(scale * h, EPS)


@pytest.mark.parametrize("seed", range(10))
def test_high_multiplicity(seed: int) -> None:
    """Eigenvalues of multiplicity up to ~n/5 on both sides of eps (tight clusters that an
    unreduced tridiagonal only resolves at round-off level)."""
    rng = np.random.default_rng(400 + seed)
    n = int(rng.integers(5, 61))
    vals = rng.choice([0.0, EPS, EPS * (1 + 1e-15), 1e-12, 2.0], n)
    check(planted(vals, rng) * 10.0 ** rng.uniform(-3.0, 3.0))


@pytest.mark.parametrize("n", [5, 21, 41, 60])
def test_wilkinson_and_graded(n: int) -> None:
    rng = np.random.default_rng(n)
    m = n // 2
    w = np.diag(np.abs(np.arange(-m, n - m)).astype(float))
    w += np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)
    perm = rng.permutation(n)
    check(w[np.ix_(perm, perm)], 1.0)
    g = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-8.0, 0.0, (1, n))
    check(g @ g.T)
