"""A symmetric matrix from its upper triangle, and its products, without forming it."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from bbweights.solvers.symmetric import symmetric_from_upper, symmetric_nnz, symmetric_product

from .test_factorization import wide_spd_block


def test_the_whole_matrix_and_its_products_from_the_upper_triangle():
    rng = np.random.default_rng(12)
    A = wide_spd_block()
    U = sp.triu(A, format="csr")
    np.testing.assert_array_equal(symmetric_from_upper(U).toarray(), A.toarray())
    assert symmetric_from_upper(U).has_sorted_indices
    assert symmetric_nnz(U, upper=True) == symmetric_nnz(A, upper=False) == A.nnz
    X = rng.standard_normal((A.shape[0], 2))
    np.testing.assert_allclose(symmetric_product(U, X), A @ X, rtol=1e-12, atol=1e-12 * abs(A @ X).max())
    np.testing.assert_allclose(symmetric_product(U, X[:, 0]), A @ X[:, 0], rtol=1e-12,
                               atol=1e-12 * abs(A @ X).max())
