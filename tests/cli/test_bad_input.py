"""Bad input to ``bbw weights`` (and to every other command): exit status 2, one ``bbw: error:`` line, nothing written.

Every case builds its input in ``tmp_path`` and names the output ``out.dmat``
there; the contract checked for each: exit status 2, exactly one line on
stderr starting with ``bbw: error:`` that names the problem (and file and
line for parse errors), no traceback, and no file at the ``-o`` path (nor any
temporary file left beside it). Runs with ``--quiet`` must print that line
alone; without it, only progress lines may come before it.
"""
from __future__ import annotations

import builtins
import errno
import io
import os
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from bbweights.cli import main
from bbweights.io import read_matrix, read_tgf, write_matrix, write_mesh, write_tgf
from tests.conftest import shared_file

from .test_cli import PROGRESS_LINE, sphere_surface, square_case, surface_case

UNIT_SQUARE_V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
UNIT_SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def check_error(result, out: Path, *patterns: str, quiet: bool) -> str:
    """Assert the error contract; return the error line."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output
    lines = result.stderr.splitlines()
    errors = [line for line in lines if line.startswith("bbw: error:")]
    assert len(errors) == 1, lines
    if quiet:
        assert lines == errors, lines
    else:
        assert lines[-1] == errors[0] and all(PROGRESS_LINE.match(line) for line in lines[:-1]), lines
    assert result.stdout == ""
    assert errors[0].isprintable(), repr(errors[0])  # no raw control characters from the file
    for pattern in patterns:
        assert re.search(pattern, errors[0]), (pattern, errors[0])
    assert not out.exists(), "a failed run wrote its output"
    if out.parent.exists():
        assert not [p.name for p in out.parent.iterdir() if "partial" in p.name or ".tmp" in p.name]
    return errors[0]


def square_mesh(folder: Path) -> Path:
    path = folder / "sq.obj"
    write_mesh(path, UNIT_SQUARE_V, F=UNIT_SQUARE_F)
    return path


def corner_rig(folder: Path) -> Path:
    path = folder / "corners.tgf"
    write_tgf(path, [[0., 0, 0], [1, 1, 0]])
    return path


def cube_tets() -> tuple[np.ndarray, np.ndarray]:
    """The unit cube split into 5 positive tetrahedra."""
    V = np.array([[x, y, z] for x in (0., 1) for y in (0., 1) for z in (0., 1)])
    T = np.array([[0, 1, 2, 4], [1, 3, 2, 7], [1, 2, 4, 7], [1, 4, 5, 7], [2, 4, 6, 7]])
    X = V[T]
    vol = np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), X[:, 3] - X[:, 0])
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    return V, T


# ---------------------------------------------------------------------- the cases
# Each builds its input in the folder and returns (arguments before -o, regexes the error line must match).
def missing_mesh(d):
    return [d / "nope.obj", "--handles", corner_rig(d)], [r"nope\.obj", r"No such file|cannot read"]


def missing_rig(d):
    return [square_mesh(d), "--handles", d / "nope.tgf"], [r"nope\.tgf", r"No such file|cannot read"]


def unknown_extension(d):
    (d / "shape.xyz").write_text("0 0 0\n")
    return [d / "shape.xyz", "--handles", corner_rig(d)], [r"shape\.xyz", r"unknown mesh format '\.xyz'"]


def malformed_obj(d):
    (d / "bad.obj").write_text("v 0 0 0\nv 1 0 0\n# a comment\nv 1 x 0\nf 1 2 3\n")
    return [d / "bad.obj", "--handles", corner_rig(d)], [re.escape(f"{d / 'bad.obj'}:4:"), r"'1 x 0'"]


def malformed_obj_face(d):
    (d / "badf.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n")
    return [d / "badf.obj", "--handles", corner_rig(d)], [re.escape(f"{d / 'badf.obj'}:4:"), r"3 vertex indices"]


def binary_garbage_obj(d):
    (d / "garbage.obj").write_bytes(b"v 0 0 0\nv 1 0 0\nv \x00\x1b[31m\xff 1\nf 1 2 3\n")
    return [d / "garbage.obj", "--handles", corner_rig(d)], [re.escape(f"{d / 'garbage.obj'}:3:"), r"\\x00"]


def obj_index_out_of_range(d):
    (d / "range.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 3 9\n")
    return [d / "range.obj", "--handles", corner_rig(d)], [re.escape(f"{d / 'range.obj'}:5:"), r"vertex 9"]


def malformed_tgf(d):
    (d / "bad.tgf").write_text("1 0 0 0\n2 1 one 0\n#\n#\n")
    return [square_mesh(d), "--handles", d / "bad.tgf"], [re.escape(f"{d / 'bad.tgf'}:2:"), r"'2 1 one 0'"]


def tgf_edge_out_of_range(d):
    (d / "edge.tgf").write_text("1 0 0 0\n2 1 1 0\n#\n1 2\n1 5\n#\n")
    return [square_mesh(d), "--handles", d / "edge.tgf"], [re.escape(f"{d / 'edge.tgf'}:5:"), r"joint 5",
                                                           r"1\.\.2"]


def nan_coordinate(d):
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    return [d / "nan.obj", "--handles", corner_rig(d)], [r"nan\.obj", r"NaN", r"vertex 2"]


def nan_joint(d):
    (d / "nan.tgf").write_text("1 0 0 0\n2 nan 1 0\n#\n#\n")
    return [square_mesh(d), "--handles", d / "nan.tgf"], [r"nan\.tgf", r"NaN", r"joint 1"]


def degenerate_triangle(d):
    V = np.vstack([UNIT_SQUARE_V, [[2., 0, 0]]])
    write_mesh(d / "degen.obj", V, F=np.vstack([UNIT_SQUARE_F, [[0, 1, 4]]]))
    return [d / "degen.obj", "--handles", corner_rig(d)], [r"degen\.obj", r"degenerate", r"element 2"]


def inverted_tet(d):
    V, T = cube_tets()
    T[3] = T[3][[1, 0, 2, 3]]
    write_mesh(d / "inv.mesh", V, T=T)
    write_tgf(d / "c.tgf", [[0., 0, 0], [1, 1, 1]])
    return [d / "inv.mesh", "--handles", d / "c.tgf"], [r"inv\.mesh", r"inverted", r"element 3"]


def open_surface(d):
    # TetGen needs a closed surface (the default domain carves a volume out of an open one instead).
    V, F = sphere_surface(60)
    write_mesh(d / "open.obj", V, F=F[1:])
    write_tgf(d / "o.tgf", [[0., 0, 0]])
    return [d / "open.obj", "--handles", d / "o.tgf", "--domain", "tetgen"], [r"open\.obj", r"not closed", r"tet"]


def point_outside_2d(d):
    write_tgf(d / "far.tgf", [[0., 0, 0], [3, 0.5, 0]])
    # The nearest vertex of the square to (3, 0.5) is a corner, sqrt(4 + 0.25) away.
    distance = f"{np.hypot(2.0, 0.5):.6g}"
    return [square_mesh(d), "--handles", d / "far.tgf"], [r"far\.tgf", r"handle 1 \(point, joint 1\)", re.escape(distance)]


def point_outside_3d_surface(d):
    # Every handle outside: nothing to weight (one handle outside of several gets a zero column instead).
    case = surface_case(d)
    write_tgf(d / "far.tgf", [[0., 0, 2], [0, 0, 3]])
    return [case.mesh, "--handles", d / "far.tgf"], [r"far\.tgf", r"every handle lies outside", r"handle 0 \(point, joint 0\)"]


def points_on_one_vertex(d):
    write_tgf(d / "same.tgf", [[0., 0, 0], [1, 1, 0], [1e-9, 0, 0]])
    return [square_mesh(d), "--handles", d / "same.tgf"], [r"same\.tgf", r"share mesh vertex 0"]


def zero_length_bone(d):
    write_tgf(d / "zero.tgf", [[0.5, 0.5, 0], [0.5, 0.5, 0]], bones=[[0, 1]])
    return [square_mesh(d), "--handles", d / "zero.tgf"], [r"zero\.tgf", r"bone 0", r"zero length"]


def rig_without_joints(d):
    (d / "empty.tgf").write_text("#\n1 2\n#\n")
    return [square_mesh(d), "--handles", d / "empty.tgf"], [re.escape(f"{d / 'empty.tgf'}:1:"), r"no joint"]


def empty_rig_file(d):
    (d / "empty.tgf").write_text("")
    return [square_mesh(d), "--handles", d / "empty.tgf"], [r"empty\.tgf", r"no joint"]


def partition_of_unity_harmonic(d):
    return ([square_mesh(d), "--handles", corner_rig(d), "--method", "harmonic", "--partition-of-unity"],
            [r"--partition-of-unity", r"harmonic"])


def raw_biharmonic(d):
    return ([square_mesh(d), "--handles", corner_rig(d), "--method", "biharmonic", "--raw"],
            [r"--raw", r"biharmonic"])


def remesh_3d(d):
    case = surface_case(d)
    return [case.mesh, "--handles", case.rig, "--remesh"], [r"--remesh", r"2-D"]


def tetgen_switches_without_p(d):
    # TetGen itself would crash the process on these (segmentation fault), so bbw refuses them.
    case = surface_case(d)
    return [case.mesh, "--handles", case.rig, "--tetgen", "z"], [r"--tetgen 'z'", r"'p'"]


def tetgen_help_switch(d):
    case = surface_case(d)
    return [case.mesh, "--handles", case.rig, "--tetgen", "pq2Yh"], [r"--tetgen 'pq2Yh'"]


def tetgen_with_a_carved_volume(d):
    case = surface_case(d)
    return ([case.mesh, "--handles", case.rig, "--domain", "volume", "--tetgen", "pq1.5Y"],
            [r"--tetgen does not apply to --domain volume"])


def malformed_ply(d):
    (d / "bad.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n0 0\n\xff\n")
    return [d / "bad.ply", "--handles", corner_rig(d)], [r"bad\.ply"]


def unknown_weights_format(d):
    return [square_mesh(d), "--handles", corner_rig(d), "--json", d / "r.json"], [r"out\.txt", r"'\.txt'"]


def tets_to_a_surface_format(d):
    # Found only after the solve (the domain is made of tetrahedra): still nothing may be written.
    case = surface_case(d)
    return ([case.mesh, "--handles", case.rig, "--volume", d / "vol.obj", "--json", d / "r.json"],
            [r"vol\.obj", r"tetrahedra"])


def volume_overwrites_the_mesh(d):
    case = square_case(d)
    return [case.mesh, "--handles", case.rig, "--volume", case.mesh], [r"--volume", r"input mesh"]


def volume_weights_are_the_output(d):
    case = square_case(d)
    return [case.mesh, "--handles", case.rig, "--volume", d / "out.mesh"], [r"out\.dmat", r"both write"]


def plane_soup(d):
    # A flat square standing in space (not a 2-D mesh: its z varies): no volume to carve.
    V = np.array([[0., 0, 0], [1, 1, 0], [1, 1, 1], [0, 0, 1]])
    write_mesh(d / "plane.obj", V, F=np.array([[0, 1, 2], [0, 2, 3]]))
    write_tgf(d / "p.tgf", [[0.5, 0.5, 0.5]])
    return [d / "plane.obj", "--handles", d / "p.tgf"], [r"plane\.obj", r"enclose no volume", r"--domain surface"]


def line_soup(d):
    V = np.array([[0., 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3]])  # a line in space
    write_mesh(d / "line.obj", V, F=np.array([[0, 1, 2], [1, 2, 3]]))
    write_tgf(d / "l.tgf", [[1.0, 0, 0]])
    return [d / "line.obj", "--handles", d / "l.tgf"], [r"line\.obj", r"positive area"]


def infinite_coordinate_3d(d):
    (d / "inf.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 inf\nf 1 2 3\nf 1 2 4\n")
    write_tgf(d / "i.tgf", [[0.1, 0.1, 0.1]])
    return [d / "inf.obj", "--handles", d / "i.tgf"], [r"inf\.obj", r"NaN or infinite", r"vertex 3"]


def empty_mesh_file(d):
    (d / "empty.obj").write_text("")
    return [d / "empty.obj", "--handles", corner_rig(d)], [r"empty\.obj", r"no vertices|empty"]


def rig_outside_a_soup(d):
    # An open sphere (a soup TetGen cannot fill) and a rig far away from it: nothing left to weight.
    V, F = sphere_surface(60)
    write_mesh(d / "open.obj", V, F=F[1:])
    write_tgf(d / "far.tgf", [[5., 5, 5], [6, 6, 6]], bones=[[0, 1]])
    return [d / "open.obj", "--handles", d / "far.tgf"], [r"far\.tgf", r"every handle lies outside the volume"]


def domain_for_a_2d_mesh(d):
    return [square_mesh(d), "--handles", corner_rig(d), "--domain", "volume"], [r"--domain volume",
                                                                                r"3-D triangle surfaces"]


def _crossing_woody_cage(d, *method):
    # woody-cage.tgf's polygon visited 2, 1, 0, 3, ..., 22 (0-based): edges 0 -> 3 and 22 -> 2 cross.
    mesh, rig = shared_file("woody-cage.obj"), read_tgf(shared_file("woody-cage.tgf"))
    order = np.array([2, 1, 0, *range(3, 23)])
    write_tgf(d / "crossed.tgf", rig.joints, cage_edges=np.column_stack([order, np.roll(order, -1)]))
    return [mesh, "--handles", d / "crossed.tgf", *method], [r"crossed\.tgf", r"cage edges cross",
                                                             r"cage edge 2 \(joints 0 -> 3\) and cage edge 22"]


def crossing_cage_mvc(d):
    return _crossing_woody_cage(d, "--method", "mvc")


def crossing_cage_bbw(d):
    return _crossing_woody_cage(d)


def duplicated_triangle_2d(d):
    write_mesh(d / "dup.obj", UNIT_SQUARE_V, F=np.vstack([UNIT_SQUARE_F, [[0, 2, 1]]]))
    return [d / "dup.obj", "--handles", corner_rig(d)], [r"dup\.obj", r"not manifold",
                                                         r"element 2 \[0, 2, 1\] repeats element 0"]


CASES = [missing_mesh, missing_rig, unknown_extension, malformed_obj, malformed_obj_face, binary_garbage_obj,
         obj_index_out_of_range,
         malformed_tgf, tgf_edge_out_of_range, nan_coordinate, nan_joint, degenerate_triangle, inverted_tet,
         open_surface, point_outside_2d, point_outside_3d_surface, points_on_one_vertex, zero_length_bone,
         rig_without_joints, empty_rig_file, partition_of_unity_harmonic, raw_biharmonic, remesh_3d,
         tetgen_switches_without_p, tetgen_help_switch, tetgen_with_a_carved_volume, malformed_ply,
         unknown_weights_format, tets_to_a_surface_format, volume_overwrites_the_mesh,
         volume_weights_are_the_output, plane_soup, line_soup, infinite_coordinate_3d, empty_mesh_file,
         rig_outside_a_soup, domain_for_a_2d_mesh, crossing_cage_mvc, crossing_cage_bbw, duplicated_triangle_2d]
OUTPUT_NAME = {unknown_weights_format: "out.txt"}


@pytest.mark.parametrize("quiet", [True, False], ids=["quiet", "verbose"])
@pytest.mark.parametrize("case", CASES, ids=[c.__name__ for c in CASES])
def test_bad_input(case, quiet, tmp_path):
    args, patterns = case(tmp_path)
    out = tmp_path / OUTPUT_NAME.get(case, "out.dmat")
    result = invoke(["weights", *args, "-o", out, *(["-q"] if quiet else [])])
    check_error(result, out, *patterns, quiet=quiet)
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "vol.obj").exists()


def test_missing_output_folder_is_not_created(tmp_path):
    case = square_case(tmp_path)
    out = tmp_path / "no" / "such" / "folder" / "w.dmat"
    result = invoke(["weights", case.mesh, "--handles", case.rig, "-o", out])
    check_error(result, out, r"does not exist", re.escape(str(tmp_path / "no" / "such" / "folder")), quiet=True)
    assert not (tmp_path / "no").exists()
    for flag in ("--json", "--volume"):
        other = tmp_path / "nowhere" / ("r.json" if flag == "--json" else "v.mesh")
        result = invoke(["weights", case.mesh, "--handles", case.rig, "-o", tmp_path / "w.dmat", flag, other])
        check_error(result, tmp_path / "w.dmat", r"does not exist", r"nowhere", quiet=True)


def test_failed_run_leaves_an_existing_output_untouched(tmp_path):
    case = surface_case(tmp_path)
    out = tmp_path / "w.dmat"
    out.write_text("previous weights\n")
    result = invoke(["weights", case.mesh, "--handles", case.rig, "-o", out, "--volume", tmp_path / "v.stl", "-q"])
    assert result.exit_code == 2 and result.stderr.startswith("bbw: error:")
    assert out.read_text() == "previous weights\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.obj", "ball.tgf", "w.dmat"]


def test_bone_partly_outside_a_closed_surface_warns_and_succeeds(tmp_path):
    case = surface_case(tmp_path)
    write_tgf(tmp_path / "long.tgf", [[-0.5, 0, 0], [0.5, 0.1, 0], [0, 0, -0.5], [0, 0, 1.5]], bones=[[2, 3]])
    out = tmp_path / "w.dmat"
    for _ in range(2):  # the warning shows on every run, not only the first in a process
        result = invoke(["weights", case.mesh, "--handles", tmp_path / "long.tgf", "-o", out, "-q"])
        assert result.exit_code == 0, result.output
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("bbw: warning:"), lines
        assert re.search(r"bone 0 .*outside", lines[0])
        W = read_matrix(out)
        assert W.shape == (len(case.V), 3)
        np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
        # The bone's inside part carries its weight: the vertex nearest the tip's inside end (top pole).
        top = int(np.argmax(case.V[:, 2]))
        assert W[top, 2] > 0.9
    result = invoke(["weights", case.mesh, "--handles", tmp_path / "long.tgf", "-o", out])
    assert [line for line in result.stderr.splitlines() if not PROGRESS_LINE.match(line)] == [lines[0]]


def test_a_rig_files_warning_shows_once(tmp_path):
    """A .tgf without '#' lines is read once: its warning is one line, and the run goes on."""
    case = surface_case(tmp_path)
    (tmp_path / "points.tgf").write_text("1 0 0 0\n2 0 0 0.5\n")
    out = tmp_path / "w.dmat"
    result = invoke(["weights", case.mesh, "--handles", tmp_path / "points.tgf", "-o", out, "-q"])
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("bbw: warning:") and "no '#' line" in lines[0], lines
    assert read_matrix(out).shape == (len(case.V), 2)


def test_click_usage_errors_exit_2(tmp_path):
    case = square_case(tmp_path)
    for args in (["weights", case.mesh, "-o", tmp_path / "w.dmat"],  # no --handles
                 ["weights", case.mesh, "--handles", case.rig, "-o", tmp_path / "w.dmat", "--method", "nope"]):
        result = invoke(args)
        assert result.exit_code == 2 and "Traceback" not in result.output
        assert not (tmp_path / "w.dmat").exists()


def test_demo_output_folder_under_a_file(tmp_path):
    (tmp_path / "file").write_text("")
    result = invoke(["demo", "-o", tmp_path / "file" / "demo", "-q"])
    assert result.exit_code == 2
    assert result.stderr.splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith("bbw: error:") and "file" in result.stderr


# ---------------------------------------------------------------------- every command: the same contract
# Each case builds its inputs in the folder and returns (the whole command line, regexes the error line must
# match). The run must leave the folder as it found it: nothing written, replaced or left behind.
def _square(d, scale: float = 1.0):
    """The unit square of square_case (a mesh and a rig of 2 point handles and a bone), scaled."""
    case = square_case(d)
    if scale != 1.0:
        write_mesh(case.mesh, case.V * scale, F=case.elements)
        write_tgf(case.rig, np.asarray(case.joints) * scale, bones=case.bones)
    return case


def _deform_inputs(d, scale: float = 1.0):
    """``--handles``, ``--weights`` and ``--pose`` (angles) of the square for ``bbw deform``."""
    case = _square(d, scale)
    n, m = len(case.V), 3
    write_matrix(d / "w.dmat", np.full((n, m), 1 / m))
    write_matrix(d / "pose.dmat", [[0.3]])
    return case, ["--handles", case.rig, "--weights", d / "w.dmat"]


# Click's usage errors: bad values, ranges, choices and paths, missing and unknown arguments.
def usage_unknown_method(d):
    case = _square(d)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat", "--method", "nope"],
            [r"Invalid value for '--method'", r"got 'nope'", r"see 'bbw weights --help'$"])


def usage_order_0(d):
    case = _square(d)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat", "--order", "0"],
            [r"'--order'", r"0 is not in the range"])


def usage_order_7(d):
    case = _square(d)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat", "--order", "7"],
            [r"'--order'", r"7 is not in the range"])


def usage_output_is_a_folder(d):
    case = _square(d)
    (d / "folder.dmat").mkdir()
    return ["weights", case.mesh, "--handles", case.rig, "-o", d / "folder.dmat"], [r"'--output'", r"is a directory"]


def usage_mesh_is_a_folder(d):
    case = _square(d)
    (d / "shape.obj").mkdir()
    return (["weights", d / "shape.obj", "--handles", case.rig, "-o", d / "out.dmat"],
            [r"'MESH'", r"shape\.obj", r"is a directory"])


def usage_missing_handles(d):
    case = _square(d)
    return ["weights", case.mesh, "-o", d / "out.dmat"], [r"Missing option '--handles'"]


def usage_unknown_option(d):
    case = _square(d)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat", "--nope"],
            [r"No such option.*--nope"])


def usage_unknown_command(d):
    return ["weight", "x.obj"], [r"No such command 'weight'", r"see 'bbw --help'$"]


def usage_bad_solver(d):
    case = _square(d)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat", "--solver", "cplex"],
            [r"'--solver'", r"'cplex'"])


def usage_top_k_0(d):
    case, args = _deform_inputs(d)
    return ["deform", case.mesh, *args, "--pose", d / "pose.dmat", "-o", d / "out.obj", "--top-k", "0"], [
        r"'--top-k'", r"0 is not in the range", r"see 'bbw deform --help'$"]


def usage_empty_methods(d):
    case = _square(d)
    return ["compare", case.mesh, "--handles", case.rig, "--methods", ""], [r"'--methods'", r"comma-separated"]


def usage_demo_output_is_a_file(d):
    (d / "results").write_text("not a folder\n")
    return ["demo", "-o", d / "results"], [r"'--output-dir'", r"results", r"is a file"]


def usage_export_output_is_a_folder(d):
    case, args = _deform_inputs(d)
    (d / "out.glb").mkdir()
    return ["export", case.mesh, *args, "-o", d / "out.glb"], [r"'--output'", r"is a directory"]


def usage_rig_influences_0(d):
    (d / "in.glb").write_bytes(b"")
    return ["rig", d / "in.glb", "-o", d / "out.glb", "--influences", "0"], [r"'--influences'", r"0 is not in"]


def usage_image_tolerance(d):
    return (["image", d / "in.png", "--handles", d / "r.tgf", "--pose", d / "p.dmat", "-o", d / "out.png",
             "--tolerance", "2"], [r"'--tolerance'", r"2\.0 is not in the range 0<=x<1"])


def usage_view_port(d):
    case = _square(d)
    return ["view", case.mesh, "--handles", case.rig, "--port", "70000"], [r"'--port'", r"70000"]


# Coordinates too large (or a shape too small) to compute with: one error naming the file and the
# coordinates, not numpy's overflow warnings followed by an error about a symptom ("bone 0 has zero length").
def huge_shape_weights(d):
    case = _square(d, 1e200)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat"],
            [r"square\.obj: coordinates up to 1e\+200 \(vertex \d+\)", r"too large", r"scale the shape"])


def huge_rig_weights(d):
    case = _square(d)
    write_tgf(case.rig, np.asarray(case.joints) * 1e200, bones=case.bones)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat"],
            [r"square\.tgf: coordinates up to 8\.5e\+199 \(joint \d\)", r"scale the shape and its rig"])


def huge_woody_weights(d):
    from bbweights.io import read_mesh

    data = read_mesh(shared_file("woody.obj"))
    rig = read_tgf(shared_file("woody.tgf"))
    write_mesh(d / "woody.obj", data.vertices * 1e200, F=data.triangles)
    write_tgf(d / "woody.tgf", rig.joints * 1e200, bones=rig.bones)
    return (["weights", d / "woody.obj", "--handles", d / "woody.tgf", "-o", d / "out.dmat"],
            [r"woody\.obj: coordinates up to 4\.03e\+202 \(vertex 44\)", r"scale the shape"])


def huge_shape_compare(d):
    case = _square(d, 1e200)
    return ["compare", case.mesh, "--handles", case.rig], [r"square\.obj: coordinates up to 1e\+200"]


def huge_shape_deform(d):
    case, args = _deform_inputs(d, 1e200)
    return (["deform", case.mesh, *args, "--pose", d / "pose.dmat", "-o", d / "out.obj"],
            [r"square\.obj: coordinates up to 1e\+200"])


def huge_shape_export(d):
    case, args = _deform_inputs(d, 1e200)
    return ["export", case.mesh, *args, "-o", d / "out.glb"], [r"square\.obj: coordinates up to 1e\+200"]


def huge_shape_view(d):
    case = _square(d, 1e200)
    return ["view", case.mesh, "--handles", case.rig], [r"square\.obj: coordinates up to 1e\+200"]


def tiny_shape_weights(d):
    case = _square(d, 1e-60)
    return (["weights", case.mesh, "--handles", case.rig, "-o", d / "out.dmat"],
            [r"square\.obj: the shape spans only 1e-60", r"too small", r"scale the shape and its rig up"])


USAGE_CASES = [usage_unknown_method, usage_order_0, usage_order_7, usage_output_is_a_folder, usage_mesh_is_a_folder,
               usage_missing_handles, usage_unknown_option, usage_unknown_command, usage_bad_solver, usage_top_k_0,
               usage_empty_methods, usage_demo_output_is_a_file, usage_export_output_is_a_folder,
               usage_rig_influences_0, usage_image_tolerance, usage_view_port]
COMMAND_CASES = [huge_shape_weights, huge_rig_weights, huge_woody_weights, huge_shape_compare, huge_shape_deform,
                 huge_shape_export, huge_shape_view, tiny_shape_weights]


def folder_state(folder: Path) -> dict:
    """Every path under ``folder`` with what it is and its contents' size and time: to see that nothing changed."""
    state = {}
    for p in sorted(folder.rglob("*")):
        st = p.lstat()
        state[str(p.relative_to(folder))] = (p.is_symlink(), p.is_dir(), st.st_size, st.st_mtime_ns)
    return state


@pytest.mark.parametrize("case", USAGE_CASES + COMMAND_CASES, ids=[c.__name__ for c in USAGE_CASES + COMMAND_CASES])
def test_bad_input_of_every_command(case, tmp_path):
    args, patterns = case(tmp_path)
    before = folder_state(tmp_path)
    result = invoke([*args, "-q"])
    check_error(result, tmp_path / "never-written", *patterns, quiet=True)
    assert folder_state(tmp_path) == before


def test_the_catalogue_keeps_its_cases():
    """Bad inputs are added, never dropped: a catalogue smaller than today's (69 inputs) fails here."""
    names = [c.__name__ for c in CASES + USAGE_CASES + COMMAND_CASES]
    assert len(set(names)) == len(names)
    assert len(CASES) >= 39 and len(USAGE_CASES) >= 16 and len(COMMAND_CASES) >= 8, (
        len(CASES), len(USAGE_CASES), len(COMMAND_CASES))
    assert len(names) + len(FULL_DISK_OUTPUTS) >= 69


# ---------------------------------------------------------------------- writing: a full disk, symbolic links
class _FullDiskFile:
    """A file opened for writing on a full disk: every write fails with ENOSPC, as the kernel's would."""

    def __init__(self, fh):
        self._fh = fh

    def write(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self._fh.close()

    def __getattr__(self, name):
        return getattr(self._fh, name)


@pytest.fixture
def full_disk(monkeypatch):
    """``full_disk(out)``: from now on the disk is full for ``out``: every file opened for writing in its folder
    under a name holding its stem (its temporary files) fails to take data. Other files are written as usual."""
    real_open = builtins.open

    def fill(out: Path):
        def fake_open(file, mode="r", *args, **kwargs):
            fh = real_open(file, mode, *args, **kwargs)
            if isinstance(file, (str, os.PathLike)) and set(mode) & set("wax+"):
                path = Path(os.path.abspath(os.fspath(file)))
                if path.parent == out.parent and out.stem in path.name:
                    return _FullDiskFile(fh)
            return fh

        monkeypatch.setattr(builtins, "open", fake_open)
        monkeypatch.setattr(io, "open", fake_open)  # pathlib's write_text opens through io.open

    return fill


FULL_DISK_OUTPUTS = ["out.dmat", "out.npy", "out.csv", "report.json", "out.obj", "out.glb"]


@pytest.mark.parametrize("name", FULL_DISK_OUTPUTS)
def test_a_full_disk_names_the_output_not_a_temporary_file(name, tmp_path, full_disk):
    case, args = _deform_inputs(tmp_path)
    out = tmp_path / name
    command = {".obj": ["deform", case.mesh, *args, "--pose", tmp_path / "pose.dmat", "-o", out],
               ".glb": ["export", case.mesh, *args, "-o", out],
               ".json": ["weights", case.mesh, "--handles", case.rig, "-o", tmp_path / "w2.dmat", "--json", out]}
    before = folder_state(tmp_path)
    full_disk(out)
    result = invoke([*command.get(out.suffix, ["weights", case.mesh, "--handles", case.rig, "-o", out]), "-q"])
    line = check_error(result, out, quiet=True)
    assert line == f"bbw: error: {out}: cannot write the file: No space left on device"
    assert folder_state(tmp_path) == before


def test_output_through_a_symbolic_link_writes_the_file_it_points_to(tmp_path):
    case = _square(tmp_path)
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "weights.dmat"
    target.write_text("previous weights\n")
    link = tmp_path / "w.dmat"
    link.symlink_to(Path("real") / "weights.dmat")
    dangling = tmp_path / "new.dmat"
    dangling.symlink_to(Path("real") / "new-weights.dmat")
    for out, written in ((link, target), (dangling, tmp_path / "real" / "new-weights.dmat")):
        result = invoke(["weights", case.mesh, "--handles", case.rig, "-o", out, "-q"])
        assert result.exit_code == 0, result.output
        assert out.is_symlink() and out.resolve() == written
        assert read_matrix(written).shape == (len(case.V), 3)
    assert sorted(p.name for p in (tmp_path / "real").iterdir()) == ["new-weights.dmat", "weights.dmat"]


# ---------------------------------------------------------------------- warnings that are right
def test_a_pose_in_degrees_warns_that_angles_are_radians(tmp_path):
    case, args = _deform_inputs(tmp_path)
    write_matrix(tmp_path / "degrees.dmat", [[90.0]])
    result = invoke(["deform", case.mesh, *args, "--pose", tmp_path / "degrees.dmat", "-o", tmp_path / "p.obj",
                     "-q"])
    assert result.exit_code == 0, result.output
    (line,) = result.stderr.splitlines()
    assert line.startswith(f"bbw: warning: {tmp_path / 'degrees.dmat'}: bone 0 turns by 90 radians"), line
    assert "pose angles are radians" in line and "1.5708 radians" in line
    result = invoke(["deform", case.mesh, *args, "--pose", tmp_path / "pose.dmat", "-o", tmp_path / "p.obj", "-q"])
    assert result.exit_code == 0 and result.stderr == "", result.output


def test_numeric_warnings_of_a_failed_run_are_not_shown(tmp_path, monkeypatch):
    """A numpy warning on the way to an error is dropped (the error says what is wrong); after a success it shows."""
    import warnings

    from bbweights.errors import RigError
    from bbweights.rig import Rig

    case = _square(tmp_path)
    real = Rig.from_tgf

    def overflowing(tgf, fail):
        warnings.warn("overflow encountered in multiply", RuntimeWarning)
        if fail:
            raise RigError("bone 0 (joints 0 -> 1) has zero length")
        return real(tgf)

    for fail in (True, False):
        monkeypatch.setattr(Rig, "from_tgf", staticmethod(lambda tgf, fail=fail: overflowing(tgf, fail)))
        result = invoke(["weights", case.mesh, "--handles", case.rig, "-o", tmp_path / "w.dmat", "-q"])
        lines = result.stderr.splitlines()
        if fail:
            assert result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("bbw: error:"), lines
        else:
            assert result.exit_code == 0 and lines == ["bbw: warning: overflow encountered in multiply"], lines
