"""``bbw compare``: the property table, its JSON and its figure, on a generated shape and the shared cases.

The reported figures are checked against direct calls of the analysis
functions on separately computed weights, and a few of them (minimum,
negative entries, partition error, spurious extrema) against this file's own
numpy/scipy computations, which share no code with bbweights.analysis.
"""
from __future__ import annotations

import json
import warnings
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from click.testing import CliRunner

from bbweights import analysis
from bbweights.cli import main
from bbweights.cli.compare import ROWS
from bbweights.domain import triangulate_outline
from bbweights.io import write_mesh, write_tgf
from bbweights.methods import method_names, registry
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig
from tests.conftest import DATA, require_data, shared_cases

from .test_bad_input import check_error

TABLE_KEYS = ["energy", "min_weight", "negative_entries", "shape_leak", "sparsity", "spurious_extrema",
              "partition_error", "interpolation_error", "linear_precision_error", "seconds"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(*args, expect: int = 0):
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == expect, (result.output, result.exception)
    assert "Traceback" not in result.output
    return result


def extrema_count(T: np.ndarray, W: np.ndarray, b: np.ndarray, tol: float) -> int:
    """Vertices off ``b`` above or below all their neighbours by more than ``tol``, summed over columns.

    An independent count: neighbours from a sparse adjacency matrix, their
    max and min as row maxima of shifted positive values.
    """
    pairs = np.vstack([T[:, [i, j]] for i, j in combinations(range(T.shape[1]), 2)])
    n = len(W)
    A = sp.coo_matrix((np.ones(2 * len(pairs)), (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]])),
                      shape=(n, n)).tocsr()
    A.data[:] = 1.0
    free = np.ones(n, bool)
    free[b] = False
    shift = 1.0 + 2 * np.abs(W).max()
    total = 0
    for w in W.T:
        hi = np.asarray(A.multiply((w + shift)[None, :]).max(axis=1).todense()).ravel() - shift
        lo = shift - np.asarray(A.multiply((shift - w)[None, :]).max(axis=1).todense()).ravel()
        total += int(np.count_nonzero(free & ((w > hi + tol) | (w < lo - tol))))
    return total


def table_row(stdout: str, label: str) -> list[str]:
    line = next(line for line in stdout.splitlines() if line.startswith(label))
    return line[len(label):].split()


class Spy:
    """Records every RigWeights that compute_weights returns (to check figures against the same weights)."""

    def __init__(self, monkeypatch):
        import bbweights.pipeline

        self.runs = {}
        real = bbweights.pipeline.compute_weights

        def spy(mesh, rig=None, method="bbw", **kw):
            rw = real(mesh, rig, method, **kw)
            self.runs[method] = rw
            return rw

        monkeypatch.setattr(bbweights.pipeline, "compute_weights", spy)


def check_against_direct(report: dict, runs: dict) -> None:
    """Each method's figures equal the analysis functions on its weights, and this file's own counts."""
    for name, rw in runs.items():
        V, T, W = rw.domain.vertices, rw.domain.elements, rw.result.weights
        got = report[name]
        assert set(TABLE_KEYS) <= set(got), name
        direct = analysis.weight_properties(V, T, W, rw.rig, rw.conditions).as_dict()
        for key in TABLE_KEYS[:-1]:
            want = direct[key]
            assert (got[key] is None and np.isnan(want)) or got[key] == pytest.approx(want, rel=1e-12), (name, key)
        assert got["energy"] == pytest.approx(analysis.energy(V, T, W).sum(), rel=1e-12)
        assert got["min_weight"] == W.min()
        assert got["negative_entries"] == int((W < -1e-12).sum())
        assert got["partition_error"] == pytest.approx(np.abs(W.sum(axis=1) - 1).max(), abs=1e-15)
        assert got["spurious_extrema"] == extrema_count(T, W, rw.conditions.b, tol=1e-6), name
        assert got["seconds"] > 0


# ---------------------------------------------------------------------- a generated 2-D shape
U_OUTLINE = np.array([[0, 0], [3, 0], [3, 3], [1.7, 3], [1.7, 0.8], [1.3, 0.8], [1.3, 3], [0, 3]], float)
U_JOINTS = np.array([[0.9, 2.6, 0.0], [2.1, 2.6, 0.0], [1.5, 0.3, 0.0]])


@pytest.fixture(scope="module")
def u_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("u")
    V, F = triangulate_outline(U_OUTLINE, rig=Rig(joints=U_JOINTS), max_area=0.01)
    mesh, rig = folder / "u.obj", folder / "u.tgf"
    write_mesh(mesh, np.column_stack([V, np.zeros(len(V))]), F=F)
    write_tgf(rig, U_JOINTS)
    return mesh, rig, folder


@pytest.fixture(scope="module")
def u_run(u_files):
    mesh, rig, folder = u_files
    out, fig = folder / "u.json", folder / "u.png"
    result = run("compare", mesh, "--handles", rig, "--json", out, "--figure", fig, "--handle", 1)
    return result, json.loads(out.read_text()), fig


def test_table_has_every_property_and_a_column_per_method(u_run):
    result, report, _ = u_run
    names = list(method_names())          # bbw, harmonic, biharmonic, and whatever else is registered
    assert list(report) == names
    lines = result.stdout.splitlines()
    assert "3 handles (3 point handles)" in lines[0]
    assert lines[1].split() == names
    for label, key, _ in ROWS:
        cells = table_row(result.stdout, label)
        assert len(cells) == len(names), label
    for key, label in (("spurious_extrema", "spurious extrema"), ("negative_entries", "negative entries")):
        # A method that cannot take this rig (mvc: cages only) is a column of dashes.
        expected = ["-" if "skipped" in report[n] else f"{report[n][key]:,}" for n in names]
        assert table_row(result.stdout, label) == expected
    assert "drawing handle 1 (point, joint 1)" in result.stderr and "wrote" in result.stderr


def test_json_figures_equal_direct_calls_on_separately_computed_weights(u_files, u_run):
    mesh, rig, _ = u_files
    _, report, _ = u_run
    for name in ("bbw", "harmonic", "biharmonic"):
        rw = compute_weights(mesh, rig, name)
        check_against_direct({name: report[name]}, {name: rw})
    # What the methods are known for, on a shape with a slot: harmonic weights have no spurious extrema
    # on a Delaunay mesh, biharmonic ones go negative, bbw stays in [0, 1]; Euclidean leaks do not happen.
    assert report["harmonic"]["spurious_extrema"] == 0
    assert report["biharmonic"]["negative_entries"] > 0 and report["bbw"]["negative_entries"] == 0
    assert report["bbw"]["min_weight"] >= 0 and report["bbw"]["shape_leak"] < 0.05
    assert report["harmonic"]["linear_precision_error"] > 0.01      # point handles do not reproduce x


def test_figure_is_a_png_showing_the_handle(u_run):
    from matplotlib.image import imread

    _, _, fig = u_run
    assert fig.read_bytes()[:8] == PNG_MAGIC
    img = imread(fig)
    assert img.ndim == 3 and img.shape[1] > 600 and img.shape[0] > 250
    highlight = np.array([1.0, 0x3B / 255, 0x30 / 255])          # the shown handle, in red
    assert (np.abs(img[..., :3] - highlight).max(axis=2) < 0.04).sum() > 20


def test_methods_option_chooses_and_orders_the_columns(u_files, tmp_path):
    mesh, rig, _ = u_files
    out = tmp_path / "r.json"
    result = run("compare", mesh, "--handles", rig, "--methods", "biharmonic,harmonic", "--json", out, "-q")
    assert list(json.loads(out.read_text())) == ["biharmonic", "harmonic"]
    assert result.stdout.splitlines()[1].split() == ["biharmonic", "harmonic"]
    assert result.stderr == ""


def test_a_method_that_cannot_take_the_rig_is_skipped_by_default_and_refused_by_name(tmp_path, monkeypatch):
    joints = np.array([[0.6, 2.6, 0.0], [0.6, 0.4, 0.0], [2.3, 1.5, 0.0]])
    V, F = triangulate_outline(U_OUTLINE, rig=Rig(joints=joints, bones=[[0, 1]]), max_area=0.01)
    mesh, rig = tmp_path / "u.obj", tmp_path / "bone.tgf"
    write_mesh(mesh, np.column_stack([V, np.zeros(len(V))]), F=F)
    write_tgf(rig, joints, bones=[[0, 1]])

    def never(inp):
        raise AssertionError("a skipped method must not run")

    monkeypatch.setitem(registry._REGISTRY, "points-only",
                        registry.Method("points-only", never, "test method", handles=("points",)))
    out = tmp_path / "s.json"
    result = run("compare", mesh, "--handles", rig, "--json", out, "-q")
    report = json.loads(out.read_text())
    assert "bones" in report["points-only"]["skipped"]
    assert result.stdout.splitlines()[1].split()[-1] == "points-only"
    assert table_row(result.stdout, "spurious extrema")[-1] == "-"
    assert any(line.startswith("note: points-only skipped") for line in result.stdout.splitlines())
    assert report["harmonic"]["linear_precision_error"] is None          # a bone: undefined, and said why
    assert "undefined for bones" in report["harmonic"]["notes"]["linear_precision_error"]
    bad = CliRunner().invoke(main, ["compare", str(mesh), "--handles", str(rig), "--methods",
                                    "harmonic,points-only", "--json", str(tmp_path / "t.json"), "-q"])
    check_error(bad, tmp_path / "t.json", r"--methods points-only", r"bones", quiet=True)


def test_an_unknown_method_is_a_usage_error_listing_the_methods(u_files):
    mesh, rig, _ = u_files
    result = CliRunner().invoke(main, ["compare", str(mesh), "--handles", str(rig), "--methods", "bbw,nosuch"])
    assert result.exit_code == 2 and "nosuch" in result.stderr and "biharmonic" in result.stderr


@pytest.mark.parametrize("args, patterns", [
    (["--handle", "3", "--figure", "{d}/f.png"], [r"--handle 3", r"3 handles"]),
    (["--handle", "1"], [r"--handle.*--figure"]),
    (["--figure", "{d}/f.jpg"], [r"\.jpg", r"\.png"]),
    (["--json", "{mesh}"], [r"input mesh"]),
    (["--json", "{d}/missing/r.json"], [r"does not exist"]),
    (["--tetgen", "z"], [r"--tetgen 'z'", r"'p'"]),
    (["--tetgen", "pq1.5Y", "--domain", "surface"], [r"--tetgen does not apply to --domain surface"]),
])
def test_bad_options_fail_with_one_line_and_write_nothing(u_files, tmp_path, args, patterns):
    mesh, rig, _ = u_files
    before = mesh.read_bytes()
    args = [a.format(d=tmp_path, mesh=mesh) for a in args]
    result = CliRunner().invoke(main, ["compare", str(mesh), "--handles", str(rig), "-q", *args])
    check_error(result, tmp_path / "f.png", *patterns, quiet=True)
    assert not list(tmp_path.iterdir())
    assert mesh.read_bytes() == before


# ---------------------------------------------------------------------- the shared data
def test_woody(monkeypatch, tmp_path):
    require_data("woody.obj", "woody.tgf")
    spy = Spy(monkeypatch)
    out, fig = tmp_path / "woody.json", tmp_path / "woody.png"
    result = run("compare", DATA / "woody.obj", "--handles", DATA / "woody.tgf", "--json", out, "--figure", fig)
    report = json.loads(out.read_text())
    ran = {n: r for n, r in report.items() if "skipped" not in r}     # mvc and natural-neighbors skip bones
    assert {"bbw", "harmonic", "biharmonic"} <= set(ran) and set(spy.runs) == set(ran)
    check_against_direct(ran, spy.runs)
    assert all(ran[n]["linear_precision_error"] is None for n in ran)   # bones: undefined, said so
    assert "undefined for bones" in result.stdout
    assert fig.read_bytes()[:8] == PNG_MAGIC


def _measured_cases():
    cases = shared_cases()
    two_d = sorted(n for n, c in cases.items() if c["dim"] == 2)
    # hand-skeleton-3d is the quickest 3-D case for bbw (about 30 s on 2 cores; the bunnies take minutes).
    three_d = [pytest.param("hand-skeleton-3d", marks=pytest.mark.slow)] if "hand-skeleton-3d" in cases else []
    return two_d + three_d or ["(shared data absent)"]


@pytest.mark.parametrize("name", _measured_cases())
def test_shared_case_reports_the_spurious_extrema_of_bbw_and_biharmonic(name, monkeypatch, tmp_path):
    require_data("cases.json")
    case = shared_cases()[name]
    spy = Spy(monkeypatch)
    out = tmp_path / "r.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run("compare", DATA / case.get("mesh", case.get("surface")), "--handles", DATA / case["handles"],
                     "--methods", "bbw,biharmonic", "--json", out, "-q")
    report = json.loads(out.read_text())
    assert list(report) == ["bbw", "biharmonic"]
    counts = table_row(result.stdout, "spurious extrema")
    for name_, cell in zip(report, counts):
        rw = spy.runs[name_]
        direct = extrema_count(rw.domain.elements, rw.result.weights, rw.conditions.b, tol=1e-6)
        assert report[name_]["spurious_extrema"] == direct and cell == f"{direct:,}", (name_, cell, direct)
    assert report["bbw"]["negative_entries"] == 0 and report["biharmonic"]["negative_entries"] > 0
    assert Path(out).exists()
