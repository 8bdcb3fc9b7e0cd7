"""Weights with controlled extrema: no spurious extremum, bounds, and the energy against Clarabel."""
from __future__ import annotations

import numpy as np
import pytest
import triangle

from bbweights.analysis import spurious_extrema
from bbweights.geometry import mesh_edges
from bbweights.methods import biharmonic_weights, bounded_biharmonic_weights, monotonic_weights
from bbweights.methods.monotonic import harmonic_representative, monotonicity_pairs, repair_extrema
from bbweights.methods.problem import WeightProblem
from bbweights.solvers.box_qp import BoxQPOptions
from bbweights.solvers.constrained_qp import ConstrainedQPOptions
from tests.conftest import case_domain, shared_cases

# bbw's energies are certified within this relative gap of its optimum, which bounds monotonic's from below.
BBW_GAP = BoxQPOptions().gap_tol


def bumpy_square(seed=0, area=0.004):
    """A square with three point handles, meshed with obtuse triangles allowed (no quality switch)."""
    rng = np.random.default_rng(seed)
    pts = np.vstack([[[0, 0], [1, 0], [1, 1], [0, 1]], rng.random((120, 2))])
    t = triangle.triangulate({"vertices": pts}, f"a{area}")
    V, T = t["vertices"], t["triangles"]
    H = np.array([[0.15, 0.2], [0.85, 0.3], [0.45, 0.85]])
    b = np.array([np.argmin(np.linalg.norm(V - h, axis=1)) for h in H])
    return V, T, b, np.eye(3)


def test_representative_obeys_the_maximum_principle():
    V, T, b, bc = bumpy_square()
    U = harmonic_representative(V, T, b, bc)
    assert not spurious_extrema(T, U, b, tol=0.0).any()
    assert U.min() >= -1e-14 and U.max() <= 1 + 1e-14
    np.testing.assert_allclose(U.sum(axis=1), 1.0, atol=1e-12)


def test_every_vertex_gets_a_way_up_and_down():
    V, T, b, bc = bumpy_square()
    U = harmonic_representative(V, T, b, bc)
    P = monotonicity_pairs(V, T, U[:, 0], b)
    assert np.all(U[P[:, 0], 0] > U[P[:, 1], 0])           # each pair goes up in u
    interior = np.setdiff1d(np.arange(len(V)), b)
    has_up = np.isin(interior, P[:, 1])
    has_down = np.isin(interior, P[:, 0])
    assert has_up.all() and has_down.all()


@pytest.mark.parametrize("order", [2, 3])
def test_no_spurious_extrema_and_energy_matches_clarabel(order):
    V, T, b, bc = bumpy_square(seed=1)
    P = WeightProblem.build(V, T, b, bc, order=order)
    ours = monotonic_weights(V, T, b, bc, order=order, problem=P)
    # Each column stops at a feasible point whose certified gap meets the tolerance, or at a KKT point.
    assert ours.solver.success
    assert np.all((ours.solver.duality_gap <= ConstrainedQPOptions().gap_tol) | (ours.solver.kkt_residual <= 1e-9))
    # Clarabel on the same problem is the reference (at k = 3 too, its objective scaled to O(1)).
    ref = monotonic_weights(V, T, b, bc, order=order, problem=P, solver="clarabel", normalize=False)
    assert not spurious_extrema(T, ours.raw, b).any()
    assert not spurious_extrema(T, ours.weights, b).any()      # normalized and repaired
    assert ours.raw.min() >= 0 and ours.raw.max() <= 1
    assert ours.weights.min() >= 0 and ours.weights.max() <= 1
    np.testing.assert_array_equal(ours.raw[b], bc)
    np.testing.assert_allclose(ours.weights.sum(axis=1), 1.0, atol=1e-12)
    # The repair moves little: the weights stay within its largest move of the plain normalization.
    plain = ours.raw / ours.raw.sum(axis=1, keepdims=True)
    assert np.abs(ours.weights - plain).max() <= ours.info["repair"]["largest_move"] + 1e-15
    # Our energy is at least as low as the generic solver's, from a point that violates no constraint;
    # at k = 2 the two also agree from below (at k = 3 Clarabel's 1e-9 gap on the scaled objective leaves
    # its energy up to about 1e-5 above ours).
    # At k = 3 the energies themselves carry rounding noise of about 1e-5 (the triharmonic matrix's
    # entries reach 1e14, and 1/2 w'Qw cancels them down to 1e3), so the difference is taken from its
    # exact expansion around our weights: E(ref) - E(ours) = g'd + 1/2 d'Qd, g = Q w_ours, d = w_ref - w_ours.
    assert ours.solver.max_violation <= 1e-12
    d = ref.raw - ours.raw
    excess = np.einsum("ij,ij->j", P.Q @ ours.raw, d) + 0.5 * np.einsum("ij,ij->j", d, P.Q @ d)
    assert np.all(excess >= -1e-6 * ours.energy)
    if order == 2:
        assert np.all(excess <= 1e-6 * ours.energy)
        np.testing.assert_allclose(ours.energy, ref.energy, rtol=1e-6)
    # The monotonic energy is an upper bound of bbw's (bbw has fewer constraints).
    bbw = bounded_biharmonic_weights(V, T, b, bc, order=order, problem=P)
    assert np.all(ours.energy >= bbw.energy * (1 - BBW_GAP))


def test_columns_whose_bounded_weights_are_monotone_already_take_no_constrained_step():
    """A strip held at its two ends: bbw's weights keep every monotonicity constraint, so the bounds-alone
    solve's answer is certified as the monotonic one before any constrained step, at Clarabel's energy."""
    t = triangle.triangulate({"vertices": np.array([[0, 0], [2, 0], [2, 1], [0, 1.]])}, "qa0.002")
    V, T = t["vertices"], t["triangles"]
    b = np.flatnonzero((V[:, 0] < 1e-9) | (V[:, 0] > 2 - 1e-9))
    bc = np.stack([V[b, 0] < 1, V[b, 0] > 1], 1).astype(float)
    P = WeightProblem.build(V, T, b, bc)
    ours = monotonic_weights(V, T, b, bc, problem=P, normalize=False)
    ref = monotonic_weights(V, T, b, bc, problem=P, solver="clarabel", normalize=False)
    assert ours.solver.success and ours.solver.total_iterations == 0
    assert np.all(ours.solver.duality_gap <= ConstrainedQPOptions().gap_tol)
    assert not spurious_extrema(T, ours.raw, b).any()
    np.testing.assert_allclose(ours.energy, ref.energy, rtol=1e-8)
    bbw = bounded_biharmonic_weights(V, T, b, bc, problem=P, normalize=False)
    np.testing.assert_allclose(ours.raw, bbw.raw, atol=1e-12)


@pytest.mark.parametrize("order", [2, 3])
def test_gap_stop_matches_the_exact_kkt_point(order):
    """The certified-gap stop (the default) against the exact stop at a KKT point (gap_tol=0)."""
    V, T, b, bc = bumpy_square(seed=3)
    P = WeightProblem.build(V, T, b, bc, order=order)
    tol = 1e-13 if order >= 3 else 1e-11  # the tolerance solve_columns takes for k >= 3
    exact = monotonic_weights(V, T, b, bc, order=order, problem=P, normalize=False,
                              options=ConstrainedQPOptions(gap_tol=0.0, tol=tol))
    fast = monotonic_weights(V, T, b, bc, order=order, problem=P, normalize=False,
                             options=ConstrainedQPOptions(tol=tol))
    assert exact.solver.success and np.max(exact.solver.kkt_residual) <= 1e-9
    if order == 2:
        # At k = 3 the flow rule, which only the gap stop enables (it needs the certificate to stop), takes
        # a few more steps than the sign rule on one column of this square.
        assert fast.solver.total_iterations <= exact.solver.total_iterations
    # The gap certifies the energy: within gap_tol of the exact optimum, never below it by more than rounding.
    total = fast.energy
    assert np.all(fast.energy - exact.energy <= ConstrainedQPOptions().gap_tol * np.abs(total) + 1e-12)
    assert np.all(fast.energy - exact.energy >= -1e-9 * np.abs(total))
    # Feasible exactly: bounds, and no spurious extremum.
    assert fast.raw.min() >= 0 and fast.raw.max() <= 1
    assert not spurious_extrema(T, fast.raw, b).any()


def test_repair_removes_bumps_and_keeps_row_sums():
    V, T, b, bc = bumpy_square(seed=2)
    W = monotonic_weights(V, T, b, bc).weights
    assert not spurious_extrema(T, W, b).any()
    # Bump a few interior entries of the smallest column above all their neighbours, taking the
    # amount from the largest column at the same vertex (rows still sum to one).
    rng = np.random.default_rng(0)
    inner = np.setdiff1d(np.arange(len(V)), b)
    rows = rng.choice(inner, 6, replace=False)
    E = np.vstack([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    bumped = W.copy()
    for i in rows:
        j, k = np.argmin(W[i]), np.argmax(W[i])
        nb = np.unique(E[(E == i).any(axis=1)])
        bump = W[nb[nb != i], j].max() + 1e-4 - W[i, j]
        bumped[i, j] += bump
        bumped[i, k] -= bump
    assert spurious_extrema(T, bumped, b).any()
    R, info = repair_extrema(bumped, T, b)
    given, given_info = repair_extrema(bumped, T, b, edges=mesh_edges(T))  # the caller's edges: the same
    np.testing.assert_array_equal(given, R)
    assert given_info == info
    assert info["left"] == 0 and info["moved"] >= 1
    assert not spurious_extrema(T, R, b).any()
    np.testing.assert_allclose(R.sum(axis=1), bumped.sum(axis=1), atol=1e-15)
    assert R.min() >= 0 and R.max() <= 1
    changed = np.flatnonzero(np.abs(R - bumped).max(axis=1) > 0)
    assert set(changed) <= set(rows)                  # only the bumped vertices move
    assert np.abs(R - bumped).max() <= 1e-4 + 1e-12    # by no more than the bumps


def test_repair_reports_what_it_cannot_move():
    # A single column has nowhere to move its excess: the extremum is reported, not hidden.
    T = np.array([[0, 1, 2], [1, 3, 2]])
    W = np.array([[0.0], [0.9], [0.4], [0.5]])
    R, info = repair_extrema(W, T, b=[0, 3])
    assert info["left"] == 1 and info["moved"] == 0
    np.testing.assert_array_equal(R, W)


CASES = shared_cases()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES) or ["(no shared data)"])
def test_shared_cases_have_no_spurious_extrema(name):
    if name not in CASES:
        pytest.skip("shared test data ../shared/data is absent")
    domain, cond = case_domain(name)
    r = monotonic_weights(domain.vertices, domain.elements, cond.b, cond.bc)
    assert r.solver.success
    assert not spurious_extrema(domain.elements, r.raw, cond.b).any()
    assert not spurious_extrema(domain.elements, r.weights, cond.b).any()      # after normalizing too
    assert r.raw.min() >= 0 and r.raw.max() <= 1
    assert r.weights.min() >= 0 and r.weights.max() <= 1
    np.testing.assert_allclose(r.weights.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(r.raw[cond.b], cond.bc)
    # Every column is ours: none churns into the fallback (glued plateaus take the flow rule), each
    # certified by its duality gap or a KKT point.
    assert not r.solver.fallbacks.any()
    assert np.all((r.solver.duality_gap <= ConstrainedQPOptions().gap_tol) | (r.solver.kkt_residual <= 1e-9))
    assert r.solver.max_violation <= 1e-9
    assert r.info["repair"]["left"] == 0 and r.info["repair"]["largest_move"] <= 1e-2
    # The unconstrained biharmonic weights on the same problem have spurious extrema (the benchmark
    # benchmarks/monotonic_vs_bbw.py prints how many, with bbw's).
    bih = biharmonic_weights(domain.vertices, domain.elements, cond.b, cond.bc)
    assert spurious_extrema(domain.elements, bih.raw, cond.b).any()
    if CASES[name]["dim"] == 2:
        # bbw too (in 2-D, where it is quick): it has spurious extrema, which monotonic removes, at an
        # energy no lower than bbw's.
        bbw = bounded_biharmonic_weights(domain.vertices, domain.elements, cond.b, cond.bc)
        assert spurious_extrema(domain.elements, bbw.raw, cond.b).any()
        assert np.all(r.energy >= bbw.energy * (1 - BBW_GAP))


def test_3d_limb_with_bones_has_no_spurious_extrema():
    """3-D and bones: the built-in limb, tetrahedralized with its skeleton embedded (coarse, for speed)."""
    from bbweights.domain import prepare_domain
    from bbweights.examples import limb_3d
    from bbweights.io import MeshData
    from bbweights.rig import boundary_conditions

    ex = limb_3d(n_around=20, n_along=30, n_cap=4)
    domain = prepare_domain(MeshData(vertices=ex.vertices, triangles=ex.faces), ex.rig, samples_per_bone=6)
    cond = boundary_conditions(domain.vertices, domain.rig)
    r = monotonic_weights(domain.vertices, domain.elements, cond.b, cond.bc)
    assert r.solver.success
    assert not spurious_extrema(domain.elements, r.raw, cond.b).any()
    assert not spurious_extrema(domain.elements, r.weights, cond.b).any()
    assert r.raw.min() >= 0 and r.raw.max() <= 1
    bbw = bounded_biharmonic_weights(domain.vertices, domain.elements, cond.b, cond.bc)
    assert np.all(r.energy >= bbw.energy * (1 - BBW_GAP))


def test_the_coarse_start_of_the_bounds_alone_solve(monkeypatch):
    # Started from a coarser triangulation's bounded biharmonic weights (here on a mesh below the size
    # where that pays), the box phase, and so the constrained solve, reaches the same certified optimum.
    import bbweights.methods.bbw as bbw_module
    from bbweights.domain import triangulate_outline
    from bbweights.errors import InputError
    from bbweights.examples import character_2d
    from bbweights.io import MeshData
    from bbweights.pipeline import compute_weights

    V, F, b, bc = bumpy_square(area=0.0006)
    monkeypatch.setattr(bbw_module, "COARSE_START_MIN_VERTICES", 500)
    P = WeightProblem.build(V, F, b, bc)
    said = {True: [], False: []}
    runs = {c: monotonic_weights(V, F, b, bc, problem=P, coarse_start=c,
                                 progress=lambda done, total, message, c=c: said[c].append(message))
            for c in (False, True)}
    assert any(m.startswith("coarse start on") for m in said[True])
    assert not any(m.startswith("coarse start on") for m in said[False])
    warm, cold = runs[True], runs[False]
    gap = ConstrainedQPOptions().gap_tol
    assert warm.solver.success and np.all(warm.solver.duality_gap <= gap)
    np.testing.assert_allclose(P.energy(warm.raw), P.energy(cold.raw), rtol=2 * gap)
    assert spurious_extrema(F, warm.raw, b).sum() == 0
    assert np.abs(warm.weights - cold.weights).max() < 1e-3
    with pytest.raises(InputError, match="coarse_start must be True or False"):
        monotonic_weights(V, F, b, bc, problem=P, coarse_start="yes")
    ex = character_2d(n_boundary=120)
    with pytest.raises(InputError, match="coarse_start must be True or False"):
        compute_weights(MeshData(*triangulate_outline(ex.outline, rig=ex.rig, max_area=0.01)), ex.rig,
                        method="monotonic", options={"coarse_start": 1})
