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
