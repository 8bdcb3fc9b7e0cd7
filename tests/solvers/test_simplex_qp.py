"""The coupled partition-of-unity QP against Clarabel on the same problem."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.solvers.reference import solve_qp
from bbweights.solvers.simplex_qp import SimplexQPOptions, solve_simplex_qp
from tests.solvers.test_box_qp import grid_biharmonic


def clarabel_coupled(H, F):
    n, m = F.shape
    big = sp.block_diag([H] * m, format="csc")
    A = sp.hstack([sp.identity(n)] * m, format="csc")
    ref = solve_qp(big, F.T.ravel(), lo=0.0, A_eq=A, b_eq=np.ones(n), tol=1e-11)
    assert ref.success
    return ref.x[:, 0].reshape(m, n).T, ref.objective[0]


@pytest.mark.parametrize("seed", range(4))
def test_coupled_solution_matches_clarabel(seed):
    rng = np.random.default_rng(seed)
    H = grid_biharmonic(8, 6, 1e-2)
    F = rng.normal(size=(48, 4)) * 2
    res = solve_simplex_qp(H, F)
    assert res.success
    X = res.x
    assert X.min() >= 0.0
    assert np.abs(X.sum(axis=1) - 1).max() <= 1e-12
    assert res.total_duality_gap <= 1e-7  # certified on the returned (feasible) point
    Xr, obj = clarabel_coupled(H, F)
    assert res.objective.sum() == pytest.approx(obj, rel=1e-6)
    assert res.objective.sum() <= obj + 1e-7 * abs(obj)  # certified within gap_tol
    # At the active sets' fixed point the solutions themselves agree, not only the energies.
    tight = solve_simplex_qp(H, F, options=SimplexQPOptions(gap_tol=1e-10))
    assert tight.success and np.abs(tight.x - Xr).max() < 1e-4


def test_warm_start_and_single_column():
    H = grid_biharmonic(5, 5, 1e-1)
    F = np.random.default_rng(0).normal(size=(25, 3))
    cold = solve_simplex_qp(H, F)
    warm = solve_simplex_qp(H, F, x0=cold.x)
    assert warm.success and warm.total_iterations <= cold.total_iterations
    # Each is certified within gap_tol (1e-7) of the optimum, so they agree to about that.
    np.testing.assert_allclose(warm.objective.sum(), cold.objective.sum(), rtol=2e-7)
    one = solve_simplex_qp(H, F[:, :1])
    np.testing.assert_allclose(one.x, 1.0)  # a single handle owns every vertex


@pytest.mark.parametrize("seed", range(3))
def test_loose_inner_solves_reach_the_same_certified_optimum(seed):
    # Inner solves to cg_rtol_gap times the gap (at most cg_rtol_loose) far from the optimum, or to
    # cg_rtol at every step: both certified within gap_tol of Clarabel's optimum.
    rng = np.random.default_rng(10 + seed)
    H = grid_biharmonic(12, 10, 1e-2)
    F = rng.normal(size=(120, 5)) * 2
    _, obj = clarabel_coupled(H, F)
    loose = solve_simplex_qp(H, F)
    tight = solve_simplex_qp(H, F, options=SimplexQPOptions(cg_rtol_loose=1e-13))
    for r in (loose, tight):
        assert r.success and r.total_duality_gap <= 1e-7
        assert r.objective.sum() <= obj + 1e-7 * abs(obj)
    assert loose.total_cg_iterations < tight.total_cg_iterations


@pytest.mark.parametrize("seed", [0, 26])
def test_a_fixed_point_reached_through_loose_inner_solves_is_confirmed_tightly(monkeypatch, seed):
    # On these problems the zero set stops changing while the inner solves are still loose; that is
    # no answer yet: one more step with a tight inner solve (cg_rtol) confirms it.
    import bbweights.solvers.simplex_qp as simplex

    real = simplex.conjugate_gradients
    rtols = []

    def spy(apply, b, x0, precondition, rtol, max_iter, **kw):
        rtols.append(rtol)
        return real(apply, b, x0, precondition, rtol, max_iter, **kw)
    monkeypatch.setattr(simplex, "conjugate_gradients", spy)
    H = grid_biharmonic(12, 10, 1e-2)
    F = np.random.default_rng(seed).normal(size=(120, 4)) * 2
    r = solve_simplex_qp(H, F)
    assert rtols[0] == 0.1 and rtols[-1] == 1e-13  # loose first, confirmed tightly last
    _, obj = clarabel_coupled(H, F)
    assert r.success and r.objective.sum() <= obj + 1e-7 * abs(obj)


def test_a_row_left_without_a_positive_entry_goes_to_its_largest():
    from bbweights.solvers.simplex_qp import _onto_simplex

    X = np.array([[0.2, 0.6, -0.1], [-0.3, -0.1, -0.2], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(_onto_simplex(X), [[0.25, 0.75, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def test_column_groups_balance_the_free_entries():
    from bbweights.solvers.simplex_qp import _column_groups

    sizes = np.array([10, 9, 1, 1, 8, 2])
    groups = _column_groups(sizes, 2)
    assert sorted(np.concatenate(groups).tolist()) == list(range(6))
    loads = sorted(int(sizes[g].sum()) for g in groups)
    assert loads[1] - loads[0] <= sizes.max()  # greedy, largest first: within one column of even
    assert len(groups[0]) > 1 and len(groups[1]) > 1
    assert len(_column_groups(sizes[:1], 2)) == 1  # no empty group


def test_columns_split_over_two_processes_give_the_same_optimum(monkeypatch):
    import bbweights.solvers.simplex_qp as simplex

    groups = []
    real = simplex._column_groups
    monkeypatch.setattr(simplex, "_column_groups", lambda sizes, w: groups.append(real(sizes, w)) or groups[-1])
    H = grid_biharmonic(12, 10, 1e-2)
    F = np.random.default_rng(4).normal(size=(120, 5)) * 2
    one = solve_simplex_qp(H, F, options=SimplexQPOptions(workers=1))
    calls = len(groups)
    two = solve_simplex_qp(H, F, options=SimplexQPOptions(workers=2))
    assert {len(g) for g in groups[:calls]} == {1}
    assert {len(g) for g in groups[calls:]} == {2}  # the second run did split the columns, at every step
    assert len(groups) - calls == two.total_iterations + 1  # dealt out at the start and at each factorization
    _, obj = clarabel_coupled(H, F)
    for r in (one, two):
        assert r.success and r.objective.sum() <= obj + 1e-7 * abs(obj)
        assert np.abs(r.x.sum(axis=1) - 1).max() <= 1e-12
    np.testing.assert_allclose(two.objective.sum(), one.objective.sum(), rtol=2e-7)


def test_a_failing_worker_raises_in_the_caller(monkeypatch):
    import bbweights.solvers.simplex_qp as simplex
    from bbweights.errors import SolverError

    real = simplex._ColumnBlocks.factor

    def failing(self, free, columns):
        if 0 not in columns:  # the forked worker's group
            raise SolverError("factorization failed in the worker")
        return real(self, free, columns)
    monkeypatch.setattr(simplex._ColumnBlocks, "factor", failing)
    H = grid_biharmonic(8, 6, 1e-2)
    F = np.random.default_rng(5).normal(size=(48, 4)) * 2
    with pytest.raises(SolverError, match="in the worker"):
        solve_simplex_qp(H, F, options=SimplexQPOptions(workers=2))


def test_a_group_left_without_columns_when_they_are_dealt_out_again_adds_nothing():
    from bbweights.solvers.factorization import factorize
    from bbweights.solvers.principal_blocks import PrincipalBlocks
    from bbweights.solvers.simplex_qp import _SplitBlocks

    H = sp.csr_matrix(grid_biharmonic(8, 7, 1e-2))
    n = H.shape[0]
    free = np.zeros((n, 3), dtype=bool)
    free[:, 0] = True  # columns 1 and 2 have no free entry: dealt out to two groups, the third gets none
    r = np.random.default_rng(9).normal(size=n)
    with _SplitBlocks(PrincipalBlocks(H, None), factorize(H), [np.array([j]) for j in range(3)], "cholmod",
                      n) as blocks:
        assert blocks.factor(free) == 1
        assert sorted(len(g.columns) for g in blocks.groups) == [0, 1, 2]
        np.testing.assert_allclose(blocks.schur(r), np.linalg.solve(H.toarray(), r), rtol=1e-8)
        D = np.random.default_rng(10).normal(size=(n, 3))
        np.testing.assert_allclose(blocks.inverse(D), np.linalg.solve(H.toarray(), D), rtol=1e-8)  # every column


def test_the_preconditioner_inverts_the_schur_complement_when_nothing_is_fixed():
    from bbweights.solvers.principal_blocks import PrincipalBlocks
    from bbweights.solvers.simplex_qp import _SplitBlocks

    H = sp.csr_matrix(grid_biharmonic(8, 7, 1e-2))
    n, m = H.shape[0], 3
    r = np.random.default_rng(5).normal(size=n)
    with _SplitBlocks(PrincipalBlocks(H, None), None, [np.arange(m)], "cholmod", n) as blocks:
        blocks.factor(np.ones((n, m), dtype=bool))
        Ri = 1.0 / blocks.weigh(np.full((n, m), 1.0 / m))  # equal weights
        S_r = blocks.schur(r)
        np.testing.assert_allclose(S_r, m * np.linalg.solve(H.toarray(), r), rtol=1e-8)
        np.testing.assert_allclose(Ri * blocks.energy(Ri * S_r), r, rtol=1e-8)  # P S r = r


def test_weighing_the_preconditioner_by_the_iterate_saves_conjugate_gradient_iterations(monkeypatch):
    import bbweights.solvers.simplex_qp as simplex

    H = grid_biharmonic(20, 18, 1e-2)
    F = np.random.default_rng(6).normal(size=(360, 6)) * 2
    _, obj = clarabel_coupled(H, F)
    weighted = solve_simplex_qp(H, F, options=SimplexQPOptions(workers=1))
    monkeypatch.setattr(simplex, "PRECONDITIONER_FLOOR", 1.0)  # every weight 1: the row counts' scaling
    equal = solve_simplex_qp(H, F, options=SimplexQPOptions(workers=1))
    for r in (weighted, equal):
        assert r.success and r.objective.sum() <= obj + 1e-7 * abs(obj)
    assert weighted.total_cg_iterations < 0.7 * equal.total_cg_iterations


def test_the_gap_bound_spares_solves_and_the_answer_is_still_certified(monkeypatch):
    # A lower bound of the gap from the last solves (made afresh every GAP_PROBE_STEPS steps) spares
    # the gap's solves with H at steps that cannot stop; the answer is certified all the same.
    import bbweights.solvers.simplex_qp as simplex

    solves = []
    real = simplex._ColumnBlocks.inverse
    monkeypatch.setattr(simplex._ColumnBlocks, "inverse", lambda self, D: solves.append(1) or real(self, D))
    H = grid_biharmonic(20, 18, 1e-2)
    F = np.random.default_rng(6).normal(size=(360, 6)) * 2
    _, obj = clarabel_coupled(H, F)
    runs = {}
    for bound in (True, False):
        solves.clear()
        runs[bound] = (solve_simplex_qp(H, F, options=SimplexQPOptions(workers=1, gap_bound=bound)), len(solves))
    (with_bound, n_with), (plain, n_plain) = runs[True], runs[False]
    assert n_plain == plain.total_iterations and n_with < 0.7 * n_plain
    assert abs(with_bound.total_iterations - plain.total_iterations) <= 1
    for r in (with_bound, plain):
        assert r.success and r.total_duality_gap <= 1e-7
        assert r.objective.sum() <= obj + 1e-7 * abs(obj)


def test_the_parent_and_its_workers_run_one_blas_thread_while_the_workers_live(monkeypatch):
    import bbweights.solvers.simplex_qp as simplex
    from threadpoolctl import threadpool_info

    from bbweights.solvers.factorization import factorize
    from bbweights.solvers.principal_blocks import PrincipalBlocks

    def threads(self=None):
        return sorted({lib["num_threads"] for lib in threadpool_info() if lib["internal_api"] == "openblas"})
    monkeypatch.setattr(simplex._ColumnBlocks, "blas_threads", threads, raising=False)  # forked with the class
    before = threads()
    H = sp.csr_matrix(grid_biharmonic(8, 7, 1e-2))
    with simplex._SplitBlocks(PrincipalBlocks(H, None), factorize(H), [np.array([0]), np.array([1])], "cholmod",
                              H.shape[0]) as blocks:
        assert blocks._all("blas_threads") == [[1], [1]]  # this process, then the worker
    assert threads() == before


def test_a_step_of_the_multipliers_reaches_the_workers_primal_with_the_next_request():
    # advance() makes no round trip of its own: the forked group gets it with the next call. Followed
    # through start, schur, advance and primal, two processes give one process's primal iterate.
    from bbweights.solvers.factorization import factorize
    from bbweights.solvers.principal_blocks import PrincipalBlocks
    from bbweights.solvers.simplex_qp import _SplitBlocks

    H = sp.csr_matrix(grid_biharmonic(8, 7, 1e-2))
    n, m = H.shape[0], 3
    rng = np.random.default_rng(12)
    F, lam, p = rng.normal(size=(n, m)), rng.normal(size=n), rng.normal(size=n)
    free = rng.random((n, m)) < 0.7
    primals = []
    for groups in ([np.arange(m)], [np.array([0]), np.array([1, 2])]):
        with _SplitBlocks(PrincipalBlocks(H, None), factorize(H), groups, "cholmod", n) as blocks:
            blocks.factor(free)
            blocks.start(F, lam)
            blocks.schur(p)
            blocks.advance(0.5)
            blocks.schur(p)
            blocks.advance(-0.25)
            primals.append(blocks.primal())
    np.testing.assert_allclose(primals[1], primals[0], rtol=1e-10, atol=1e-12)
    # The primal iterate is -blockdiag(H_jj^-1) (f_j + lam + 0.25 p) on each column's free entries.
    for j in range(m):
        idx = np.flatnonzero(free[:, j])
        x = -np.linalg.solve(H[idx][:, idx].toarray(), F[idx, j] + lam[idx] + 0.25 * p[idx])
        np.testing.assert_allclose(primals[0][idx, j], x, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_the_gap_terms_bound_the_distance_to_clarabels_optimum_from_any_point(seed):
    # Weak duality: from any iterate and multipliers, primal - gap is a lower bound of the optimum, and
    # the feasible point's objective an upper one.
    from bbweights.solvers.simplex_qp import coupled_gap_terms

    rng = np.random.default_rng(20 + seed)
    H = grid_biharmonic(8, 6, 1e-2)
    F = rng.normal(size=(48, 3)) * 2
    _, obj = clarabel_coupled(H, F)
    X = rng.normal(size=F.shape) * 0.5 + 1.0 / 3
    lam = rng.normal(size=48)
    Xf, primal, partial, delta, G = coupled_gap_terms(H, F, X, lam)
    gap = partial + 0.5 * float(np.sum(delta * np.linalg.solve(H.toarray(), delta)))
    assert Xf.min() >= 0 and np.allclose(Xf.sum(axis=1), 1)
    assert primal >= obj - 1e-9 * abs(obj)
    assert primal - gap <= obj + 1e-9 * abs(obj)
    np.testing.assert_allclose(G, H @ X + F + lam[:, None])


def test_per_column_counts_are_the_columns_and_the_totals_the_runs(monkeypatch):
    # The columns step together: the run's steps and CG iterations are counted once (not in every
    # column); a column's count stops where its zero set stopped changing.
    import bbweights.solvers.simplex_qp as simplex

    real = simplex.conjugate_gradients
    per_step = []

    def spy(*args, **kw):
        out = real(*args, **kw)
        per_step.append(out[1])
        return out
    monkeypatch.setattr(simplex, "conjugate_gradients", spy)
    H = grid_biharmonic(20, 18, 1e-2)
    F = np.random.default_rng(6).normal(size=(360, 6)) * 2
    r = solve_simplex_qp(H, F, options=SimplexQPOptions(workers=1))
    assert r.success and r.total_iterations == len(per_step)
    assert r.total_cg_iterations == sum(per_step)
    assert r.iterations.max() <= r.total_iterations and r.iterations.min() < r.total_iterations  # not repeated
    np.testing.assert_array_equal(r.cg_iterations, np.cumsum([0] + per_step)[r.iterations])
    # The columns' gap shares add up to the certified gap of the total energy.
    E = r.objective
    assert np.sum(r.duality_gap * np.abs(E)) == pytest.approx(r.total_duality_gap * abs(E.sum()), rel=1e-6)
    assert r.factorizations >= r.total_iterations + 1


def test_the_options_are_one_class_and_used():
    from bbweights.errors import InputError
    from bbweights.solvers.box_qp import BoxQPOptions
    from bbweights.solvers.result import QPStatus

    H = grid_biharmonic(8, 6, 1e-2)
    F = np.random.default_rng(1).normal(size=(48, 3)) * 2
    with pytest.raises(InputError, match="BoxQPOptions do not apply to the coupled partition-of-unity solve; "
                                         "use SimplexQPOptions"):
        solve_simplex_qp(H, F, options=BoxQPOptions())
    with pytest.raises(TypeError):
        solve_simplex_qp(H, F, gap_tol=1e-9)  # the old keywords are gone, not ignored
    with pytest.raises(InputError, match="max_iter"):
        SimplexQPOptions(max_iter=0)
    capped = solve_simplex_qp(H, F, options=SimplexQPOptions(max_iter=1))
    assert capped.status is QPStatus.MAX_ITERATIONS and capped.total_iterations == 1
    assert "iteration cap" in capped.message
    with pytest.raises(InputError, match="offset"):
        solve_simplex_qp(H, F, offset=np.zeros(2))
    # Per-column offsets: the stopping test is relative to the total energy, as with their sum.
    off = np.array([1.0, 2.0, 3.0])
    a = solve_simplex_qp(H, F, offset=off)
    b = solve_simplex_qp(H, F, offset=np.full(3, 2.0))
    assert a.total_iterations == b.total_iterations and a.total_duality_gap == pytest.approx(b.total_duality_gap)
