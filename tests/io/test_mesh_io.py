"""Mesh reading and writing: shared meshes against libigl and meshio, round trips, malformed files."""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from bbweights.errors import FormatError, InputError, MeshError
from bbweights.io import MeshData, read_mesh, write_mesh
from bbweights.io import mesh as mesh_module
from bbweights.io.mesh import register_format, supported_extensions

igl = pytest.importorskip("igl")
meshio = pytest.importorskip("meshio")

from tests.conftest import shared_file

TET_FORMATS = [".mesh", ".msh", ".vtk", ".vtu"]
SURFACE_FORMATS = [".obj", ".off", ".ply", ".stl"]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def two_tets():
    """Five vertices, two tetrahedra sharing a face, and the four outer triangles of the first."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1.0 / 3, 1 / 3, -0.7]])
    T = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    return V, F, T


def grid_2d():
    """A 3 x 3 vertex grid in the plane with irrational-looking coordinates, 8 triangles."""
    x, y = np.meshgrid(np.linspace(0, 1, 3), np.linspace(0, np.pi, 3))
    V = np.column_stack([x.ravel(), y.ravel()]) + 1e-3 / 7
    q = np.array([[0, 1, 4], [0, 4, 3]])
    F = np.vstack([q + 3 * r + c for r in range(2) for c in range(2)])
    return V, F


def corner_sets(V, F):
    """Triangles as sorted tuples of corner coordinates: invariant to vertex renumbering."""
    return sorted(tuple(sorted(map(tuple, np.round(V[f], 12)))) for f in F)


# ---------------------------------------------------------------------------- shared meshes
@pytest.mark.parametrize("name, n, f, dim", [("woody.obj", 2863, 5478, 2), ("woody-cage.obj", 2649, 5095, 2),
                                             ("big-buck-bunny.obj", 4080, 8156, 3)])
def test_shared_obj_matches_igl_and_meshio(name, n, f, dim):
    p = shared_file(name)
    m = read_mesh(p)
    V, _, _, F, _, _ = igl.readOBJ(str(p))
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.triangles, F)
    ref = meshio.read(p)
    np.testing.assert_array_equal(m.vertices, ref.points)
    np.testing.assert_array_equal(m.triangles, ref.cells_dict["triangle"])
    assert m.vertices.shape == (n, 3) and m.triangles.shape == (f, 3) and m.tetrahedra.shape == (0, 4)
    assert m.triangles.dtype == np.int64
    assert m.dim == dim and not m.is_volume and m.path == str(p)


@pytest.mark.parametrize("name, n, t", [("hand.mesh", 7234, 29998), ("bunny.mesh", 7676, 36926)])
def test_shared_medit_matches_igl(name, n, t):
    # Reading time: benchmarks/quick_steps.py (no wall-clock limit here).
    p = shared_file(name)
    m = read_mesh(p)
    V, T, F = igl.readMESH(str(p))
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.tetrahedra, T)
    np.testing.assert_array_equal(m.triangles, F)
    assert m.vertices.shape == (n, 3) and m.tetrahedra.shape == (t, 4)
    assert m.dim == 3 and m.is_volume


def test_shared_medit_matches_meshio():
    p = shared_file("hand.mesh")
    m = read_mesh(p)
    ref = meshio.read(p)
    # meshio keeps MeshVersionFormatted 1 coordinates in single precision; we (and libigl) keep doubles.
    np.testing.assert_allclose(m.vertices, ref.points, rtol=1e-6, atol=0)
    np.testing.assert_array_equal(m.tetrahedra, ref.cells_dict["tetra"])


# ---------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("ext", SURFACE_FORMATS + TET_FORMATS)
def test_round_trip_3d_triangles(tmp_path, ext):
    V, F, _ = two_tets()
    V0, F0 = V.copy(), F.copy()
    p = tmp_path / f"m{ext}"
    write_mesh(p, V, F)
    np.testing.assert_array_equal(V, V0)
    np.testing.assert_array_equal(F, F0)
    m = read_mesh(p)
    assert m.tetrahedra.shape == (0, 4)
    if ext == ".stl":  # STL stores corner coordinates; meshio merges them back into vertices
        assert corner_sets(m.vertices, m.triangles) == corner_sets(V, F)
    else:
        np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(m.triangles, F)
    assert m.dim == 3
    assert os.listdir(tmp_path) == [p.name]  # no temporary file left behind


@pytest.mark.parametrize("ext", SURFACE_FORMATS + TET_FORMATS)
def test_round_trip_2d_triangles_written_with_zero_z(tmp_path, ext):
    V, F = grid_2d()
    V0 = V.copy()
    p = tmp_path / f"g{ext}"
    write_mesh(str(p), V, F)
    np.testing.assert_array_equal(V, V0)
    m = read_mesh(str(p))
    assert m.dim == 2
    if ext == ".stl":
        assert corner_sets(m.vertices_2d, m.triangles) == corner_sets(V, F)
    else:
        np.testing.assert_array_equal(m.vertices[:, 2], 0.0)
        np.testing.assert_allclose(m.vertices_2d, V, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(m.triangles, F)


@pytest.mark.parametrize("ext", TET_FORMATS)
def test_round_trip_tetrahedra_with_and_without_triangles(tmp_path, ext):
    V, F, T = two_tets()
    T0 = T.copy()
    for faces in (F, None):
        p = tmp_path / f"t{ext}"
        write_mesh(p, V, faces, T)
        m = read_mesh(p)
        np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(m.tetrahedra, T)
        np.testing.assert_array_equal(m.triangles, F if faces is not None else np.zeros((0, 3)))
        assert m.is_volume and m.dim == 3
    np.testing.assert_array_equal(T, T0)


def test_text_writers_are_exact_for_awkward_floats(tmp_path):
    V = np.array([[0.1, 1e-300, -2.5e300], [np.pi, -0.0, 1 / 3], [7.0, 2.0**-1074, 123456789.123456789]])
    F = np.array([[0, 1, 2]])
    for ext in (".obj", ".off", ".mesh"):
        write_mesh(tmp_path / f"x{ext}", V, F)
        np.testing.assert_array_equal(read_mesh(tmp_path / f"x{ext}").vertices, V)


@pytest.mark.parametrize("ext, reader", [(".obj", lambda p: igl.readOBJ(p)[::3][:2]),
                                         (".off", lambda p: igl.readOFF(p)[:2]),
                                         (".stl", lambda p: igl.readSTL(p)[:2])])
def test_our_surface_files_read_by_igl(tmp_path, ext, reader):
    V, F, _ = two_tets()
    p = str(tmp_path / f"s{ext}")
    write_mesh(p, V, F)
    V2, F2 = reader(p)
    assert corner_sets(V2, F2) == corner_sets(V, F)


def test_our_medit_file_read_by_igl(tmp_path):
    V, F, T = two_tets()
    p = str(tmp_path / "t.mesh")
    write_mesh(p, V, F, T)
    V2, T2, F2 = igl.readMESH(p)
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(T2, T)
    np.testing.assert_array_equal(F2, F)


def test_igl_files_read_by_us(tmp_path):
    V, F, T = two_tets()
    igl.writeOBJ(str(tmp_path / "a.obj"), V, F)
    igl.writeOFF(str(tmp_path / "a.off"), V, F)
    igl.writeMESH(str(tmp_path / "a.mesh"), V, T, F)
    igl.writeMSH(str(tmp_path / "a.msh"), V, F, T)
    for name in ("a.obj", "a.off", "a.mesh"):
        m = read_mesh(tmp_path / name)
        np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(m.triangles, F)
    m = read_mesh(tmp_path / "a.mesh")
    np.testing.assert_array_equal(m.tetrahedra, T)
    m = read_mesh(tmp_path / "a.msh")
    np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m.tetrahedra, T)
    np.testing.assert_array_equal(m.triangles, F)


# ---------------------------------------------------------------------------- OBJ features
def test_obj_polygons_slashes_negative_indices_and_ignored_lines(tmp_path):
    p = write(tmp_path / "poly.obj", "\n".join([
        "# comment", "mtllib x.mtl", "o thing", "g group",
        "v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0 1.0",      # w coordinate ignored
        "vt 0 0", "vn 0 0 1", "s off", "usemtl red",
        "f 1/1/1 2/1/1 3/1/1 4/1/1",                         # quad -> 2 triangles
        "  v 2 0 0 0.5 0.5 0.5",                              # leading blank, colours ignored
        "f -4//1 -3//1 -1//1",                                # relative to the 5 vertices so far
        "v 2 1 0", "v 3 1 0",
        "f 2 5 6 3 7",                                        # pentagon -> 3 triangles
        "l 1 2", "p 3",
    ]) + "\r\n")
    m = read_mesh(p)
    assert m.vertices.shape == (7, 3)
    np.testing.assert_array_equal(m.vertices[3], [0, 1, 0])
    np.testing.assert_array_equal(m.vertices[4], [2, 0, 0])
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [1, 2, 4], [1, 4, 5], [1, 5, 2], [1, 2, 6]]


def test_crlf_line_endings(tmp_path):
    p = tmp_path / "crlf.obj"
    p.write_bytes(b"v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n")
    assert read_mesh(p).triangles.tolist() == [[0, 1, 2]]


def test_nan_coordinates_pass_through(tmp_path):
    p = write(tmp_path / "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 1 3 4\n")
    m = read_mesh(p)
    assert np.isnan(m.vertices[1, 0]) and np.isfinite(np.delete(m.vertices, 1, 0)).all()
    assert m.dim == 2  # the NaN row does not hide that the mesh is flat


# ---------------------------------------------------------------------------- OFF and MEDIT features
def test_off_variants(tmp_path):
    p = write(tmp_path / "c.off", "COFF 5 2 0\n# a comment\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
                                  "1 1 0 0 0 255 255\n0 1 0 1 1 1 1\n\n2 2 0 0 0 0 0\n"
                                  "4 0 1 2 3 255 0 0\n3 1 4 2  # trailing comment\n")
    m = read_mesh(p)
    assert m.vertices.shape == (5, 3)
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    q = write(tmp_path / "plain.off", "OFF\n\n3 1 3\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    assert read_mesh(q).triangles.tolist() == [[0, 1, 2]]


def test_medit_dimension_2_and_layout_variants(tmp_path):
    p = write(tmp_path / "d2.mesh", "MeshVersionFormatted 2\nDimension\n2\n# comment\nVertices 4\n"
                                    "0 0 1\n1 0 1\n1 1 1\n0 1 1\nEdges\n1\n1 2 7\nTriangles\n2\n"
                                    "1 2 3 0\n1 3 4 0\nCorners\n0\nEnd\n")
    m = read_mesh(p)
    assert m.vertices.shape == (4, 2)  # 2-D as in the file
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3]] and m.dim == 2 and not m.is_volume
    np.testing.assert_array_equal(m.vertices_2d, m.vertices)


# ---------------------------------------------------------------------------- MeshData
def test_meshdata_dim_is_relative_to_size():
    F = [[0, 1, 2]]
    flat_high = MeshData([[0, 0, 5], [1e6, 0, 5], [0, 1e6, 5 + 1e-8]], F)
    assert flat_high.dim == 2 and flat_high.vertices_2d.shape == (3, 2)
    tiny = MeshData([[0, 0, 0], [1e-6, 0, 0], [0, 1e-6, 1e-9]], F)
    assert tiny.dim == 3
    with pytest.raises(MeshError, match="3-D"):
        tiny.vertices_2d
    assert MeshData([[0, 0], [1, 0], [0, 1]], F).dim == 2


@pytest.mark.parametrize("kwargs, match", [
    (dict(vertices=[[0, 0, 0, 0]]), r"\(n, 2\) or \(n, 3\)"),
    (dict(vertices=[[0, 0, 0]] * 3, triangles=[[0, 1]]), r"\(k, 3\)"),
    (dict(vertices=[[0, 0, 0]] * 3, triangles=[[0, 1, 3]]), "vertex 3"),
    (dict(vertices=[[0, 0, 0]] * 3, triangles=[[0, 1, -1]]), "vertex -1"),
    (dict(vertices=[[0, 0, 0]] * 4, tetrahedra=[[0, 1, 2, 2.5]]), "integer"),
])
def test_meshdata_rejects_bad_arrays(kwargs, match):
    with pytest.raises(MeshError, match=match):
        MeshData(**kwargs)


# ---------------------------------------------------------------------------- registry
def test_registering_a_format_is_one_call(tmp_path):
    fmt = register_format("OBJ under another name", [".OBJX"], mesh_module._read_obj, mesh_module._write_obj,
                          tetrahedra=False)
    try:
        assert ".objx" in supported_extensions()
        V, F, _ = two_tets()
        write_mesh(tmp_path / "a.objx", V, F)
        np.testing.assert_array_equal(read_mesh(tmp_path / "a.objx").triangles, F)
    finally:
        for ext in fmt.extensions:
            del mesh_module._FORMATS[ext]


# ---------------------------------------------------------------------------- malformed files
@pytest.mark.parametrize("name, text, line, match", [
    ("woody.obj", "v 0 0 0\nv 1 0 0\n\n# c\nv x y\nf 1 2 3\n", 5, "expected 3 numbers after 'v', found 'x y'"),
    ("a.obj", "v 0 0 0\nv 1 0\nf 1 2 3\n", 2, "expected 3 numbers after 'v', found '1 0'"),
    ("a.obj", "v 0 0 0\nv 1 0 1e\nf 1 2 3\n", 2, "expected 3 numbers after 'v'"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", 4, "at least 3 vertex indices"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 a\n", 5, "integer vertex indices"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n", 5, "vertex 4, but the file has 3 vertices"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nf 1 2 -3\nv 0 1 0\n", 3, "only 2 vertices precede it"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4, "start at 1"),
    ("a.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", 6, "vertex 3"),
    ("a.off", "OFF\n3 1 0\n0 0 0\n1 0 z\n0 1 0\n3 0 1 2\n", 4, "3 vertex coordinates"),
    ("a.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", 6, "k >= 3"),
    # k + 1 overflowed int64: IndexError or "array is too big" before (found by tests/io/test_fuzz.py)
    ("a.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n9223372036854775807 3 0 1 2\n", 7, "k >= 3"),
    ("a.off", "OFF\nthree 1 0\n", 2, "counts"),
    ("a.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 2, "only 4 data lines follow"),
    ("a.mesh", "Dimension 3\nVertices\n3\n0 0 0 0\n1 0 0 0\n0 1 0 0\nTriangles\n1\n1 2 4 0\nEnd\n", 9,
     "vertex 4, but the file has 3 vertices"),
    ("a.mesh", "Dimension 3\nVertices\n3\n0 0 0 0\n1 0 0 0\n0 1 0 0\nTriangles\n1\n1 2 0 0\nEnd\n", 9,
     "vertex 0"),
    # reported as 9223372036854775808 before: 1 was subtracted first, and wrapped around
    ("a.mesh", "Vertices\n3\n0 0 0 0\n1 0 0 0\n0 1 0 0\nTriangles\n1\n1 2 -9223372036854775808 0\n", 8,
     "refers to vertex -9223372036854775808, but the file has 3 vertices"),
    ("a.mesh", "Dimension 3\nVertices\n3\n0 0 0 0\n1 0 q 0\n0 1 0 0\nTriangles\n1\n1 2 3 0\n", 5,
     "3 coordinates"),
    ("a.mesh", "Dimension 3\nVertices\n3\n0 0 0 0\n1 0 0 0\n0 1 0 0\nTetrahedra\n1\n1 2 3 0.5\n", 9,
     "4 vertex indices"),
    ("a.mesh", "Dimension 3\nVertices\n3x\n", 3, "integer after 'Vertices'"),
    ("a.mesh", "Dimension 3\nVertices\n5\n0 0 0 0\n", 3, "declares 5 rows, but 1 lines follow"),
    ("a.mesh", "Dimension 4\n", 1, "Dimension 2"),
    ("a.mesh", "Dimension 3\n1 2 3\n", 2, "expected a keyword"),
])
def test_malformed_files_name_file_and_line(tmp_path, name, text, line, match):
    p = write(tmp_path / name, text)
    with pytest.raises(FormatError, match=match) as info:
        read_mesh(p)
    assert str(info.value).startswith(f"{p}:{line}: ")
    assert info.value.line == line and info.value.path == str(p)


@pytest.mark.parametrize("name, text, match", [
    ("empty.obj", "", "no faces"),
    ("points.obj", "v 0 0 0\nv 1 0 0\n", "no elements"),
    ("empty.off", "# nothing\n", "empty"),
    ("nofaces.off", "OFF\n1 0 0\n0 0 0\n", "no elements"),
    ("novertices.mesh", "MeshVersionFormatted 1\nEnd\n", "no 'Vertices'"),
    ("noelements.mesh", "Vertices\n1\n0 0 0 0\nEdges\n0\nEnd\n", "no elements"),
])
def test_files_without_elements(tmp_path, name, text, match):
    p = write(tmp_path / name, text)
    with pytest.raises(FormatError, match=match):
        read_mesh(p)


def test_unknown_extension_lists_supported(tmp_path):
    with pytest.raises(FormatError, match=r"unknown mesh format '\.xyz'.*\.mesh.*\.obj.*\.vtu"):
        read_mesh(tmp_path / "a.xyz")
    with pytest.raises(FormatError, match="no extension"):
        write_mesh(tmp_path / "noext", [[0, 0, 0]] * 3, [[0, 1, 2]])


@pytest.mark.parametrize("ext", [".obj", ".mesh", ".ply", ".vtk"])
def test_missing_file_or_folder(tmp_path, ext):
    with pytest.raises(FormatError, match="cannot read") as info:
        read_mesh(tmp_path / f"missing{ext}")
    assert str(tmp_path / f"missing{ext}") in str(info.value)
    (tmp_path / f"dir{ext}").mkdir()
    with pytest.raises(FormatError, match="folder|not a regular file"):
        read_mesh(tmp_path / f"dir{ext}")


@pytest.mark.parametrize("ext, content", [(".ply", b"ply\nformat ascii 1.0\nelement vertex 3\ngarbage\n"),
                                          (".vtk", b"# vtk DataFile Version 4.2\nnot really\n"),
                                          (".vtu", b"<VTKFile type='Unstructured"),
                                          (".stl", b"\x00\x01\x02"),
                                          (".msh", b"$MeshFormat\n9.9 0 8\n")])
def test_corrupt_meshio_files_become_format_errors(tmp_path, ext, content):
    p = tmp_path / f"bad{ext}"
    p.write_bytes(content)
    with pytest.raises(FormatError) as info:
        read_mesh(p)
    assert str(p) in str(info.value)


def test_meshio_file_without_triangles_or_tets(tmp_path):
    p = tmp_path / "lines.vtk"
    meshio.write(p, meshio.Mesh(np.eye(3), [("line", np.array([[0, 1], [1, 2]]))]))
    with pytest.raises(FormatError, match="no triangles or tetrahedra.*line"):
        read_mesh(p)


# ---------------------------------------------------------------------------- OBJ 'v' lines
@pytest.mark.parametrize("first", ["v 0 0 0", "v 0 0 0 1", "v 0 0 0 0.5 0.25 1", "v 0 0 0 # a comment",
                                   "v\t0 0 0 1.0 # w", "v 0 0 0\r"])
def test_obj_vertex_lines_of_three_four_or_six_numbers(tmp_path, first):
    """x y z, x y z w (the specification) and x y z r g b (the colour extension), mixed in one file."""
    m = read_mesh(write(tmp_path / "v.obj", f"{first}\nv 1 0 0 1 0 0\nv 0 1 0 1\nf 1 2 3\n"))
    assert m.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


@pytest.mark.parametrize("line, count", [("v 0 0 0 1 1", 5), ("v 0 0 0 1 1 1 1", 7), ("v", 0),
                                         ("v " + "1 " * 2_000_000, 2_000_000)])
def test_obj_vertex_lines_of_other_lengths_are_refused(tmp_path, line, count):
    p = write(tmp_path / "v.obj", f"v 0 0 0\n{line}\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(FormatError, match=rf"found .*\({count} numbers; a 'v' line holds x y z, x y z w or "
                                          r"x y z r g b\)") as info:
        read_mesh(p)
    assert info.value.line == 2 and len(str(info.value)) < 300


def test_obj_vertex_line_with_a_word_after_the_coordinates_is_refused(tmp_path):
    with pytest.raises(FormatError, match="expected 3 numbers after 'v'.*found '0 0 0 foo'") as info:
        read_mesh(write(tmp_path / "v.obj", "v 1 0 0\nv 0 0 0 foo\nv 0 1 0\nf 1 2 3\n"))
    assert info.value.line == 2


# ---------------------------------------------------------------------------- wrong types
@pytest.mark.parametrize("path, found", [(["a.obj"], "list"), ({"a": 1}, "dict"), (None, "NoneType"), (3, "int")])
def test_a_path_of_the_wrong_type_is_an_input_error(tmp_path, path, found):
    with pytest.raises(InputError, match=f"path must be a file path \\(str or os.PathLike\\), got {found}"):
        read_mesh(path)
    with pytest.raises(InputError, match=f"got {found}"):
        write_mesh(path, *two_tets()[:2])


def test_a_path_with_a_nul_character_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="NUL"):
        read_mesh(str(tmp_path / "a\0.obj"))
    with pytest.raises(InputError, match="NUL"):
        write_mesh(str(tmp_path / "a\0.obj"), *two_tets()[:2])
    assert os.listdir(tmp_path) == []


def test_bytes_paths_are_paths(tmp_path):
    p = write(tmp_path / "t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert read_mesh(os.fsencode(p)).path == str(p)


@pytest.mark.parametrize("vertices", [["x", "y"], {"a": 1}, [[0, 0], [1]], [[2**1100, 0, 0]]])
def test_mesh_data_of_non_numbers_is_a_mesh_error(vertices):
    with pytest.raises(MeshError, match="vertices must be an array of numbers"):
        MeshData(vertices=vertices, triangles=[[0, 1, 2]])


@pytest.mark.parametrize("index, shown", [(2**63, "9223372036854775808"), (2**64, "18446744073709551616"),
                                          (-2**70, "-1180591620717411303424"), (1e30, "1e+30"), (3.0, "3")])
def test_an_index_past_int64_is_reported_as_given(index, shown):
    V = np.zeros((3, 3))
    with pytest.raises(MeshError, match=rf"^triangles refer to vertex {re.escape(shown)}, but there are vertices "
                                        r"0\.\.2$"):
        MeshData(vertices=V, triangles=[[0, 1, index]])
    with pytest.raises(MeshError, match=rf"F refer to vertex {re.escape(shown)}, but there are vertices 0\.\.2"):
        write_mesh("never.obj", V, np.array([[0, 1, index]]) if isinstance(index, float) else [[0, 1, index]])


def test_meshio_quads_are_split(tmp_path):
    p = tmp_path / "quad.vtu"
    V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    meshio.write(p, meshio.Mesh(V, [("quad", np.array([[0, 1, 2, 3]]))]))
    assert read_mesh(p).triangles.tolist() == [[0, 1, 2], [0, 2, 3]]


# ---------------------------------------------------------------------------- write errors
@pytest.mark.parametrize("V, F, T, match", [
    (np.zeros((3, 4)), [[0, 1, 2]], None, r"V must have shape"),
    (np.zeros(3), [[0, 1, 2]], None, r"V must have shape"),
    (np.zeros((3, 3)), [[0, 1, 3]], None, "F refer to vertex 3"),
    (np.zeros((3, 3)), [[0, 1, 1.5]], None, "integer"),
    (np.zeros((3, 3)), [[0, 1]], None, r"\(k, 3\)"),
    (np.zeros((4, 3)), None, [[0, 1, 2]], r"\(k, 4\)"),
    (np.zeros((3, 3)), None, None, "nothing to write"),
])
def test_write_rejects_bad_input_and_writes_nothing(tmp_path, V, F, T, match):
    with pytest.raises(MeshError, match=match):
        write_mesh(tmp_path / "x.mesh", V, F, T)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("ext", SURFACE_FORMATS)
def test_tets_refused_by_surface_formats(tmp_path, ext):
    V, F, T = two_tets()
    with pytest.raises(FormatError, match=r"store no tetrahedra.*\.mesh"):
        write_mesh(tmp_path / f"x{ext}", V, F, T)
    assert os.listdir(tmp_path) == []


def test_write_to_missing_folder(tmp_path):
    with pytest.raises(FormatError, match="cannot write") as info:
        write_mesh(tmp_path / "no" / "such" / "x.obj", [[0, 0, 0]] * 3, [[0, 1, 2]])
    assert info.value.path == str(tmp_path / "no" / "such" / "x.obj")


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    V, F, _ = two_tets()
    p = tmp_path / "keep.obj"
    write_mesh(p, V, F)
    before = p.read_bytes()

    def broken(path, V, F, T):
        with open(path, "w") as fh:
            fh.write("v 0 0 0\n")  # half a file, then failure
        raise OSError(28, "No space left on device")

    monkeypatch.setitem(mesh_module._FORMATS, ".obj", mesh_module.MeshFormat("OBJ", (".obj",),
                                                                          mesh_module._read_obj, broken, False))
    with pytest.raises(FormatError, match="No space left") as info:
        write_mesh(p, V * 2, F)
    assert info.value.path == str(p)
    assert p.read_bytes() == before
    assert os.listdir(tmp_path) == ["keep.obj"]


def test_meshio_write_failure_names_the_target(tmp_path, monkeypatch):
    def explode(*args, **kwargs):
        raise KeyError("boom")

    monkeypatch.setattr(meshio.vtu, "write", explode)
    p = tmp_path / "x.vtu"
    with pytest.raises(FormatError, match="meshio cannot write it as vtu.*boom") as info:
        write_mesh(p, *two_tets()[:2])
    assert info.value.path == str(p)
    assert os.listdir(tmp_path) == []
