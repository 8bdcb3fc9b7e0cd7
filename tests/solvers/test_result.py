"""The solvers' shared certificate pieces against dense linear algebra."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.solvers.result import GapProbe


def test_the_gap_probe_bounds_each_columns_term_from_below():
    rng = np.random.default_rng(11)
    A = rng.normal(size=(30, 30))
    H = A @ A.T + 30 * np.eye(30)
    delta0 = rng.normal(size=(30, 4))
    probe = GapProbe(delta0, np.linalg.solve(H, delta0), step=1)
    term = lambda D: float(np.sum(D * np.linalg.solve(H, D)))  # noqa: E731
    assert probe.energy == pytest.approx(term(delta0), rel=1e-12)
    assert probe.bound(delta0) == pytest.approx(term(delta0), rel=1e-12)  # tight on the probe itself
    for scale in (1e-3, 1e-1, 1.0, 10.0):
        delta = delta0 + scale * rng.normal(size=delta0.shape)
        assert probe.bound(delta) <= term(delta) * (1 + 1e-12)
    near = delta0 + 1e-3 * rng.normal(size=delta0.shape)
    assert probe.bound(near) >= 0.99 * term(near)
    # One problem as a vector (the per-handle solver's use): the same bound as its single column.
    v, w = delta0[:, 0], near[:, 0]
    one = GapProbe(v, np.linalg.solve(H, v))
    assert one.energy == pytest.approx(term(v[:, None]), rel=1e-12)
    assert one.bound(w) <= term(w[:, None]) * (1 + 1e-12) and one.bound(w) >= 0.99 * term(w[:, None])


# ---------------------------------------------------------------- one contract for every backend
import dataclasses  # noqa: E402

import scipy.sparse as sp  # noqa: E402

from bbweights.solvers.result import QPResult, QPStatus, moved_point, stack_columns, total_gap  # noqa: E402

COLUMN_FIELDS = ("iterations", "objective", "kkt_residual", "fallbacks", "duality_gap", "cg_iterations")
RUN_FIELDS = ("factorizations", "total_iterations", "total_cg_iterations", "total_duality_gap", "max_violation",
              "seconds")


def _grid(nx=8, ny=6, shift=1e-2):
    from tests.solvers.test_box_qp import grid_biharmonic

    return grid_biharmonic(nx, ny, shift)


def _solve(backend: str):
    """(result, H, F, how many columns) of a small problem solved by ``backend``."""
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
    from bbweights.solvers.constrained_qp import ConstrainedQP, LinearConstraints
    from bbweights.solvers.reference import solve_qp
    from bbweights.solvers.simplex_qp import solve_simplex_qp

    H = _grid()
    n = H.shape[0]
    F = np.random.default_rng(3).normal(size=(n, 3)) * 2
    if backend == "pdas":
        return BoxQP(H, BoxQPOptions(workers=1)).solve(F), H, F
    if backend == "pdas-simplex":
        return solve_simplex_qp(H, F), H, F
    if backend == "pdas-constrained":
        c = LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=[[0, 1], [1, 2]],
                              A_eq=sp.csr_matrix(np.ones((1, n))), b_eq=[n / 4])
        return ConstrainedQP(H).solve(F, c), H, F
    name, _, kind = backend.partition("-")
    if kind == "rows":  # one column with an equality row
        return solve_qp(H, F[:, 0], lo=0.0, hi=1.0, A_eq=sp.csr_matrix(np.ones((1, n))), b_eq=[n / 4],
                        backend=name), H, F[:, :1]
    if kind == "coupled":  # the partition-of-unity problem as one QP, its columns as blocks
        m = F.shape[1]
        big = sp.block_diag([H] * m, format="csc")
        A = sp.hstack([sp.identity(n)] * m, format="csc")
        return solve_qp(big, F.T.ravel(), lo=0.0, hi=1.0, A_eq=A, b_eq=np.ones(n), backend=name, columns=m), H, F
    return solve_qp(H, F[:, 0], lo=0.0, hi=1.0, backend=name), H, F[:, :1]


BACKENDS = ["pdas", "pdas-simplex", "pdas-constrained", "clarabel", "osqp", "clarabel-rows", "osqp-rows",
            "clarabel-coupled", "osqp-coupled"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_backend_fills_every_field_with_read_only_arrays(backend):
    if backend.startswith(("clarabel", "osqp")):
        pytest.importorskip(backend.split("-")[0])
    res, H, F = _solve(backend)
    assert res.success, res.message
    m = F.shape[1]
    for f in dataclasses.fields(QPResult):
        assert getattr(res, f.name) is not None, f.name
    assert res.x.shape == (H.shape[0], m)
    for name in COLUMN_FIELDS:
        a = getattr(res, name)
        assert a.shape == (m,), name
        assert not a.flags.writeable, name
    assert not res.x.flags.writeable
    with pytest.raises(ValueError):
        res.x[0, 0] = 0.5
    with pytest.raises(ValueError):
        res.iterations[0] = 0
    for name in RUN_FIELDS:
        assert np.isscalar(getattr(res, name)), name
    # A certified gap everywhere: finite, small for these solved problems, and consistent with the total.
    assert np.all(np.isfinite(res.duality_gap)) and np.isfinite(res.total_duality_gap)
    assert res.total_duality_gap <= 1e-6
    assert np.all(np.isfinite(res.kkt_residual))
    assert res.total_iterations >= res.iterations.max() >= 1
    assert res.total_cg_iterations >= res.cg_iterations.max() >= 0


@pytest.mark.parametrize("backend", ["clarabel", "osqp"])
def test_a_reference_answers_gap_certifies_it_against_the_exact_optimum(backend):
    # Our fixed point (gap_tol = 0) is the optimum to rounding: the reference's objective is above it by
    # at most its certified gap.
    pytest.importorskip(backend)
    from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
    from bbweights.solvers.reference import solve_qp

    H = _grid()
    F = np.random.default_rng(4).normal(size=(H.shape[0], 2)) * 2
    exact = BoxQP(H, BoxQPOptions(gap_tol=0.0, workers=1)).solve(F)
    for j in range(F.shape[1]):
        for tol in (1e-10, 1e-5):
            r = solve_qp(H, F[:, j], lo=0.0, hi=1.0, backend=backend, tol=tol, offset=3.0)
            excess = r.objective[0] - exact.objective[j]
            assert excess <= r.duality_gap[0] * abs(r.objective[0] + 3.0) * (1 + 1e-9) + 1e-13
            assert r.duality_gap[0] <= 1e-3


def test_stacked_columns_sum_the_runs_counts_and_keep_each_columns_fields():
    from bbweights.solvers.reference import solve_qp

    H = _grid()
    F = np.random.default_rng(5).normal(size=(H.shape[0], 2))
    cols = [solve_qp(H, F[:, j], lo=0.0, hi=1.0, offset=1.0) for j in range(2)]
    r = stack_columns(cols, np.hstack([c.x for c in cols]), [1.0, 1.0], "both")
    assert r.total_iterations == sum(c.total_iterations for c in cols)
    assert r.iterations.tolist() == [int(c.iterations[0]) for c in cols]
    assert r.factorizations == sum(c.factorizations for c in cols)
    np.testing.assert_array_equal(r.duality_gap, [c.duality_gap[0] for c in cols])
    E = r.objective + 1.0
    assert r.total_duality_gap == pytest.approx(np.sum(r.duality_gap * np.abs(E)) / abs(E.sum()))
    assert total_gap([0.1, np.inf], [1.0, 1.0]) == np.inf


def test_a_moved_points_gap_grows_by_its_objectives_change():
    from bbweights.solvers.reference import solve_qp

    H = _grid()
    f = np.random.default_rng(6).normal(size=H.shape[0])
    r = solve_qp(H, f, lo=0.0, hi=1.0, offset=2.0)
    x = np.clip(r.x + 1e-3, 0.0, 1.0)
    obj = 0.5 * x[:, 0] @ (H @ x[:, 0]) + f @ x[:, 0]
    moved = moved_point(r, x, [obj], 2.0)
    before = r.duality_gap[0] * abs(r.objective[0] + 2.0)
    assert moved.duality_gap[0] * abs(obj + 2.0) == pytest.approx(before + obj - r.objective[0], rel=1e-9)
    assert moved.objective[0] == obj and moved.x[0, 0] == x[0, 0]


def test_a_result_without_a_field_or_with_a_column_array_of_the_wrong_size_is_refused():
    base = dict(x=np.zeros((3, 2)), status=QPStatus.SOLVED, message="", solver="test", iterations=[1, 1],
                factorizations=1, objective=[0.0, 0.0], max_violation=0.0, kkt_residual=[0.0, 0.0], seconds=0.0,
                fallbacks=[False, False], duality_gap=[0.0, 0.0], cg_iterations=[0, 0], total_iterations=2,
                total_cg_iterations=0, total_duality_gap=0.0)
    QPResult(**base)
    with pytest.raises(TypeError):
        QPResult(**{k: v for k, v in base.items() if k != "total_duality_gap"})
    with pytest.raises(TypeError, match="duality_gap"):
        QPResult(**{**base, "duality_gap": None})
    with pytest.raises(ValueError, match="iterations"):
        QPResult(**{**base, "iterations": [1, 1, 1]})


def test_the_worst_status_names_the_run():
    assert QPStatus.worst([QPStatus.SOLVED, QPStatus.MAX_ITERATIONS, QPStatus.CYCLED]) is QPStatus.CYCLED
    assert QPStatus.worst([QPStatus.CYCLED, QPStatus.INFEASIBLE]) is QPStatus.INFEASIBLE
    assert QPStatus.worst([QPStatus.SOLVED, QPStatus.SOLVED]) is QPStatus.SOLVED
