"""Forward kinematics against an independent recursive computation, and closed-form small rigs."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bbweights.deform import LinearBlendSkinning, forward_kinematics, handle_transforms, read_pose
from bbweights.errors import RigError
from bbweights.io import read_matrix
from bbweights.rig import Rig

from .conftest import hand


def oracle_pose(C, BE, quats):
    """Independent FK: a recursive point map per bone, rotations from scipy.

    ``move(e, x)`` is where a point rigidly attached to bone ``e`` goes: turn
    it about the bone's tail, then let the parent (found by searching for the
    bone whose tip is this tail) carry it.
    """
    rot = Rotation.from_quat(quats)  # x y z w

    def parent(e):
        hits = [f for f in range(len(BE)) if BE[f][1] == BE[e][0]]
        return hits[0] if hits else None

    def move(e, x):
        r = C[BE[e][0]]
        y = rot[e].apply(x - r) + r
        p = parent(e)
        return y if p is None else move(p, y)

    return move


def test_hand_pose_lbs_matches_an_independent_computation():
    mesh, rig, W, pose_path = hand()
    V = mesh.vertices
    quats = read_matrix(pose_path).reshape(-1, 4)
    move = oracle_pose(rig.joints, rig.bones.tolist(), quats)
    expected = sum(W[:, [e]] * move(e, V) for e in range(len(rig.bones)))  # LBS, one bone at a time
    A = read_pose(pose_path, rig)
    got = LinearBlendSkinning(V, W).deform(A)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10)
    assert np.abs(got - V).max() > 0.1  # the pose really moves the hand
    # The sparse path keeps every non-zero weight here at k = the densest row.
    k = int(np.count_nonzero(W, axis=1).max())
    if k < W.shape[1]:
        np.testing.assert_allclose(LinearBlendSkinning(V, W, top_k=k).deform(A), expected, atol=1e-10)


def test_hand_bone_vertices_follow_their_bone_rigidly():
    mesh, rig, W, pose_path = hand()
    V = mesh.vertices
    A = read_pose(pose_path, rig)
    U = LinearBlendSkinning(V, W).deform(A)
    quats = read_matrix(pose_path).reshape(-1, 4)
    move = oracle_pose(rig.joints, rig.bones.tolist(), quats)
    for e in range(len(rig.bones)):
        own = np.flatnonzero(W[:, e] >= 1 - 1e-12)
        assert len(own) >= 2
        np.testing.assert_allclose(U[own], V[own] @ A[e, :, :3].T + A[e, :, 3], atol=1e-12)
        np.testing.assert_allclose(U[own], move(e, V[own]), atol=1e-12)
        # Rigid: distances among the bone's own vertices are kept.
        d0 = np.linalg.norm(V[own][:, None] - V[own][None], axis=2)
        d1 = np.linalg.norm(U[own][:, None] - U[own][None], axis=2)
        np.testing.assert_allclose(d1, d0, atol=1e-12)


def test_posed_bones_stay_connected():
    _, rig, _, pose_path = hand()
    A = read_pose(pose_path, rig)
    C, BE = rig.joints, rig.bones
    parent = rig.bone_parents()
    for e in np.flatnonzero(parent >= 0):
        tail = C[BE[e, 0]]  # the parent's tip: both bones must put it in one place
        p = parent[e]
        np.testing.assert_allclose(A[e, :, :3] @ tail + A[e, :, 3], A[p, :, :3] @ tail + A[p, :, 3], atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(A[e, :, :3]), 1, atol=1e-13)


def test_2d_bone_rotated_90_degrees():
    rig = Rig(joints=[[1., 1], [2, 1]], bones=[[0, 1]])
    for rotation in ([np.pi / 2], [[0, 0, np.sqrt(0.5), np.sqrt(0.5)]], [[[0, -1], [1, 0]]]):
        A = forward_kinematics(rig, rotation)
        np.testing.assert_allclose(A[0], [[0, -1, 2], [1, 0, 0]], atol=1e-15)  # x -> R (x - (1, 1)) + (1, 1)
        np.testing.assert_allclose(A[0, :, :2] @ [2, 1] + A[0, :, 2], [1, 2], atol=1e-15)
    # Two vertices, weight 1 each, on a 2-D rig with a second, untouched bone.
    rig2 = Rig(joints=[[0., 0], [1, 0], [0, 5], [0, 6]], bones=[[0, 1], [2, 3]])
    A = handle_transforms(rig2, rotations=[np.pi / 2, 0])
    U = LinearBlendSkinning([[1., 0], [0, 6]], np.eye(2)).deform(A)
    np.testing.assert_allclose(U, [[0, 1], [0, 6]], atol=1e-15)


def test_a_chain_carries_its_children_and_translations_are_libigls():
    # Arm along x: joints 0 - 1 - 2; the child's dT is in the parent's rest frame.
    rig = Rig(joints=[[0., 0], [1, 0], [2, 0]], bones=[[1, 2], [0, 1]])  # child listed first on purpose
    A = forward_kinematics(rig, [0.0, np.pi / 2])
    tip = A[0, :, :2] @ [2, 0] + A[0, :, 2]
    np.testing.assert_allclose(tip, [0, 2], atol=1e-15)
    A = forward_kinematics(rig, [0.0, np.pi / 2], translations=[[1.0, 0], [0, 0]])
    np.testing.assert_allclose(A[0, :, :2] @ [2, 0] + A[0, :, 2], [0, 3], atol=1e-15)  # R_parent (1, 0) = (0, 1)
    A = forward_kinematics(rig, None, translations=[[0, 0], [0.5, 0.25]])  # a root translation moves all
    np.testing.assert_allclose(A[:, :, 2], [[0.5, 0.25], [0.5, 0.25]])


def test_2d_pose_of_a_3d_rig_and_a_cycle():
    rig3 = Rig(joints=[[1., 1, 0], [2, 1, 0]], bones=[[0, 1]])
    np.testing.assert_allclose(forward_kinematics(rig3, [np.pi / 2], dim=2)[0], [[0, -1, 2], [1, 0, 0]],
                               atol=1e-15)
    cycle = Rig(joints=[[0., 0], [1, 0], [0, 1]], bones=[[0, 1], [1, 2], [2, 0]])
    with pytest.raises(RigError, match="cycle"):
        forward_kinematics(cycle, np.zeros(3))


def test_bone_order_puts_every_parent_first_whatever_the_listing():
    """The one bone order (forward kinematics and the viewer's gizmos): level by level, index order within."""
    from bbweights.deform import bone_order

    # A chain listed tip first, with a branch at joint 1 and a second root.
    rig = Rig(joints=[[0., 0], [1, 0], [2, 0], [3, 0], [1, 1], [5, 5], [6, 5]],
              bones=[[2, 3], [1, 2], [0, 1], [1, 4], [5, 6]])
    order = bone_order(rig)
    assert order.tolist() == [2, 4, 1, 3, 0]
    position = np.argsort(order)
    parent = rig.bone_parents()
    assert all(position[p] < position[e] for e, p in enumerate(parent) if p >= 0)
    assert bone_order(Rig(joints=[[0., 0], [1, 1]])).tolist() == []  # point handles only
    cycle = Rig(joints=[[0., 0], [1, 0], [0, 1], [3, 3]], bones=[[0, 1], [1, 2], [2, 0]])
    with pytest.raises(RigError, match="cycle through bone"):
        bone_order(cycle)
