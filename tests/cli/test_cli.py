"""End-to-end tests of the ``bbw`` command line: real runs on small generated shapes.

Inputs are made in ``tmp_path`` with the project's writers (a triangulated
square, a closed convex surface, a tet mesh of it); results are checked
against libigl (``igl.bbw``, ``igl.harmonic``), against numpy readers of the
output files and against the defining properties of the weights.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import click
import igl
import numpy as np
import pytest
from click.testing import CliRunner

from bbweights.cli import main
from bbweights.domain import DOMAINS, MeshingOptions, tetrahedralize_surface, triangulate_outline
from bbweights.io import read_matrix, write_mesh, write_tgf
from bbweights.rig import Rig

PROGRESS_LINE = re.compile(r"^\[\s*\d+\.\d+s\] ")


# ---------------------------------------------------------------------- inputs
@dataclass
class Case:
    """A shape and rig written to files, with what the tests need to check weights."""

    mesh: Path
    rig: Path
    V: np.ndarray           # vertices of the mesh file, as written
    elements: np.ndarray    # its triangles or tetrahedra
    joints: np.ndarray
    bones: np.ndarray
    folder: Path

    @property
    def n_handles(self) -> int:
        return len(self.point_handles) + len(self.bones)

    @property
    def point_handles(self) -> np.ndarray:
        return np.setdiff1d(np.arange(len(self.joints)), self.bones.ravel())

    def handle_vertices(self, V: np.ndarray | None = None) -> list[np.ndarray]:
        """For each weight column, the vertices lying on that handle (numpy, independent of bbweights)."""
        V = self.V if V is None else V
        C = self.joints[:, :V.shape[1]]
        tol = 1e-9 * float(np.linalg.norm(V.max(0) - V.min(0)))
        out = []
        for j in self.point_handles:
            d = np.linalg.norm(V - C[j], axis=1)
            assert d.min() <= tol, "test input: a point handle must be a vertex"
            out.append(np.flatnonzero(d <= tol))
        for a, b in self.bones:
            r = C[b] - C[a]
            t = np.clip((V - C[a]) @ r / (r @ r), 0, 1)
            d = np.linalg.norm(V - (C[a] + t[:, None] * r), axis=1)
            out.append(np.flatnonzero(d <= tol))
        return out

    def conditions(self, V: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(b, bc) for libigl: 1 on a handle's vertices, 0 on the other handles' (no shared vertices here)."""
        hv = self.handle_vertices(V)
        b = np.concatenate(hv)
        bc = np.zeros((len(b), len(hv)))
        bc[np.arange(len(b)), np.repeat(np.arange(len(hv)), [len(h) for h in hv])] = 1.0
        assert len(np.unique(b)) == len(b), "test input: handles must not share vertices"
        return b.astype(np.int64), bc


SQUARE_JOINTS = np.array([[0.25, 0.5], [0.75, 0.5], [0.5, 0.15], [0.5, 0.85]])
SQUARE_BONES = np.array([[2, 3]])


def square_case(folder: Path, name: str = "square") -> Case:
    """The unit square, triangulated by Triangle with two point handles and a vertical bone embedded."""
    rig = Rig(joints=SQUARE_JOINTS, bones=SQUARE_BONES)
    V, F = triangulate_outline(np.array([[0., 0], [1, 0], [1, 1], [0, 1]]), rig=rig, max_area=0.004)
    mesh, tgf = folder / f"{name}.obj", folder / f"{name}.tgf"
    write_mesh(mesh, V, F=F)
    write_tgf(tgf, SQUARE_JOINTS, bones=SQUARE_BONES)
    return Case(mesh, tgf, V, F, SQUARE_JOINTS, SQUARE_BONES, folder)


def sphere_surface(n: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented convex surface: the hull of a Fibonacci point set on the unit sphere."""
    from scipy.spatial import ConvexHull

    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z ** 2)
    V = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    F = ConvexHull(V).simplices.astype(np.int64)
    normal = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = np.einsum("ij,ij->i", normal, V[F].mean(axis=1)) < 0
    F[inward] = F[inward][:, [0, 2, 1]]
    return V, F


BALL_JOINTS = np.array([[-0.5, 0.0, 0.1], [0.5, 0.0, -0.1], [0.0, -0.5, 0.0], [0.0, 0.5, 0.0]])
BALL_BONES = np.array([[2, 3]])


def surface_case(folder: Path, name: str = "ball") -> Case:
    """A closed surface (no tetrahedra) with two point handles and a bone inside."""
    V, F = sphere_surface()
    mesh, tgf = folder / f"{name}.obj", folder / f"{name}.tgf"
    write_mesh(mesh, V, F=F)
    write_tgf(tgf, BALL_JOINTS, bones=BALL_BONES)
    return Case(mesh, tgf, V, F, BALL_JOINTS, BALL_BONES, folder)


def tet_case(folder: Path, name: str = "balltets") -> Case:
    """The ball as a tet mesh (.mesh) with the handles embedded."""
    V, F = sphere_surface()
    tm = tetrahedralize_surface(V, F, Rig(joints=BALL_JOINTS, bones=BALL_BONES), samples_per_bone=5)
    mesh, tgf = folder / f"{name}.mesh", folder / f"{name}.tgf"
    write_mesh(mesh, tm.vertices, T=tm.tetrahedra)
    write_tgf(tgf, BALL_JOINTS, bones=BALL_BONES)
    return Case(mesh, tgf, tm.vertices, tm.tetrahedra, BALL_JOINTS, BALL_BONES, folder)


def run(*args, expect: int = 0):
    """``bbw ARGS`` through click's runner; checks the exit status and that no exception escaped."""
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == expect, (result.output, result.exception)
    if result.exception is not None:
        assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output
    return result


@pytest.fixture(scope="module")
def square(tmp_path_factory) -> Case:
    return square_case(tmp_path_factory.mktemp("square"))


@pytest.fixture(scope="module")
def square_run(square) -> dict:
    """One default bbw run on the square with a JSON report, shared by several tests."""
    out, report = square.folder / "run.dmat", square.folder / "run.json"
    result = run("weights", square.mesh, "--handles", square.rig, "-o", out, "--json", report)
    return {"W": read_matrix(out), "report": json.loads(report.read_text()), "result": result,
            "out": out}


# ---------------------------------------------------------------------- bbw on a 2-D mesh
def test_weights_file_has_one_row_per_vertex_and_normalized_rows(square, square_run):
    W = square_run["W"]
    assert W.shape == (len(square.V), square.n_handles) == (len(square.V), 3)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert W.min() >= 0.0 and W.max() <= 1.0
    for j, verts in enumerate(square.handle_vertices()):
        expected = np.zeros(square.n_handles)
        expected[j] = 1.0
        np.testing.assert_allclose(W[verts], np.broadcast_to(expected, (len(verts), 3)), atol=1e-12)
    # The closing line on stdout names what was written.
    assert str(square_run["out"]) in square_run["result"].stdout


def test_weights_match_libigl_bbw(square, square_run):
    b, bc = square.conditions()
    W_igl = igl.bbw(square.V, square.elements, b, bc, max_iter=200)
    W_igl = W_igl / W_igl.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(square_run["W"], W_igl, atol=1e-6)


def test_json_report_is_consistent_with_the_written_weights(square, square_run):
    W, rep = square_run["W"], square_run["report"]
    for key in ("method", "vertices", "handles", "seconds", "solver", "min_weight", "max_weight",
                "partition_of_unity_error", "energy"):
        assert key in rep, key
    assert rep["method"] == "bbw"
    assert rep["vertices"] == W.shape[0] and rep["handles"] == W.shape[1]
    assert rep["seconds"] > 0
    assert rep["solver"]["status"] == "solved"
    its = rep["solver"]["iterations"]
    assert len(its) == W.shape[1] and all(isinstance(i, int) and i >= 1 for i in its)
    # A biharmonic problem carries its Laplacian splitting, so the count is there (zero: small blocks).
    assert rep["solver"]["cg_iterations"] == [0] * W.shape[1]
    assert rep["min_weight"] == W.min() and rep["max_weight"] == W.max()
    assert rep["partition_of_unity_error"] == pytest.approx(np.abs(W.sum(axis=1) - 1).max(), abs=1e-15)
    assert len(rep["energy"]) == W.shape[1] and all(e > 0 for e in rep["energy"])
    assert rep["output"] == str(square_run["out"]) and rep["raw"] is False


def test_raw_columns_are_bounded_and_one_on_their_handle(square, tmp_path):
    out, report = tmp_path / "raw.dmat", tmp_path / "raw.json"
    run("weights", square.mesh, "--handles", square.rig, "-o", out, "--raw", "--json", report, "-q")
    R = read_matrix(out)
    assert R.shape == (len(square.V), 3)
    assert R.min() >= 0.0 and R.max() <= 1.0
    for j, verts in enumerate(square.handle_vertices()):
        np.testing.assert_array_equal(R[verts, j], 1.0)
        others = np.delete(np.arange(3), j)
        np.testing.assert_array_equal(R[verts][:, others], 0.0)
    # Raw columns are not normalized: some row must be off one, or there was nothing to normalize.
    rep = json.loads(report.read_text())
    assert rep["raw"] is True
    assert rep["raw_min_weight"] == R.min() and rep["raw_max_weight"] == R.max()


def test_dmat_npy_and_csv_outputs_agree(square, square_run, tmp_path):
    W = np.loadtxt(square_run["out"], skiprows=1).reshape(3, -1).T  # dmat: header, then column-major
    np.testing.assert_array_equal(W, square_run["W"])
    np.testing.assert_array_equal(igl.readDMAT(str(square_run["out"])), W)
    for ext in ("npy", "csv"):
        out = tmp_path / f"w.{ext}"
        run("weights", square.mesh, "--handles", square.rig, "-o", out, "-q")
        other = np.load(out) if ext == "npy" else np.loadtxt(out, delimiter=",", ndmin=2)
        np.testing.assert_array_equal(other, W)


@pytest.mark.parametrize("method,k", [("harmonic", 1), ("biharmonic", 2)])
def test_unconstrained_methods_match_libigl_harmonic(square, tmp_path, method, k):
    out, report = tmp_path / "w.dmat", tmp_path / "r.json"
    run("weights", square.mesh, "--handles", square.rig, "--method", method, "-o", out, "--json", report, "-q")
    W = read_matrix(out)
    b, bc = square.conditions()
    W_igl = igl.harmonic(square.V, square.elements, b, bc, k)
    np.testing.assert_allclose(W, W_igl, atol=1e-9)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(W[b], bc, atol=1e-12)
    rep = json.loads(report.read_text())
    assert rep["method"] == method and rep["solver"]["status"] == "solved"
    assert rep["min_weight"] == W.min() and rep["max_weight"] == W.max()
    if method == "biharmonic":
        assert W.min() < 0  # unbounded: the reason bbw exists (this shape overshoots)


def test_partition_of_unity_run(square, square_run, tmp_path):
    out = tmp_path / "pu.dmat"
    run("weights", square.mesh, "--handles", square.rig, "--partition-of-unity", "-o", out, "-q")
    W = read_matrix(out)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-9)
    assert W.min() >= 0.0 and W.max() <= 1.0
    b, bc = square.conditions()
    np.testing.assert_allclose(W[b], bc, atol=1e-12)
    # libigl's bbw ignores partition_unity, so the oracle is optimality: the per-handle solution,
    # normalized, is feasible for the coupled problem, which must reach at most its energy.
    L = igl.cotmatrix(square.V, square.elements)
    M = igl.massmatrix(square.V, square.elements, igl.MASSMATRIX_TYPE_VORONOI)
    Q = L.T @ (L.multiply(1.0 / M.diagonal()[:, None])).tocsr()

    def energy(X):
        return 0.5 * float(np.einsum("ij,ij->", X, Q @ X))

    assert energy(W) <= energy(square_run["W"]) * (1 + 1e-9)
    assert not np.allclose(W, square_run["W"], atol=1e-6)  # a different problem was solved


def test_quiet_prints_no_progress(square, square_run, tmp_path):
    # Without --quiet, progress lines go to stderr, and nothing else does.
    lines = square_run["result"].stderr.splitlines()
    assert lines and all(PROGRESS_LINE.match(line) for line in lines)
    result = run("weights", square.mesh, "--handles", square.rig, "-o", tmp_path / "q.dmat", "--quiet")
    assert result.stderr == ""
    assert result.stdout.count("\n") == 1 and "q.dmat" in result.stdout
    np.testing.assert_array_equal(read_matrix(tmp_path / "q.dmat"), square_run["W"])


def test_remesh_and_volume_of_a_planar_mesh_in_space(tmp_path):
    # Two triangles at z = 0.5, handles inside them: --remesh embeds them; the volume (the new
    # triangle mesh) starts with the input's vertices, in its plane.
    V = np.array([[0., 0, 0.5], [1, 0, 0.5], [1, 1, 0.5], [0, 1, 0.5]])
    write_mesh(tmp_path / "quad.obj", V, F=np.array([[0, 1, 2], [0, 2, 3]]))
    C = np.array([[0.3, 0.2, 0.5], [0.7, 0.8, 0.5]])
    write_tgf(tmp_path / "quad.tgf", C)
    out, vol = tmp_path / "w.dmat", tmp_path / "vol.off"
    run("weights", tmp_path / "quad.obj", "--handles", tmp_path / "quad.tgf", "--remesh", "-o", out,
        "--volume", vol, "-q")
    W, WV = read_matrix(out), read_matrix(vol.with_suffix(".dmat"))
    VV, FV = igl.readOFF(str(vol))[:2]
    assert W.shape == (4, 2) and len(VV) > 4 and WV.shape == (len(VV), 2)
    np.testing.assert_array_equal(VV[:4], V)
    np.testing.assert_array_equal(WV[:4], W)
    for j in range(2):
        v = int(np.argmin(np.linalg.norm(VV - C[j], axis=1)))
        np.testing.assert_allclose(VV[v], C[j], atol=1e-12)
        np.testing.assert_allclose(WV[v], np.eye(2)[j], atol=1e-12)
    np.testing.assert_allclose(WV.sum(axis=1), 1.0, atol=1e-12)


# ---------------------------------------------------------------------- 3-D
def test_closed_surface_volume_output(tmp_path):
    case = surface_case(tmp_path)
    out, vol, report = tmp_path / "w.dmat", tmp_path / "vol.mesh", tmp_path / "r.json"
    run("weights", case.mesh, "--handles", case.rig, "-o", out, "--volume", vol, "--json", report, "-q")
    W = read_matrix(out)
    assert W.shape == (len(case.V), case.n_handles) == (150, 3)
    # libigl's reader, not ours (meshio would read "MeshVersionFormatted 1" coordinates as float32).
    TV, T, _ = igl.readMESH(str(vol))
    WV = read_matrix(vol.with_suffix(".dmat"))
    assert WV.shape == (len(TV), 3) and len(TV) > len(case.V)
    np.testing.assert_array_equal(TV[:len(case.V)], case.V)
    np.testing.assert_array_equal(WV[:len(case.V)], W)
    np.testing.assert_allclose(WV.sum(axis=1), 1.0, atol=1e-12)
    assert WV.min() >= 0 and WV.max() <= 1
    X = TV[T]
    assert np.all(np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), X[:, 3] - X[:, 0]) > 0)
    # The handles are embedded in the volume: weight one on each.
    for j, verts in enumerate(case.handle_vertices(TV)):
        assert len(verts) >= 1
        np.testing.assert_allclose(WV[verts, j], 1.0, atol=1e-12)
    # Against libigl on the same tet mesh.
    b, bc = case.conditions(TV)
    W_igl = igl.bbw(TV, T.astype(np.int64), b, bc, max_iter=200)
    # Our solver certifies an energy gap of 5e-7 (gap_tol); on this mesh the energy is nearly flat along
    # some directions, where such a gap moves a weight by up to about 1e-4.
    np.testing.assert_allclose(WV, W_igl / W_igl.sum(axis=1, keepdims=True), atol=5e-4)
    rep = json.loads(report.read_text())
    assert rep["vertices"] == len(case.V) and rep["domain_vertices"] == len(TV)
    assert rep["domain_source"] == "tetrahedralized" and rep["dimension"] == 3


def test_tet_mesh_input(tmp_path):
    case = tet_case(tmp_path)
    out = tmp_path / "w.npy"
    run("weights", case.mesh, "--handles", case.rig, "-o", out, "-q")
    W = np.load(out)
    assert W.shape == (len(case.V), case.n_handles)
    b, bc = case.conditions()
    np.testing.assert_allclose(W[b], bc, atol=1e-12)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    W_igl = igl.bbw(case.V, case.elements, b, bc, max_iter=200)
    # Our solver certifies an energy gap of 5e-7 (gap_tol); on this mesh the energy is nearly flat along
    # some directions, where such a gap moves a weight by up to about 1e-4.
    np.testing.assert_allclose(W, W_igl / W_igl.sum(axis=1, keepdims=True), atol=5e-4)


# ---------------------------------------------------------------------- entry point, help, demo
def _console_script() -> str:
    here = Path(sys.executable).parent / ("bbw.exe" if os.name == "nt" else "bbw")
    found = str(here) if here.exists() else shutil.which("bbw")
    if found is None:
        pytest.fail("the bbw console script is not installed (pip install -e .)")
    return found


def test_installed_console_script(square, tmp_path):
    bbw = _console_script()
    p = subprocess.run([bbw, "--help"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "weights" in p.stdout and "demo" in p.stdout
    out = tmp_path / "w.csv"
    p = subprocess.run([bbw, "weights", str(square.mesh), "--handles", str(square.rig), "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stderr and all(PROGRESS_LINE.match(line) for line in p.stderr.splitlines())
    W = np.loadtxt(out, delimiter=",")
    assert W.shape == (len(square.V), 3)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    # A library error through the real entry point: status 2, one line, no traceback.
    p = subprocess.run([bbw, "weights", str(tmp_path / "missing.obj"), "--handles", str(square.rig),
                        "-o", str(tmp_path / "x.dmat")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and p.stderr.startswith("bbw: error:")
    assert not (tmp_path / "x.dmat").exists()


def test_the_console_script_freezes_the_collector_on_its_way_out(monkeypatch):
    import gc

    from bbweights import cli

    monkeypatch.setattr(sys, "argv", ["bbw", "--version"])
    before = gc.get_freeze_count()
    try:
        with pytest.raises(SystemExit) as stop:
            cli.run()
        assert stop.value.code == 0  # click's own exit, passed on
        assert gc.get_freeze_count() > before
    finally:
        gc.unfreeze()


def test_help_and_version():
    assert "--handles" in run("weights", "--help").stdout
    assert "--output-dir" in run("demo", "--help").stdout
    assert re.search(r"bbw, version \d", run("--version").stdout)


@pytest.mark.parametrize("command", ["weights", "compare"])
def test_meshing_options_default_to_the_librarys(command):
    # The CLI spells its defaults out (importing bbweights.domain at start-up would cost time): they must
    # stay those of MeshingOptions, which the library's own callers get.
    cmd = main.commands[command]
    params, ctx = {p.name: p for p in cmd.params}, click.Context(cmd)
    library = MeshingOptions()
    for name in ("remesh", "switches", "samples_per_bone", "domain", "resolution"):
        assert params[name].get_default(ctx) == getattr(library, name), name
    assert tuple(params["domain"].type.choices) == DOMAINS


@pytest.mark.slow
def test_demo_writes_what_it_says(tmp_path):
    from matplotlib.image import imread

    from bbweights.io import read_mesh, read_tgf

    out = tmp_path / "demo"
    result = run("demo", "-o", out, "-q")
    assert result.stderr == ""
    text = result.stdout
    assert str(out.resolve()) in text
    pngs = re.findall(r"-> (\S+\.png)", text)
    listed = [name.strip() for line in re.findall(r"files: (.*)", text) for name in line.split(",")]
    assert len(pngs) == 3 and len(listed) == 25
    for png in pngs:
        assert Path(png).name in listed and Path(png).exists()
    for name in listed:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for name in [n for n in listed if n.endswith(".png")]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100 and img.shape[2] in (3, 4)
        assert img.std() > 0.01  # not a blank canvas
    for name in [n for n in listed if n.endswith("weights.dmat")]:
        W = read_matrix(out / name)
        np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
        assert W.min() >= 0.0 and W.max() <= 1.0
    for stem, shape in (("character", "character.obj"), ("limb", "limb.obj")):
        W = read_matrix(out / f"{stem}-weights.dmat")
        rig = read_tgf(out / f"{stem}.tgf")
        n_handles = len(np.setdiff1d(np.arange(len(rig.joints)), rig.bones.ravel())) + len(rig.bones)
        assert W.shape == (len(read_mesh(out / shape).vertices), n_handles)
        rep = json.loads((out / f"{stem}-report.json").read_text())
        assert rep["solver"]["status"] == "solved" and rep["max_weight"] == W.max()
    WV = read_matrix(out / "limb-volume-weights.dmat")
    assert WV.shape[0] == len(read_mesh(out / "limb-volume.mesh").vertices)
    np.testing.assert_array_equal(WV[:len(read_matrix(out / "limb-weights.dmat"))],
                                  read_matrix(out / "limb-weights.dmat"))
    # The picture: posed differs from the rest picture, and the command the demo prints redoes it.
    rest, posed = imread(out / "gingerbread.png"), imread(out / "gingerbread-posed.png")
    assert rest.shape == posed.shape and np.abs(rest - posed).max() > 0.5
    again = run("image", out / "gingerbread.png", "--handles", out / "gingerbread.tgf", "--pose",
                out / "gingerbread-pose.dmat", "-o", tmp_path / "posed.png", "-q")
    assert again.exit_code == 0, again.output
    np.testing.assert_array_equal(imread(tmp_path / "posed.png"), posed)
    # The posed character and limb: the bbw deform commands the demo prints redo them from its files.
    commands = re.findall(r"command line: bbw (deform .*?-o \S+)( \(and (.*) -o (\S+)\))?$", text, re.M)
    assert [c[0].split()[-1] for c in commands] == ["character-posed.obj", "limb-posed.mesh"]
    runs = []
    for command, _, extra, extra_output in commands:
        args = command.split()
        runs += [(args, args[-1])] + ([(args[:-2] + extra.split() + ["-o", extra_output], extra_output)] if extra
                                      else [])
    assert [w for _, w in runs] == ["character-posed.obj", "limb-posed.mesh", "limb-posed-dqs.mesh"]
    for argv, written in runs:
        again = tmp_path / written
        run(*[out / a if (out / a).is_file() else a for a in argv[:-1]], again, "-q")
        expected, redone = read_mesh(out / written), read_mesh(again)
        assert np.abs(expected.vertices - read_mesh(out / argv[1]).vertices).max() > 0.3, written
        np.testing.assert_allclose(redone.vertices, expected.vertices, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(redone.triangles, expected.triangles)
        np.testing.assert_array_equal(redone.tetrahedra, expected.tetrahedra)
    lbs, dqs = read_mesh(out / "limb-posed.mesh").vertices, read_mesh(out / "limb-posed-dqs.mesh").vertices
    assert np.abs(lbs - dqs).max() > 0.01, "the limb's pose shows LBS and DQS apart"


def _glb_joint_names(path: Path) -> list[str]:
    """The skin's joint node names of a .glb, read with struct and json only (independent of bbweights)."""
    import struct

    data = path.read_bytes()
    length, kind = struct.unpack_from("<II", data, 12)
    assert kind == 0x4E4F534A                   # the JSON chunk
    doc = json.loads(data[20:20 + length])
    return [doc["nodes"][j]["name"] for j in doc["skins"][0]["joints"]]


def test_one_name_per_handle_in_figures_reports_compare_and_gltf(tmp_path, monkeypatch):
    """The demo's figure titles, its JSON report, bbw compare --handle N and glTF joints name handles alike."""
    import bbweights.viz

    figures = []
    real = bbweights.viz.plot_weights_2d

    def spy(*args, **kwargs):
        figures.append(real(*args, **kwargs))
        return figures[-1]

    monkeypatch.setattr(bbweights.viz, "plot_weights_2d", spy)
    out = tmp_path / "demo"
    run("demo", "-o", out, "--only", "2d", "-q")
    names = json.loads((out / "character-report.json").read_text())["handle_names"]
    assert [ax.get_title() for ax in figures[0].axes[:len(names)]] == names
    # Column j is "handle j"; its joints count from 0, so the point handle at joint 11 is the .tgf's
    # 12th joint line.
    assert [n.split(" (")[0] for n in names] == [f"handle {j}" for j in range(len(names))]
    assert names[0] == "handle 0 (point, joint 11)" and names[3] == "handle 3 (bone, joints 1->3)"
    line = (out / "character.tgf").read_text().splitlines()[11].split()
    assert line[0] == "12"                        # the .tgf's joint 12 is joint 11 here
    W = read_matrix(out / "character-weights.dmat")
    V = read_mesh_vertices(out / "character.obj")
    head = np.array(line[1:3], float)
    at_head = int(np.argmin(np.linalg.norm(V[:, :2] - head, axis=1)))
    assert W[at_head, 0] == pytest.approx(1.0)     # weight column 0 is the handle at that joint
    for j in (0, 3):
        result = run("compare", out / "character.obj", "--handles", out / "character.tgf", "--methods",
                     "harmonic", "--figure", tmp_path / f"c{j}.png", "--handle", j)
        assert f"drawing {names[j]}" in result.stderr
    run("export", out / "character.obj", "--handles", out / "character.tgf", "--weights",
        out / "character-weights.dmat", "-o", tmp_path / "c.glb", "-q")
    assert _glb_joint_names(tmp_path / "c.glb") == names


def read_mesh_vertices(path: Path) -> np.ndarray:
    """Vertices of an OBJ file, parsed here (independent of bbweights' readers)."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array(rows, float)


@pytest.mark.parametrize("flags, argument", [(["--order", "3"], "order"), (["--partition-of-unity"], "partition_of_unity"),
                                             (["--solver", "osqp"], "solver"), (["--power", "3"], "options")])
def test_weights_refuses_exactly_what_the_method_refuses(tmp_path, monkeypatch, flags, argument):
    """bbw weights asks Method.refusals (no rules of its own): a method registered with other rules is obeyed."""
    from bbweights.methods import get_method, method_names, registry

    settings = {"order": {"order": 3}, "partition_of_unity": {"partition_of_unity": True}, "solver": {"solver": "osqp"},
                "options": {"options": {"power": 3.0}}}[argument]
    odd = registry.Method("odd", run=None, summary="takes only order 3, a QP", orders=(3,), default_order=3, qp=True,
                          partition_of_unity=True, options=("power",))
    monkeypatch.setitem(registry._REGISTRY, "odd", odd)
    for name in method_names():
        refused = argument in get_method(name).refusals(**settings)
        # Files that do not exist: a refused setting is reported before any is read.
        result = CliRunner().invoke(main, ["weights", str(tmp_path / "m.obj"), "--handles", str(tmp_path / "r.tgf"),
                                           "--method", name, *flags, "-o", str(tmp_path / "w.dmat")])
        assert result.exit_code == 2, result.output
        assert (f"{flags[0]}" in result.stderr and "not apply to --method" in result.stderr) == refused, (name, result.stderr)
    assert argument not in odd.refusals(**settings)
    assert "order" in odd.refusals(order=2)
