"""Products with vectors that vanish off a few rows: gathered from the rows or taken whole, against dense algebra."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.solvers import sparse_rows
from bbweights.solvers.sparse_rows import SparseRows


def random_matrix(n: int, seed: int, symmetric: bool) -> sp.csr_matrix:
    A = sp.random(n, n, density=0.05, random_state=seed, format="csr")
    return sp.csr_matrix(A + A.T) if symmetric else A


@pytest.mark.parametrize("symmetric", [True, False])
@pytest.mark.parametrize("count", [0, 1, 7, 60, 200])  # from none to every row: both routes
def test_products_match_dense_algebra_on_either_route(symmetric, count, monkeypatch):
    rng = np.random.default_rng(count)
    A = random_matrix(200, 3 + count, symmetric)
    rows = np.sort(rng.choice(200, count, replace=False))
    v = np.zeros(200)
    v[rows] = rng.standard_normal(count)
    dense = A.toarray()
    gathered = []
    # The whole product where the rows hold more than the share, the gathered one below it: force each.
    for share in (0.0, 1.0):
        monkeypatch.setattr(sparse_rows, "GATHER_MAX_SHARE", share)
        R = SparseRows(A)
        gathered.append(R._entries(rows) is not None)
        np.testing.assert_allclose(R.transposed_product(rows, v), dense.T @ v, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(R.quadratic(rows, v), v @ dense @ v, rtol=1e-12, atol=1e-12)
    assert gathered == [count == 0 or A[rows].nnz == 0, True]


def test_the_default_share_gathers_few_rows_and_multiplies_by_the_whole_for_many():
    A = random_matrix(400, 1, symmetric=True)
    R = SparseRows(A)
    assert R._entries(np.arange(5)) is not None
    assert R._entries(np.arange(400)) is None
