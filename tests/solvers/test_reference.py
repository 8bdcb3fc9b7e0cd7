"""The generic reference backends: Clarabel's stalls just short of a tight tolerance are retried."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.solvers.reference import solve_qp

clarabel = pytest.importorskip("clarabel")


def _box_problem():
    rng = np.random.default_rng(0)
    B = sp.random(30, 30, density=0.2, random_state=1) + sp.identity(30)
    H = sp.csr_matrix(B.T @ B)
    return H, rng.standard_normal(30)


def test_a_stalled_clarabel_solve_is_retried_at_ten_times_the_tolerance(monkeypatch):
    H, f = _box_problem()
    exact = solve_qp(H, f, lo=0.0, hi=1.0, backend="clarabel", tol=1e-9)
    assert exact.success and "at tolerance" not in exact.message

    real = clarabel.DefaultSolver
    tolerances = []

    class Stalls:  # the first solve reports AlmostSolved, as Clarabel does when it stalls near 1e-9
        def __init__(self, *args):
            tolerances.append(args[-1].tol_gap_rel)
            self.inner = real(*args)

        def solve(self):
            sol = self.inner.solve()
            if len(tolerances) > 1:
                return sol

            class Almost:
                status, x, iterations = "AlmostSolved", sol.x, sol.iterations
            return Almost()

    monkeypatch.setattr(clarabel, "DefaultSolver", Stalls)
    r = solve_qp(H, f, lo=0.0, hi=1.0, backend="clarabel", tol=1e-9)
    assert tolerances == [1e-9, 1e-8]
    assert r.success and r.message == "clarabel: Solved at tolerance 1e-08"
    np.testing.assert_allclose(r.x, exact.x, atol=1e-5)
    np.testing.assert_allclose(r.objective, exact.objective, rtol=1e-6)
