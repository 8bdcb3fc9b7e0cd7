"""The .tgf handle graph: shared rigs, flag semantics, round trips, malformed files."""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from bbweights.errors import FormatError, InputError, RigError
from bbweights.io import TGF, read_tgf, write_tgf
from bbweights.rig import Rig

from tests.conftest import shared_file


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def reference_tgf(path: Path):
    """Line-by-line reader with libigl's readTGF rules (sscanf of 'index x y z', then 'i j [b p c]').

    Returns joints (c, 3), every edge E (libigl's E, the tutorials' bones) and the
    flagged lists (bone flag, pseudo flag, cage flag), all 0-based.
    """
    C, E, flags = [], [], []
    section = 0
    for line in path.read_text().split("\n"):
        if line.startswith("#"):
            section += 1
            continue
        t = line.split()
        if not t or section > 1:
            continue
        if section == 0:
            C.append([float(x) for x in t[1:4]])
        else:
            E.append([int(t[0]) - 1, int(t[1]) - 1])
            flags.append([int(x) for x in (t[2:5] + ["0"] * 3)[:3]])
    return np.array(C), np.array(E, dtype=int).reshape(-1, 2), np.array(flags, dtype=int).reshape(-1, 3)


# ---------------------------------------------------------------------------- shared rigs
@pytest.mark.parametrize("name, joints, bones, cage, points", [
    ("woody.tgf", 9, 8, 0, 0),
    ("woody-points.tgf", 9, 0, 0, 9),
    ("woody-cage.tgf", 23, 0, 23, 23),
    ("hand.tgf", 21, 20, 0, 0),
    ("big-buck-bunny.tgf", 21, 20, 0, 0),
    ("bunny-points.tgf", 12, 0, 0, 12),
])
def test_shared_rigs(name, joints, bones, cage, points):
    p = shared_file(name)
    t = read_tgf(p)
    C, E, flags = reference_tgf(p)
    assert t.joints.shape == (joints, 3) and t.bones.shape == (bones, 2) and t.cage_edges.shape == (cage, 2)
    assert t.pseudo_edges.shape == (0, 2)
    assert t.bones.dtype == np.int64 and t.cage_edges.dtype == np.int64
    np.testing.assert_array_equal(t.joints, C)
    if cage:  # flagged file: cage edges are the ones with is_cage set
        np.testing.assert_array_equal(t.cage_edges, E[flags[:, 2] == 1])
    else:     # bare 'i j' lines: every edge is a bone, as libigl's tutorials use E
        np.testing.assert_array_equal(t.bones, E)
    rig = Rig.from_file(p)
    assert len(rig.point_handles) == points and rig.n_handles == points + bones


def test_hand_extra_joint_columns_are_ignored():
    p = shared_file("hand.tgf")
    first = p.read_text().split("\n")[0].split()
    assert len(first) > 4  # the file really carries extra columns
    np.testing.assert_array_equal(read_tgf(p).joints[0], [float(x) for x in first[1:4]])


# ---------------------------------------------------------------------------- flags
JOINTS = "1 0 0 0\n2 1 0 0\n3 2 0 0\n4 3 0 0\n#\n"


@pytest.mark.parametrize("edge, kind", [
    ("1 2", "bones"), ("1 2 1 0 0", "bones"), ("1 2 0 0 0", "bones"), ("1 2 0", "bones"),
    ("1 2 1", "bones"), ("1 2 0 1 0", "pseudo_edges"), ("1 2 0 1", "pseudo_edges"),
    ("1 2 0 0 1", "cage_edges"), ("1 2 1 0 1", "bones"), ("1 2 1 1 0", "bones"),
    ("1 2 0 0 1 9 9 extra", "cage_edges"), ("1\t2\t0 0 1", "cage_edges"),
])
def test_edge_flags(tmp_path, edge, kind):
    t = read_tgf(write(tmp_path / "e.tgf", JOINTS + edge + "\n#\n"))
    for name in ("bones", "pseudo_edges", "cage_edges"):
        expected = [[0, 1]] if name == kind else []
        assert getattr(t, name).tolist() == expected, name


def test_pseudo_and_cage_flags_together(tmp_path):
    t = read_tgf(write(tmp_path / "e.tgf", JOINTS + "1 2 0 1 1\n3 4 0 0 1\n#\n"))
    assert t.pseudo_edges.tolist() == [[0, 1]] and t.cage_edges.tolist() == [[0, 1], [2, 3]]
    assert t.bones.shape == (0, 2)


def test_sections_blank_lines_and_trailing_content(tmp_path):
    text = "\n1 0 0 0\n\n2 1 0 0\n  # joints end\n\n2 1\n#\n3 4 5 this is ignored\n"
    t = read_tgf(write(tmp_path / "s.tgf", text))
    assert t.joints.shape == (2, 3) and t.bones.tolist() == [[1, 0]]
    no_edges = read_tgf(write(tmp_path / "p.tgf", "1 0 0 0\n2 1 1 1\n#\n"))
    assert no_edges.bones.shape == (0, 2)
    with pytest.warns(UserWarning, match="no '#' line, so the file is read as 2 joints and no edges"):
        no_marks = read_tgf(write(tmp_path / "n.tgf", "1 0 0 0\n2 1 1 1"))
    assert no_marks.joints.shape == (2, 3) and no_marks.bones.shape == (0, 2)


def test_two_dimensional_joints(tmp_path):
    t = read_tgf(write(tmp_path / "2d.tgf", "1 0.5 1.5\n2 2.5 3.5\n#\n1 2\n#\n"))
    assert t.joints.tolist() == [[0.5, 1.5], [2.5, 3.5]]
    assert Rig(joints=t.joints, bones=t.bones).dim == 2


def test_nan_joint_passes_through_to_the_rig(tmp_path):
    t = read_tgf(write(tmp_path / "nan.tgf", "1 nan 0 0\n2 1 0 0\n#\n#\n"))
    assert np.isnan(t.joints[0, 0])
    with pytest.raises(RigError, match="NaN"):
        Rig(joints=t.joints)


# ---------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("dim", [2, 3])
def test_round_trip(tmp_path, dim):
    rng = np.random.default_rng(dim)
    C = rng.standard_normal((7, dim)) * 1e3 + 1 / 3
    BE = np.array([[0, 1], [1, 2]])
    PE = np.array([[2, 3]])
    CE = np.array([[4, 5], [5, 6], [6, 4]])
    saved = [a.copy() for a in (C, BE, PE, CE)]
    p = tmp_path / "r.tgf"
    write_tgf(p, C, bones=BE, cage_edges=CE, pseudo_edges=PE)
    for a, b in zip((C, BE, PE, CE), saved):
        np.testing.assert_array_equal(a, b)
    t = read_tgf(p)
    np.testing.assert_array_equal(t.joints[:, :dim], C)  # exact: repr round trip
    assert t.joints.shape == (7, 3)
    if dim == 2:
        np.testing.assert_array_equal(t.joints[:, 2], 0.0)
    np.testing.assert_array_equal(t.bones, BE)
    np.testing.assert_array_equal(t.pseudo_edges, PE)
    np.testing.assert_array_equal(t.cage_edges, CE)
    # libigl's rules read the same file: flags 1 0 0 / 0 1 0 / 0 0 1, every line 'index x y z'.
    C_ref, E_ref, flags = reference_tgf(p)
    np.testing.assert_array_equal(C_ref, t.joints)
    np.testing.assert_array_equal(E_ref[flags[:, 0] == 1], BE)
    assert os.listdir(tmp_path) == ["r.tgf"]


def test_rig_to_file_and_back(tmp_path):
    rig = Rig(joints=[[0, 0], [1, 0], [2, 1], [5, 5]], bones=[[0, 1], [1, 2]])
    rig.to_file(tmp_path / "rig.tgf")
    back = Rig.from_file(tmp_path / "rig.tgf")
    np.testing.assert_array_equal(back.joints[:, :2], rig.joints)
    np.testing.assert_array_equal(back.bones, rig.bones)
    assert back.point_handles.tolist() == [3]


def test_igl_binding_reads_our_file_if_it_has_a_reader(tmp_path):
    igl = pytest.importorskip("igl")
    reader = getattr(igl, "readTGF", None) or getattr(igl, "read_tgf", None)
    if reader is None:
        pytest.skip("this libigl Python binding has no TGF reader; reference_tgf mirrors its rules instead")
    p = tmp_path / "r.tgf"
    write_tgf(p, np.eye(3), bones=[[0, 1]], cage_edges=None)
    C, E = reader(str(p))[:2]
    np.testing.assert_array_equal(C, np.eye(3))
    np.testing.assert_array_equal(E, [[0, 1]])


# ---------------------------------------------------------------------------- malformed files
@pytest.mark.parametrize("text, line, match", [
    ("1 0 0 0\n2 1 x 0\n#\n#\n", 2, "expected a joint line 'index x y z'"),
    ("1 0 0 0\n2 1\n#\n#\n", 2, "expected a joint line"),
    ("1 0 0 0\n3 1 0 0\n#\n#\n", 2, "joint index 3 out of order: expected 2"),
    ("0 0 0 0\n#\n#\n", 1, "joint index 0 out of order: expected 1"),
    ("1.5 0 0 0\n#\n#\n", 1, "expected a joint line"),
    ("1 0 0 0\n2 1 0\n#\n#\n", 2, "2 coordinates but the first joint has 3"),
    ("1 0 0\n2 1 0 0\n#\n#\n", 2, "3 coordinates but the first joint has 2"),
    ("1 0 0 0\n2 1 0 0\n#\n1 3\n#\n", 4, "joint 3, but the joints are numbered 1..2"),
    ("1 0 0 0\n2 1 0 0\n#\n1 2\n0 2\n#\n", 5, "joint 0"),
    ("1 0 0 0\n2 1 0 0\n#\n1\n#\n", 4, "expected an edge line"),
    ("1 0 0 0\n2 1 0 0\n#\n1 b\n#\n", 4, "expected integers in the edge line"),
    ("1 0 0 0\n2 1 0 0\n#\n1 2 yes 0 0\n#\n", 4, "expected integers in the edge line"),
    ("#\n#\n", 1, "no joint lines"),
])
def test_malformed_files_name_file_and_line(tmp_path, text, line, match):
    p = write(tmp_path / "bad.tgf", text)
    with pytest.raises(FormatError, match=match) as info:
        read_tgf(p)
    assert str(info.value).startswith(f"{p}:{line}: ")


def test_empty_and_missing_files(tmp_path):
    with pytest.raises(FormatError, match="no joint lines"):
        read_tgf(write(tmp_path / "empty.tgf", ""))
    with pytest.raises(FormatError, match="cannot read"):
        read_tgf(tmp_path / "missing.tgf")


@pytest.mark.parametrize("kwargs, match", [
    (dict(joints=np.zeros((0, 3))), "c >= 1"),
    (dict(joints=np.zeros((2, 4))), r"\(c, 2\) or \(c, 3\)"),
    (dict(joints=np.zeros((2, 3)), bones=[[0, 2]]), "bones refer to joint 2"),
    (dict(joints=np.zeros((2, 3)), cage_edges=[[0, 1, 1]]), r"cage_edges must have shape \(k, 2\)"),
    (dict(joints=np.zeros((2, 3)), pseudo_edges=[[0, 0.5]]), "integer"),
])
def test_write_rejects_bad_rigs(tmp_path, kwargs, match):
    with pytest.raises(RigError, match=match):
        write_tgf(tmp_path / "x.tgf", **kwargs)
    assert os.listdir(tmp_path) == []


def test_a_file_without_hash_lines_warns_and_holds_joints_only(tmp_path):
    with pytest.warns(UserWarning, match=r"no '#' line, so the file is read as 3 joints and no edges; a \.tgf file "
                                         r"lists its joints, a line '#'"):
        t = read_tgf(write(tmp_path / "p.tgf", "1 0 0 0\n2 1 0 0\n3 2 0 0\n"))
    assert t.joints.shape == (3, 3) and t.bones.shape == t.cage_edges.shape == (0, 2)


@pytest.mark.parametrize("text, line, match", [
    ("1 0 0 0\n2 1 0 0\n1 2\n", 3, "expected a joint line 'index x y z' \\(or 'index x y'\\), found '1 2'"),
    ("1 0 0 0\n2 1 0 0\n1 2 1 0 0\n", 3, "joint index 1 out of order: expected 3"),
])
def test_edge_lines_without_a_hash_line_name_the_missing_line(tmp_path, text, line, match):
    p = write(tmp_path / "e.tgf", text)
    with pytest.raises(FormatError, match=match + r".*the file has no '#' line ending the joints") as info:
        read_tgf(p)
    assert info.value.line == line


@pytest.mark.parametrize("path", [["a.tgf"], {"a": 1}, None, 3.5])
def test_a_path_of_the_wrong_type_is_an_input_error(tmp_path, path):
    with pytest.raises(InputError, match=f"path must be a file path .*got {type(path).__name__}"):
        read_tgf(path)
    with pytest.raises(InputError, match=f"got {type(path).__name__}"):
        write_tgf(path, [[0, 0, 0]])
    with pytest.raises(InputError, match=f"got {type(path).__name__}"):
        Rig.from_file(path)


@pytest.mark.parametrize("joints", ["ab", ["a", "b"], {"a": 1}, [[0, 0], [1]]])
def test_joints_that_are_not_numbers_are_a_rig_error(tmp_path, joints):
    with pytest.raises(RigError, match="joints must be an array of numbers"):
        TGF(joints=joints)
    with pytest.raises(RigError, match="joints must be an array of numbers"):
        write_tgf(tmp_path / "x.tgf", joints)


@pytest.mark.parametrize("index, shown", [(2**63, "9223372036854775808"), (2**64, "18446744073709551616"),
                                          (1e30, "1e+30")])
def test_an_edge_index_past_int64_is_reported_as_given(index, shown):
    with pytest.raises(RigError, match=rf"^bones refer to joint {re.escape(shown)}, but there are joints 0\.\.1$"):
        TGF(joints=np.zeros((2, 3)), bones=[[0, index]])


def test_tgf_dataclass_normalises_and_checks():
    t = TGF(joints=[[0, 0, 0], [1, 0, 0]], bones=np.array([[0.0, 1.0]]))
    assert t.bones.dtype == np.int64 and t.pseudo_edges.shape == (0, 2)
    with pytest.raises(RigError, match="joint 5"):
        TGF(joints=[[0, 0, 0]], cage_edges=[[0, 5]])
