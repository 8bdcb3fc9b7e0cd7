"""2-D meshing with handles embedded (Triangle), 2-D inside tests, prepare_domain in 2-D."""
import warnings
from types import SimpleNamespace

import igl
import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from bbweights.domain import (boundary_loops, even_odd_inside_2d, prepare_domain, remesh_2d,
                              triangulate_outline, validate_mesh, winding_number_2d)
from bbweights.errors import MeshError, RigError
from bbweights.geometry import bounding_box_diagonal, point_segment_distance, simplex_signed_volumes
from bbweights.rig import Rig

from tests.conftest import DATA
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _read_tgf(path):
    """The rig of a .tgf file (the reader itself is tested in tests/io)."""
    return Rig.from_file(path)


def _edges(F):
    return np.unique(np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)


def _distance_to_edges(V, F, X):
    E = _edges(F)
    d, _ = point_segment_distance(X[:, None, :], V[E[:, 0]][None], V[E[:, 1]][None])
    return d.min(axis=1)


def _has_vertex(V, x):
    return bool(np.any(np.all(V == np.asarray(x), axis=1)))


def _area(V, F):
    """Total signed area (libigl's doublearea is signed for 2-D vertices)."""
    return float(np.sum(igl.doublearea(V, F)) / 2)


def test_square_with_bone_and_point_handle():
    rig = Rig(joints=[[0.2, 0.3], [0.7, 0.6], [0.4, 0.8]], bones=[[0, 1]])
    V, F = triangulate_outline(SQUARE, rig=rig)
    validate_mesh(V, F)
    np.testing.assert_array_equal(V[:4], SQUARE)  # input points first, in order
    for j in range(3):  # joints and the point handle are vertices, exactly
        assert _has_vertex(V, rig.joints[j])
    # The bone is covered by mesh edges: every point of it lies on one.
    t = np.linspace(0, 1, 201)[:, None]
    X = (1 - t) * rig.joints[0] + t * rig.joints[1]
    assert _distance_to_edges(V, F, X).max() <= 1e-12 * bounding_box_diagonal(SQUARE)
    assert np.all(simplex_signed_volumes(V, F) > 0)
    assert _area(V, F) == pytest.approx(1.0, rel=1e-12)
    # Default size bound and Triangle's quality switch.
    assert igl.doublearea(V, F).max() / 2 <= (np.sqrt(2) / 40) ** 2 * (1 + 1e-12)
    assert np.degrees(igl.internal_angles(V, F).min()) >= 30.0 - 1e-6


def test_default_sizes_scale_with_the_shape():
    rig = Rig(joints=[[0.2, 0.3], [0.7, 0.6]], bones=[[0, 1]])
    V1, F1 = triangulate_outline(SQUARE, rig=rig)
    big = Rig(joints=rig.joints * 1e4, bones=rig.bones)
    V2, F2 = triangulate_outline(SQUARE * 1e4, rig=big)
    # Same sizes relative to the shape (Triangle's rounding differs a little between scales).
    assert abs(len(F1) - len(F2)) <= 0.05 * len(F1)
    assert igl.doublearea(V2, F2).max() / 2 <= (1e4 * np.sqrt(2) / 40) ** 2 * (1 + 1e-12)
    np.testing.assert_array_equal(V2[:4], SQUARE * 1e4)


def test_three_column_joints_must_be_planar():
    V, _ = triangulate_outline(SQUARE, rig=Rig(joints=[[0.3, 0.3, 0.0]]), max_area=0.1)
    assert _has_vertex(V, [0.3, 0.3])
    with pytest.raises(RigError, match="planar joints"):
        triangulate_outline(SQUARE, rig=Rig(joints=[[0.3, 0.3, 0.0], [0.5, 0.5, 1.0]]))


def test_bone_leaving_the_outline_is_clipped_with_a_warning():
    rig = Rig(joints=[[0.5, 0.5], [1.5, 0.5]], bones=[[0, 1]])
    with pytest.warns(UserWarning, match=r"bone 0 \(joints 0 -> 1\).*50.0%.*clipped"):
        V, F = triangulate_outline(SQUARE, rig=rig)
    validate_mesh(V, F)
    assert np.all((V >= 0) & (V <= 1))
    assert _has_vertex(V, [1.0, 0.5])  # where the bone leaves
    t = np.linspace(0, 1, 101)[:, None]
    X = (1 - t) * np.array([0.5, 0.5]) + t * np.array([1.0, 0.5])
    assert _distance_to_edges(V, F, X).max() <= 1e-12
    assert _area(V, F) == pytest.approx(1.0, rel=1e-12)


def test_bone_crossing_the_whole_outline_is_clipped_on_both_sides():
    rig = Rig(joints=[[-0.5, 0.25], [1.5, 0.75]], bones=[[0, 1]])
    with pytest.warns(UserWarning, match="50.0%"):
        V, F = triangulate_outline(SQUARE, rig=rig)
    assert _has_vertex(V, [0.0, 0.375]) and _has_vertex(V, [1.0, 0.625])
    validate_mesh(V, F)


def test_cage_edge_is_a_chain_of_mesh_edges():
    rig = Rig(joints=[[0.2, 0.2], [0.8, 0.3], [0.5, 0.9]], cage_edges=[[0, 1], [1, 2], [2, 0]])
    V, F = triangulate_outline(SQUARE, rig=rig)
    for a, b in rig.cage_edges:
        t = np.linspace(0, 1, 51)[:, None]
        X = (1 - t) * rig.joints[a] + t * rig.joints[b]
        assert _distance_to_edges(V, F, X).max() <= 1e-12


def test_handles_outside_raise():
    with pytest.raises(RigError, match=r"handle 0 \(point, joint 2\) .* outside"):
        triangulate_outline(SQUARE, rig=Rig(joints=[[0.2, 0.2], [0.3, 0.3], [2.0, 2.0]],
                                            bones=[[0, 1]]))
    with pytest.raises(RigError, match="bone 0 .* entirely outside"):
        triangulate_outline(SQUARE, rig=Rig(joints=[[2.0, 2.0], [3.0, 2.0]], bones=[[0, 1]]))


def test_point_handle_on_an_outline_vertex_reuses_it():
    V, F = triangulate_outline(SQUARE, rig=Rig(joints=[[1.0, 1.0], [0.5, 0.0]]), max_area=0.05)
    validate_mesh(V, F)  # no duplicate (unused) vertex
    assert np.sum(np.all(V == [1.0, 1.0], axis=1)) == 1
    assert _has_vertex(V, [0.5, 0.0])  # on an outline segment: splits it


def _square_with_hole():
    P = np.vstack([SQUARE * 3, SQUARE + 1])
    S = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    return P, S


@pytest.mark.parametrize("holes, area", [(None, 8.0), ([[1.5, 1.5]], 8.0), (np.zeros((0, 2)), 9.0)])
def test_holes(holes, area):
    P, S = _square_with_hole()
    V, F = triangulate_outline(P, S, holes=holes, max_area=0.1)
    validate_mesh(V, F)
    assert _area(V, F) == pytest.approx(area, rel=1e-12)
    np.testing.assert_array_equal(V[:8], P)


def test_handle_in_a_hole_is_outside():
    P, S = _square_with_hole()
    with pytest.raises(RigError, match="outside"):
        triangulate_outline(P, S, rig=Rig(joints=[[1.5, 1.5]]))
    with pytest.raises(RigError, match="outside"):
        triangulate_outline(P, S, holes=[[1.5, 1.5]], rig=Rig(joints=[[1.5, 1.5]]))


@pytest.mark.parametrize("kwargs, match", [
    (dict(outline=np.zeros((2, 2))), r"shape \(k, 2\) with k >= 3"),
    (dict(outline=SQUARE, segments=[[0, 1], [1, 4]]), "refer to point 4"),
    (dict(outline=SQUARE, segments=[[0, 1], [1, 1]]), "joins a point to itself"),
    (dict(outline=np.vstack([SQUARE, [[1.0, 1.0]]])), "coincident points; first: points 2 and 4"),
    (dict(outline=SQUARE, min_angle=40), "min_angle"),
    (dict(outline=SQUARE, max_area=-1.0), "max_area"),
    (dict(outline=np.array([[0, 0], [np.nan, 0], [0, 1.0]])), "NaN"),
])
def test_bad_outline_arguments(kwargs, match):
    with pytest.raises(MeshError, match=match):
        triangulate_outline(**kwargs)


def test_winding_number_2d_and_even_odd_against_matplotlib():
    th = np.linspace(0, 2 * np.pi, 11)[:-1]
    r = np.where(np.arange(10) % 2 == 0, 1.0, 0.4)  # a star: concave
    P = np.column_stack([r * np.cos(th), r * np.sin(th)])
    E = np.column_stack([np.arange(10), np.roll(np.arange(10), -1)])
    X = np.random.default_rng(0).uniform(-1.2, 1.2, (2000, 2))
    ref = MplPath(P).contains_points(X)
    w = winding_number_2d(P, E, X)
    np.testing.assert_allclose(w[ref], 1.0, atol=1e-9)
    np.testing.assert_allclose(w[~ref], 0.0, atol=1e-9)
    np.testing.assert_allclose(winding_number_2d(P, E[:, ::-1], X), -w, atol=1e-12)
    np.testing.assert_array_equal(even_odd_inside_2d(P, E[:, ::-1], X), ref)


def _annulus(n_r=4, n_t=32):
    r = np.linspace(1.0, 2.0, n_r)
    th = np.linspace(0, 2 * np.pi, n_t + 1)[:-1]
    R, T = np.meshgrid(r, th, indexing="ij")
    V = np.column_stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel()])
    idx = np.arange(len(V)).reshape(n_r, n_t)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    c, d = idx[1:], np.roll(idx[1:], -1, axis=1)
    F = np.vstack([np.column_stack([a.ravel(), b.ravel(), d.ravel()]),
                   np.column_stack([a.ravel(), d.ravel(), c.ravel()])])
    return V, F  # clockwise, to exercise the orientation fix


def test_remesh_annulus_keeps_vertices_and_the_hole():
    V, F = _annulus()
    assert np.all(simplex_signed_volumes(V, F) < 0)
    rig = Rig(joints=[[1.5, 0.1], [0.0, 1.2], [0.0, 1.8]], bones=[[1, 2]])
    V2, F2 = remesh_2d(V, F, rig, max_area=0.02)
    validate_mesh(V2, F2)
    np.testing.assert_array_equal(V2[:len(V)], V)
    assert _area(V2, F2) == pytest.approx(-_area(V, F), rel=1e-12)  # input is clockwise
    assert len(boundary_loops(F2)) == 2
    # No triangle in the hole (the inner polygon lies outside the circle of radius cos(pi/32)).
    assert np.linalg.norm(V2[F2].mean(axis=1), axis=1).min() > np.cos(np.pi / 32)
    assert _has_vertex(V2, [1.5, 0.1])
    t = np.linspace(0, 1, 51)[:, None]
    X = (1 - t) * rig.joints[1] + t * rig.joints[2]
    assert _distance_to_edges(V2, F2, X).max() <= 1e-12


def test_remesh_rejects_bad_input():
    V, F = _annulus()
    with pytest.raises(MeshError, match="inverted or folded"):
        remesh_2d(V, np.vstack([F[:-1], F[-1:, ::-1]]), Rig(joints=[[1.5, 0.0]]))
    with pytest.raises(MeshError, match="constant z"):
        remesh_2d(np.column_stack([V, np.arange(len(V))]), F, Rig(joints=[[1.5, 0.0]]))
    with pytest.raises(RigError, match="outside"):
        remesh_2d(V, F, Rig(joints=[[0.0, 0.0]]))


def test_remesh_woody_keeps_vertices_and_embeds_points():
    if not (DATA / "woody.obj").exists() or not (DATA / "woody-points.tgf").exists():
        pytest.skip(f"woody data not found in {DATA}")
    V, F = igl.read_triangle_mesh(str(DATA / "woody.obj"))
    rig = _read_tgf(DATA / "woody-points.tgf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        V2, F2 = remesh_2d(V, F, rig)
    validate_mesh(V2, F2)
    np.testing.assert_array_equal(V2[:len(V)], V[:, :2])
    assert _area(V2, F2) == pytest.approx(_area(V[:, :2], F), rel=1e-12)
    # The handles round woody's vertices to 1e-7 of its size: they snap onto them.
    diag = bounding_box_diagonal(V)
    d = np.linalg.norm(V2[None] - rig.joints[:, None, :2], axis=2).min(axis=1)
    assert d.max() <= 1e-6 * diag


def test_prepare_domain_2d():
    V3 = np.column_stack([SQUARE, np.full(4, 2.0)])
    mesh = SimpleNamespace(vertices=V3, triangles=np.array([[0, 2, 1], [0, 3, 2]]), tetrahedra=None)
    rig = Rig(joints=[[0.3, 0.3, 2.0], [0.6, 0.7, 2.0]], bones=[[0, 1]])
    d = prepare_domain(mesh, rig)
    assert (d.dim, d.source, d.n_input) == (2, "given", 4)
    np.testing.assert_array_equal(d.vertices, SQUARE)
    assert np.all(simplex_signed_volumes(d.vertices, d.elements) > 0)
    assert d.rig.joints.shape == (2, 2)
    r = prepare_domain(mesh, rig, remesh=True, max_area=0.01)
    assert (r.dim, r.source, r.n_input) == (2, "remeshed", 4)
    np.testing.assert_array_equal(r.vertices[:4], SQUARE)
    assert _has_vertex(r.vertices, [0.3, 0.3]) and _has_vertex(r.vertices, [0.6, 0.7])
    with pytest.raises(RigError, match="planar at z = 2"):
        prepare_domain(mesh, Rig(joints=[[0.3, 0.3, 0.0]]))
    with pytest.raises(MeshError, match="needs triangles"):
        prepare_domain(SimpleNamespace(vertices=V3, triangles=None,
                                       tetrahedra=np.array([[0, 1, 2, 3]])), rig)
    with pytest.raises(MeshError, match="degenerate"):
        prepare_domain(SimpleNamespace(vertices=np.vstack([V3, [[2.0, 0.0, 2.0]]]),
                                       triangles=np.array([[0, 1, 2], [0, 1, 4]]),
                                       tetrahedra=None), rig)
