"""``bbw export``: weights files to skinned glTF, and its refusals.

The written files are decoded by tests/io/gltf_check.py (our reader, independent of the writer) and
compared with the weights file read back by numpy-level code; the real 2-D shape (woody, from
../shared/data) also goes through the Khronos validator.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from bbweights.io import read_matrix, write_matrix, write_mesh, write_tgf

from ..conftest import require_data
from ..io.gltf_check import dense_weights, primitive, read_gltf, validate
from .test_bad_input import check_error, cube_tets, invoke


def top(W: np.ndarray, k: int) -> np.ndarray:
    """Each row's k largest weights renormalised (ties: lower column), the others 0."""
    out = np.zeros_like(W)
    for i, row in enumerate(W):
        keep = sorted(range(len(row)), key=lambda j: (-row[j], j))[:k]
        out[i, keep] = row[keep] / row[keep].sum()
    return out


@pytest.fixture
def cube(tmp_path):
    """A tet cube (8 vertices, all on the surface) with 3 point handles at corners and random weights."""
    V, T = cube_tets()
    write_mesh(tmp_path / "cube.mesh", V, T=T)
    write_tgf(tmp_path / "cube.tgf", V[[0, 3, 7]])
    W = np.random.default_rng(0).dirichlet(np.ones(3), size=len(V))
    write_matrix(tmp_path / "w.dmat", W)
    return tmp_path, V, T, W


def test_export_of_the_real_2d_shape_is_valid_and_holds_its_weights(tmp_path):
    data = require_data("woody.obj", "woody.tgf")
    mesh, rig = data / "woody.obj", data / "woody.tgf"
    w = tmp_path / "w.dmat"
    result = invoke(["weights", mesh, "--handles", rig, "--method", "harmonic", "-o", w, "-q"])
    assert result.exit_code == 0, result.output
    W = read_matrix(w)
    # --truncate: each vertex's 4 largest weights, renormalised, with a warning saying what was dropped.
    out = tmp_path / "woody.glb"
    result = invoke(["export", mesh, "--handles", rig, "--weights", w, "-o", out, "-q", "--truncate"])
    assert result.exit_code == 0, result.output
    assert re.fullmatch(r"bbw: warning: keeping the 4 largest weights dropped up to [\d.]+% of a vertex's weight "
                        r"\(re-solve without --truncate, or raise --influences\)\n", result.stderr), result.stderr
    assert re.match(rf"{re.escape(str(out))}: {len(W)} vertices, \d+ triangles, {W.shape[1]} joints, 4 weights "
                    r"per vertex \(unsigned_short\)", result.stdout), result.stdout
    attrs = primitive(*read_gltf(out))
    assert len(attrs["POSITION"]) == len(W)  # every woody vertex is on a triangle, in file order
    np.testing.assert_allclose(dense_weights(attrs, W.shape[1]), top(W, 4), atol=1 / 65535)
    # By default: re-solved, the best bounded biharmonic weights with each vertex's 4 largest as support.
    solved = tmp_path / "woody-solved.glb"
    result = invoke(["export", mesh, "--handles", rig, "--weights", w, "-o", solved, "-q"])
    assert result.exit_code == 0, result.output
    assert "re-solved with 4 influences" in result.stdout and result.stderr == ""
    R = dense_weights(primitive(*read_gltf(solved)), W.shape[1])
    assert ((R > 0).sum(axis=1) <= 4).all()
    assert not (R[top(W, 4) == 0] > 0).any()  # within each vertex's 4 largest
    np.testing.assert_allclose(R.sum(axis=1), 1.0, atol=1e-12)
    for path in (out, solved):
        (report,) = validate([path])
        assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]


def test_export_of_a_tet_mesh_writes_its_surface(cube):
    folder, V, T, W = cube
    out = folder / "cube.gltf"
    result = invoke(["export", folder / "cube.mesh", "--handles", folder / "cube.tgf", "--weights", folder / "w.dmat",
                     "-o", out, "--influences", "2", "--weight-type", "float", "--truncate"])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"{out}: 8 vertices, 12 triangles, 3 joints, 2 weights per vertex (float)")
    doc, buffer = read_gltf(out)
    attrs = primitive(doc, buffer)
    np.testing.assert_allclose(attrs["POSITION"], V)
    np.testing.assert_allclose(dense_weights(attrs, 3), top(W, 2), atol=1e-6)
    assert [n["name"] for n in doc["nodes"][1:4]] == ["handle 0 (point, joint 0)", "handle 1 (point, joint 1)", "handle 2 (point, joint 2)"]


def test_help_lists_export():
    result = invoke(["--help"])
    assert result.exit_code == 0 and "export" in result.stdout


@pytest.mark.parametrize("quiet", [True, False], ids=["quiet", "verbose"])
@pytest.mark.parametrize("case", ["rows", "columns", "extension", "influences", "missing_weights",
                                  "output_is_input", "bad_weights_file"])
def test_bad_input(case, quiet, cube):
    folder, V, T, W = cube
    mesh, rig, w = folder / "cube.mesh", folder / "cube.tgf", folder / "w.dmat"
    out = folder / "out.glb"
    extra: list = []
    if case == "rows":
        write_matrix(w, W[:-1])
        patterns = [r"--weights .*w\.dmat is 7 x 3, but .*cube\.mesh has 8 vertices and .*cube\.tgf 3 handles"]
    elif case == "columns":
        write_matrix(w, W[:, :2])
        patterns = [r"is 8 x 2, but .* 3 handles", "one column per handle"]
    elif case == "extension":
        out = folder / "out.fbx"
        patterns = [r"unknown glTF format '\.fbx'", r"\.glb, \.gltf"]
    elif case == "influences":
        extra = ["--influences", "0"]
        patterns = [r"--influences must be at least 1, got 0"]
    elif case == "missing_weights":
        w = folder / "nope.dmat"
        patterns = [r"nope\.dmat"]
    elif case == "output_is_input":
        out = folder / "w.glb"
        w.rename(out)
        w = out
        patterns = [r"-o .*w\.glb is the --weights file"]
    else:
        w.write_text("3 8\n1 2\n")
        patterns = [r"w\.dmat"]
    before = out.read_bytes() if out.exists() else None
    result = invoke(["export", mesh, "--handles", rig, "--weights", w, "-o", out, *extra, *(["-q"] if quiet else [])])
    if before is None:
        check_error(result, out, *patterns, quiet=quiet)
    else:  # the output named an input: refused, the input untouched
        assert result.exit_code == 2 and re.search(patterns[0], result.stderr), result.stderr
        assert out.read_bytes() == before
    leftovers = [p.name for p in folder.iterdir()
                 if p != out and (p.suffix in (".glb", ".gltf", ".fbx") or "partial" in p.name or ".tmp" in p.name)]
    assert leftovers == []


def test_dropped_weight_too_small_to_matter_is_zero(cube):
    """A weight beyond --influences smaller than the file can hold (1e-10) drops nothing: 0%, and no warning."""
    folder, V, T, W = cube
    W = W.copy()
    W[:, :2] /= W[:, :2].sum(axis=1, keepdims=True)
    W[:, 2] = 0.0
    W[1] = [0.5, 0.5 - 1e-10, 1e-10]  # three weights on vertex 1, the third below float32's resolution
    write_matrix(folder / "w.dmat", W)
    args = ["export", folder / "cube.mesh", "--handles", folder / "cube.tgf", "--weights", folder / "w.dmat",
            "--influences", "2", "-q"]
    result = invoke([*args, "-o", folder / "solved.glb"])
    assert result.exit_code == 0 and result.stderr == "", result.output
    assert "re-solved with 2 influences" in result.stdout
    assert "would have dropped up to 0% of a vertex's weight" in result.stdout, result.stdout
    result = invoke([*args, "-o", folder / "truncated.glb", "--truncate"])
    assert result.exit_code == 0 and result.stderr == "", result.output

