"""Our active-set box-QP solver against generic solvers, on small random and degenerate problems."""
from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.solvers.box_qp import BoxQP, BoxQPOptions, solve_box_qp
from bbweights.solvers.reference import solve_qp
from bbweights.solvers.result import QPStatus, box_kkt_residual
from bbweights.errors import InfeasibleError


def grid_biharmonic(nx: int, ny: int, shift: float = 0.0) -> sp.csr_matrix:
    """(L' L + shift I) for a 5-point grid Laplacian: SPD, not an M-matrix, like the BBW energy."""
    def lap1(n):
        return sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    L = sp.kron(lap1(nx), sp.identity(ny)) + sp.kron(sp.identity(nx), lap1(ny))
    return sp.csr_matrix(L @ L + shift * sp.identity(nx * ny))


def random_problem(seed: int, nx: int = 9, ny: int = 7, m: int = 3):
    rng = np.random.default_rng(seed)
    H = grid_biharmonic(nx, ny, shift=rng.uniform(1e-3, 1e-1))
    F = rng.normal(size=(nx * ny, m)) * rng.uniform(0.1, 3.0, size=m)
    return H, F


@pytest.mark.parametrize("seed", range(8))
def test_random_problems_match_clarabel(seed):
    H, F = random_problem(seed)
    res = solve_box_qp(H, F, 0.0, 1.0)
    assert res.status is QPStatus.SOLVED and res.success
    assert res.x.min() >= 0.0 and res.x.max() <= 1.0
    assert np.all(res.duality_gap <= BoxQPOptions().gap_tol)
    # Run to the active sets' fixed point to compare the solutions themselves, not only energies.
    tight = solve_box_qp(H, F, 0.0, 1.0, options=BoxQPOptions(gap_tol=0.0))
    assert tight.success
    for j in range(F.shape[1]):
        ref = solve_qp(H, F[:, j], lo=0.0, hi=1.0, backend="clarabel", tol=1e-10)
        assert ref.success
        # Ours is certified within gap_tol of the optimum, so never worse than the interior-point answer
        # by more than that.
        assert res.objective[j] <= ref.objective[0] + BoxQPOptions().gap_tol * abs(ref.objective[0])
        assert res.objective[j] >= ref.objective[0] - 1e-6 * abs(ref.objective[0])
        assert np.abs(tight.x[:, j] - ref.x[:, 0]).max() < 1e-4


@pytest.mark.parametrize("seed", range(4))
def test_one_column_at_a_time_is_solve_s_column(seed):
    """``solve_column`` from the unconstrained start gives ``solve``'s column, bit for bit, with its steps
    (its certified gap to rounding: the gap's solves see other memory layouts)."""
    H, F = random_problem(seed)
    lo, hi = -0.2 * np.ones(H.shape[0]), np.ones(H.shape[0])
    whole = BoxQP(H, BoxQPOptions(workers=1)).solve(F, lo, hi, offset=2.0)
    qp = BoxQP(H, BoxQPOptions(workers=1))
    X0 = qp.unconstrained(F)
    for j in range(F.shape[1]):
        col = qp.solve_column(F[:, j], lo, hi, X0[:, j], offset=2.0)
        np.testing.assert_array_equal(col.x, whole.x[:, j])
        assert col.iterations == whole.iterations[j]
        assert col.gap == pytest.approx(whole.duality_gap[j], rel=1e-6, abs=1e-15)
        assert col.converged and not col.fell_back and col.factorizations >= 1
        assert col.x.min() >= -0.2 and col.x.max() <= 1.0
    assert qp.factorization() is qp.factorization()  # made once
    assert qp.blocks.rank is not None


def test_a_column_that_misses_the_test_is_not_converged():
    """A column stopped at the step cap, without fallback, is reported as not converged."""
    H, F = random_problem(3)
    qp = BoxQP(H, BoxQPOptions(workers=1, max_iter=1, fallback=None))
    col = qp.solve_column(F[:, 0], 0.0, 1.0, qp.unconstrained(F[:, :1])[:, 0])
    whole = qp.solve(F[:, :1], 0.0, 1.0)
    assert not whole.success and not col.converged
    np.testing.assert_array_equal(col.x, whole.x[:, 0])


@pytest.mark.parametrize("seed", range(3))
def test_random_problems_match_osqp(seed):
    H, F = random_problem(100 + seed, m=1)
    res = solve_box_qp(H, F)
    ref = solve_qp(H, F[:, 0], lo=0.0, hi=1.0, backend="osqp", tol=1e-10)
    assert ref.success
    assert res.objective[0] == pytest.approx(ref.objective[0], rel=1e-6)


def test_general_bounds_per_entry_and_column():
    H, F = random_problem(7, m=2)
    rng = np.random.default_rng(3)
    lo = rng.uniform(-1.0, 0.0, size=(H.shape[0], 2))
    hi = lo + rng.uniform(0.1, 2.0, size=lo.shape)
    res = solve_box_qp(H, F * 10, lo, hi)
    assert res.success
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    for j in range(2):
        ref = solve_qp(H, 10 * F[:, j], lo=lo[:, j], hi=hi[:, j])
        assert res.objective[j] == pytest.approx(ref.objective[0], rel=1e-7)


def test_solution_on_the_upper_bound_almost_everywhere():
    # A strong pull upwards: the answer is 1 nearly everywhere (a handle owning the whole shape).
    H = grid_biharmonic(8, 8, 1e-2)
    F = -np.ones((64, 1)) * 50.0
    res = solve_box_qp(H, F)
    ref = solve_qp(H, F[:, 0], lo=0.0, hi=1.0)
    assert res.success
    assert (res.x == 1.0).mean() > 0.9
    assert res.objective[0] == pytest.approx(ref.objective[0], rel=1e-8)


def test_inactive_bounds_give_the_unconstrained_solution():
    H = grid_biharmonic(6, 6, 1.0)
    x_true = np.linspace(0.2, 0.8, 36)
    F = -(H @ x_true)[:, None]
    res = solve_box_qp(H, F)
    assert res.success and res.iterations[0] == 1
    np.testing.assert_allclose(res.x[:, 0], x_true, atol=1e-12)


def test_nearly_identical_columns_and_single_column_vector():
    H, F = random_problem(11, m=1)
    F2 = np.hstack([F, F * (1 + 1e-12)])
    res = solve_box_qp(H, F2)
    assert res.success
    np.testing.assert_allclose(res.x[:, 0], res.x[:, 1], atol=1e-9)
    res1 = solve_box_qp(H, F[:, 0])
    assert res1.x.shape == (H.shape[0], 1)


def test_warm_start_reaches_the_same_answer_in_fewer_iterations():
    H, F = random_problem(5, m=2)
    cold = solve_box_qp(H, F)
    warm = solve_box_qp(H, F, x0=cold.x)
    assert warm.success
    assert np.all(warm.iterations <= cold.iterations)
    np.testing.assert_allclose(warm.objective, cold.objective, rtol=1e-10)


@pytest.mark.parametrize("seed", range(8))
def test_cycling_or_cap_falls_back_to_the_reference_backend(seed):
    H, F = random_problem(seed, m=1)
    res = BoxQP(H, BoxQPOptions(max_iter=1)).solve(F)
    assert res.fallbacks[0]
    ref = solve_qp(H, F[:, 0], lo=0.0, hi=1.0)
    # The interior-point answer is snapped onto the bounds it approaches, so one active-set step (the
    # cap here) certifies it; unsnapped, its active set would start empty and the step would not.
    assert res.success, res.message
    assert res.objective[0] == pytest.approx(ref.objective[0], rel=1e-7)


@pytest.mark.parametrize("lo, hi", [(-np.inf, 0.5), (0.0, np.inf), (-0.2, 0.3)])
def test_infinite_bounds_match_clarabel(lo, hi):
    H, F = random_problem(3, m=2)
    res = solve_box_qp(H, F, lo, hi)
    assert res.success
    for j in range(F.shape[1]):
        ref = solve_qp(H, F[:, j], lo=lo, hi=hi)
        assert res.objective[j] == pytest.approx(ref.objective[0], rel=1e-7)
        np.testing.assert_allclose(res.x[:, j], ref.x[:, 0], atol=1e-6)


def test_no_fallback_reports_non_convergence():
    H, F = random_problem(4, m=1)
    res = BoxQP(H, BoxQPOptions(max_iter=1, fallback=None)).solve(F)
    if res.iterations[0] == 1 and not res.success:
        assert res.status is QPStatus.MAX_ITERATIONS
        assert not res.fallbacks[0]
    assert np.all(res.x >= 0) and np.all(res.x <= 1)  # bounds hold even when not converged


def test_superlu_backend_agrees_with_cholmod():
    H, F = random_problem(9)
    a = solve_box_qp(H, F)
    b = solve_box_qp(H, F, options=BoxQPOptions(linear_solver="superlu"))
    np.testing.assert_allclose(a.objective, b.objective, rtol=1e-10)


def test_crossed_bounds_are_infeasible():
    H, F = random_problem(1, m=1)
    with pytest.raises(InfeasibleError):
        solve_box_qp(H, F, lo=1.0, hi=0.0)


def test_kkt_residual_is_scale_free_and_detects_wrong_multipliers():
    H, F = random_problem(3, m=1)
    x = solve_box_qp(H, F).x
    r = box_kkt_residual(H, F, x, 0.0, 1.0)[0]
    assert r == pytest.approx(box_kkt_residual(1e6 * H, 1e6 * F, x, 0.0, 1.0)[0], rel=1e-9, abs=1e-15)
    # Moving an entry off its optimum raises the residual well above the tolerance.
    bad = x.copy()
    bad[np.argmax((x[:, 0] > 0.1) & (x[:, 0] < 0.9))] += 0.05
    assert box_kkt_residual(H, F, bad, 0.0, 1.0)[0] > 1e-4


def test_result_fields_are_filled():
    H, F = random_problem(0)
    res = solve_box_qp(H, F)
    assert res.solver == "pdas" and res.seconds > 0 and res.factorizations >= 1
    assert res.iterations.shape == res.objective.shape == res.kkt_residual.shape == (F.shape[1],)
    assert res.max_violation >= 0
    ref = solve_qp(H, F[:, 0], lo=0.0, hi=1.0)
    assert ref.solver == "clarabel" and ref.iterations.shape == (1,) and ref.x.shape == (H.shape[0], 1)


def cube_bbw_problem(m: int = 6):
    """A small 3-D biharmonic weight problem (Kuhn cube, two handles at opposite corners' faces)."""
    from bbweights.methods.problem import WeightProblem
    from tests.test_fem import cube_tets

    V, T = cube_tets(m)
    b = np.flatnonzero((V[:, 0] == 0) | (V[:, 0] == 1))  # the faces x = 0 and x = 1
    bc = np.zeros((len(b), 3))
    bc[:, 0] = V[b, 0] == 0
    bc[:, 1] = (V[b, 0] == 1) & (V[b, 1] < 0.5)
    bc[:, 2] = (V[b, 0] == 1) & (V[b, 1] >= 0.5)
    return WeightProblem.build(V, T, b, bc)


def test_laplacian_splitting_bounds_the_biharmonic_matrix_from_below():
    P = cube_bbw_problem()
    L, m = P.laplacian
    low = (L @ sp.diags(1.0 / m) @ L).toarray()
    gap = P.H.toarray() - low  # the free blocks' boundary-ring term: positive semi-definite
    assert np.linalg.eigvalsh(gap).min() >= -1e-10 * np.abs(P.H).max()
    assert np.abs(gap).max() > 1e-3 * np.abs(P.H).max()  # and not zero: a real approximation
    assert np.linalg.eigvalsh(L.toarray()).min() > 0  # L on the unknowns is positive definite


def test_preconditioned_cg_blocks_give_the_factored_answer():
    P = cube_bbw_problem()
    assert P.H.nnz > 30 * P.H.shape[0]  # dense enough to take the 3-D route
    direct = BoxQP(P.H, BoxQPOptions(workers=1), laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    assert direct.success and direct.cg_iterations.sum() == 0  # blocks below pcg_min_rows are factored
    # Every block solved to pcg_rtol (no loose early steps): the same steps as factored.
    pcg = BoxQP(P.H, BoxQPOptions(workers=1, pcg_min_rows=0, pcg_min_flops=0, pcg_rtol_loose=1e-11),
                laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    assert pcg.success
    assert pcg.cg_iterations.sum() > 0  # a column whose start is already exact needs none
    np.testing.assert_allclose(pcg.x, direct.x, atol=1e-8)
    np.testing.assert_array_equal(pcg.iterations, direct.iterations)
    assert pcg.factorizations == direct.factorizations  # one Laplacian factor per step instead
    ref = solve_qp(P.H, P.F[:, 1], lo=0.0, hi=1.0, backend="clarabel", tol=1e-10)
    assert pcg.objective[1] <= ref.objective[0] + BoxQPOptions().gap_tol * abs(ref.objective[0] + P.fixed_energy[1])
    # Conjugate gradients that run out of iterations hand the block to a factorization.
    capped = BoxQP(P.H, BoxQPOptions(workers=1, pcg_min_rows=0, pcg_min_flops=0, pcg_max_iter=1),
                   laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    assert capped.success
    np.testing.assert_allclose(capped.x, direct.x, atol=1e-8)
    assert capped.factorizations > direct.factorizations


def test_blocks_that_factor_cheaply_are_factored_instead_of_solved_by_cg():
    from bbweights.solvers import cholmod

    if not cholmod.available():
        pytest.skip("the operation count needs CHOLMOD called directly")
    P = cube_bbw_problem()
    runs = {}
    for min_flops in (0.0, 1e300):  # every large block by CG; none (each counts fewer operations)
        o = BoxQPOptions(workers=1, pcg_min_rows=0, pcg_min_flops=min_flops)
        runs[min_flops] = BoxQP(P.H, o, laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    assert runs[0.0].cg_iterations.sum() > 0 and runs[1e300].cg_iterations.sum() == 0
    factored = BoxQP(P.H, BoxQPOptions(workers=1), laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    np.testing.assert_array_equal(runs[1e300].iterations, factored.iterations)  # the factored steps exactly
    np.testing.assert_allclose(runs[1e300].x, factored.x, atol=1e-12)
    for r in runs.values():
        assert r.success and np.all(r.duality_gap <= BoxQPOptions().gap_tol)


def test_a_block_takes_the_route_its_operation_count_says_whichever_is_tried_first():
    from bbweights.solvers import cholmod

    if not cholmod.available():
        pytest.skip("the operation count needs CHOLMOD called directly")
    P = cube_bbw_problem()
    q = BoxQP(P.H, BoxQPOptions(workers=1), laplacian=P.laplacian)
    q._full_factor()
    n = q.n
    free = np.ones(n, dtype=bool)
    free[::7] = False  # a proper block
    idx, A = q._blocks.take(free)
    flops = cholmod.Factor(A, np.arange(len(idx)), simplicial=False).flops
    rhs = -P.F[idx, 0]
    exact = np.linalg.solve(A.toarray(), rhs)
    for threshold, cg_expected in ((flops / 100, True), (flops * 100, False)):
        q.options = BoxQPOptions(workers=1, pcg_min_rows=0, pcg_min_flops=threshold, pcg_rtol_loose=1e-11)
        for by_cg in (False, True):
            x, nfac, cg, loose, took_cg = q._solve_block(free, idx, rhs, np.zeros(len(idx)), 1e-11, by_cg)
            assert took_cg == cg_expected and (cg > 0) == cg_expected and nfac == 1 and not loose
            np.testing.assert_allclose(x, exact, rtol=1e-7, atol=1e-9 * np.abs(exact).max())


def test_laplacian_splitting_of_the_wrong_shape_is_refused():
    from bbweights.errors import InputError

    P = cube_bbw_problem(3)
    L, m = P.laplacian
    with pytest.raises(InputError, match="laplacian"):
        BoxQP(P.H, laplacian=(L[:-1, :-1], m[:-1]))
    with pytest.raises(InputError, match="positive"):
        BoxQP(P.H, laplacian=(L, -m))


def test_the_gap_bound_spares_solves_without_changing_a_step(monkeypatch):
    # A lower bound of the duality gap (Cauchy-Schwarz on the last solve's answer) skips the gap's solve
    # with H at steps that cannot stop; the steps, the answer and the certified gaps stay the same.
    P = cube_bbw_problem(8)
    runs = {}
    for bound in (True, False):
        q = BoxQP(P.H, BoxQPOptions(workers=1, gap_bound=bound, gap_tol=1e-9))
        solves = []
        real = q._solve_full
        monkeypatch.setattr(q, "_solve_full", lambda b, real=real: solves.append(1) or real(b))
        runs[bound] = (q.solve(P.F, offset=P.fixed_energy), len(solves))
    (with_bound, n_with), (plain, n_plain) = runs[True], runs[False]
    assert with_bound.success and plain.success
    np.testing.assert_array_equal(with_bound.iterations, plain.iterations)
    np.testing.assert_array_equal(with_bound.x, plain.x)
    np.testing.assert_array_equal(with_bound.duality_gap, plain.duality_gap)
    assert n_plain == plain.iterations.sum() and n_with < n_plain
    # The reported gaps certify the returned (clipped) answers, recomputed independently.
    q = BoxQP(P.H)
    for j in range(P.F.shape[1]):
        _, primal, gap = q.duality_gap(P.F[:, j], np.zeros(P.H.shape[0]), np.ones(P.H.shape[0]), with_bound.x[:, j])
        assert gap <= 1e-9 * (primal + P.fixed_energy[j]) * (1 + 1e-6)


def assert_certified(P, res, gap_tol):
    """The reported gaps hold for the returned weights, recomputed independently, and beat Clarabel's energy."""
    n = P.H.shape[0]
    q = BoxQP(P.H)
    for j in range(P.F.shape[1]):
        _, primal, gap = q.duality_gap(P.F[:, j], np.zeros(n), np.ones(n), res.x[:, j])
        assert gap <= gap_tol * (primal + P.fixed_energy[j]) * (1 + 1e-6)
        ref = solve_qp(P.H, P.F[:, j], lo=0.0, hi=1.0, backend="clarabel", tol=1e-10)
        assert res.objective[j] <= ref.objective[0] + gap_tol * abs(ref.objective[0] + P.fixed_energy[j])


def test_loose_early_cg_solves_keep_the_answer_certified():
    # Far from the optimum the blocks are solved to a tolerance tied to the gap (pcg_rtol_gap), from
    # pcg_rtol_loose down to pcg_rtol: fewer CG iterations, the same certified answer.
    P = cube_bbw_problem()
    runs = {}
    for loose in (1e-11, 1e-2, 0.5):
        runs[loose] = BoxQP(P.H, BoxQPOptions(workers=1, pcg_min_rows=0, pcg_min_flops=0, pcg_rtol_loose=loose),
                            laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    tight = runs[1e-11]
    for loose in (1e-2, 0.5):
        r = runs[loose]
        assert r.success and not r.fallbacks.any()
        assert r.cg_iterations.sum() < tight.cg_iterations.sum()
        # Both stop within gap_tol of the optimum, so their energies agree to about that much.
        energy, energy_tight = r.objective + P.fixed_energy, tight.objective + P.fixed_energy
        np.testing.assert_allclose(energy, energy_tight, rtol=2 * BoxQPOptions().gap_tol)
        assert_certified(P, r, BoxQPOptions().gap_tol)


def test_stalled_loose_solves_are_confirmed_exactly(monkeypatch):
    # A loose solve that does not move (here: it returns its warm start) makes the active sets repeat;
    # that is no cycle yet: the column goes on with solves to pcg_rtol and converges.
    P = cube_bbw_problem()
    o = BoxQPOptions(workers=1, pcg_min_rows=0, pcg_min_flops=0, fallback=None)
    q = BoxQP(P.H, o, laplacian=P.laplacian)
    real = q._pcg
    loose = []

    def stalled(idx, A, rhs, guess, rtol=None, **kw):
        if rtol is not None and rtol > o.pcg_rtol:
            loose.append(rtol)
            return guess.copy(), 0
        return real(idx, A, rhs, guess, rtol, **kw)
    monkeypatch.setattr(q, "_pcg", stalled)
    r = q.solve(P.F, offset=P.fixed_energy)
    assert loose and r.success and not r.fallbacks.any()
    assert_certified(P, r, o.gap_tol)


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_reports_the_steps_within_columns_here_and_from_forked_workers(monkeypatch, workers):
    # A long column reports its active-set steps every STEP_REPORT_SECONDS, not only when it ends; from
    # forked workers they come through shared memory, read here between results.
    import time

    import bbweights.solvers.box_qp as box

    monkeypatch.setattr(box, "STEP_REPORT_SECONDS", 0.01)
    real = box.BoxQP._solve_block

    def slow(self, *args, **kwargs):  # forked with the class: slow in the workers too
        time.sleep(0.03)
        return real(self, *args, **kwargs)
    monkeypatch.setattr(box.BoxQP, "_solve_block", slow)
    H = grid_biharmonic(8, 8, 1e-2)
    F = np.random.default_rng(3).normal(size=(64, 2)) * 3
    messages = []
    r = BoxQP(H, BoxQPOptions(workers=workers)).solve(F, progress=lambda d, t, msg: messages.append((d, t, msg)))
    assert r.success and r.iterations.min() >= 3
    assert messages[0] == (0, 2, "columns solved: none yet, factoring the 64-row matrix")
    assert (0, 2, f"columns solved: starting, in {workers} process{'es' if workers > 1 else ''}") in messages
    steps = [msg for _, _, msg in messages if " at active-set step " in msg]
    assert steps and all(re.fullmatch(r"columns solved: column \d at active-set step \d+ \([\d,]+ free entries\)"
                                      r"(, column \d at step \d+ \([\d,]+ free entries\))?", s) for s in steps), steps
    solved = [(d, msg) for d, _, msg in messages if msg.endswith(" active-set steps")]
    assert [d for d, _ in solved] == [1, 2] and messages[-1][0] == 2
    assert sorted(msg for _, msg in solved) == [f"columns solved: column {j + 1} in {r.iterations[j]} active-set steps"
                                                for j in (0, 1)]
    assert all(0 <= d <= t == 2 for d, t, _ in messages)


def test_a_cycling_column_is_reported_as_cycled_not_as_the_iteration_cap(monkeypatch):
    # Every other solve lands below the box: the free set empties, then every multiplier frees its entry
    # again, and the third step's sets are the first's. That is a cycle, after exact steps.
    H = grid_biharmonic(4, 4, 1.0)
    F = -np.ones((16, 1))

    def below(self, idx, A, rhs, guess, rtol, by_cg=False, upper=False):
        return -np.ones(len(idx)), 1, 0, False, False
    monkeypatch.setattr(BoxQP, "_solve_block", below)
    res = BoxQP(H, BoxQPOptions(workers=1, fallback=None)).solve(F, x0=np.zeros((16, 1)))
    assert res.status is QPStatus.CYCLED and not res.success
    assert res.iterations[0] == 3 and res.total_iterations == 3
    assert "cycled" in res.message and not res.fallbacks[0]
    assert res.duality_gap[0] > BoxQPOptions().gap_tol
    capped = BoxQP(H, BoxQPOptions(workers=1, fallback=None, max_iter=2)).solve(F, x0=np.zeros((16, 1)))
    assert capped.status is QPStatus.MAX_ITERATIONS and "iteration cap" in capped.message


def test_per_column_counts_and_the_runs_totals():
    H, F = random_problem(2, m=4)
    res = BoxQP(H, BoxQPOptions(workers=1)).solve(F)
    assert res.total_iterations == res.iterations.sum() and res.total_cg_iterations == res.cg_iterations.sum()
    assert res.factorizations == 1 + res.iterations.sum()  # H's, then one free block per step
    E = res.objective
    assert res.total_duality_gap == pytest.approx(np.sum(res.duality_gap * np.abs(E)) / abs(E.sum()))
    again = BoxQP(H, BoxQPOptions(workers=1))
    again.solve(F)
    warm = again.solve(F, x0=res.x)
    assert warm.factorizations == warm.iterations.sum()  # H was factored by the first solve


@pytest.mark.parametrize("bad, match", [(dict(max_iter=0), "max_iter"), (dict(fallback="mosek"), "fallback")])
def test_box_options_out_of_range_are_refused(bad, match):
    from bbweights.errors import InputError

    with pytest.raises(InputError, match=match):
        BoxQPOptions(**bad)
