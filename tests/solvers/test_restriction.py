"""A QP's constraints restricted to a region, against loops over the constraints; the region's solve against H^-1."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.solvers.factorization import factorize
from bbweights.solvers.restriction import RegionSolve, restrict


@pytest.mark.parametrize("seed", range(6))
def test_restrict_matches_a_loop_over_the_constraints(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 40))
    lo = np.where(rng.random(n) < 0.2, -np.inf, -rng.random(n))
    hi = np.where(rng.random(n) < 0.2, np.inf, rng.random(n))
    order = rng.integers(0, n, size=(3 * n, 2))
    order = order[order[:, 0] != order[:, 1]]
    x = np.round(rng.uniform(-1, 1, n), 1)  # ties between held values
    region = rng.random(n) < 0.5
    r = restrict(lo, hi, order, x, region)
    rows = np.flatnonzero(region)
    assert r.rows.tolist() == rows.tolist()
    want_lo, want_hi = lo[rows].copy(), hi[rows].copy()
    kept = []
    for q, (u, v) in enumerate(order):
        if region[u] and region[v]:
            kept.append(q)
        elif region[u]:
            i = int(np.searchsorted(rows, u))
            want_lo[i] = max(want_lo[i], x[v])
        elif region[v]:
            i = int(np.searchsorted(rows, v))
            want_hi[i] = min(want_hi[i], x[u])
    assert np.array_equal(r.lo, want_lo) and np.array_equal(r.hi, want_hi)
    assert r.order_from.tolist() == kept
    assert np.array_equal(rows[r.order], order[kept])
    for i, row in enumerate(rows):
        q = r.lo_from[i]
        if want_lo[i] > lo[row]:  # a crossing constraint sets it: that one
            u, v = order[q]
            assert u == row and not region[v] and x[v] == want_lo[i]
        else:
            assert q == -1
        q = r.hi_from[i]
        if want_hi[i] < hi[row]:
            u, v = order[q]
            assert v == row and not region[u] and x[u] == want_hi[i]
        else:
            assert q == -1


def test_the_region_solve_is_the_whole_inverse_on_the_region():
    rng = np.random.default_rng(0)
    n = 30
    A = sp.random(n, n, density=0.2, random_state=0)
    H = (A @ A.T + sp.identity(n)).tocsc()
    rows = np.sort(rng.choice(n, 12, replace=False))
    solve = RegionSolve(factorize(H), rows, n)
    B = rng.normal(size=(12, 3))
    want = np.linalg.inv(H.toarray())[np.ix_(rows, rows)] @ B
    assert np.allclose(solve.solve(B), want, rtol=1e-10, atol=1e-12)
    assert np.allclose(solve.solve(B[:, 0]), want[:, 0], rtol=1e-10, atol=1e-12)
