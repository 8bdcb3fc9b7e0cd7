"""Shepard's inverse-distance weights: closed forms on small rigs, and the rig's boundary conditions."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.domain import triangulate_outline
from bbweights.errors import InputError, RigError
from bbweights.methods import get_method, shepard_weights
from bbweights.rig import Rig, boundary_conditions
from tests.conftest import case_domain, require_data


@pytest.mark.parametrize("p", [0.5, 1.0, 2.0, 3.5])
def test_two_points_on_a_line(p):
    # Handles at 0 and L: w_0(x) = x^-p / (x^-p + (L - x)^-p) = (L - x)^p / (x^p + (L - x)^p).
    L = 2.0
    x = np.linspace(0, L, 41)
    W = shepard_weights(np.column_stack([x, np.zeros_like(x)]), Rig(joints=[[0, 0], [L, 0]]), power=p).weights
    expected = (L - x) ** p / (x ** p + (L - x) ** p)
    np.testing.assert_allclose(W[:, 0], expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-15)


def test_point_and_bone_by_segment_distance():
    # A bone from (0, 0) to (1, 0) and a point handle at (0.5, 2): the bone's distance is |y| above the
    # bone and the distance to the nearer end beyond it.
    rig = Rig(joints=[[0.5, 2.0], [0.0, 0.0], [1.0, 0.0]], bones=[[1, 2]])
    X = np.array([[0.5, 0.5], [0.2, -1.0], [2.0, 1.0], [-1.0, 0.0], [0.5, 1.0]])
    d_bone = np.array([0.5, 1.0, np.hypot(1, 1), 1.0, 1.0])
    d_point = np.linalg.norm(X - [0.5, 2.0], axis=1)
    p = 2.0
    expected_bone = d_bone ** -p / (d_bone ** -p + d_point ** -p)
    W = shepard_weights(X, rig, power=p).weights
    assert rig.handle_names() == ["handle 0 (point, joint 0)", "handle 1 (bone, joints 1->2)"]
    np.testing.assert_allclose(W[:, 1], expected_bone, atol=1e-14)
    np.testing.assert_allclose(W[:, 0], 1 - expected_bone, atol=1e-14)


def test_cage_edge_interpolates_its_ends_by_the_closest_point():
    # One cage edge (joints 0, 1) and a point handle: the edge's term carries (1 - t, t) at its closest point.
    rig = Rig(joints=[[0.0, 0.0], [1.0, 0.0], [0.5, 1.0]], cage_edges=[[0, 1]])
    x = np.array([[0.25, 0.5]])
    d_edge, t = 0.5, 0.25
    d_point = np.hypot(0.25, 0.5)
    f_e, f_p = d_edge ** -2, d_point ** -2
    expected = np.array([f_e * (1 - t), f_e * t, f_p]) / (f_e + f_p)
    np.testing.assert_allclose(shepard_weights(x, rig).weights[0], expected, atol=1e-14)
    # On the edge the weights are linear: exactly (1 - t, t, 0).
    s = np.linspace(0, 1, 11)
    W = shepard_weights(np.column_stack([s, np.zeros_like(s)]), rig).weights
    np.testing.assert_allclose(W, np.column_stack([1 - s, s, np.zeros_like(s)]), atol=1e-15)


def test_exactly_one_at_handles_and_split_where_bones_meet():
    rig = Rig(joints=[[0, 0], [1, 0], [2, 0], [1, 1]], bones=[[0, 1], [1, 2]])
    X = np.array([[0.0, 0], [0.5, 0], [1.0, 0], [1.5, 0], [1.0, 1.0]])
    W = shepard_weights(X, rig, power=1).weights
    # Columns: point 3, bone 0, bone 1.
    np.testing.assert_array_equal(W, [[0, 1, 0], [0, 1, 0], [0, 0.5, 0.5], [0, 0, 1], [1, 0, 0]])


def rig_of_every_kind():
    """A point, a two-bone chain and a triangular cage, all inside a 4 x 3 rectangle."""
    joints = np.array([[0.5, 2.5], [0.5, 0.5], [1.5, 0.5], [1.5, 1.5],
                       [2.5, 0.5], [3.5, 0.5], [3.0, 2.5]])
    return Rig(joints=joints, bones=[[1, 2], [2, 3]], cage_edges=[[4, 5], [5, 6], [6, 4]])


def test_agrees_with_boundary_conditions_on_a_mesh_with_every_kind_of_handle():
    rig = rig_of_every_kind()
    V, F = triangulate_outline(np.array([[0., 0], [4, 0], [4, 3], [0, 3]]), rig=rig, max_area=0.01)
    bcs = boundary_conditions(V, rig)
    r = shepard_weights(V, rig, power=2)
    assert r.weights.shape == (len(V), rig.n_handles) == (len(V), 6)
    np.testing.assert_allclose(r.weights[bcs.b], bcs.bc, atol=1e-12)
    assert r.info["on_handles"] == len(bcs.b)
    assert r.weights.min() >= 0 and r.weights.max() <= 1
    np.testing.assert_allclose(r.weights.sum(axis=1), 1.0, atol=1e-14)
    assert r.method == "shepard" and np.isnan(r.energy).all() and r.energy.shape == (6,)
    assert r.raw is r.weights


def test_three_d_bone_by_segment_distance_and_cage_face_barycentric():
    rig = Rig(joints=[[0., 0, 0], [0, 0, 1], [2, 0, 0.5]], bones=[[0, 1]])
    X = np.array([[1.0, 0, 0.5], [0.0, 1, 2]])
    d_bone = np.array([1.0, np.sqrt(2)])
    d_point = np.linalg.norm(X - [2, 0, 0.5], axis=1)
    W = shepard_weights(X, rig, power=3).weights  # columns: point 2, bone 0
    np.testing.assert_allclose(W[:, 1], d_bone ** -3 / (d_bone ** -3 + d_point ** -3), atol=1e-14)
    C = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    cage = Rig(joints=C, cage_faces=[[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    on_face = np.array([0.2, 0.5, 0.3]) @ C[[0, 1, 2]]
    np.testing.assert_allclose(shepard_weights(on_face[None], cage).weights, [[0.2, 0.5, 0.3, 0]], atol=1e-15)


def test_refuses_bad_power_and_faces_on_2d_points():
    rig = Rig(joints=[[0, 0], [1, 0]])
    for bad in (0, -1, float("nan"), float("inf"), "two"):
        with pytest.raises(InputError, match="power"):
            shepard_weights(np.zeros((1, 2)), rig, power=bad)
    tet = Rig(joints=[[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], cage_faces=[[0, 1, 2]])
    with pytest.raises(RigError, match="3-D"):
        shepard_weights(np.zeros((1, 2)), tet)


def test_registered_with_power_option():
    m = get_method("shepard")
    assert m.options == ("power",) and m.bounded and set(m.handles) == {"points", "bones", "cages"}
    with pytest.raises(InputError, match="does not take option"):
        m.check(Rig(joints=[[0, 0], [1, 0]]), options={"alpha": 1})


@pytest.mark.parametrize("case", ["woody-skeleton-2d", "woody-cage-2d", "hand-skeleton-3d"])
def test_real_rigs_agree_with_their_boundary_conditions(case):
    require_data("cases.json")
    domain, bcs = case_domain(case)
    r = shepard_weights(domain.vertices, domain.rig)
    np.testing.assert_allclose(r.weights[bcs.b], bcs.bc, atol=1e-12)
    np.testing.assert_allclose(r.weights.sum(axis=1), 1.0, atol=1e-13)
    assert r.weights.min() >= 0 and r.weights.max() <= 1
