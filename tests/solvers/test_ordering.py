"""A fill-reducing order made once and given to the solvers: the same factorizations, no second ordering.

Oracles: each solver's own run without the order (which orders the matrix itself, METIS for a large
3-D one) must give bitwise the same answer with it; a foreign order (reversed) must give the same
answer to the solvers' tolerance; METIS's calls are counted.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.errors import InputError
from bbweights.solvers import ordering
from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
from bbweights.solvers.constrained_qp import ConstrainedQP, ConstrainedQPOptions, LinearConstraints
from bbweights.solvers.simplex_qp import SimplexQPOptions, solve_simplex_qp


def grid_kron_3d(k: int) -> sp.csr_matrix:
    """``T (x) T (x) T`` for the k-point 1-D Laplacian ``T``: SPD, 27 non-zeros per row, a 3-D fill pattern."""
    T = sp.diags([-np.ones(k - 1), 2.01 * np.ones(k), -np.ones(k - 1)], [-1, 0, 1])
    return sp.csr_matrix(sp.kron(sp.kron(T, T), T))


@pytest.fixture
def metis_calls(monkeypatch):
    """METIS for matrices from 500 rows on (as for large 3-D ones), its calls counted."""
    monkeypatch.setattr(ordering, "NESTED_DISSECTION_MIN_ROWS", 500)
    calls = []
    real = ordering.nested_dissection

    def counted(A):
        calls.append(A.shape[0])
        return real(A)

    monkeypatch.setattr(ordering, "nested_dissection", counted)
    return calls


@pytest.fixture(scope="module")
def problem():
    H = grid_kron_3d(9)  # 729 rows
    F = np.random.default_rng(3).standard_normal((H.shape[0], 3)) * 0.3
    return H, F


def _box(H, F, **kw):
    return BoxQP(H, BoxQPOptions(workers=1), **kw).solve(F, lo=0.0, hi=1.0)


def _simplex(H, F, **kw):
    return solve_simplex_qp(H, F, options=SimplexQPOptions(workers=1), **kw)


def _constrained(H, F, **kw):
    n = H.shape[0]
    chain = np.stack([np.arange(1, 40), np.arange(0, 39)], axis=1)  # x[1] >= x[0], x[2] >= x[1], ...
    cons = [LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=chain) for _ in range(F.shape[1])]
    return ConstrainedQP(H, ConstrainedQPOptions(workers=1), **kw).solve(F, cons)


@pytest.mark.parametrize("solve", [_box, _simplex, _constrained])
def test_a_given_order_is_used_as_the_solver_would_make_it(problem, metis_calls, solve):
    H, F = problem
    order = ordering.fill_order(H)
    assert order is not None and metis_calls == [H.shape[0]]
    own = solve(H, F)
    assert own.success and metis_calls == [H.shape[0]] * 2  # the solver ordered H itself
    given = solve(H, F, order=order)
    assert given.success and len(metis_calls) == 2  # and not again with the order given
    np.testing.assert_array_equal(given.x, own.x)  # METIS is deterministic: the same factorizations
    # Another valid order factors the same matrix: the same optimum, to the solvers' certified gap.
    other = solve(H, F, order=np.arange(H.shape[0])[::-1].copy())
    assert other.success and len(metis_calls) == 2
    e = lambda X: 0.5 * np.einsum("ij,ij->", X, H @ X) + np.sum(F * X)  # noqa: E731
    assert abs(e(other.x) - e(own.x)) <= 1e-6 * abs(e(own.x))


@pytest.mark.parametrize("solve", [_box, _simplex, _constrained])
def test_orders_that_are_not_permutations_or_not_for_cholmod_are_refused(problem, solve):
    H, F = problem
    n = H.shape[0]
    for bad in (np.arange(n - 1), np.zeros(n, dtype=int), np.arange(n, dtype=float)):
        with pytest.raises(InputError, match="order must be a permutation"):
            solve(H, F, order=bad)
    with pytest.raises(InputError, match="CHOLMOD backend only"):
        ordering.given_order(np.arange(n), n, "superlu")


def test_small_or_sparse_matrices_get_no_order_of_their_own(metis_calls):
    assert ordering.fill_order(grid_kron_3d(5)) is None  # 125 rows: below the (lowered) threshold
    T = sp.diags([-np.ones(999), 2.01 * np.ones(1000), -np.ones(999)], [-1, 0, 1], format="csr")
    assert ordering.fill_order(T) is None  # 3 entries a row: CHOLMOD's AMD orders it better
    assert metis_calls == []
    # An upper triangle counts both triangles' entries, as the factorization does.
    A = grid_kron_3d(9)
    np.testing.assert_array_equal(ordering.fill_order(sp.triu(A, format="csr"), upper=True), ordering.fill_order(A))
