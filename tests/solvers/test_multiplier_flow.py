"""Multipliers from a maximum flow, against linear programming (scipy's HiGHS) on random active graphs."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from bbweights.solvers.multiplier_flow import flow_multipliers


def incidence(n, edges):
    """C (p, n): +1 at each edge's upper end, -1 at its lower end; fixed ends (>= n) left out."""
    p = len(edges)
    rows = np.repeat(np.arange(p), 2)
    cols = edges.ravel()
    vals = np.tile([1.0, -1.0], p)
    keep = cols < n
    return sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(p, n))


def random_graph(seed, n=14, order_edges=30, bounds=4):
    """A random active graph: order edges with cycles (glued plateaus) and a few bound edges to fixed nodes."""
    rng = np.random.default_rng(seed)
    E = rng.integers(0, n, size=(order_edges, 2))
    E = E[E[:, 0] != E[:, 1]]
    lo = rng.choice(n, bounds, replace=False)
    hi = rng.choice(np.setdiff1d(np.arange(n), lo), bounds // 2, replace=False)
    E = np.concatenate([E, np.stack([lo, n + lo], 1), np.stack([2 * n + hi, hi], 1)])
    r = rng.normal(size=n)
    return E, r, rng


def feasible(C, r):
    """Whether C' lam = r has a solution lam >= 0 (the oracle)."""
    res = linprog(np.zeros(C.shape[0]), A_eq=C.T.toarray(), b_eq=r, bounds=(0, None), method="highs")
    return res.status == 0


@pytest.mark.parametrize("seed", range(40))
def test_flow_finds_nonnegative_multipliers_exactly_where_they_exist(seed):
    n = 14
    E, r, rng = random_graph(seed, n)
    C = incidence(n, E)
    # Half the cases: a gradient made from non-negative multipliers, so that they exist; the rest random.
    if seed % 2 == 0:
        r = C.T @ (rng.exponential(size=len(E)) * (rng.random(len(E)) < 0.7))
    use = np.ones(len(E), bool)
    out = flow_multipliers(n, r, E, use)
    oracle = feasible(C, r)
    assert (not out.release.any()) == oracle
    assert out.lam.min() >= 0.0
    if oracle:
        # Balanced to the second flow's rounding: far below the first's 2**-28 of the supply.
        np.testing.assert_allclose(C.T @ out.lam, r, atol=1e-12 * np.abs(r).sum())
        assert out.deficit <= 1e-6 * np.abs(r).sum()
    else:
        assert out.deficit > 1e-6 * np.abs(r).sum()


def test_released_edges_admit_a_descent_that_keeps_the_rest_glued():
    """Releasing the cut must free a direction that lowers the energy while every other active edge holds."""
    n = 14
    released = 0
    for seed in range(40):
        E, r, _ = random_graph(seed, n)
        out = flow_multipliers(n, r, E, np.ones(len(E), bool))
        if not out.release.any():
            continue  # multipliers exist: nothing to release (the test above checks that they do)
        released += 1
        # min r'd  s.t.  d_u = d_v on kept edges, d_u >= d_v on released ones, fixed nodes at 0, |d| <= 1.
        C = incidence(n, E)
        kept = ~out.release
        res = linprog(r, A_eq=C[kept].toarray(), b_eq=np.zeros(kept.sum()),
                      A_ub=-C[out.release].toarray(), b_ub=np.zeros(out.release.sum()),
                      bounds=(-1, 1), method="highs")
        assert res.status == 0 and res.fun < -1e-9, seed
    assert released >= 30  # random gradients: most have no non-negative multipliers


def test_only_the_edges_given_are_used():
    n = 3
    E = np.array([[0, 1], [1, 2], [0, 2], [0, n]])  # a cycle 0 > 1 > 2 and 0 >= lower bound
    r = np.array([1.0, 0.0, -1.0])
    use = np.array([True, True, False, False])
    out = flow_multipliers(n, r, E, use)
    assert not out.release.any()
    np.testing.assert_allclose(out.lam, [1.0, 1.0, 0.0, 0.0], atol=1e-12)


def test_a_glued_cycle_takes_the_flow_the_minimum_norm_solution_gets_wrong():
    """Three unknowns glued in a cycle with one lower bound: the minimum-norm multipliers go negative."""
    n = 3
    E = np.array([[0, 1], [1, 2], [2, 0], [2, n + 2]])
    r = np.array([2.0, 0.0, -1.0])  # 0 pushed down, 2 pulled up: lambda_01 = lambda_12 = 2, bound 1
    C = incidence(n, E)
    min_norm = np.linalg.lstsq(C.T.toarray(), r, rcond=None)[0]
    assert min_norm.min() < -1e-3
    out = flow_multipliers(n, r, E, np.ones(4, bool))
    assert not out.release.any() and out.lam.min() >= 0
    np.testing.assert_allclose(C.T @ out.lam, r, atol=1e-12)


def test_free_groups_balance_their_rounding():
    """A free group's exact supplies sum to zero; their rounding must not read as a deficit."""
    n = 40
    rng = np.random.default_rng(0)
    chain = np.stack([np.arange(n - 1), np.arange(1, n)], 1)
    E = np.concatenate([chain, chain[:, ::-1]])  # glued both ways: one free group
    r = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 0, n)
    r -= r.mean()
    out = flow_multipliers(n, r, E, np.ones(len(E), bool), free_group=np.zeros(n, np.int64))
    assert not out.release.any()
    np.testing.assert_allclose(incidence(n, E).T @ out.lam, r, atol=1e-12 * np.abs(r).sum())
