"""The sparse Cholesky backends agree with a dense solve and refuse matrices that are not positive definite."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bbweights.errors import SolverError
from bbweights.fem import k_harmonic_energy
from bbweights.solvers import cholmod as direct
from bbweights.solvers.linalg import (BACKENDS, PrincipalBlocks, _cpu_blas_core, factorize, symmetric_from_upper,
                                      symmetric_product)


@pytest.fixture(params=["direct", "cvxopt"], autouse=True)
def cholmod_path(request, monkeypatch):
    """Every test runs on both ways to CHOLMOD: called directly, and through cvxopt's wrappers (the fallback)."""
    if request.param == "cvxopt":
        monkeypatch.setattr(direct, "available", lambda: False)
    elif not direct.available():
        pytest.skip("CHOLMOD cannot be called directly with this cvxopt build")
    return request.param


def biharmonic_block():
    """The biharmonic energy of a small grid, with a few rows pinned: SPD and ill-conditioned like ours."""
    import triangle

    t = triangle.triangulate({"vertices": [[0, 0], [1, 0], [1, 1], [0, 1]]}, "qa0.002")
    Q = sp.csr_matrix(k_harmonic_energy(t["vertices"], t["triangles"], k=2))
    keep = np.arange(4, Q.shape[0])
    return Q[keep][:, keep]


@pytest.mark.parametrize("backend", BACKENDS)
def test_solves_match_a_dense_solve(backend):
    H = biharmonic_block()
    rng = np.random.default_rng(0)
    B = rng.standard_normal((H.shape[0], 3))
    X = factorize(H, backend=backend).solve(B)
    ref = np.linalg.solve(H.toarray(), B)
    np.testing.assert_allclose(X, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    x = factorize(H, backend=backend).solve(B[:, 0])
    assert x.shape == (H.shape[0],)
    np.testing.assert_allclose(x, ref[:, 0], rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_cholesky_refuses_an_indefinite_matrix():
    A = sp.csr_matrix(np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]]))
    assert A.nnz <= 30 * A.shape[0]  # the simplicial LDL' path, which checks its pivots itself
    with pytest.raises(SolverError, match="not positive definite"):
        factorize(A)


def test_unknown_backend_is_refused():
    with pytest.raises(SolverError, match="must be one of"):
        factorize(sp.identity(3), backend="mumps")


def wide_spd_block():
    """The biharmonic block squared, shifted to a moderate condition number: more than 30 non-zeros per row, as in 3-D."""
    H = biharmonic_block()
    HH = H @ H
    A = sp.csr_matrix(HH / abs(HH).max() + 1e-3 * sp.identity(H.shape[0]))
    assert A.nnz > 30 * A.shape[0]
    return A


def test_sparse_rows_are_factored_simplicially_and_wide_ones_supernodally():
    rng = np.random.default_rng(1)
    for A, mode in [(biharmonic_block(), "simplicial"), (wide_spd_block(), "supernodal")]:
        f = factorize(A)
        assert f.mode == mode
        B = rng.standard_normal(A.shape[0])
        ref = np.linalg.solve(A.toarray(), B)
        np.testing.assert_allclose(f.solve(B), ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())


def _is_ldl(f) -> bool:
    """Whether CHOLMOD holds an LDL' factor: its D solve (sys=6) is the identity for an LL' one."""
    from cvxopt import cholmod, matrix

    if isinstance(f._cholmod, direct.Factor):
        return not f._cholmod.is_ll
    d = matrix(np.ones(f.n))
    cholmod.solve(f._cholmod, d, sys=6)
    return not np.allclose(np.array(d), 1.0)


def test_a_requested_mode_overrides_the_density_rule():
    rng = np.random.default_rng(3)
    A = biharmonic_block()  # sparse: simplicial LDL' by default
    assert _is_ldl(factorize(A))
    B = rng.standard_normal(A.shape[0])
    ref = np.linalg.solve(A.toarray(), B)
    f = factorize(A, mode="supernodal")
    assert f.mode == "supernodal" and not _is_ldl(f)
    np.testing.assert_allclose(f.solve(B), ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
    wide = wide_spd_block()
    assert not _is_ldl(factorize(wide))
    g = factorize(wide, mode="simplicial")
    assert g.mode == "simplicial" and _is_ldl(g)
    with pytest.raises(SolverError, match="mode"):
        factorize(A, mode="dense")


def test_supernodal_factorization_refuses_an_indefinite_matrix():
    A = wide_spd_block().tolil()
    A[0, 0] = -1.0
    with pytest.raises(SolverError, match="not positive definite"):
        factorize(sp.csr_matrix(A))


def test_natural_order_keeps_a_given_fill_reducing_order():
    rng = np.random.default_rng(2)
    for A in (biharmonic_block(), wide_spd_block()):
        n = A.shape[0]
        shuffle = rng.permutation(n)
        A = sp.csr_matrix(A[shuffle][:, shuffle])  # no longer in a fill-reducing order
        full = factorize(A)
        perm, rank = full.permutation(), full.rank()
        assert not np.array_equal(perm, np.arange(n))
        assert np.array_equal(np.sort(perm), np.arange(n))
        assert np.array_equal(rank[perm], np.arange(n))
        # In the order CHOLMOD chose (and postordered), natural_order changes nothing; without it the
        # shuffled matrix would be reordered, as above.
        ordered = factorize(sp.csr_matrix(A[perm][:, perm]), natural_order=True)
        assert np.array_equal(ordered.permutation(), np.arange(n))
        idx, sub = PrincipalBlocks(A, rank).take(np.arange(n) % 2 == 0)
        b = rng.standard_normal(idx.size)
        ref = np.linalg.solve(sub.toarray(), b)
        x = factorize(sub, natural_order=True).solve(b)
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
    assert factorize(biharmonic_block(), backend="superlu").rank() is None


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_factorization_is_freed_as_soon_as_it_is_dropped(backend):
    # The solvers make hundreds of factorizations of tens of MB each; one that only the cyclic garbage
    # collector can free (a reference cycle) made the worker's memory grow with every column.
    import gc
    import weakref

    H = biharmonic_block()
    enabled = gc.isenabled()
    gc.disable()
    try:
        fac = factorize(H, backend=backend)
        fac.solve(np.ones(H.shape[0]))
        ref = weakref.ref(fac)
        del fac
        assert ref() is None
    finally:
        if enabled:
            gc.enable()


def grid_kron_3d(k: int) -> sp.csr_matrix:
    """``T (x) T (x) T`` for the k-point 1-D Laplacian ``T``: SPD, 27 non-zeros per row, a 3-D fill pattern."""
    T = sp.diags([-np.ones(k - 1), 2.01 * np.ones(k), -np.ones(k - 1)], [-1, 0, 1])
    return sp.csr_matrix(sp.kron(sp.kron(T, T), T))


def _factor_nnz(f) -> int:
    from cvxopt import cholmod

    if isinstance(f._cholmod, direct.Factor):
        return f._cholmod.nnz
    return len(cholmod.getfactor(f._cholmod))  # converts the factor in place: only for throwaway ones


def test_large_matrices_are_ordered_by_nested_dissection(monkeypatch):
    from bbweights.solvers import linalg
    from bbweights.solvers.linalg import nested_dissection

    A = grid_kron_3d(16)  # 4,096 rows
    perm = nested_dissection(A)
    assert np.array_equal(np.sort(perm), np.arange(A.shape[0]))
    amd = factorize(A)
    amd_perm = amd.permutation()
    monkeypatch.setattr(linalg, "NESTED_DISSECTION_MIN_ROWS", 1000)
    nd = factorize(A)
    # CHOLMOD takes METIS's order (up to postordering, which keeps the root, the last pivot, in place)
    # and fills less than with its own AMD on this 3-D grid.
    assert nd.permutation()[-1] == perm[-1]
    assert not np.array_equal(nd.permutation(), amd_perm)
    # Its upper triangle alone is as dense for the rule (both triangles count), so it is ordered alike even
    # where the triangle's own entries per row fall below the rule's threshold.
    U = sp.triu(A, format="csr")
    with monkeypatch.context() as patch:
        patch.setattr(linalg, "NESTED_DISSECTION_MIN_ROW_NNZ", 0.5 * (A.nnz + U.nnz) / A.shape[0])
        np.testing.assert_array_equal(factorize(U, upper=True).permutation(), nd.permutation())
    B = np.random.default_rng(4).standard_normal(A.shape[0])
    ref = spla.spsolve(A.tocsc(), B)
    np.testing.assert_allclose(nd.solve(B), ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    assert _factor_nnz(factorize(A)) < 0.9 * _factor_nnz(amd)
    # Sparse (2-D-like) matrices keep AMD however large: there METIS costs more than it saves.
    monkeypatch.setattr(linalg, "NESTED_DISSECTION_MIN_ROW_NNZ", 30)
    assert np.array_equal(factorize(A).permutation(), amd_perm)


def spd_system(seed: int, n: int, shift: float):
    """A dense SPD ``(A, b, diag(A))`` for the conjugate-gradient tests."""
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((n, n))
    A = R @ R.T + shift * np.eye(n)
    return A, rng.standard_normal(n), np.diag(A)


def test_conjugate_gradients_match_a_dense_solve():
    from bbweights.solvers.linalg import conjugate_gradients

    A, b, d = spd_system(5, 40, 40.0)
    x, its, ok = conjugate_gradients(lambda v: A @ v, b, np.zeros(40), lambda r: r / d, 1e-12, 200)
    assert ok and 0 < its <= 40
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9)
    _, its1, ok1 = conjugate_gradients(lambda v: A @ v, b, np.zeros(40), lambda r: r / d, 1e-12, 1)
    assert its1 == 1 and not ok1
    x0 = np.linalg.solve(A, b)  # an exact start needs no iteration
    _, its0, ok0 = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-10, 200)
    assert its0 == 0 and ok0
    _, its0, ok0 = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-10, 200, reduce=0.1)
    assert its0 == 0 and ok0  # ... even when asked to improve on it (double precision's floor)


def test_conjugate_gradients_improve_on_a_warm_start_that_already_meets_a_loose_tolerance():
    from bbweights.solvers.linalg import conjugate_gradients

    A, b, d = spd_system(6, 60, 5.0)
    x0 = np.linalg.solve(A, b) + 1e-5 * np.random.default_rng(7).standard_normal(60)
    r0 = np.linalg.norm(b - A @ x0)
    assert r0 < 1e-2 * np.linalg.norm(b)  # the start meets rtol = 1e-2 already
    _, its, ok = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-2, 200)
    assert its == 0 and ok
    x, its, ok = conjugate_gradients(lambda v: A @ v, b, x0, lambda r: r / d, 1e-2, 200, reduce=0.1)
    assert ok and its > 0
    assert np.linalg.norm(b - A @ x) <= 0.1 * r0


@pytest.mark.parametrize("with_rank", [True, False])
def test_principal_blocks_are_the_submatrices_in_the_given_order(with_rank):
    rng = np.random.default_rng(4)
    A = biharmonic_block()
    n = A.shape[0]
    rank = rng.permutation(n) if with_rank else None
    blocks = PrincipalBlocks(A, rank)
    for _ in range(3):
        mask = rng.random(n) < 0.4
        idx, sub = blocks.take(mask)
        assert np.array_equal(np.sort(idx), np.flatnonzero(mask))
        if with_rank:
            assert np.all(np.diff(rank[idx]) > 0)
        else:
            assert np.all(np.diff(idx) > 0)
        np.testing.assert_array_equal(sub.toarray(), A.toarray()[np.ix_(idx, idx)])
        assert sub.has_sorted_indices
        sub_unsorted = sp.csr_matrix(A[idx][:, idx])
        b = rng.standard_normal(idx.size)  # the sorted path (CHOLMOD's upper triangle) solves alike
        np.testing.assert_allclose(factorize(sub, natural_order=with_rank).solve(b),
                                   np.linalg.solve(sub_unsorted.toarray(), b), rtol=1e-8,
                                   atol=1e-10 * np.abs(np.linalg.solve(sub.toarray(), b)).max())


def blocks_and_masks(seed: int, with_rank: bool, fractions: list[float]):
    """PrincipalBlocks of the biharmonic block (a random order or none) and random masks, one column per fraction."""
    rng = np.random.default_rng(seed)
    A = biharmonic_block()
    n = A.shape[0]
    blocks = PrincipalBlocks(A, rng.permutation(n) if with_rank else None)
    return blocks, rng.random((n, len(fractions))) < fractions


@pytest.mark.parametrize("with_rank", [True, False])
def test_stacked_principal_blocks_are_the_blocks_on_a_diagonal(with_rank):
    blocks, masks = blocks_and_masks(8, with_rank, [0.3, 0.0, 0.6, 1.0])  # an empty block among them
    rows, cols, B = blocks.take_stacked(masks)
    taken = [blocks.take(masks[:, c]) for c in range(4)]
    np.testing.assert_array_equal(rows, np.concatenate([idx for idx, _ in taken]))
    np.testing.assert_array_equal(cols, np.repeat(np.arange(4), masks.sum(axis=0)))
    np.testing.assert_array_equal(B.toarray(), sp.block_diag([sub for _, sub in taken]).toarray())
    assert B.has_canonical_format and B.has_sorted_indices
    # The flags are set, not computed: the arrays must deserve them (scipy checks them afresh here).
    assert sp.csr_matrix((B.data, B.indices.copy(), B.indptr.copy()), shape=B.shape).has_canonical_format
    rows, cols, B = blocks.take_stacked(masks[:, :0])
    assert B.shape == (0, 0) and rows.size == cols.size == 0


@pytest.mark.parametrize("with_rank", [True, False])
def test_upper_blocks_are_the_upper_triangles_of_the_blocks(with_rank):
    blocks, masks = blocks_and_masks(11, with_rank, [0.3, 0.7, 1.0])
    for c in range(3):
        idx, sub = blocks.take(masks[:, c])
        idx_u, up = blocks.take(masks[:, c], upper=True)
        np.testing.assert_array_equal(idx_u, idx)
        np.testing.assert_array_equal(up.toarray(), np.triu(sub.toarray()))
        assert up.has_sorted_indices
    rows, cols, B = blocks.take_stacked(masks)
    rows_u, cols_u, B_u = blocks.take_stacked(masks, upper=True)
    np.testing.assert_array_equal(rows_u, rows)
    np.testing.assert_array_equal(cols_u, cols)
    np.testing.assert_array_equal(B_u.toarray(), np.triu(B.toarray()))
    assert B_u.has_canonical_format


def test_the_whole_matrix_and_its_products_from_the_upper_triangle():
    rng = np.random.default_rng(12)
    A = wide_spd_block()
    U = sp.triu(A, format="csr")
    np.testing.assert_array_equal(symmetric_from_upper(U).toarray(), A.toarray())
    assert symmetric_from_upper(U).has_sorted_indices
    X = rng.standard_normal((A.shape[0], 2))
    np.testing.assert_allclose(symmetric_product(U, X), A @ X, rtol=1e-12, atol=1e-12 * abs(A @ X).max())
    np.testing.assert_allclose(symmetric_product(U, X[:, 0]), A @ X[:, 0], rtol=1e-12,
                               atol=1e-12 * abs(A @ X).max())


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("make", [biharmonic_block, wide_spd_block])
def test_a_factorization_of_the_upper_triangle_is_that_of_the_matrix(backend, make):
    rng = np.random.default_rng(13)
    A = make()
    U = sp.triu(A, format="csr")
    B = rng.standard_normal((A.shape[0], 2))
    ref = np.linalg.solve(A.toarray(), B)
    whole, up = factorize(A, backend=backend), factorize(U, backend=backend, upper=True)
    assert up.mode == whole.mode  # the density rule counts both triangles
    for refine in (0, 1):  # refinement multiplies by the whole matrix
        np.testing.assert_allclose(up.solve(B, refine=refine), ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(up.product(B), A @ B, rtol=1e-12, atol=1e-12 * abs(A @ B).max())
    np.testing.assert_array_equal(up.whole().toarray(), A.toarray())


def _blas_core_in_fresh_process(env):
    import json
    import os
    import subprocess
    import sys

    code = ("import json, os; from bbweights.solvers.linalg import blas_core; "
            "print(json.dumps([blas_core(), os.environ.get('OPENBLAS_CORETYPE')]))")
    full = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"} | env
    out = subprocess.run([sys.executable, "-c", code], env=full, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_cholmod_blas_runs_the_kernels_of_this_cpu():
    # cvxopt's OpenBLAS 0.3.15 falls back to its SSE3 kernels on CPUs newer than it; the backend tells
    # it which family to run, only for its own import, and leaves a user's choice alone.
    expected = _cpu_blas_core()
    if expected is None:
        pytest.skip("no AVX2 or AVX-512 CPU flags in /proc/cpuinfo")
    core, left = _blas_core_in_fresh_process({})
    if core is None:
        pytest.skip("cvxopt's OpenBLAS does not report its kernels")
    assert core == expected
    assert left is None  # the variable is removed again after the import
    assert _blas_core_in_fresh_process({"OPENBLAS_CORETYPE": "Haswell"}) == ["Haswell", "Haswell"]

