"""3-D meshing with handles embedded (TetGen), winding numbers, prepare_domain in 3-D."""
import warnings
from types import SimpleNamespace

import igl
import numpy as np
import pytest

from bbweights.domain import (TetMesh, prepare_domain, tetrahedralize_surface, validate_mesh,
                              winding_number)
from bbweights.errors import MeshError, RigError
from bbweights.geometry import bounding_box_diagonal, simplex_signed_volumes
from bbweights.rig import Rig

from tests.conftest import DATA

BOX_V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0],
                  [0, 0, 1], [2, 0, 1], [2, 1, 1], [0, 1, 1]], dtype=float)
BOX_F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


def _read_tgf(path):
    """The rig of a .tgf file (the reader itself is tested in tests/io)."""
    return Rig.from_file(path)


def _vertex_rows(V, X, rtol=1e-12):
    """Index of the vertex equal to each point (to rtol of the size), -1 where none."""
    tol = rtol * bounding_box_diagonal(V)
    d = np.linalg.norm(V[None] - X[:, None], axis=2)
    i = d.argmin(axis=1)
    return np.where(d[np.arange(len(X)), i] <= tol, i, -1)


def _enclosed_volume(V, F):
    """Volume inside a closed outward surface, by the divergence theorem."""
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


def test_winding_number_against_libigl(monkeypatch):
    import bbweights.domain.inside as inside_module

    X = np.random.default_rng(1).uniform(-0.5, 2.5, (300, 3))
    w = winding_number(BOX_V, BOX_F, X)
    np.testing.assert_allclose(w, igl.winding_number(BOX_V, BOX_F, X), atol=1e-10)
    inside = np.all((X > 0) & (X < [2, 1, 1]), axis=1)
    np.testing.assert_array_equal(np.abs(w) > 0.5, inside)
    np.testing.assert_allclose(winding_number(BOX_V, BOX_F[:, ::-1], X), -w, atol=1e-12)
    monkeypatch.setattr(inside_module, "_CHUNK_ENTRIES", 100)  # 8 points per chunk, the last one short
    np.testing.assert_allclose(winding_number(BOX_V, BOX_F, X), w, atol=1e-14)


def test_box_with_point_handle_bone_and_cage():
    rig = Rig(joints=[[0.5, 0.5, 0.5], [0.3, 0.2, 0.3], [1.7, 0.8, 0.6],
                      [1.0, 0.3, 0.4], [1.2, 0.6, 0.5]],
              bones=[[1, 2]], cage_edges=[[3, 4]])
    m = tetrahedralize_surface(BOX_V, BOX_F, rig, samples_per_bone=5)
    assert isinstance(m, TetMesh) and m.n_surface == 8
    validate_mesh(m.vertices, m.tetrahedra)
    np.testing.assert_array_equal(m.vertices[:8], BOX_V)
    assert np.all(simplex_signed_volumes(m.vertices, m.tetrahedra) > 0)
    assert simplex_signed_volumes(m.vertices, m.tetrahedra).sum() == pytest.approx(2.0, rel=1e-12)
    # Every requested point is a vertex, and `embedded` says which.
    t = np.arange(1, 6) / 6
    bone = rig.joints[1] + t[:, None] * (rig.joints[2] - rig.joints[1])
    cage = rig.joints[3] + t[:, None] * (rig.joints[4] - rig.joints[3])
    wanted = np.vstack([rig.joints[[0, 3, 4]], rig.joints[[1, 2]], bone, cage])
    rows = _vertex_rows(m.vertices, wanted)
    assert np.all(rows >= 8)
    assert sorted(rows) == sorted(m.embedded)
    np.testing.assert_array_equal(m.vertices[m.embedded[:3]], rig.joints[[0, 3, 4]])


def test_coincident_handle_points_share_a_vertex():
    rig = Rig(joints=[[0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [2.0, 1.0, 1.0]])  # the last is a corner
    m = tetrahedralize_surface(BOX_V, BOX_F, rig)
    assert m.embedded[0] == m.embedded[1] and m.embedded[2] == 6
    validate_mesh(m.vertices, m.tetrahedra)


def test_bunny_with_bones():
    obj, tgf = DATA / "big-buck-bunny.obj", DATA / "big-buck-bunny.tgf"
    if not obj.exists() or not tgf.exists():
        pytest.skip(f"bbbunny-tetgen-3d data not found in {DATA}")
    V, F = igl.read_triangle_mesh(str(obj))
    rig = _read_tgf(tgf)
    assert (len(V), len(F), len(rig.bones)) == (4080, 8156, 20)
    with pytest.warns(UserWarning, match=r"bone 9 .*: 4 of 12 samples lie outside") as record:
        m = tetrahedralize_surface(V, F, rig, switches="pq2YQ", samples_per_bone=10)
    assert len([w for w in record if issubclass(w.category, UserWarning)]) == 1
    validate_mesh(m.vertices, m.tetrahedra)
    np.testing.assert_array_equal(m.vertices[:4080], V)
    assert np.all(simplex_signed_volumes(m.vertices, m.tetrahedra) > 0)
    # All kept samples are vertices: 21 joints + 200 interior samples - 4 outside.
    pts, _ = rig.bone_samples(10)
    kept = pts[np.abs(igl.winding_number(V, F, pts)) > 0.5]
    assert len(kept) == 217 == len(m.embedded)
    rows = _vertex_rows(m.vertices[m.n_surface:], kept)
    assert np.all(rows >= 0)
    np.testing.assert_array_equal(m.vertices[m.embedded], kept)
    # TetGen meshes the surface rounded to 2**-20 of its diagonal, and may put a point on a face it
    # cannot recover (two on the ears here): the tetrahedra fill the input surface to that rounding.
    total = simplex_signed_volumes(m.vertices, m.tetrahedra).sum()
    assert total == pytest.approx(_enclosed_volume(V, F), rel=1e-8)


def test_open_surface_is_rejected():
    with pytest.raises(MeshError, match="not closed"):
        tetrahedralize_surface(BOX_V, BOX_F[:-1])
    flipped = BOX_F.copy()
    flipped[3] = flipped[3][::-1]
    with pytest.raises(MeshError, match="not consistently oriented"):
        tetrahedralize_surface(BOX_V, flipped)
    with pytest.raises(MeshError, match=r"shape \(n, 3\)"):
        tetrahedralize_surface(BOX_V[:, :2], BOX_F)


def test_handles_outside_the_surface():
    # A handle with nothing inside is named in a warning and listed as lost (a zero weight column).
    with pytest.warns(UserWarning, match=r"handle 1 \(point, joint 1\) at .* lies outside the surface: its weight column is zero"):
        m = tetrahedralize_surface(BOX_V, BOX_F, Rig(joints=[[0.5, 0.5, 0.5], [3.0, 0.5, 0.5]]))
    assert m.lost.tolist() == [False, True]
    np.testing.assert_array_equal(m.vertices[m.embedded], [[0.5, 0.5, 0.5]])
    rig = Rig(joints=[[3, 0, 0], [4, 0, 0.0], [0.5, 0.5, 0.5]], bones=[[0, 1]])
    with pytest.warns(UserWarning, match=r"bone 0 .* entirely outside the surface: its weight column is zero"):
        m = tetrahedralize_surface(BOX_V, BOX_F, rig)
    assert m.lost.tolist() == [False, True]
    # Nothing left at all is an error.
    with pytest.raises(RigError, match="every handle lies outside"):
        tetrahedralize_surface(BOX_V, BOX_F, Rig(joints=[[3, 0, 0], [4, 0, 0.0]], bones=[[0, 1]]))
    with pytest.raises(RigError, match="3-D joints"):
        tetrahedralize_surface(BOX_V, BOX_F, Rig(joints=[[0.5, 0.5]]))
    # A bone poking out: its outside samples are dropped with a warning.
    rig = Rig(joints=[[1.0, 0.5, 0.5], [3.0, 0.5, 0.5]], bones=[[0, 1]])
    with pytest.warns(UserWarning, match=r"bone 0 \(joints 0 -> 1\): 6 of 11 samples"):
        m = tetrahedralize_surface(BOX_V, BOX_F, rig, samples_per_bone=9)
    assert np.all(m.vertices[m.embedded][:, 0] < 2.0)


def test_max_volume_and_quiet(capfd):
    # Without Y TetGen may split the surface too, but the input vertices keep their indices.
    m = tetrahedralize_surface(BOX_V, BOX_F, switches="pq2", max_volume=0.001)
    validate_mesh(m.vertices, m.tetrahedra)
    np.testing.assert_array_equal(m.vertices[:8], BOX_V)
    assert len(m.tetrahedra) > 2000
    # TetGen's smoothing after refinement may exceed the bound a little.
    assert simplex_signed_volumes(m.vertices, m.tetrahedra).max() <= 0.002
    assert capfd.readouterr().out == ""
    with pytest.raises(MeshError, match="max_volume"):
        tetrahedralize_surface(BOX_V, BOX_F, max_volume=0.0)


def test_prepare_domain_3d():
    rig = Rig(joints=[[0.3, 0.2, 0.3], [1.7, 0.8, 0.6]], bones=[[0, 1]])
    d = prepare_domain(SimpleNamespace(vertices=BOX_V, triangles=BOX_F, tetrahedra=None), rig)
    assert (d.dim, d.source, d.n_input) == (3, "tetrahedralized", 8)
    assert d.elements.shape[1] == 4 and len(d.embedded) == 12
    given = prepare_domain(SimpleNamespace(vertices=d.vertices, triangles=None,
                                           tetrahedra=d.elements), rig)
    assert (given.source, given.n_input) == ("given", len(d.vertices))
    np.testing.assert_array_equal(given.elements, d.elements)
    bad = d.elements.copy()
    bad[0] = bad[0][[1, 0, 2, 3]]
    with pytest.raises(MeshError, match="inverted"):
        prepare_domain(SimpleNamespace(vertices=d.vertices, triangles=None, tetrahedra=bad), rig)
    with pytest.raises(RigError, match="3-D joints"):
        prepare_domain(SimpleNamespace(vertices=BOX_V, triangles=BOX_F, tetrahedra=None),
                       Rig(joints=[[0.5, 0.5]]))
    with pytest.raises(ValueError, match="2-D triangle meshes only"):
        prepare_domain(SimpleNamespace(vertices=d.vertices, triangles=None, tetrahedra=d.elements),
                       rig, remesh=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        prepare_domain(SimpleNamespace(vertices=BOX_V, triangles=BOX_F, tetrahedra=np.zeros((0, 4))),
                       rig)


@pytest.mark.parametrize("switches", ["", "z", "pH", "ph", "pq2Yk", "q2Y", 3])
def test_unsafe_tetgen_switches_are_refused_before_tetgen_runs(switches):
    from bbweights.domain import check_tetgen_switches
    from bbweights.errors import InputError

    with pytest.raises(InputError, match="expected switches including 'p'"):
        check_tetgen_switches(switches)
    with pytest.raises(InputError):
        tetrahedralize_surface(BOX_V, BOX_F, switches=switches)


@pytest.mark.parametrize("switches", ["p", "pq2Y", "pq1.2/10Ya0.01", "pYQ", "pq2YQT1e-8"])
def test_safe_tetgen_switches_pass(switches):
    from bbweights.domain import check_tetgen_switches

    check_tetgen_switches(switches)
