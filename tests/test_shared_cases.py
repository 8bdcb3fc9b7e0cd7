"""Every case of ../shared/data/cases.json end to end, against libigl's converged igl.bbw.

Per case: our boundary conditions equal igl.boundary_conditions on the same
domain; each raw (per-handle) column's energy 1/2 w'Qw is no higher than
libigl's times (1 + 1e-6); raw weights lie in [0, 1]; normalized rows sum to
one within 1e-12; every handle has weight 1 on its own vertices.
"""
from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from bbweights.methods import WeightProblem
from bbweights.pipeline import compute_weights
from tests.conftest import DATA, as_igl, case_names, igl_or_skip, require_data, shared_cases

CASES = sorted(shared_cases()) or ["(shared data absent)"]
# libigl solves each handle's column on its own (it ignores partition of unity), so the oracle may run on a
# subset of the columns. In 3-D libigl takes 1 to 10 s a column, the largest share of the suite: three
# columns spread over the rig keep the comparison (benchmarks/bbw_vs_libigl.py compares all of them).
ORACLE_COLUMNS = {"bunny-points-3d": slice(0, None, 5), "hand-skeleton-3d": slice(0, None, 7),
                  "bbbunny-tetgen-3d": slice(0, None, 8)}


def run_case(name: str):
    case = shared_cases()[name]
    tet = case.get("tetgen", {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # bbbunny: 4 bone samples outside the surface are dropped with a warning
        return compute_weights(DATA / case.get("mesh", case.get("surface")), DATA / case["handles"],
                               switches=tet.get("switches", "pq2Y"), samples_per_bone=tet.get("samples_per_bone", 10))


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_case_against_libigl(name):
    require_data("cases.json")
    igl = igl_or_skip()
    rw = run_case(name)
    dom, rig, bcs = rw.domain, rw.rig, rw.conditions
    V, T = dom.vertices, dom.elements.astype(np.int64)

    # Boundary conditions: the same vertices and values as libigl's (which indexes cage edges into P).
    P = rig.point_handles
    CE = np.searchsorted(P, rig.cage_edges) if len(rig.cage_edges) else np.zeros((0, 2), np.int64)
    b_ref, bc_ref = igl.boundary_conditions(as_igl(V), T, as_igl(rig.joints), P.astype(np.int64),
                                            rig.bones.astype(np.int64) if len(rig.bones) else np.zeros((0, 2), np.int64),
                                            CE.astype(np.int64), np.zeros((0, 3), np.int64))
    # libigl accepts a vertex on a bone only within 1e-7 of the segment's parameter range, so at a joint
    # that the mesh vertex misses by a rounding error it drops some of the bones meeting there (and can
    # miss a leaf bone's tip). Away from joints the conditions must agree exactly; at a joint ours split
    # the vertex evenly between every bone that meets there.
    diag = np.linalg.norm(np.ptp(V, axis=0))
    at_joint = np.linalg.norm(V[bcs.b][:, None, :] - rig.joints[None, :, :], axis=2).min(axis=1) <= 1e-6 * diag
    assert np.isin(b_ref, bcs.b).all() and np.isin(np.setdiff1d(bcs.b, b_ref), bcs.b[at_joint]).all()
    rows = np.searchsorted(bcs.b, b_ref)
    away = ~at_joint[rows]
    np.testing.assert_allclose(bcs.bc[rows[away]], bc_ref[away], atol=1e-12)
    p = len(rig.point_handles)
    for r in np.flatnonzero(at_joint):
        j = np.argmin(np.linalg.norm(rig.joints - V[bcs.b[r]], axis=1))
        bones = np.flatnonzero((rig.bones == j).any(axis=1))
        if len(bones):
            expected = np.zeros(rig.n_handles)
            expected[p + bones] = 1.0 / len(bones)
            np.testing.assert_allclose(bcs.bc[r], expected, atol=1e-15)

    raw, W = rw.result.raw, rw.result.weights
    assert rw.result.solver.success
    assert raw.min() >= 0.0 and raw.max() <= 1.0
    assert np.abs(W.sum(axis=1) - 1).max() <= 1e-12
    for col, verts in enumerate(bcs.handle_vertices):
        interior = verts if len(verts) == 1 else verts[(bcs.bc[np.searchsorted(bcs.b, verts), col] == 1.0)]
        assert len(interior) and np.all(raw[interior, col] == 1.0), rig.handle_names()[col]

    # Energies against libigl's converged active-set solution on the same problem.
    cols = np.arange(rig.n_handles)[ORACLE_COLUMNS.get(name, slice(None))]
    W_igl = igl.bbw(V, T, bcs.b.astype(np.int64), np.ascontiguousarray(bcs.bc[:, cols]))
    problem = WeightProblem.build(V, T, bcs.b, bcs.bc[:, cols])
    ours, theirs = problem.energy(raw[:, cols]), problem.energy(W_igl)
    assert np.all(ours <= theirs * (1 + 1e-6)), (ours - theirs) / theirs
    assert rw.weights.shape == (dom.n_input, rig.n_handles)


def test_case_names_are_checked_against_cases_json():
    path = DATA / "cases.json"
    known = list(json.loads(path.read_text())) if path.exists() else []
    assert case_names() == known
    assert case_names(known[:1]) == known[:1]
    with pytest.raises(ValueError, match="unknown cases nope, woody; known: ") as err:
        case_names(["nope", *known[:1], "woody"])
    assert all(name in str(err.value) for name in known)


@pytest.mark.parametrize("script", ["monotonic_vs_bbw.py", "pou_vs_clarabel.py"])
def test_benchmarks_refuse_an_unknown_case_by_name(script):
    require_data("cases.json")
    root = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, str(root / "benchmarks" / script), "--cases", "woody-points"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1 and run.stdout == ""
    assert "unknown case woody-points; known: " in run.stderr and "woody-points-2d" in run.stderr
