"""The sparse Cholesky backends agree with a dense solve and refuse matrices that are not positive definite."""
from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.errors import SolverError
from bbweights.fem import k_harmonic_energy
from bbweights.solvers.linalg import BACKENDS, HAS_SCIKIT_SPARSE, cholmod_wrapper, factorize


def biharmonic_block():
    """The biharmonic energy of a small grid, with a few rows pinned: SPD and ill-conditioned like ours."""
    import triangle

    t = triangle.triangulate({"vertices": [[0, 0], [1, 0], [1, 1], [0, 1]]}, "qa0.002")
    Q = sp.csr_matrix(k_harmonic_energy(t["vertices"], t["triangles"], k=2))
    keep = np.arange(4, Q.shape[0])
    return Q[keep][:, keep]


def available(backend: str) -> None:
    if backend == "scikit-sparse" and not HAS_SCIKIT_SPARSE:
        if os.environ.get("CI"):
            pytest.fail("scikit-sparse is not installed; .ci/install-suitesparse.sh installs it")
        pytest.skip("scikit-sparse is not installed (apt-get install libsuitesparse-dev; pip install -e '.[fast]')")


@pytest.mark.parametrize("backend", BACKENDS)
def test_solves_match_a_dense_solve(backend):
    available(backend)
    H = biharmonic_block()
    rng = np.random.default_rng(0)
    B = rng.standard_normal((H.shape[0], 3))
    X = factorize(H, backend=backend).solve(B)
    ref = np.linalg.solve(H.toarray(), B)
    np.testing.assert_allclose(X, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    x = factorize(H, backend=backend).solve(B[:, 0])
    assert x.shape == (H.shape[0],)
    np.testing.assert_allclose(x, ref[:, 0], rtol=1e-9, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("backend", ["scikit-sparse", "cholespy"])
def test_cholesky_refuses_an_indefinite_matrix(backend):
    available(backend)
    A = sp.csr_matrix(np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]]))
    with pytest.raises(SolverError, match="not positive definite"):
        factorize(A, backend=backend)


def test_cholmod_uses_the_fastest_installed_wrapper():
    f = factorize(biharmonic_block(), backend="cholmod")
    assert f.backend == cholmod_wrapper() == ("scikit-sparse" if HAS_SCIKIT_SPARSE else "cholespy")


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


def test_scikit_sparse_factors_sparse_rows_simplicially_and_wide_ones_supernodally():
    available("scikit-sparse")
    rng = np.random.default_rng(1)
    for A, mode in [(biharmonic_block(), "simplicial"), (wide_spd_block(), "supernodal")]:
        f = factorize(A, backend="scikit-sparse")
        assert f.mode == mode
        B = rng.standard_normal(A.shape[0])
        ref = np.linalg.solve(A.toarray(), B)
        np.testing.assert_allclose(f.solve(B), ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())


def test_supernodal_factorization_refuses_an_indefinite_matrix():
    available("scikit-sparse")
    A = wide_spd_block().tolil()
    A[0, 0] = -1.0
    with pytest.raises(SolverError, match="not positive definite"):
        factorize(sp.csr_matrix(A), backend="scikit-sparse")


def test_natural_order_of_a_submatrix_in_the_full_fill_reducing_order():
    available("scikit-sparse")
    for A in (biharmonic_block(), wide_spd_block()):
        full = factorize(A, backend="scikit-sparse")
        perm, rank = full.permutation(), full.rank()
        assert np.array_equal(np.sort(perm), np.arange(A.shape[0]))
        assert np.array_equal(rank[perm], np.arange(A.shape[0]))
        idx = np.arange(0, A.shape[0], 2)
        idx = idx[np.argsort(rank[idx])]
        sub = sp.csr_matrix(A[idx][:, idx])
        b = np.random.default_rng(2).standard_normal(idx.size)
        ref = np.linalg.solve(sub.toarray(), b)
        x = factorize(sub, backend="scikit-sparse", natural_order=True).solve(b)
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max())
    assert factorize(biharmonic_block(), backend="cholespy").rank() is None
