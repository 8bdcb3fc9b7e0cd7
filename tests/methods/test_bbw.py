"""Bounded biharmonic weights: per-handle and coupled solves against generic solvers."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.errors import ConvergenceError, InputError
from bbweights.examples import character_2d
from bbweights.methods import WeightProblem, biharmonic_weights, bounded_biharmonic_weights
from bbweights.rig import boundary_conditions
from bbweights.solvers.box_qp import BoxQPOptions
from bbweights.solvers.simplex_qp import SimplexQPOptions


@pytest.fixture(scope="module")
def character():
    ex = character_2d(n_boundary=120)
    V, F = triangulate_outline(ex.outline, rig=ex.rig, max_area=0.004)
    bcs = boundary_conditions(V, ex.rig)
    return V, F, bcs


def test_bounds_interpolation_and_rows(character):
    V, F, bcs = character
    r = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc)
    assert r.raw.min() >= 0.0 and r.raw.max() <= 1.0
    np.testing.assert_array_equal(r.raw[bcs.b], bcs.bc)
    assert np.abs(r.weights.sum(axis=1) - 1).max() <= 1e-12
    assert r.solver.success and np.all(r.solver.duality_gap <= BoxQPOptions().gap_tol)
    # The bounds matter here: the unconstrained biharmonic weights leave [0, 1].
    unc = biharmonic_weights(V, F, bcs.b, bcs.bc).weights
    assert unc.min() < -1e-3
    assert np.all(r.energy >= biharmonic_weights(V, F, bcs.b, bcs.bc).energy - 1e-12)


def test_per_handle_energies_match_clarabel(character):
    V, F, bcs = character
    ours = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc)
    ref = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, solver="clarabel")
    assert np.all(ours.energy <= ref.energy * (1 + 1e-9))
    np.testing.assert_allclose(ours.energy, ref.energy, rtol=1e-6)


def test_partition_of_unity_matches_clarabel(character):
    V, F, bcs = character
    ours = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=True)
    assert ours.solver.success
    W = ours.weights
    assert W.min() >= 0.0 and W.max() <= 1.0
    assert np.abs(W.sum(axis=1) - 1).max() <= 1e-9
    np.testing.assert_array_equal(W[bcs.b], bcs.bc)
    ref = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=True, solver="clarabel")
    assert ours.energy.sum() == pytest.approx(ref.energy.sum(), rel=1e-6)
    assert ours.energy.sum() <= ref.energy.sum() * (1 + 1e-9)
    # The coupled optimum differs from normalizing the independent solutions, and costs more energy
    # than the independent per-handle minima.
    sep = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc)
    assert ours.energy.sum() >= sep.energy.sum() - 1e-12
    assert np.abs(ours.weights - sep.weights).max() > 1e-4


def test_warm_start_gives_the_same_weights_faster(character):
    V, F, bcs = character
    cold = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc)
    warm = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, warm_start=cold.raw)
    np.testing.assert_allclose(warm.energy, cold.energy, rtol=BoxQPOptions().gap_tol)  # both certified
    assert warm.solver.iterations.sum() <= cold.solver.iterations.sum()
    with pytest.raises(InputError, match="warm_start must have shape"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, warm_start=cold.raw[:5])


def test_triharmonic_order(character):
    V, F, bcs = character
    r = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, order=3)
    assert r.info["order"] == 3 and r.raw.min() >= 0 and r.raw.max() <= 1
    P3 = WeightProblem.build(V, F, bcs.b, bcs.bc, order=3)
    np.testing.assert_allclose(r.energy, P3.energy(r.raw))


def test_the_old_name_k_of_the_order_still_works_with_a_warning(character):
    V, F, bcs = character
    with pytest.warns(DeprecationWarning, match=r"bounded_biharmonic_weights\(k=\.\.\.\) is deprecated.*order=3"):
        old = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, k=3)
    assert old.info["order"] == 3
    np.testing.assert_array_equal(old.weights, bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, order=3).weights)
    with pytest.raises(InputError, match="order=3 and k=2 both give the energy order"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, order=3, k=2)


def test_non_convergence_raises_with_the_result(character):
    V, F, bcs = character
    with pytest.raises(ConvergenceError) as info:
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, options=BoxQPOptions(max_iter=1, fallback=None))
    assert info.value.result is not None and not info.value.result.success


def test_unknown_solver():
    with pytest.raises(InputError, match="solver must be one of"):
        bounded_biharmonic_weights(np.eye(3)[:, :2], [[0, 1, 2]], [0], [[1.0]], solver="mosek")


# ---------------------------------------------------------------- options reach the solve they are for
def _free_vertex(V, bcs, count=1):
    return np.setdiff1d(np.arange(len(V)), bcs.b)[len(V) // 3:len(V) // 3 + count]


def test_box_options_are_refused_by_the_coupled_solve_and_its_own_options_are_used(character):
    # The case: these options used to be dropped, and the solve succeeded after 6 steps.
    from bbweights.solvers.result import QPStatus

    V, F, bcs = character
    with pytest.raises(InputError, match="options: BoxQPOptions do not apply to the coupled partition-of-unity "
                                         "solve; use SimplexQPOptions"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=True,
                                   options=BoxQPOptions(max_iter=1, fallback=None))
    with pytest.raises(ConvergenceError) as info:
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=True, options=SimplexQPOptions(max_iter=1))
    assert info.value.result.status is QPStatus.MAX_ITERATIONS and info.value.result.total_iterations == 1
    with pytest.raises(InputError, match="SimplexQPOptions do not apply to the per-handle solve; use BoxQPOptions"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, options=SimplexQPOptions())


def test_the_reference_backends_take_their_options_and_refuse_what_they_cannot_use(character):
    from bbweights.solvers.reference import ReferenceOptions

    V, F, bcs = character
    for pou in (False, True):
        with pytest.raises(InputError, match="options: BoxQPOptions do not apply to solver='clarabel'; use "
                                             "ReferenceOptions"):
            bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=pou, solver="clarabel",
                                       options=BoxQPOptions())
        with pytest.raises(ConvergenceError):  # used: one interior-point iteration does not converge
            bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=pou, solver="clarabel",
                                       options=ReferenceOptions(max_iter=1))
    cold = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc)
    with pytest.raises(InputError, match="warm_start: solver='clarabel'"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, solver="clarabel", warm_start=cold.raw)
    pytest.importorskip("osqp")
    warm = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, solver="osqp", warm_start=cold.raw)
    np.testing.assert_allclose(warm.energy, cold.energy, rtol=1e-6)


def test_reference_results_carry_per_column_certified_gaps(character):
    V, F, bcs = character
    ours = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc)
    ref = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, solver="clarabel")
    m = bcs.bc.shape[1]
    assert ref.solver.duality_gap.shape == (m,) and np.all(ref.solver.duality_gap <= 1e-6)
    assert ref.solver.total_iterations == ref.solver.iterations.sum()
    # Each reference energy is above our certified one by at most the reference's own gap.
    assert np.all(ref.energy - ours.energy <= ref.solver.duality_gap * ref.energy * (1 + 1e-9) + 1e-12)
    pou = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, partition_of_unity=True, solver="clarabel")
    s = pou.solver
    assert s.duality_gap.shape == (m,) and s.total_duality_gap <= 1e-6
    assert np.sum(s.duality_gap * pou.energy) == pytest.approx(s.total_duality_gap * pou.energy.sum(), rel=1e-6)


def test_options_and_warm_starts_for_the_solves_with_user_constraints(character):
    from bbweights.methods.constraints import WeightConstraints
    from bbweights.solvers.constrained_qp import ConstrainedQPOptions
    from bbweights.solvers.reference import ReferenceOptions

    V, F, bcs = character
    (v,) = _free_vertex(V, bcs)
    bounds = WeightConstraints.from_dict({"bounds": [{"vertices": [int(v)], "handle": 0, "upper": 0.05}]})
    rows = WeightConstraints.from_dict({"inequalities": [{"handle": 0, "vertices": [int(v)], "coefficients": [1],
                                                           "rhs": 0.05}]})
    base = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=bounds, normalize=False)
    # Normalized: one coupled problem by Clarabel, which takes ReferenceOptions and no warm start.
    with pytest.raises(InputError, match="warm_start: the coupled solve with user constraints"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=bounds, warm_start=base.raw)
    with pytest.raises(InputError, match="BoxQPOptions do not apply to the coupled solve with user constraints"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=bounds, options=BoxQPOptions())
    with pytest.raises(ConvergenceError):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=bounds, options=ReferenceOptions(max_iter=1))
    # Per handle with rows: the constrained solver's options, used (one step, no fallback, no gap stop: it
    # cannot converge).
    with pytest.raises(InputError, match="BoxQPOptions do not apply to the per-handle solve with user rows; use "
                                         "ConstrainedQPOptions"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=rows, normalize=False, options=BoxQPOptions())
    with pytest.raises(ConvergenceError):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=rows, normalize=False,
                                   options=ConstrainedQPOptions(max_iter=1, fallback=None, gap_tol=0.0))
    # Per handle with bounds only: the box solver's.
    with pytest.raises(InputError, match="ConstrainedQPOptions do not apply to the per-handle solve with user "
                                         "bounds; use BoxQPOptions"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, constraints=bounds, normalize=False,
                                   options=ConstrainedQPOptions())


def test_coarse_start_gives_the_same_weights_in_fewer_steps(monkeypatch):
    """The coarse start (a coarser triangulation's weights, interpolated) against the unconstrained start."""
    import bbweights.methods.bbw as bbw_module

    ex = character_2d(n_boundary=120)
    V, F = triangulate_outline(ex.outline, rig=ex.rig, max_area=2e-4)
    bcs = boundary_conditions(V, ex.rig)
    P = WeightProblem.build(V, F, bcs.b, bcs.bc)
    monkeypatch.setattr(bbw_module, "COARSE_START_MIN_VERTICES", 5_000)  # this mesh has about 7,700
    assert P.n >= 5_000
    cold = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, problem=P, coarse_start=False)
    messages = []
    warm = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, problem=P,
                                      progress=lambda done, total, message: messages.append(message))
    assert any(m.startswith("coarse start on") for m in messages)
    assert warm.solver.success and np.all(warm.solver.duality_gap <= BoxQPOptions().gap_tol)
    # Both certified within gap_tol of the optimum: the energies agree to that.
    np.testing.assert_allclose(warm.energy, cold.energy, rtol=2 * BoxQPOptions().gap_tol)
    assert warm.solver.total_iterations < cold.solver.total_iterations / 2
    assert np.abs(warm.weights - cold.weights).max() < 1e-3
    # And against libigl's solver on the same problem where it is installed (the test extra).
    igl = pytest.importorskip("igl")
    ref = igl.bbw(V, F.astype(np.int64), bcs.b.astype(np.int64), bcs.bc.astype(float))
    assert np.all(warm.energy <= P.energy(np.clip(ref, 0, 1)) * (1 + 1e-6))


def test_the_coarse_start_option(character):
    from bbweights.io import MeshData
    from bbweights.pipeline import compute_weights

    V, F, _ = character
    mesh = MeshData(vertices=V, triangles=F)
    ex = character_2d(n_boundary=120)
    a = compute_weights(mesh, ex.rig, options={"coarse_start": False})
    b = compute_weights(mesh, ex.rig)
    np.testing.assert_allclose(a.weights, b.weights, atol=1e-9)  # below the threshold: the same solve
    with pytest.raises(InputError, match="coarse_start must be True or False"):
        compute_weights(mesh, ex.rig, options={"coarse_start": "yes"})
    bcs = boundary_conditions(V, ex.rig)
    with pytest.raises(InputError, match="coarse_start must be True or False"):
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, coarse_start="yes")


def test_coarse_start_of_the_coupled_partition_of_unity_solve(monkeypatch):
    import bbweights.methods.bbw as bbw_module

    ex = character_2d(n_boundary=120)
    V, F = triangulate_outline(ex.outline, rig=ex.rig, max_area=2e-4)
    bcs = boundary_conditions(V, ex.rig)
    P = WeightProblem.build(V, F, bcs.b, bcs.bc)
    monkeypatch.setattr(bbw_module, "COARSE_START_MIN_VERTICES", 5_000)
    cold = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, problem=P, partition_of_unity=True, coarse_start=False)
    warm = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, problem=P, partition_of_unity=True)
    assert warm.solver.success and warm.solver.total_duality_gap <= SimplexQPOptions().gap_tol
    assert warm.energy.sum() == pytest.approx(cold.energy.sum(), rel=2 * SimplexQPOptions().gap_tol)
    assert np.abs(warm.weights.sum(axis=1) - 1).max() <= 1e-9
    assert warm.solver.total_iterations < cold.solver.total_iterations / 2


def test_no_coarse_start_for_a_triangle_surface_in_3d(monkeypatch):
    """A coarse start re-triangulates a planar region: a curved surface in 3-D starts without one."""
    import bbweights.methods.bbw as bbw_module

    ex = character_2d(n_boundary=120)
    V, F = triangulate_outline(ex.outline, rig=ex.rig, max_area=2e-4)
    bcs = boundary_conditions(V, ex.rig)
    monkeypatch.setattr(bbw_module, "COARSE_START_MIN_VERTICES", 5_000)
    flat = np.column_stack([V, np.full(len(V), 0.25)])            # planar, a constant third column
    bumped = np.column_stack([V, 0.3 * np.sin(3 * V[:, 0]) * np.cos(2 * V[:, 1])])
    for W, expected in ((flat, True), (bumped, False)):
        messages = []
        r = bounded_biharmonic_weights(W, F, bcs.b, bcs.bc,
                                       progress=lambda done, total, message: messages.append(message))
        assert r.solver.success
        assert any(m.startswith("coarse start on") for m in messages) is expected
