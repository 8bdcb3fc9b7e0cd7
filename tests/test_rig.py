"""Rig validation and boundary conditions: exact tiny cases and every error."""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.errors import RigError
from bbweights.rig import Rig, boundary_conditions
from tests.conftest import DATA, require_data


def grid(n=5):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    return np.column_stack([x.ravel(), y.ravel()])


def test_point_handles_and_column_order():
    rig = Rig(joints=[[0, 0], [1, 1], [0.5, 0.5], [1, 0]], bones=[[2, 3]])
    assert rig.point_handles.tolist() == [0, 1]
    assert rig.n_handles == 3
    assert rig.handle_names() == ["handle 0 (point, joint 0)", "handle 1 (point, joint 1)",
                                  "handle 2 (bone, joints 2->3)"]


def test_handle_names_lead_with_the_weight_column_and_count_joints_from_zero():
    # Joint 3 is the point handle (column 0); bones 0->1 and 1->2 are columns 1 and 2.
    rig = Rig(joints=[[0, 0], [1, 0], [2, 0], [5, 5]], bones=[[0, 1], [1, 2]])
    names = rig.handle_names()
    assert names == ["handle 0 (point, joint 3)", "handle 1 (bone, joints 0->1)", "handle 2 (bone, joints 1->2)"]
    for col, name in enumerate(names):
        assert name.startswith(f"handle {col} (")       # the number --handle N and W[:, N] use
    # Grouped bones: one handle, its bones listed.
    grouped = Rig(joints=[[0, 0], [1, 0], [1, 1], [9, 9]], bones=[[0, 1], [0, 2]], bone_groups=[0, 0])
    assert grouped.handle_names() == ["handle 0 (point, joint 3)", "handle 1 (bones, joints 0->1, 0->2)"]
    # Names from an asset are kept as they are.
    named = Rig(joints=[[0, 0], [1, 0], [2, 0]], bones=[[0, 1], [1, 2]], joint_names=["Hips", "Spine", "Head"])
    assert named.handle_names() == ["Hips", "Spine"]


def test_handle_names_of_a_tgf_count_its_joints_from_zero(tmp_path):
    # The .tgf's joint lines count from 1: its bone "2 4" is joints 1->3 here.
    f = tmp_path / "r.tgf"
    f.write_text("1 0 0 0\n2 1 0 0\n3 2 0 0\n4 1 1 0\n#\n2 4\n#\n")
    rig = Rig.from_file(f)
    assert rig.bones.tolist() == [[1, 3]]
    assert rig.handle_names() == ["handle 0 (point, joint 0)", "handle 1 (point, joint 2)",
                                  "handle 2 (bone, joints 1->3)"]


def test_point_conditions_are_deltas():
    V = grid()
    bcs = boundary_conditions(V, Rig(joints=[[0, 0], [1, 1]]))
    assert bcs.b.tolist() == [0, 24]
    np.testing.assert_array_equal(bcs.bc, np.eye(2))


def test_bone_conditions_cover_the_segment_and_split_shared_joints():
    V = grid()  # spacing 0.25; bones along y = 0 from x = 0 to 0.5 to 1
    rig = Rig(joints=[[0, 0], [0.5, 0], [1, 0], [0, 1]], bones=[[0, 1], [1, 2]])
    bcs = boundary_conditions(V, rig)
    assert bcs.b.tolist() == [0, 1, 2, 3, 4, 20]
    expected = np.array([[0, 1, 0], [0, 1, 0], [0, 0.5, 0.5], [0, 0, 1], [0, 0, 1], [1, 0, 0]], float)
    np.testing.assert_allclose(bcs.bc, expected)
    assert [v.tolist() for v in bcs.handle_vertices] == [[20], [0, 1, 2], [2, 3, 4]]


def test_cage_edges_interpolate_linearly():
    V = grid()
    rig = Rig(joints=[[0, 0], [1, 0]], cage_edges=[[0, 1]])
    bcs = boundary_conditions(V, rig)
    assert bcs.b.tolist() == [0, 1, 2, 3, 4]
    x = V[bcs.b, 0]
    np.testing.assert_allclose(bcs.bc, np.column_stack([1 - x, x]), atol=1e-15)


def test_cage_faces_are_barycentric():
    rng = np.random.default_rng(0)
    A, B, C = np.array([0., 0, 0]), np.array([1., 0, 0]), np.array([0., 1, 0])
    bary = rng.dirichlet([1, 1, 1], size=10)
    inside = bary @ np.stack([A, B, C])
    V = np.vstack([A, B, C, inside, [[0.3, 0.3, 0.5]]])
    rig = Rig(joints=[A, B, C], cage_faces=[[0, 1, 2]])
    bcs = boundary_conditions(V, rig)
    assert bcs.b.tolist() == list(range(13))
    np.testing.assert_allclose(bcs.bc[3:], bary, atol=1e-12)


def test_two_column_rig_on_a_three_column_domain_is_refused():
    with pytest.raises(RigError, match="2-D but the mesh is 3-D"):
        boundary_conditions(np.zeros((3, 3)) + np.eye(3), Rig(joints=[[0, 0]]))


def test_handle_off_the_mesh_reports_its_distance():
    with pytest.raises(RigError, match=r"not on a mesh vertex: the nearest vertex 0 is 0\.1 away"):
        boundary_conditions(grid(), Rig(joints=[[-0.1, 0.0]]))


def test_bone_without_vertices_is_reported():
    with pytest.raises(RigError, match=r"handle 0 \(bone, joints 0->1\) has no mesh vertex"):
        boundary_conditions(grid(), Rig(joints=[[2, 2], [3, 3]], bones=[[0, 1]]))


def test_two_handles_on_one_vertex():
    with pytest.raises(RigError, match="share mesh vertex 0"):
        boundary_conditions(grid(), Rig(joints=[[0, 0], [1e-9, 0]]))
    with pytest.raises(RigError, match="share mesh vertex"):
        boundary_conditions(grid(), Rig(joints=[[0.25, 0], [0, 0], [1, 0]], bones=[[1, 2]]))


@pytest.mark.parametrize("kwargs, message", [
    (dict(joints=np.zeros((0, 2))), "empty"),
    (dict(joints=[[0, 0, 0, 0]]), "2-D or 3-D"),
    (dict(joints=[[0, np.nan]]), "NaN"),
    (dict(joints=[[0, 0], [1, 1]], bones=[[0, 2]]), "refer to joint 2"),
    (dict(joints=[[0, 0], [1, 1]], bones=[[0, -1]]), "refer to joint -1"),
    (dict(joints=[[0, 0], [0, 0]], bones=[[0, 1]]), "zero length"),
    (dict(joints=[[0, 0], [1, 1], [2, 0]], bones=[[0, 1]], cage_edges=[[1, 2]]), "lies on a bone"),
    (dict(joints=[[0, 0], [1, 1]], bones=[[0, 1, 2]]), "shape"),
    (dict(joints=[[0, 0], [1, 1]], bones=[[0.5, 1]]), "integer"),
])
def test_rig_validation(kwargs, message):
    with pytest.raises(RigError, match=message):
        Rig(**kwargs)


def test_bone_parents_follow_the_hierarchy():
    require_data("woody.tgf")
    rig = Rig.from_file(DATA / "woody.tgf")
    parents = rig.bone_parents()
    for e, p in enumerate(parents):
        if p >= 0:
            assert rig.bones[p, 1] == rig.bones[e, 0]
        else:
            assert rig.bones[e, 0] not in rig.bones[:, 1]


def test_round_trip_through_tgf(tmp_path):
    rig = Rig(joints=[[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], bones=[[0, 1], [1, 2]],
              pseudo_edges=[[0, 3]])
    rig.to_file(tmp_path / "r.tgf")
    back = Rig.from_file(tmp_path / "r.tgf")
    np.testing.assert_array_equal(back.joints, rig.joints)
    np.testing.assert_array_equal(back.bones, rig.bones)
    np.testing.assert_array_equal(back.pseudo_edges, rig.pseudo_edges)


def test_bone_samples():
    rig = Rig(joints=[[0, 0], [1, 0]], bones=[[0, 1]])
    pts, owner = rig.bone_samples(3)
    np.testing.assert_allclose(pts, [[0, 0], [1, 0], [0.25, 0], [0.5, 0], [0.75, 0]])
    assert owner.tolist() == [-1, -1, 0, 0, 0]


def test_bone_only_partly_on_a_given_mesh_warns():
    V = grid()
    rig = Rig(joints=[[0, 0], [2, 0]], bones=[[0, 1]])  # half of the bone is off the unit square
    with pytest.warns(UserWarning, match=r"only from 0 to 0\.5 of its length"):
        bcs = boundary_conditions(V, rig)
    assert bcs.b.tolist() == [0, 1, 2, 3, 4]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        boundary_conditions(V, rig, warn_partial=False)


@pytest.mark.parametrize("joints", [["a", "b"], {"x": 1}, [[0, 0], [1]]])
def test_joints_of_the_wrong_type_are_a_rig_error(joints):
    with pytest.raises(RigError, match="joints"):
        Rig(joints=joints)
