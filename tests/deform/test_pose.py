"""Handle transforms of a rig and poses read from matrix files."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from bbweights.deform import forward_kinematics, handle_transforms, identity_transforms, read_pose, stack_transforms
from bbweights.errors import FormatError, InputError
from bbweights.io import read_matrix, write_matrix
from bbweights.rig import Rig

from .conftest import hand

# Point handles 1 and 4 (joints on no bone), bones 0-2 (child) and 2-3 (grandchild): m = 2 + 2 columns.
MIXED = Rig(joints=[[0., 0], [5, 5], [1, 0], [2, 0], [-3, 1]], bones=[[0, 2], [2, 3]])


def test_columns_are_point_handles_then_bones():
    A = handle_transforms(MIXED, rotations=[np.pi / 2, 0], translations=[[1., 2], [3, 4]])
    np.testing.assert_allclose(A[:2], [[[1, 0, 1], [0, 1, 2]], [[1, 0, 3], [0, 1, 4]]])
    np.testing.assert_allclose(A[2:], forward_kinematics(MIXED, [np.pi / 2, 0]), atol=0)
    np.testing.assert_array_equal(handle_transforms(MIXED), identity_transforms(4, 2))
    # (m, d) translations: point rows then each bone's dT.
    t = np.array([[1., 0], [0, 0], [0, 0], [0, 1]])
    A = handle_transforms(MIXED, translations=t)
    np.testing.assert_allclose(A[0, :, 2], [1, 0])
    np.testing.assert_allclose(A[3], forward_kinematics(MIXED, None, t[2:])[1])


def test_point_transforms_and_refusals():
    P = identity_transforms(2, 2)
    P[1, :, :2] = [[0, -1], [1, 0]]
    np.testing.assert_array_equal(handle_transforms(MIXED, point_transforms=P)[:2], P)
    with pytest.raises(InputError, match="either translations or point_transforms"):
        handle_transforms(MIXED, translations=np.ones((2, 2)), point_transforms=P)
    with pytest.raises(InputError, match=r"\(2, 2\) \(one per point handle\) or \(4, 2\)"):
        handle_transforms(MIXED, translations=np.ones((3, 2)))
    with pytest.raises(InputError, match="no bones"):
        handle_transforms(Rig(joints=[[0., 0]]), rotations=[0.3])


def test_read_the_hand_pose_in_every_layout(tmp_path):
    _, rig, _, pose_path = hand()
    q = read_matrix(pose_path)
    assert q.shape == (80, 1)  # libigl's column of quaternions
    A = read_pose(pose_path, rig)
    np.testing.assert_array_equal(A, handle_transforms(rig, rotations=q.reshape(20, 4)))
    write_matrix(tmp_path / "rows.csv", q.reshape(20, 4))
    np.testing.assert_array_equal(read_pose(tmp_path / "rows.csv", rig), A)
    write_matrix(tmp_path / "T.dmat", stack_transforms(A))  # libigl's LBS T, (m (d+1), d)
    np.testing.assert_allclose(read_pose(tmp_path / "T.dmat", rig), A, rtol=0, atol=1e-15)


def test_read_2d_angles_and_point_translations(tmp_path):
    write_matrix(tmp_path / "angles.npy", [[np.pi / 2], [0.0]])
    np.testing.assert_allclose(read_pose(tmp_path / "angles.npy", MIXED)[2:],
                               forward_kinematics(MIXED, [np.pi / 2, 0]), atol=1e-15)
    write_matrix(tmp_path / "moves.npy", [[1., 2], [3, 4]])
    np.testing.assert_array_equal(read_pose(tmp_path / "moves.npy", MIXED)[:2, :, 2], [[1, 2], [3, 4]])
    # A 3-D .tgf rig posed in its plane.
    rig3 = Rig(joints=[[0., 0, 0], [1, 0, 0]], bones=[[0, 1]])
    write_matrix(tmp_path / "z.dmat", [[0, 0, 1, 0]])
    np.testing.assert_allclose(read_pose(tmp_path / "z.dmat", rig3, dim=2), [[[-1, 0, 0], [0, -1, 0]]], atol=1e-15)


@pytest.mark.parametrize("values, match", [
    (np.ones((3, 3)), r"must be \(2, 4\) or \(8, 1\) quaternions.*\(2, 2\) translations.*\(12, 2\) stacked.*3 x 3"),
    (np.array([[0, 0, 0, 0], [0, 0, 0, 1.]]), "quaternion 0 is zero"),
    (np.array([[0, 0, np.nan, 1], [0, 0, 0, 1.]]), r"NaN or infinite value \(row 1, column 3\)"),
    (np.array([[0, 0, 1, 1], [1, 0, 0, 1.]]), "not a rotation about z"),
])
def test_bad_pose_files(tmp_path, values, match):
    path = tmp_path / "bad.dmat"
    write_matrix(path, values)
    with pytest.raises(FormatError, match=match) as info:
        read_pose(path, MIXED)
    assert str(info.value).startswith(f"{path}: ")


def test_angles_in_degrees_warn(tmp_path):
    """A 2-D angle beyond two full turns is almost surely degrees: the pose is used, with a warning saying so."""
    path = tmp_path / "degrees.dmat"
    write_matrix(path, [[90.0], [-45.0]])
    with pytest.warns(UserWarning, match=r"degrees\.dmat: bone 0 turns by 90 radians, 14\.3 full turns \(2 of 2 "
                                         r"angles exceed 4 pi\): pose angles are radians.*1\.5708 radians"):
        A = read_pose(path, MIXED)
    np.testing.assert_allclose(A[2:], forward_kinematics(MIXED, [90.0, -45.0]), atol=1e-12)
    write_matrix(path, [[4 * np.pi], [-2 * np.pi]])  # two full turns are still radians
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_pose(path, MIXED)
