"""At most N influences per vertex by re-solving: the coupled problem with a support, against Clarabel.

Oracles: Clarabel on the same restricted problem (every column stacked, rows summing to one,
entries outside the support bounded to zero); optimality orderings that hold for any correct
solver (the unrestricted coupled optimum <= the re-solve <= the truncation to the same support).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse as sp

from bbweights.domain import triangulate_outline
from bbweights.errors import InputError
from bbweights.examples import character_2d, limb_3d
from bbweights.io import MeshData
from bbweights.methods import bounded_biharmonic_weights
from bbweights.methods.influences import limit_influences, top_support
from bbweights.methods.problem import WeightProblem
from bbweights.pipeline import compute_weights
from bbweights.rig import boundary_conditions
from bbweights.solvers.box_qp import BoxQPOptions
from bbweights.solvers.reference import solve_qp
from bbweights.solvers.simplex_qp import solve_simplex_qp


@pytest.fixture(scope="module")
def small():
    ex = character_2d(n_boundary=100)
    V, F = triangulate_outline(ex.outline, rig=ex.rig, max_area=0.02)
    bc = boundary_conditions(V, ex.rig)
    P = WeightProblem.build(V, F, bc.b, bc.bc)
    return V, F, bc, P


def test_support_restricted_coupled_qp_against_clarabel(small):
    V, F, bc, P = small
    n, m = P.F.shape
    X = solve_simplex_qp(P.H, P.F).x
    S = top_support(X, 2)
    r = solve_simplex_qp(P.H, P.F, support=S)
    assert r.success, r.message
    assert not (r.x[~S] != 0).any() and r.x.min() >= 0
    np.testing.assert_allclose(r.x.sum(axis=1), 1.0, atol=1e-12)
    big = sp.block_diag([P.H] * m, format="csc")
    ref = solve_qp(big, P.F.T.ravel(), lo=0.0, hi=np.where(S.T.ravel(), 1.0, 0.0),
                   A_eq=sp.hstack([sp.identity(n)] * m, format="csc"), b_eq=np.ones(n), backend="clarabel")
    Xr = ref.x[:, 0].reshape(m, n).T
    ours = float((0.5 * np.einsum("ij,ij->j", r.x, P.H @ r.x) + np.einsum("ij,ij->j", P.F, r.x)).sum())
    theirs = float((0.5 * np.einsum("ij,ij->j", Xr, P.H @ Xr) + np.einsum("ij,ij->j", P.F, Xr)).sum())
    assert ours <= theirs + 1e-7 * abs(theirs)
    assert np.abs(r.x - Xr).max() < 1e-4
    # The support costs energy: more than the unrestricted optimum.
    free = float((0.5 * np.einsum("ij,ij->j", X, P.H @ X) + np.einsum("ij,ij->j", P.F, X)).sum())
    assert free < ours


def test_support_errors(small):
    from bbweights.errors import InputError

    _, _, _, P = small
    n, m = P.F.shape
    with pytest.raises(InputError, match="shape"):
        solve_simplex_qp(P.H, P.F, support=np.ones((n, m + 1), bool))
    S = np.ones((n, m), bool)
    S[3] = False
    with pytest.raises(InputError, match="row 3 allows no entry"):
        solve_simplex_qp(P.H, P.F, support=S)


def test_bbw_refuses_a_support_without_partition_of_unity(small):
    from bbweights.errors import InputError

    V, F, bc, P = small
    with pytest.raises(InputError, match="support applies to the coupled partition-of-unity problem"):
        bounded_biharmonic_weights(V, F, bc.b, bc.bc, support=np.ones((len(V), bc.bc.shape[1]), bool))


@pytest.mark.parametrize("domain", ["tetgen", "volume"])
def test_limit_influences_on_a_limb(domain):
    ex = limb_3d(n_around=16, n_along=24, n_cap=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rw = compute_weights(MeshData(vertices=ex.vertices, triangles=ex.faces), ex.rig, domain=domain,
                             resolution=None if domain == "tetgen" else 2500, partition_of_unity=True)
    lim = limit_influences(rw, 2)
    W = lim.weights
    assert lim.method == "re-solved" and lim.truncated_rows == 0
    assert ((W > 0).sum(axis=1) <= 2).all() and W.min() >= 0
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    # The mesh rows keep their two largest unrestricted weights' columns.
    assert not (W[~top_support(rw.weights, 2)] > 0).any()
    # Ordering of optimal values: unrestricted (coupled) <= re-solved <= truncated to the same support.
    assert lim.energy_unrestricted <= lim.energy * (1 + 1e-6)  # both certified to 1e-7 of the optimum
    assert lim.energy <= lim.energy_truncated * (1 + 1e-6)
    assert lim.dropped_max > 0 and lim.dropped_mean <= lim.dropped_max
    d = lim.as_dict()
    assert d["energy_increase"] >= -1e-6 and d["truncation_energy_increase"] >= d["energy_increase"] - 1e-6


def test_other_methods_are_truncated_and_say_so():
    ex = limb_3d(n_around=16, n_along=24, n_cap=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rw = compute_weights(MeshData(vertices=ex.vertices, triangles=ex.faces), ex.rig, method="harmonic")
    lim = limit_influences(rw, 1)
    assert lim.method == "truncated" and np.isnan(lim.energy)
    assert ((lim.weights > 0).sum(axis=1) == 1).all()
    np.testing.assert_array_equal(np.argmax(lim.weights, axis=1), np.argmax(rw.weights, axis=1))


def test_inside_vertices_keep_the_columns_their_weights_use():
    # Domain vertices that serve no mesh vertex (inside the carved volume) keep the columns of their
    # weights before the limit; every column there (the rule without those weights) lowers the energy by
    # next to nothing.
    from bbweights.methods.influences import limit_support

    ex = limb_3d(n_around=16, n_along=24, n_cap=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rw = compute_weights(MeshData(vertices=ex.vertices, triangles=ex.faces), ex.rig, domain="volume",
                             resolution=2500)
    lim = limit_influences(rw, 2)
    inside = np.asarray((sp.csr_matrix(rw.domain.transfer) > 0).sum(axis=0)).ravel() == 0
    assert inside.sum() > 100
    W0 = rw.result.weights
    assert not (lim.domain_weights[inside] > 0)[~(W0[inside] > 0)].any()
    assert (W0[inside] > 0).sum() < 0.8 * W0[inside].size  # the rule does restrict
    every = limit_support(rw.domain, rw.conditions, 2, mesh_weights=rw.weights)
    assert (every.domain_weights[inside] > 0)[~(W0[inside] > 0)].any()  # it uses the other columns there
    assert every.energy <= lim.energy * (1 + 1e-6)
    assert lim.energy <= every.energy * (1 + 1e-4)


def test_the_re_solve_takes_the_weights_problem_and_its_order(monkeypatch):
    # The weights' problem, and the fill-reducing order of its matrix (METIS's, as for a character-scale
    # volume, here from 500 rows on), are made once: the re-solve assembles and orders nothing, and
    # ends where a re-solve that makes its own does.
    from bbweights.methods.influences import limit_support
    from bbweights.solvers import ordering

    monkeypatch.setattr(ordering, "NESTED_DISSECTION_MIN_ROWS", 500)
    ex = limb_3d(n_around=16, n_along=24, n_cap=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rw = compute_weights(MeshData(vertices=ex.vertices, triangles=ex.faces), ex.rig, domain="volume",
                             resolution=2500)
    P = rw.problem
    assert P is not None and P.order == 2 and P.n == len(rw.domain.vertices)
    np.testing.assert_allclose(P.energy(rw.result.raw), rw.result.energy, rtol=1e-12)  # the energy it minimized
    order = P.fill_order()
    assert order is not None and P.fill_order() is order  # made by the weights' solve, and kept
    assert P.fill_order(BoxQPOptions(linear_solver="superlu")) is None
    builds, orders = [], []
    real_build, real_nd = WeightProblem.build.__func__, ordering.nested_dissection
    monkeypatch.setattr(WeightProblem, "build",
                        classmethod(lambda cls, *a, **k: builds.append(1) or real_build(cls, *a, **k)))
    monkeypatch.setattr(ordering, "nested_dissection", lambda A: orders.append(1) or real_nd(A))
    lim = limit_influences(rw, 2)
    assert builds == [] and orders == []
    own = limit_support(rw.domain, rw.conditions, 2, domain_weights=rw.result.weights)
    assert builds == [1] and orders == [1]
    np.testing.assert_array_equal(lim.weights, own.weights)
    assert lim.energy == own.energy
    # A problem that is not this one is refused, as is one for truncated weights.
    other = WeightProblem.build(rw.domain.vertices, rw.domain.elements, rw.conditions.b, rw.conditions.bc, order=3)
    with pytest.raises(InputError, match="not the order-2 problem"):
        limit_support(rw.domain, rw.conditions, 2, domain_weights=rw.result.weights, problem=other)
    with pytest.raises(InputError, match="no problem is solved"):
        limit_support(rw.domain, rw.conditions, 2, domain_weights=rw.result.weights, order=None, problem=P)


def test_methods_without_a_problem_leave_none():
    ex = limb_3d(n_around=16, n_along=24, n_cap=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rw = compute_weights(MeshData(vertices=ex.vertices, triangles=ex.faces), ex.rig, method="shepard")
    assert rw.problem is None
