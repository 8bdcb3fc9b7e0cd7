"""Steps with a few entries held, solved through the whole matrix's factorization: the free block's answer."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bbweights.methods.problem import WeightProblem
from bbweights.solvers import held_entries
from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
from bbweights.solvers.factorization import factorize
from bbweights.solvers.held_entries import HeldEntries
from bbweights.solvers.reference import solve_qp
from tests.test_fem import cube_tets


class Counted:
    """A factorization that counts the right-hand sides it is asked to solve."""

    def __init__(self, factor):
        self.factor, self.columns = factor, 0
        self.flops, self.entries = factor.flops, factor.entries

    def solve(self, B, refine=None):
        self.columns += 1 if B.ndim == 1 else B.shape[1]
        return self.factor.solve(B, refine=refine)


def _face_problem(m=8):
    """Four point handles at the centres of four faces of the jittered unit cube: a few entries on a bound."""
    V, T = cube_tets(m)
    pts = [[0.5, 0.5, 0], [0.5, 0.5, 1], [0, 0.5, 0.5], [1, 0.5, 0.5]]
    b = np.array([np.argmin(np.linalg.norm(V - p, axis=1)) for p in pts])
    return WeightProblem.build(V, T, b, np.eye(len(b)))


def _free_block_solution(H, f, held, values):
    free = np.setdiff1d(np.arange(H.shape[0]), held)
    x = np.zeros(H.shape[0])
    x[held] = values
    x[free] = spla.spsolve(sp.csc_matrix(H[free][:, free]), -(f[free] + H[free][:, held] @ values))
    return x


def test_held_solves_are_the_free_blocks_and_reuse_their_solves():
    P = _face_problem()
    H, f = P.H, P.F[:, 0]
    factor = Counted(factorize(H))
    held = HeldEntries(factor, f, min_flops=0)
    assert held.max_new >= 8
    rng = np.random.default_rng(3)
    first = rng.choice(H.shape[0], 6, replace=False)
    second = np.concatenate([first[:4], rng.choice(np.setdiff1d(np.arange(H.shape[0]), first), 3, replace=False)])
    for entries, solved in ((first, 1 + 6), (second, 1 + 6 + 3)):  # z once, then one solve per new entry
        values = rng.random(len(entries))
        x = held.solve(entries, values)
        expected = _free_block_solution(H, f, entries, values)
        np.testing.assert_array_equal(x[entries], values)
        np.testing.assert_allclose(x, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
        assert factor.columns == solved


def test_held_solves_decline_where_they_do_not_pay():
    P = _face_problem()
    H, f = P.H, P.F[:, 0]
    factor = Counted(factorize(H))
    held = HeldEntries(factor, f, max_entries=10, min_flops=0)
    many = np.arange(held.max_new + 1)
    assert held.solve(many, np.zeros(len(many))) is None and factor.columns == 0  # more new ones than pay
    assert held.solve(np.arange(8), np.zeros(8)) is not None
    assert held.solve(np.arange(4, 12), np.zeros(8)) is None  # 12 would be kept: more than max_entries
    assert held.may_apply
    cheap = HeldEntries(factor, f, min_flops=np.inf)
    assert not cheap.may_apply and cheap.solve(np.arange(2), np.zeros(2)) is None
    lu = factorize(H, backend="superlu")  # tells no operation count
    assert lu.flops is None and not HeldEntries(lu, f, min_flops=0).may_apply
    assert HeldEntries(lu, f, min_flops=0).solve(np.arange(2), np.zeros(2)) is None


def test_the_box_solver_takes_held_steps_and_keeps_its_answer(monkeypatch):
    """Where few entries are on a bound the steps skip the free block's factorization; the optimum is Clarabel's."""
    P = _face_problem()
    monkeypatch.setattr(held_entries, "HELD_MIN_FLOPS", 0.0)
    held = BoxQP(P.H, BoxQPOptions(workers=1), laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    monkeypatch.setattr(held_entries, "HELD_MIN_FLOPS", np.inf)
    block = BoxQP(P.H, BoxQPOptions(workers=1), laplacian=P.laplacian).solve(P.F, offset=P.fixed_energy)
    assert held.success and block.success
    assert held.factorizations < block.factorizations
    assert held.factorizations < held.total_iterations  # some steps factored nothing
    np.testing.assert_allclose(held.x, block.x, rtol=0, atol=1e-6)
    for j in range(P.m):
        ref = solve_qp(P.H, P.F[:, j], lo=0.0, hi=1.0, backend="clarabel", tol=1e-10)
        assert abs(held.objective[j] - ref.objective[0]) <= 5e-7 * abs(ref.objective[0] + P.fixed_energy[j])
    assert held.x.min() >= 0 and held.x.max() <= 1
