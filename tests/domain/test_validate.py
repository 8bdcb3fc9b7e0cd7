"""Mesh validation, orientation and boundary queries."""
import igl
import numpy as np
import pytest

from bbweights.domain import (boundary_edges, boundary_loops, check_closed_surface,
                              orient_triangles_2d, validate_mesh)
from bbweights.errors import MeshError

SQUARE_V = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])

CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                   [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
CUBE_F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                   [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])

TET_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
TET_T = np.array([[0, 1, 2, 3], [4, 3, 2, 1]])  # orientation fixed by _positive_tets


def _positive_tets():
    T = TET_T.copy()
    vol = np.array([np.linalg.det(TET_V[t[1:]] - TET_V[t[0]]) for t in T])
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    return T


def test_valid_meshes_pass():
    validate_mesh(SQUARE_V, SQUARE_F)
    validate_mesh(SQUARE_V, SQUARE_F[:, ::-1])  # consistently clockwise is fine
    validate_mesh(np.column_stack([SQUARE_V, np.zeros(4)]), SQUARE_F)  # surface in space
    validate_mesh(TET_V, _positive_tets())
    validate_mesh(CUBE_V, CUBE_F)


def test_mesh_error_is_value_error():
    with pytest.raises(ValueError):
        validate_mesh(SQUARE_V, SQUARE_F + 10)


@pytest.mark.parametrize("V, match", [
    (np.zeros((4, 4)), r"shape \(n, 2\) or \(n, 3\)"),
    (np.zeros(4), r"shape \(n, 2\) or \(n, 3\)"),
    (np.zeros((0, 2)), "empty"),
])
def test_bad_vertices(V, match):
    with pytest.raises(MeshError, match=match):
        validate_mesh(V, SQUARE_F)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_vertex_is_named(bad):
    V = SQUARE_V.copy()
    V[2, 1] = bad
    with pytest.raises(MeshError, match="vertex 2 has a NaN or infinite"):
        validate_mesh(V, SQUARE_F)


@pytest.mark.parametrize("F, match", [
    (np.zeros((2, 5), int), r"shape \(t, 3\) or \(t, 4\)"),
    (np.zeros((0, 3), int), "empty"),
    (np.array([[0, 1, 2.5]]), "integer vertex indices"),
    (np.array([[0, 1, 2], [0, 2, 4]]), "element 1 refers to vertex 4"),
    (np.array([[0, 1, 2], [0, 2, -1]]), "element 1 refers to vertex -1"),
    (np.array([[0, 1, 2], [0, 3, 3]]), r"element 1 \[0, 3, 3\] repeats a vertex"),
])
def test_bad_elements(F, match):
    with pytest.raises(MeshError, match=match):
        validate_mesh(SQUARE_V, F)


def test_float_indices_with_integer_values_are_accepted():
    validate_mesh(SQUARE_V, SQUARE_F.astype(float))


def test_degenerate_triangle_is_named():
    V = np.vstack([SQUARE_V, [[2.0, 0.0]]])
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 4]])  # 0, 1, 4 are collinear
    with pytest.raises(MeshError, match="1 degenerate triangle.*element 2"):
        validate_mesh(V, F)


def test_degenerate_tolerance_is_relative_to_size():
    # A perfectly good mesh at a tiny scale must not look degenerate.
    validate_mesh(SQUARE_V * 1e-9, SQUARE_F)
    V = SQUARE_V.copy() * 1e6
    V = np.vstack([V, [[0.5e6, 1e-9]]])  # a sliver of area ~ 1e-3, relative 1e-15
    with pytest.raises(MeshError, match="degenerate"):
        validate_mesh(V, np.array([[0, 1, 2], [0, 2, 3], [0, 4, 1]]))


def test_degenerate_tetrahedron():
    V = np.vstack([TET_V, [[0.5, 0.5, 0.0]]])
    T = np.vstack([_positive_tets(), [[0, 1, 2, 5]]])  # flat: all in z = 0
    with pytest.raises(MeshError, match="degenerate tetrahedron.*element 2"):
        validate_mesh(V, T)


def test_inverted_tetrahedra_named_with_count():
    T = _positive_tets()
    T[1] = T[1][[1, 0, 2, 3]]
    with pytest.raises(MeshError, match="1 of 2 tetrahedra are inverted.*first: element 1"):
        validate_mesh(TET_V, T)


def test_mixed_triangle_orientation_is_folded():
    F = SQUARE_F.copy()
    F[1] = F[1][::-1]
    with pytest.raises(MeshError, match="inverted or folded"):
        validate_mesh(SQUARE_V, F)


def test_unreferenced_vertex():
    V = np.vstack([SQUARE_V, [[5.0, 5.0], [6.0, 5.0]]])
    with pytest.raises(MeshError, match="2 vertex.*used by no element.*first: vertex 4"):
        validate_mesh(V, SQUARE_F)


def test_triangles_need_2d_or_surface_tets_need_3d():
    with pytest.raises(MeshError, match="2-D vertices need triangles"):
        validate_mesh(SQUARE_V, np.array([[0, 1, 2, 3]]))


def test_orient_triangles_2d():
    F = orient_triangles_2d(SQUARE_V, SQUARE_F[:, ::-1])
    area = igl.doublearea(SQUARE_V, F) / 2  # unsigned
    a, b = SQUARE_V[F[:, 1]] - SQUARE_V[F[:, 0]], SQUARE_V[F[:, 2]] - SQUARE_V[F[:, 0]]
    signed = 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    np.testing.assert_allclose(signed, area)
    # Already counter-clockwise: unchanged, and the input is not modified.
    F0 = SQUARE_F.copy()
    np.testing.assert_array_equal(orient_triangles_2d(SQUARE_V, F0), SQUARE_F)
    np.testing.assert_array_equal(F0, SQUARE_F)
    mixed = np.array([[0, 1, 2], [0, 3, 2]])
    with pytest.raises(MeshError, match="inverted or folded"):
        orient_triangles_2d(SQUARE_V, mixed)


def panel_grid(k):
    x = np.linspace(0, 1, k + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel()])
    idx = np.arange(len(V)).reshape(k + 1, k + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    F = np.vstack([np.column_stack([a.ravel(), b.ravel(), c.ravel()]),
                   np.column_stack([a.ravel(), c.ravel(), d.ravel()])])
    return V, F


def test_boundary_edges_against_libigl():
    V, F = panel_grid(5)
    E = boundary_edges(F)
    ref = igl.boundary_facets(F)
    ref = ref[0] if isinstance(ref, tuple) else ref
    assert {tuple(e) for e in np.sort(E, axis=1)} == {tuple(e) for e in np.sort(ref, axis=1)}
    # Oriented as in their face: counter-clockwise mesh -> interior on the left.
    H = {tuple(h) for h in F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)}
    assert all(tuple(e) in H for e in E)
    mid = 0.5 * (V[E[:, 0]] + V[E[:, 1]])
    d = V[E[:, 1]] - V[E[:, 0]]
    left = mid + 1e-3 * np.column_stack([-d[:, 1], d[:, 0]])
    assert np.all((left > 0) & (left < 1))


def test_boundary_loops_match_libigl_and_annulus_has_two():
    V, F = panel_grid(4)
    (loop,) = boundary_loops(F)
    ref = np.asarray(igl.boundary_loop(F))
    assert len(loop) == len(ref) == 16
    shift = int(np.flatnonzero(loop == ref[0])[0])
    rolled = np.roll(loop, -shift)
    assert np.array_equal(rolled, ref) or np.array_equal(np.roll(rolled[::-1], 1), ref)
    # Remove the middle 2x2 cells of a 4x4 grid: an annulus, two loops of 16 and 8.
    centre = V[F].mean(axis=1)
    ring = F[~np.all(np.abs(centre - 0.5) < 0.25, axis=1)]
    loops = boundary_loops(ring)
    assert [len(l) for l in loops] == [16, 8]


def test_check_closed_surface():
    check_closed_surface(CUBE_V, CUBE_F)
    with pytest.raises(MeshError, match="not closed: 3 edge"):
        check_closed_surface(CUBE_V, CUBE_F[1:])
    flipped = CUBE_F.copy()
    flipped[0] = flipped[0][::-1]
    with pytest.raises(MeshError, match="not consistently oriented: 3 edge"):
        check_closed_surface(CUBE_V, flipped)
    # Two tetrahedra sharing only the edge (0, 1): that edge has four triangles.
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, -1]], float)
    tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    two = np.vstack([tet, np.where(tet == 2, 4, np.where(tet == 3, 5, tet))[:, ::-1]])
    with pytest.raises(MeshError, match="1 edge.*more than two triangles.*edge \\(0, 1\\)"):
        check_closed_surface(V, two)
    with pytest.raises(MeshError, match="refers to vertex 9"):
        check_closed_surface(CUBE_V, np.vstack([CUBE_F, [[0, 1, 9]]]))
