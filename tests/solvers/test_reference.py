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


def test_a_warm_start_goes_to_osqp_and_is_refused_by_clarabel():
    from bbweights.errors import InputError

    H, f = _box_problem()
    cold = solve_qp(H, f, lo=0.0, hi=1.0, backend="clarabel")
    with pytest.raises(InputError, match="x0: the Clarabel backend"):
        solve_qp(H, f, lo=0.0, hi=1.0, backend="clarabel", x0=cold.x)
    pytest.importorskip("osqp")
    warm = solve_qp(H, f, lo=0.0, hi=1.0, backend="osqp", x0=cold.x)
    assert warm.success and warm.objective[0] == pytest.approx(cold.objective[0], rel=1e-8)
    with pytest.raises(InputError, match="x0 must have"):
        solve_qp(H, f, lo=0.0, hi=1.0, backend="osqp", x0=np.zeros(3))


def test_a_problem_with_rows_has_a_certified_gap_against_our_constrained_solver():
    from bbweights.solvers.constrained_qp import ConstrainedQP, ConstrainedQPOptions, LinearConstraints

    H, f = _box_problem()
    n = len(f)
    A = sp.csr_matrix(np.ones((1, n)))
    c = LinearConstraints(lo=np.zeros(n), hi=np.ones(n), A_eq=A, b_eq=[5.0], A_in=sp.csr_matrix(np.eye(n)[:3]),
                          b_in=[0.2, 0.2, 0.2])
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c, offset=1.0)
    assert ours.success and not ours.fallbacks.any()
    for backend in ("clarabel", "osqp"):
        pytest.importorskip(backend)
        r = solve_qp(H, f, lo=0.0, hi=1.0, A_eq=A, b_eq=[5.0], A_ineq=c.A_in, b_ineq=c.b_in, backend=backend,
                     offset=1.0)
        assert r.success and np.isfinite(r.kkt_residual[0]) and r.kkt_residual[0] < 1e-5
        # Each one's certified gap bounds its distance to the other's (near-optimal) answer.
        for a, b in ((r, ours), (ours, r)):
            assert a.objective[0] - b.objective[0] <= a.duality_gap[0] * abs(a.objective[0] + 1.0) + 1e-9
        assert r.duality_gap[0] <= 1e-6 and ours.duality_gap[0] <= 1e-9


def test_columns_must_divide_the_unknowns_and_p_be_block_diagonal():
    from bbweights.errors import InputError

    H, f = _box_problem()
    with pytest.raises(InputError, match="columns must divide"):
        solve_qp(H, f, lo=0.0, hi=1.0, columns=7)
    with pytest.raises(InputError, match="block-diagonal"):
        solve_qp(H, f, lo=0.0, hi=1.0, columns=2)


def test_reference_options_are_checked():
    from bbweights.errors import InputError
    from bbweights.solvers.reference import ReferenceOptions

    with pytest.raises(InputError, match="tol"):
        ReferenceOptions(tol=0.0)
    with pytest.raises(InputError, match="max_iter"):
        ReferenceOptions(max_iter=0)
    assert ReferenceOptions().solve_kw(tol=1e-9, max_iter=500) == {"tol": 1e-9, "max_iter": 500}
    assert ReferenceOptions(max_iter=3).solve_kw(tol=1e-9) == {"tol": 1e-9, "max_iter": 3}
    H, f = _box_problem()
    r = solve_qp(H, f, lo=0.0, hi=1.0, **ReferenceOptions(max_iter=1).solve_kw())
    assert r.status.value == "max_iterations" and r.total_iterations >= 1
