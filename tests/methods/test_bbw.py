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
    r = bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, k=3)
    assert r.info["k"] == 3 and r.raw.min() >= 0 and r.raw.max() <= 1
    P3 = WeightProblem.build(V, F, bcs.b, bcs.bc, k=3)
    np.testing.assert_allclose(r.energy, P3.energy(r.raw))


def test_non_convergence_raises_with_the_result(character):
    V, F, bcs = character
    with pytest.raises(ConvergenceError) as info:
        bounded_biharmonic_weights(V, F, bcs.b, bcs.bc, options=BoxQPOptions(max_iter=1, fallback=None))
    assert info.value.result is not None and not info.value.result.success


def test_unknown_solver():
    with pytest.raises(InputError, match="solver must be one of"):
        bounded_biharmonic_weights(np.eye(3)[:, :2], [[0, 1, 2]], [0], [[1.0]], solver="mosek")
