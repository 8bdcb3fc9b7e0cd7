"""Our active-set solver for bounds, order constraints and general rows, against Clarabel."""
from __future__ import annotations

import inspect

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.errors import InfeasibleError, InputError
from bbweights.solvers.active_set import ActiveSetStop
from bbweights.solvers.box_qp import BoxQP, BoxQPOptions
from bbweights.solvers.constrained_qp import ConstrainedQP, ConstrainedQPOptions, LinearConstraints
from bbweights.solvers.reference import solve_qp
from bbweights.solvers.result import QPStatus


def reference(H, f, c: LinearConstraints):
    A_eq, b_eq, A_in, b_in = c.reference_rows()
    kw = {}
    if A_eq.shape[0]:
        kw.update(A_eq=A_eq, b_eq=b_eq)
    if A_in.shape[0]:
        kw.update(A_ineq=A_in, b_ineq=b_in)
    return solve_qp(H, f, lo=c.lo, hi=c.hi, **kw)


def grid_laplacian_problem(k: int, seed: int):
    """A biharmonic-like SPD matrix on a k x k grid and a random linear term (BBW-like problems)."""
    rng = np.random.default_rng(seed)
    n = k * k
    D = sp.diags([-np.ones(k - 1), np.ones(k)], [-1, 0], shape=(k, k))
    L1 = D.T @ D
    L = sp.kronsum(L1, L1).tocsr() + 1e-2 * sp.identity(n)
    H = (L @ L).tocsr()
    f = rng.normal(size=n) * 5
    return H, f, rng


def grid_order_problem(k: int, seed: int, columns_too: bool = False):
    """``grid_laplacian_problem`` with ``0 <= x <= 1`` and each grid row non-decreasing to the right
    (with ``columns_too``, each grid column upwards as well: order constraints with cycles)."""
    H, f, rng = grid_laplacian_problem(k, seed)
    n = k * k
    idx = np.arange(n).reshape(k, k)
    order = np.stack([idx[:, 1:].ravel(), idx[:, :-1].ravel()], 1)  # x[i, j+1] >= x[i, j]
    if columns_too:
        order = np.concatenate([order, np.stack([idx[1:, :].ravel(), idx[:-1, :].ravel()], 1)])
    return H, f, LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=order), rng


def random_problem(seed: int, rows: bool = True):
    """A small random SPD problem with bounds, random order constraints (cycles among them) and, with
    ``rows``, a few general equalities and inequalities."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 50))
    A = sp.random(n, n, density=0.2, random_state=seed)
    H = (A @ A.T + 0.1 * sp.identity(n)).tocsr()
    f = rng.normal(size=n) * 3
    order = rng.integers(0, n, size=(int(rng.integers(0, 2 * n)), 2))
    order = order[order[:, 0] != order[:, 1]]
    lo = -rng.random() * np.ones(n)
    if not rows:
        return H, f, LinearConstraints(lo=lo, hi=np.ones(n), order=order)
    ne, ni = int(rng.integers(0, 3)), int(rng.integers(0, 4))
    c = LinearConstraints(lo=lo, hi=np.ones(n), order=order,
                          A_eq=sp.csr_matrix(rng.normal(size=(ne, n)) * (rng.random((ne, n)) < 0.3)) if ne else None,
                          b_eq=np.zeros(ne) if ne else None,
                          A_in=sp.csr_matrix(rng.normal(size=(ni, n))) if ni else None,
                          b_in=rng.random(ni) if ni else None)
    return H, f, c


@pytest.mark.parametrize("seed", range(12))
def test_random_problems_match_clarabel(seed):
    H, f, c = random_problem(seed)
    ours = ConstrainedQP(H).solve(f[:, None], c)
    ref = reference(H, f, c)
    assert ours.success and ref.success
    assert ours.objective[0] <= ref.objective[0] + 1e-7 * max(1.0, abs(ref.objective[0]))
    assert ours.max_violation <= 1e-9
    assert c.violation(ours.x[:, 0]) <= 1e-9


@pytest.mark.parametrize("seed", range(40))
def test_random_order_problems_need_no_fallback(seed):
    """Chains of order constraints that join a lower bound to an upper one release the bounds, not the
    chain: these problems used to cycle (most of them) and end in Clarabel."""
    H, f, c = random_problem(seed, rows=False)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c)
    ref = reference(H, f, c)
    assert ours.success, ours.message
    energy = max(1.0, abs(ref.objective[0]))
    assert ours.objective[0] - ref.objective[0] <= ours.duality_gap[0] * energy + 1e-7 * energy
    assert c.violation(ours.x[:, 0]) <= 1e-9


@pytest.mark.parametrize("seed", [34, 65, 92])
def test_columns_that_leave_the_flow_rule_still_end_certified(seed, monkeypatch):
    """Problems (with general rows) whose columns take the flow rule and then hand back to the sign rule:
    the answer is still our own, feasible, at Clarabel's energy."""
    rules = []
    step = ConstrainedQP._step
    signature = inspect.signature(step)
    monkeypatch.setattr(ConstrainedQP, "_step", lambda self, *a: rules.append(
        signature.bind(self, *a).arguments["flows"]) or step(self, *a))
    H, f, c = random_problem(seed)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c)
    ref = reference(H, f, c)
    used = "".join("F" if flows else "s" for flows in rules)
    assert "Fs" in used, used
    assert ours.success, ours.message
    assert c.violation(ours.x[:, 0]) <= 1e-9
    assert abs(ours.objective[0] - ref.objective[0]) <= 1e-7 * max(1.0, abs(ref.objective[0]))


@pytest.mark.parametrize("seed", [0, 1, 2, 5])  # seeds whose problems PDAS solves without cycling
def test_gap_stop_is_feasible_and_certified(seed):
    """The certified-gap stop: a feasible point (order exact) whose energy is within the gap of Clarabel's."""
    k = 12
    H, f, c, rng = grid_order_problem(k, seed)
    offset = 50.0
    fast = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1, gap_tol=1e-2)).solve(f[:, None], c,
                                                                                                offset=offset)
    exact = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1, gap_tol=0.0)).solve(f[:, None], c,
                                                                                                offset=offset)
    ref = reference(H, f, c)
    assert fast.success and exact.success
    assert fast.total_iterations < exact.total_iterations    # a loose tolerance stops early
    x = fast.x[:, 0].reshape(k, k)
    assert np.all(np.diff(x, axis=1) >= 0.0) and x.min() >= 0 and x.max() <= 1
    energy = fast.objective[0] + offset
    # The certificate bounds the true distance to the optimum (Clarabel's, to its own tolerance).
    assert fast.duality_gap[0] <= 1e-2
    assert fast.objective[0] - ref.objective[0] <= fast.duality_gap[0] * abs(energy) + 1e-7 * abs(energy)
    assert fast.objective[0] >= exact.objective[0] - 1e-10 * abs(energy)
    assert exact.kkt_residual[0] <= 1e-9


def kept_order_problem(k: int, seed: int):
    """A grid problem, its bounds-alone optimum (certified to 1e-12), and order constraints between grid
    neighbours that this optimum keeps (each pair oriented by its values), with the bounds ``0 <= x <= 1``."""
    H, f, _ = grid_laplacian_problem(k, seed)
    n = k * k
    box = BoxQP(H, BoxQPOptions(workers=1, gap_tol=1e-12)).solve(f[:, None], 0.0, 1.0)
    x = box.x[:, 0]
    idx = np.arange(n).reshape(k, k)
    pairs = np.concatenate([np.stack([idx[:, 1:].ravel(), idx[:, :-1].ravel()], 1),
                            np.stack([idx[1:, :].ravel(), idx[:-1, :].ravel()], 1)])
    up = x[pairs[:, 0]] >= x[pairs[:, 1]]
    order = np.where(up[:, None], pairs, pairs[:, ::-1])
    return H, f, x, LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=order)


@pytest.mark.parametrize("seed", range(3))
def test_a_start_that_keeps_every_constraint_is_certified_before_any_step(seed):
    """The bounds-alone optimum, where it keeps the order constraints, is their optimum too: no step."""
    H, f, x_box, c = kept_order_problem(12, seed)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c,
                                                                                 x0=x_box[:, None], offset=3.0)
    ref = reference(H, f, c)
    assert ours.success and ref.success
    assert ours.iterations[0] == 0 and ours.factorizations == 1  # H's, for the certificate
    np.testing.assert_array_equal(ours.x[:, 0], x_box)
    assert c.violation(ours.x[:, 0]) == 0.0
    energy = abs(ours.objective[0] + 3.0)
    assert ours.duality_gap[0] <= 5e-7 and ours.kkt_residual[0] <= 1e-6
    # Certified against Clarabel's optimum of the problem with the order constraints.
    assert ours.objective[0] - ref.objective[0] <= ours.duality_gap[0] * energy + 1e-7 * energy
    # The same answer as the steps reach from no start, to the certificate.
    cold = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c, offset=3.0)
    assert cold.iterations[0] >= 1
    assert abs(ours.objective[0] - cold.objective[0]) <= 1e-6 * energy


def test_a_start_that_nearly_keeps_them_is_made_feasible_and_certified():
    """Rounding-sized violations: the start's feasible point (order exact) is certified before any step."""
    H, f, x_box, c = kept_order_problem(12, 0)
    u, v = c.order[:, 0], c.order[:, 1]
    at_zero = np.flatnonzero((x_box[u] == 0) & (x_box[v] == 0))[:5]  # pairs tied at the lower bound
    assert len(at_zero) == 5
    x0 = x_box.copy()
    x0[v[at_zero]] = 1e-13  # each now above its upper neighbour
    assert c.violation(x0) > 0
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c, x0=x0[:, None])
    assert ours.success and ours.iterations[0] == 0
    x = ours.x[:, 0]
    assert np.all(x[u] >= x[v]) and c.violation(x) == 0.0
    assert np.abs(x - x_box).max() <= 1e-13
    ref = reference(H, f, c)
    energy = abs(ours.objective[0])
    assert ours.objective[0] - ref.objective[0] <= ours.duality_gap[0] * energy + 1e-7 * energy


def test_a_start_that_breaks_the_constraints_takes_steps():
    """The start test does not stop a start that the order constraints move: the steps reach Clarabel's optimum."""
    k = 12
    H, f, c, _ = grid_order_problem(k, 1)
    x_box = BoxQP(H, BoxQPOptions(workers=1)).solve(f[:, None], 0.0, 1.0).x
    assert c.violation(x_box[:, 0]) > 1e-3
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c, x0=x_box)
    ref = reference(H, f, c)
    assert ours.success and ours.iterations[0] >= 1
    assert abs(ours.objective[0] - ref.objective[0]) <= 1e-6 * max(1.0, abs(ref.objective[0]))


def reachable(n: int, order: np.ndarray) -> np.ndarray:
    """``R[a, b]``: ``x[a] >= x[b]`` follows from the pairs ``(u, v)`` (``x[u] >= x[v]``), ``a == b`` included;
    the transitive closure by repeated boolean products."""
    R = np.eye(n, dtype=bool)
    R[order[:, 0], order[:, 1]] = True
    while True:
        grown = (R.astype(np.int64) @ R.astype(np.int64)) > 0
        if np.array_equal(grown, R):
            return R
        R = grown


@pytest.mark.parametrize("seed", range(8))
def test_warm_starts_are_the_closures_below_and_above(seed):
    """From a start that breaks random order constraints (cycles among them), the region's start is the
    greatest point below it that keeps them, the whole problem's the midpoint with the least point above:
    each entry's lowest value among those that must be above it, and highest among those below."""
    H, f, c = random_problem(seed, rows=False)
    n = c.n
    rng = np.random.default_rng(100 + seed)
    x0 = rng.uniform(-1.5, 1.5, n)  # past both bounds in places
    y0 = np.clip(x0, c.lo, c.hi)
    R = reachable(n, c.order)
    below = np.where(R, y0[:, None], np.inf).min(axis=0)  # min over a with x[a] >= x[b] forced
    above = np.where(R, y0[None, :], -np.inf).max(axis=1)   # max over b with x[a] >= x[b] forced
    assert np.all(below >= c.lo) and np.all(above <= c.hi)  # one lower bound for all: the closures keep it
    x_local, x_whole = ConstrainedQP._warm_starts(x0, c, 1e-12)
    np.testing.assert_array_equal(x_local, below)
    np.testing.assert_allclose(x_whole, 0.5 * (below + above), rtol=0, atol=1e-15)
    for y in (x_local, x_whole):
        assert c.violation(y) <= 1e-15


def test_warm_starts_keep_the_start_where_the_closures_break_a_bound_or_a_row():
    """A lower bound the closure below breaks, or a general equality both would: the start is kept."""
    n = 4
    x0 = np.array([0.2, 0.6, 0.1, 0.5])
    order = np.array([[0, 1]])  # x[0] >= x[1], broken by x0
    free = LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=order)
    x_local, x_whole = ConstrainedQP._warm_starts(x0, free, 1e-12)
    np.testing.assert_array_equal(x_local, [0.2, 0.2, 0.1, 0.5])
    np.testing.assert_array_equal(x_whole, [0.4, 0.4, 0.1, 0.5])
    rows = LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=order, A_eq=sp.csr_matrix(np.ones((1, n))),
                             b_eq=[x0.sum()])
    x_local, x_whole = ConstrainedQP._warm_starts(x0, rows, 1e-12)
    assert x_local is x0 and x_whole is x0
    lifted = LinearConstraints(lo=np.array([0.0, 0.3, 0, 0]), hi=np.ones(n), order=order)  # x[1] >= 0.3 > x0[0]
    x_local, x_whole = ConstrainedQP._warm_starts(x0, lifted, 1e-12)
    assert x_local is x0 and x_whole is x0


@pytest.mark.parametrize("seed", range(12))
def test_random_problems_from_a_broken_start_match_clarabel(seed):
    """Started from the bounds-alone optimum, which breaks the order constraints: Clarabel's optimum."""
    H, f, c = random_problem(seed, rows=False)
    x_box = BoxQP(H, BoxQPOptions(workers=1)).solve(f[:, None], c.lo, c.hi).x
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c, x0=x_box)
    ref = reference(H, f, c)
    assert ours.success, ours.message
    energy = max(1.0, abs(ref.objective[0]))
    assert ours.objective[0] - ref.objective[0] <= ours.duality_gap[0] * energy + 1e-7 * energy
    assert ref.objective[0] - ours.objective[0] <= 1e-7 * energy
    assert c.violation(ours.x[:, 0]) <= 1e-9


def test_the_exact_stop_takes_no_start_certificate():
    """gap_tol = 0 stops only at a fixed point of the sets: a start that keeps every constraint still takes a step."""
    H, f, x_box, c = kept_order_problem(10, 0)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1, gap_tol=0.0)).solve(
        f[:, None], c, x0=x_box[:, None])
    assert ours.success and ours.iterations[0] >= 1 and ours.kkt_residual[0] <= 1e-9


def test_gap_tol_must_not_be_negative():
    with pytest.raises(InputError, match="gap_tol"):
        ConstrainedQPOptions(gap_tol=-1.0)


@pytest.mark.parametrize("seed", range(4))
def test_order_constraints_on_a_grid_converge_without_fallback(seed):
    """The problem class of monotonic weights: chains of order constraints on a mesh-like matrix."""
    k = 12
    H, f, c, rng = grid_order_problem(k, seed)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None)).solve(f[:, None], c)
    ref = reference(H, f, c)
    assert ours.success, ours.message
    assert not ours.fallbacks.any()
    x = ours.x[:, 0].reshape(k, k)
    assert np.all(np.diff(x, axis=1) >= -1e-12)           # the order holds exactly
    assert x.min() >= 0 and x.max() <= 1
    assert abs(ours.objective[0] - ref.objective[0]) <= 1e-6 * max(1.0, abs(ref.objective[0]))
    assert ours.kkt_residual[0] <= 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_two_way_order_on_a_grid_matches_clarabel(seed, monkeypatch):
    """Order along both grid directions: glued plateaus with cycles, where the flow rule takes over."""
    import bbweights.solvers.constrained_qp as module

    calls = []
    flows = module.flow_multipliers
    monkeypatch.setattr(module, "flow_multipliers", lambda *a, **kw: calls.append(1) or flows(*a, **kw))
    k = 12
    H, f, c, _ = grid_order_problem(k, seed, columns_too=True)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c)
    ref = reference(H, f, c)
    assert ours.success and not ours.fallbacks.any()
    x = ours.x[:, 0].reshape(k, k)
    assert np.all(np.diff(x, axis=0) >= 0.0) and np.all(np.diff(x, axis=1) >= 0.0)  # exactly
    energy = abs(ref.objective[0])
    assert ours.objective[0] - ref.objective[0] <= ours.duality_gap[0] * energy + 1e-7 * energy
    assert ours.objective[0] - ref.objective[0] >= -1e-7 * energy
    if seed in (0, 3):  # these churn under the sign rule
        assert calls


def active_sets(seed: int):
    """A grid problem of two-way order constraints, the solver's edges and a random conflict-free active set
    of them: order edges (gluing free groups, several unknowns each) and a few lower bounds (gluing fixed
    ones)."""
    H, f, c, rng = grid_order_problem(9, seed, columns_too=True)
    qp = ConstrainedQP(H, ConstrainedQPOptions(workers=1))
    qp._full_factor()  # the steps' systems in H's order
    E, val = qp._edges(c)
    n, p = qp.n, len(c.order)
    S = np.zeros(len(E), bool)
    S[:p] = rng.random(p) < 0.6
    S[p:p + n] = rng.random(n) < 0.05  # lower bounds; upper ones stay inactive, so nothing conflicts
    return qp, H, f, c, E, val, S, rng


@pytest.mark.parametrize("seed", range(6))
def test_a_step_solves_the_glued_system(seed):
    """A step's iterate is the minimizer over the glued values (Z'HZ y = -Z'(H x_fixed + f)), solved
    densely here; its multipliers are the minimum-norm solution of C_S' lambda = r (least squares)."""
    qp, H, f, c, E, val, S, rng = active_sets(seed)
    n = qp.n
    step, conflict = qp._step(f, c, E, val, S, np.ones(0, bool), np.zeros(0, bool), False,
                              qp._multiplier_order(E))
    assert conflict is None
    # The oracle's groups: components of the active graph over the unknowns and one node per fixed value.
    from scipy.sparse.csgraph import connected_components

    Es = E[S]
    G = sp.csr_matrix((np.ones(len(Es)), (Es[:, 0], Es[:, 1])), shape=(len(val), len(val)))
    _, label = connected_components(G, directed=False)
    fixed_value = {label[k]: val[k] for k in range(n, len(val)) if np.any(Es == k)}
    comps = np.unique(label[:n])
    free = [g for g in comps if g not in fixed_value]
    assert any(np.count_nonzero(label[:n] == g) > 1 for g in free)  # some groups are merged
    Z = np.stack([(label[:n] == g).astype(float) for g in free], 1)
    xf = np.array([fixed_value.get(label[i], 0.0) for i in range(n)])
    Hd = H.toarray()
    y = np.linalg.solve(Z.T @ Hd @ Z, -Z.T @ (Hd @ xf + f))
    np.testing.assert_allclose(step.x, xf + Z @ y, rtol=0, atol=1e-10 * np.abs(xf + Z @ y).max())
    # Multipliers: C_S has +1 at an edge's upper end and -1 at its lower end, unknowns only.
    C = np.zeros((len(Es), n))
    rows = np.arange(len(Es))
    for end, sign in ((0, 1.0), (1, -1.0)):
        keep = Es[:, end] < n
        C[rows[keep], Es[keep, end]] = sign
    r = H @ step.x + f
    lam = np.linalg.lstsq(C.T, r, rcond=None)[0]
    scale = np.abs(r).max()
    np.testing.assert_allclose(step.lam[S], lam, rtol=0, atol=1e-9 * scale)
    assert np.all(step.lam[~S] == 0)


@pytest.mark.parametrize("seed", range(6))
def test_multipliers_of_any_active_graph_are_minimum_norm(seed):
    """The multipliers of random active sets against least squares, for a right-hand side they can balance
    exactly (one pinned unknown per free component needs no equation of its own then)."""
    qp, H, f, c, E, val, S, rng = active_sets(seed)
    n = qp.n
    _, _, label, is_fixed, conflict = qp._aggregate(E, val, S)
    assert conflict is None
    Es = E[S]
    C = np.zeros((len(Es), n))
    rows = np.arange(len(Es))
    for end, sign in ((0, 1.0), (1, -1.0)):
        keep = Es[:, end] < n
        C[rows[keep], Es[keep, end]] = sign
    r = C.T @ rng.normal(size=len(Es))
    lam, release = qp._edge_multipliers(r, E, S, label, is_fixed, 1e-12, False, qp._multiplier_order(E))
    np.testing.assert_allclose(lam[S], np.linalg.lstsq(C.T, r, rcond=None)[0], rtol=0, atol=1e-10)
    np.testing.assert_array_equal(release, S & (lam < -1e-12))


@pytest.mark.parametrize("seed", range(4))
def test_superlu_backend_orders_its_own_systems(seed):
    """With SuperLU (no CHOLMOD order to reuse) the steps order each system themselves: same answers."""
    H, f, c = random_problem(seed)
    lu = ConstrainedQP(H, ConstrainedQPOptions(linear_solver="superlu", workers=1)).solve(f[:, None], c)
    ref = reference(H, f, c)
    assert lu.success
    assert lu.objective[0] <= ref.objective[0] + 1e-7 * max(1.0, abs(ref.objective[0]))
    assert c.violation(lu.x[:, 0]) <= 1e-9


def test_glued_entries_are_exactly_equal():
    H = sp.identity(3, format="csr")
    f = np.array([1.0, -1.0, 0.3])
    c = LinearConstraints(lo=[-5] * 3, hi=[5] * 3, order=[[0, 1], [1, 2]])  # x0 >= x1 >= x2
    r = ConstrainedQP(H).solve(f[:, None], c)
    x = r.x[:, 0]
    # Isotonic regression of -f = (-1, 1, -0.3) (pool adjacent violators): (0, 0, -0.3).
    assert x[0] == x[1]
    np.testing.assert_allclose(x, [0.0, 0.0, -0.3], atol=1e-14)


def test_several_columns_with_their_own_constraints():
    H, f, _ = grid_laplacian_problem(6, 0)
    n = H.shape[0]
    F = np.stack([f, -f], 1)
    cons = [LinearConstraints(lo=np.zeros(n), hi=np.ones(n)),
            LinearConstraints(lo=np.zeros(n), hi=np.full(n, 0.5), order=[[0, 1]])]
    r = ConstrainedQP(H).solve(F, cons)
    for j, c in enumerate(cons):
        ref = reference(H, F[:, j], c)
        assert r.objective[j] == pytest.approx(ref.objective[0], rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_box_start_in_the_same_process_is_the_box_solve_then_the_constrained_one(workers):
    """``box=``: each column's bounds-alone solve then its constrained solve, as the two solves one after
    the other give them (the same answers and steps), matching Clarabel; a column whose box answer keeps
    its order constraints takes no constrained step."""
    k = 10
    H, f, c_row, _ = grid_order_problem(k, 2)
    _, _, _, c_kept = kept_order_problem(k, 2)
    F = np.stack([f, f, -0.5 * f], 1)
    cons = [c_row, c_kept, c_row]
    box = BoxQP(H, BoxQPOptions(workers=workers))
    LO, HI = np.stack([c.lo for c in cons], 1), np.stack([c.hi for c in cons], 1)
    first = BoxQP(H, BoxQPOptions(workers=1)).solve(F, LO, HI, offset=1.0)
    assert first.success
    apart = ConstrainedQP(H, ConstrainedQPOptions(workers=1)).solve(F, cons, x0=first.x, offset=1.0)
    said = []
    together = ConstrainedQP(H, ConstrainedQPOptions(workers=workers)).solve(
        F, cons, offset=1.0, box=box, progress=lambda done, total, message: said.append(message))
    assert together.success and apart.success
    np.testing.assert_array_equal(together.x, apart.x)
    np.testing.assert_array_equal(together.iterations, apart.iterations)
    assert together.iterations[1] == 0 and together.iterations[0] > 0
    # One report per column, with both phases' steps.
    assert sorted(msg for msg in said if msg.startswith("column ")) == sorted(
        f"column {j + 1}/3: {first.iterations[j]} steps with its bounds alone, "
        + ("certified as they are" if together.iterations[j] == 0 else
           f"then {together.iterations[j]} constrained steps") for j in range(3))
    # The box solve's free blocks are counted with the constrained steps' systems; H is factored once, by
    # the box solver, and not counted (each solve apart counted its own).
    assert together.factorizations == (apart.factorizations - 1) + (first.factorizations - 1)
    for j, c in enumerate(cons):
        ref = reference(H, F[:, j], c)
        assert together.objective[j] - ref.objective[0] <= 5e-7 * abs(together.objective[j] + 1.0) + 1e-9


@pytest.mark.parametrize("workers", [1, 2])
def test_a_box_start_reports_its_steps_within_columns(monkeypatch, workers):
    """The box phase of a long column reports its active-set steps as it goes, here and from forked workers."""
    import re
    import time

    import bbweights.solvers.constrained_qp as cq

    monkeypatch.setattr(cq, "STEP_REPORT_SECONDS", 0.01)
    real = BoxQP._solve_block

    def slow(self, *args, **kwargs):  # forked with the class: slow in the workers too
        time.sleep(0.03)
        return real(self, *args, **kwargs)
    monkeypatch.setattr(BoxQP, "_solve_block", slow)
    H, f, c, _ = grid_order_problem(8, 1)
    F = np.stack([f, -f], 1)
    said = []
    r = ConstrainedQP(H, ConstrainedQPOptions(workers=workers)).solve(
        F, c, box=BoxQP(H, BoxQPOptions(workers=workers)), progress=lambda d, t, msg: said.append((d, t, msg)))
    assert r.success
    assert said[0] == (0, 2, "columns solved: none yet, factoring the 64-row matrix")
    assert (0, 2, f"columns solved: starting, in {workers} process{'es' if workers > 1 else ''}") in said
    steps = [msg for _, _, msg in said if " at active-set step " in msg]
    assert steps and all(re.fullmatch(r"columns solved: column \d at active-set step \d+ \([\d,]+ free entries\)"
                                      r"(, column \d at step \d+ \([\d,]+ free entries\))? \(bounds alone\)", s)
                         for s in steps), steps
    assert [d for d, _, msg in said if " steps with its bounds alone" in msg] == [1, 2]
    assert all(0 <= d <= t == 2 for d, t, _ in said)


def test_a_box_solver_on_another_matrix_is_refused():
    H, f, c, _ = grid_order_problem(6, 0)
    other = BoxQP(H + sp.identity(H.shape[0], format="csr"))
    with pytest.raises(InputError, match="box"):
        ConstrainedQP(H).solve(f[:, None], c, box=other)


def test_infeasible_rows_are_reported():
    H = sp.identity(2, format="csr")
    c = LinearConstraints(lo=[0, 0], hi=[1, 1], A_eq=sp.csr_matrix([[1.0, 1.0]]), b_eq=[3.0])
    r = ConstrainedQP(H).solve(np.zeros((2, 1)), c)
    assert r.status is QPStatus.INFEASIBLE


def test_bad_constraints_are_refused():
    with pytest.raises(InfeasibleError, match="bounds"):
        LinearConstraints(lo=[0, 2], hi=[1, 1])
    with pytest.raises(InputError, match="order"):
        LinearConstraints(lo=[0, 0], hi=[1, 1], order=[[0, 5]])
    with pytest.raises(InputError, match="A_eq"):
        LinearConstraints(lo=[0, 0], hi=[1, 1], A_eq=sp.csr_matrix(np.ones((1, 3))), b_eq=[1.0])
    with pytest.raises(InputError, match="one constraint set per column"):
        ConstrainedQP(sp.identity(2)).solve(np.zeros((2, 2)), [LinearConstraints(lo=[0, 0], hi=[1, 1])])


@pytest.mark.parametrize("seed", range(2))
def test_order_constrained_answers_carry_a_certified_gap(seed):
    H, f, c, _ = grid_order_problem(10, seed)
    ours = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c, offset=2.0)
    ref = reference(H, f, c)
    assert ours.success and np.isfinite(ours.duality_gap[0]) and ours.duality_gap[0] <= 1e-9
    # The gap bounds the distance to any feasible point's objective from below, Clarabel's included.
    assert ours.objective[0] - ours.duality_gap[0] * abs(ours.objective[0] + 2.0) <= ref.objective[0] + 1e-9
    assert ours.total_iterations == ours.iterations[0] and ours.cg_iterations[0] == 0


def test_constrained_options_of_another_solver_are_refused():
    from bbweights.solvers.box_qp import BoxQPOptions

    with pytest.raises(InputError, match="BoxQPOptions do not apply to ConstrainedQP; use ConstrainedQPOptions"):
        ConstrainedQP(sp.identity(2, format="csr"), BoxQPOptions())
    with pytest.raises(InputError, match="max_iter"):
        ConstrainedQPOptions(max_iter=0)


def test_a_column_that_runs_out_of_steps_without_a_fallback_says_so():
    H, f, c, _ = grid_order_problem(10, 1)
    r = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, max_iter=1, workers=1)).solve(f[:, None], c)
    assert r.status is QPStatus.MAX_ITERATIONS and "max_iterations" in r.message
    assert r.duality_gap[0] > 0  # certified from the last step's multipliers, if large


def test_a_column_that_cycles_in_the_careful_rule_too_is_reported_as_cycled():
    # This problem's active sets cycle (even releasing one constraint per step, and under the flow rule):
    # CYCLED, where the status once said MAX_ITERATIONS after 12 of 300 steps; with the fallback,
    # Clarabel's answer is polished.
    H, f, c = random_problem(160)
    r = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1)).solve(f[:, None], c)
    assert r.status is QPStatus.CYCLED and "cycled" in r.message and r.iterations[0] < 300
    helped = ConstrainedQP(H, ConstrainedQPOptions(workers=1)).solve(f[:, None], c)
    assert helped.success and helped.fallbacks[0] and helped.duality_gap[0] <= 1e-9


def local_support_problem(k: int = 41, radius: float = 5.0):
    """A bounded-biharmonic-like column on a k x k grid whose weight lives on a small disc.

    The centre node is a handle at 1, a dotted circle of ``radius`` handles at 0 (gaps between them), the
    rest unknowns in ``[0, 1]``, each below its grid neighbours nearer the centre (order constraints).
    Returns ``(H, f, constraints, d)``, ``d`` each unknown's distance to the centre.
    """
    g = np.arange(k) - k // 2
    X, Y = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    d = np.hypot(X, Y)
    D = sp.diags([-np.ones(k - 1), np.ones(k)], [-1, 0], shape=(k, k))
    L1 = (D.T @ D).tocsr()
    L = sp.kronsum(L1, L1).tocsr() + 1e-3 * sp.identity(k * k)
    H_all = (L @ L).tocsr()
    one = d == 0
    fixed = one | ((np.abs(d - radius) < 0.5) & ((X + Y) % 3 == 0))
    free = np.flatnonzero(~fixed)
    at = np.full(k * k, -1)
    at[free] = np.arange(len(free))
    idx = np.arange(k * k).reshape(k, k)
    pairs = np.concatenate([np.stack([idx[1:, :].ravel(), idx[:-1, :].ravel()], 1),
                            np.stack([idx[:, 1:].ravel(), idx[:, :-1].ravel()], 1)])
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    pairs = pairs[(d[pairs[:, 0]] < d[pairs[:, 1]]) & ~fixed[pairs[:, 0]] & ~fixed[pairs[:, 1]]]
    n = len(free)
    H = H_all[free][:, free]
    f = np.asarray(H_all[free][:, np.flatnonzero(one)].sum(axis=1)).ravel()
    return H, f, LinearConstraints(lo=np.zeros(n), hi=np.ones(n), order=at[pairs]), d[free]


def local_column(qp: ConstrainedQP, f, c: LinearConstraints, x0):
    """The local start's column (the module's), or None where it does not apply."""
    E, val = qp._edges(c)
    o = qp.options
    return qp._local_column(f, c, x0, E, val, o.tol, 0.0, ActiveSetStop(o.max_iter, o.gap_tol, o.gap_bound),
                            qp._full_factor())


def test_a_local_start_is_certified_for_the_whole_problem():
    """A start whose support is a small disc: solved on the disc's neighbourhood alone, certified as a whole."""
    H, f, c, _ = local_support_problem()
    x_box = BoxQP(H, BoxQPOptions(workers=1)).solve(f[:, None], 0.0, 1.0).x
    assert np.mean(x_box > 0) < 0.1 and c.violation(x_box[:, 0]) > 1e-3  # local, and the order moves it
    options = ConstrainedQPOptions(fallback=None, workers=1)
    col = local_column(ConstrainedQP(H, options), f, c, x_box[:, 0])
    assert col is not None and col.converged and col.gap <= options.gap_tol
    ref = reference(H, f, c)
    scale = abs(ref.objective[0])
    local = ConstrainedQP(H, options).solve(f[:, None], c, x0=x_box)
    whole = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1, local=False)).solve(f[:, None], c,
                                                                                               x0=x_box)
    for r in (local, whole):
        assert r.success and r.max_violation <= 1e-11 and r.duality_gap[0] <= options.gap_tol
        assert r.objective[0] - ref.objective[0] <= r.duality_gap[0] * scale + 1e-8 * scale
        assert ref.objective[0] - r.objective[0] <= 1e-7 * scale  # Clarabel's own tolerance
    x = local.x[:, 0]
    assert np.all(x[c.order[:, 0]] >= x[c.order[:, 1]])
    assert np.abs(x - ref.x[:, 0]).max() <= 1e-4


def test_a_region_that_misses_the_optimum_hands_over_to_the_whole_problem():
    """A start cut to the handle's neighbours: the region's answer fails the whole problem's test, and the
    whole problem's steps, started from the start as without the region, reach Clarabel's optimum."""
    H, f, c, d = local_support_problem()
    x_box = BoxQP(H, BoxQPOptions(workers=1)).solve(f[:, None], 0.0, 1.0).x[:, 0]
    x0 = np.where(d <= 1.5, x_box, 0.0)
    options = ConstrainedQPOptions(fallback=None, workers=1)
    col = local_column(ConstrainedQP(H, options), f, c, x0)
    assert col is not None and not col.converged
    ours = ConstrainedQP(H, options).solve(f[:, None], c, x0=x0[:, None])
    ref = reference(H, f, c)
    scale = abs(ref.objective[0])
    assert ours.success and ours.duality_gap[0] <= options.gap_tol
    assert abs(ours.objective[0] - ref.objective[0]) <= 1e-7 * scale


def test_held_entries_that_break_a_constraint_between_them_hand_over():
    """Two far entries, held at their bounds, break the order constraint between them: the region's answer
    is no answer of the whole problem, whose steps then reach Clarabel's optimum."""
    H, f, c, d = local_support_problem()
    x_box = BoxQP(H, BoxQPOptions(workers=1)).solve(f[:, None], 0.0, 1.0).x[:, 0]  # zero far out
    far = np.flatnonzero(d > 15)
    pair = c.order[np.isin(c.order[:, 0], far) & np.isin(c.order[:, 1], far)][0]  # x[u] >= x[v]
    lo = c.lo.copy()
    lo[pair[1]] = 0.2  # v's lower bound lifts u too; the start holds both at their bounds, 0 and 0.2
    c2 = LinearConstraints(lo=lo, hi=c.hi, order=c.order)
    assert np.all(x_box[pair] == 0) and np.all(f[pair] == 0)
    options = ConstrainedQPOptions(fallback=None, workers=1)
    col = local_column(ConstrainedQP(H, options), f, c2, x_box)
    assert col is not None and not col.converged
    ours = ConstrainedQP(H, options).solve(f[:, None], c2, x0=x_box[:, None])
    ref = reference(H, f, c2)
    assert ours.success and ours.max_violation <= 1e-11
    assert abs(ours.objective[0] - ref.objective[0]) <= 1e-7 * abs(ref.objective[0])


def test_no_local_start_with_general_rows_or_a_large_region():
    H, f, c, _ = local_support_problem()
    qp = ConstrainedQP(H, ConstrainedQPOptions(fallback=None, workers=1))
    n = H.shape[0]
    rows = LinearConstraints(lo=c.lo, hi=c.hi, order=c.order, A_in=sp.csr_matrix(np.ones((1, n))), b_in=[5.0])
    x_box = BoxQP(H, BoxQPOptions(workers=1)).solve(f[:, None], 0.0, 1.0).x[:, 0]
    assert local_column(qp, f, rows, x_box) is None
    assert local_column(qp, f, c, np.full(n, 0.5)) is None  # every entry off its bound: the region is all


def test_local_must_be_a_bool():
    with pytest.raises(InputError, match="local"):
        ConstrainedQPOptions(local=1)
