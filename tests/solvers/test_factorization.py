"""The sparse Cholesky backends agree with a dense solve and refuse matrices that are not positive definite."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bbweights.errors import SolverError
from bbweights.fem import k_harmonic_energy
from bbweights.solvers import cholmod as direct
from bbweights.solvers.factorization import BACKENDS, factorize
from bbweights.solvers.principal_blocks import PrincipalBlocks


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
    Q = sp.csr_matrix(k_harmonic_energy(t["vertices"], t["triangles"], order=2))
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
    from bbweights.solvers import ordering
    from bbweights.solvers.ordering import nested_dissection

    A = grid_kron_3d(16)  # 4,096 rows
    perm = nested_dissection(A)
    assert np.array_equal(np.sort(perm), np.arange(A.shape[0]))
    amd = factorize(A)
    amd_perm = amd.permutation()
    monkeypatch.setattr(ordering, "NESTED_DISSECTION_MIN_ROWS", 1000)
    nd = factorize(A)
    # CHOLMOD takes METIS's order (up to postordering, which keeps the root, the last pivot, in place)
    # and fills less than with its own AMD on this 3-D grid.
    assert nd.permutation()[-1] == perm[-1]
    assert not np.array_equal(nd.permutation(), amd_perm)
    # Its upper triangle alone is as dense for the rule (both triangles count), so it is ordered alike even
    # where the triangle's own entries per row fall below the rule's threshold.
    U = sp.triu(A, format="csr")
    with monkeypatch.context() as patch:
        patch.setattr(ordering, "NESTED_DISSECTION_MIN_ROW_NNZ", 0.5 * (A.nnz + U.nnz) / A.shape[0])
        np.testing.assert_array_equal(factorize(U, upper=True).permutation(), nd.permutation())
    B = np.random.default_rng(4).standard_normal(A.shape[0])
    ref = spla.spsolve(A.tocsc(), B)
    np.testing.assert_allclose(nd.solve(B), ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    assert _factor_nnz(factorize(A)) < 0.9 * _factor_nnz(amd)
    # Sparse (2-D-like) matrices keep AMD however large: there METIS costs more than it saves.
    monkeypatch.setattr(ordering, "NESTED_DISSECTION_MIN_ROW_NNZ", 30)
    assert np.array_equal(factorize(A).permutation(), amd_perm)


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


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_unrefined_view_shares_the_factor_and_solves_without_refinement(backend):
    H = biharmonic_block()
    fac = factorize(H, backend=backend, refine=2)
    view = fac.unrefined()
    assert view.refine == 0 and fac.refine == 2  # the original keeps its own default
    assert view._cholmod is fac._cholmod and view._lu is fac._lu  # one factor, not a copy
    b = np.random.default_rng(1).standard_normal(H.shape[0])
    np.testing.assert_array_equal(view.solve(b), fac.solve(b, refine=0))
    np.testing.assert_array_equal(view.solve(b, refine=2), fac.solve(b))
    # Refinement is what the view leaves out: the refined solve's residual is no larger.
    ref = np.linalg.solve(H.toarray(), b)
    assert np.abs(fac.solve(b) - ref).max() <= np.abs(view.solve(b) - ref).max() + 1e-15
