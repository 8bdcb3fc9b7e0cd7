"""TriangleTree: fast winding numbers, closest points and self-intersections on triangle soups.

Oracles: the brute-force winding number of ``inside.py``; a brute-force closest point over all triangles
written here (plane projection and the three edges, not Ericson's regions); for self-intersections, an
all-pairs test written here by exact-in-generic-position orientation signs (an edge of one triangle passes
through the other), and constructions whose answer is known (touching, duplicated, folded, crossing).
"""
from __future__ import annotations

import numpy as np
import pytest

from bbweights.domain.inside import winding_number
from bbweights.domain.triangle_tree import (TriangleTree, fast_winding_number, self_intersecting_pairs,
                                            triangles_intersect)
from bbweights.errors import InputError, MeshError
from tests.conftest import shared_file

TET_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])          # outward

CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                   [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
CUBE_F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                   [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])   # outward


# -------------------------------------------------------------------------------- oracles
def brute_closest_distance(V, F, X):
    """Distance from each point to the nearest triangle: plane projection when it falls inside, else edges.

    Triangles without area (to rounding) are their three edges.
    """
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e0, e1 = B - A, C - A
    n = np.cross(e0, e1)
    nn = np.einsum("ij,ij->i", n, n)
    d00, d01, d11 = (np.einsum("ij,ij->i", e0, e0), np.einsum("ij,ij->i", e0, e1),
                     np.einsum("ij,ij->i", e1, e1))
    den = d00 * d11 - d01 * d01
    out = np.empty(len(X))
    for s in range(0, len(X), 64):
        P = X[s:s + 64, None, :]                                          # (p, 1, 3) against (f, 3)
        h = np.einsum("pfi,fi->pf", P - A, n) / np.where(nn > 0, nn, 1.0)
        proj = P - h[..., None] * n
        v0 = proj - A
        d20, d21 = np.einsum("pfi,fi->pf", v0, e0), np.einsum("pfi,fi->pf", v0, e1)
        safe = np.where(den > 0, den, 1.0)
        v, w = (d11 * d20 - d01 * d21) / safe, (d00 * d21 - d01 * d20) / safe
        inside = (den > 1e-12 * d00 * d11) & (v >= 0) & (w >= 0) & (v + w <= 1)
        dist = np.where(inside, np.abs(h) * np.sqrt(nn), np.inf)
        for S, E in ((A, B), (B, C), (C, A)):
            d = E - S
            dd = np.einsum("ij,ij->i", d, d)
            t = np.clip(np.einsum("pfi,fi->pf", P - S, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
            dist = np.minimum(dist, np.linalg.norm(P - (S + t[..., None] * d), axis=2))
        out[s:s + 64] = dist.min(axis=1)
    return out


def _orient(a, b, c, d):
    return np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))


def _edge_pierces(P, Q, A, B, C):
    """Segment PQ passes through the interior of triangle ABC (generic position: no zero orientations)."""
    sp, sq = np.sign(_orient(A, B, C, P)), np.sign(_orient(A, B, C, Q))
    s1, s2, s3 = np.sign(_orient(P, Q, A, B)), np.sign(_orient(P, Q, B, C)), np.sign(_orient(P, Q, C, A))
    return (sp * sq < 0) & (s1 == s2) & (s2 == s3)


def brute_crossing_pairs(V, F, I=None, J=None):
    """All pairs (i < j) of triangles in generic position where an edge of one passes through the other."""
    if I is None:
        I, J = np.triu_indices(len(F), 1)
    T = V[F]
    hit = np.zeros(len(I), bool)
    for a, b in ((I, J), (J, I)):
        for e in range(3):
            P, Q = T[a, e], T[a, (e + 1) % 3]
            hit |= _edge_pierces(P, Q, T[b, 0], T[b, 1], T[b, 2])
    pairs = np.sort(np.stack([I[hit], J[hit]], axis=1), axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def random_soup(rng, n_faces, spread=1.0, size=0.3):
    """Independent triangles (no shared vertices) around the unit cube, in generic position."""
    centres = rng.uniform(-spread, spread, (n_faces, 1, 3))
    V = (centres + rng.normal(scale=size, size=(n_faces, 3, 3))).reshape(-1, 3)
    return V, np.arange(3 * n_faces).reshape(-1, 3)


def hemisphere(n_ring=24, n_rings=8):
    """Open upper unit hemisphere, outward; its boundary vertices lie on the equator."""
    V = [[0.0, 0.0, 1.0]]
    for i in range(1, n_rings + 1):
        phi = 0.5 * np.pi * i / n_rings
        t = 2 * np.pi * np.arange(n_ring) / n_ring
        ring = np.column_stack([np.sin(phi) * np.cos(t), np.sin(phi) * np.sin(t), np.full(n_ring, np.cos(phi))])
        V += ring.tolist()
    V = np.array(V)
    F = [[0, 1 + j, 1 + (j + 1) % n_ring] for j in range(n_ring)]
    for i in range(n_rings - 1):
        a, b = 1 + i * n_ring, 1 + (i + 1) * n_ring
        for j in range(n_ring):
            j2 = (j + 1) % n_ring
            F += [[a + j, b + j, b + j2], [a + j, b + j2, a + j2]]
    return V, np.array(F)


def two_cubes(offset=(0.5, 0.3, 0.2)):
    V = np.vstack([CUBE_V, CUBE_V + np.array(offset)])
    return V, np.vstack([CUBE_F, CUBE_F + 8])


def bunny():
    from bbweights.io import read_mesh
    mesh = read_mesh(shared_file("big-buck-bunny.obj"))
    return mesh.vertices, mesh.triangles


# -------------------------------------------------------------------------------- winding numbers
@pytest.mark.parametrize("V, F", [(TET_V, TET_F), (CUBE_V, CUBE_F)], ids=["tetrahedron", "cube"])
def test_winding_number_closed_shapes(V, F):
    inside = np.array([[0.2, 0.2, 0.2], [0.1, 0.3, 0.15]])
    outside = np.array([[2.0, 2, 2], [-0.5, 0.3, 0.2], [0.3, 0.3, 5.0]])
    X = np.vstack([inside, outside])
    for accuracy in (2.0, np.inf):
        w = TriangleTree(V, F).winding_number(X, accuracy)
        np.testing.assert_allclose(w, [1, 1, 0, 0, 0], atol=1e-5)
        np.testing.assert_allclose(TriangleTree(V, F[:, ::-1]).winding_number(X, accuracy), -w, atol=1e-5)


def test_winding_number_far_away_is_finite_and_vanishing():
    V, F = hemisphere()
    X = np.array([[1e3, 0, 0], [0, 1e9, 1e9], [-1e30, 1e29, 0]])
    w_brute = winding_number(V, F, X)
    for accuracy in (2.0, np.inf):
        w = TriangleTree(V, F).winding_number(X, accuracy)
        assert np.all(np.isfinite(w)) and np.all(np.abs(w) < 1e-6)
        np.testing.assert_allclose(w, w_brute, atol=1e-9)


def test_winding_number_open_hemisphere_is_half_at_its_centre():
    # The triangulated cap seen from the centre covers exactly a hemisphere of directions: its edges on the
    # equator project onto the equator.
    V, F = hemisphere()
    tree = TriangleTree(V, F, leaf_size=4)
    assert abs(tree.winding_number([0.0, 0, 0], np.inf)[0] - 0.5) < 1e-12
    assert abs(tree.winding_number([0.0, 0, 0])[0] - 0.5) < 1e-3
    X = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, -0.5], [2.0, 1.0, 0.5]])
    np.testing.assert_allclose(tree.winding_number(X, np.inf), winding_number(V, F, X), atol=1e-12)


def test_winding_number_cube_with_duplicated_face():
    # One face counted twice adds its solid angle from the centre, 4 pi / 6: w = 7 / 6 there.
    F = np.vstack([CUBE_F, CUBE_F[2:4]])
    w = TriangleTree(CUBE_V, F).winding_number([[0.5, 0.5, 0.5]], np.inf)
    assert abs(w[0] - 7.0 / 6.0) < 1e-12


def test_winding_number_interpenetrating_cubes_add_up():
    V, F = two_cubes()
    X = np.array([[0.75, 0.5, 0.5], [0.2, 0.2, 0.1], [1.3, 0.9, 1.1], [3.0, 0, 0]])
    np.testing.assert_allclose(TriangleTree(V, F).winding_number(X), [2, 1, 1, 0], atol=1e-4)


@pytest.mark.parametrize("leaf_size", [1, 3, 8])
def test_winding_number_random_soup_against_brute_force(leaf_size):
    rng = np.random.default_rng(7)
    V, F = random_soup(rng, 400)
    X = rng.uniform(-2, 2, (600, 3))
    tree = TriangleTree(V, F, leaf_size=leaf_size)
    w_brute = winding_number(V, F, X)
    assert np.abs(tree.winding_number(X, np.inf) - w_brute).max() < 1e-9
    assert np.abs(tree.winding_number(X) - w_brute).max() < 1e-2
    # A larger accuracy ratio is closer (the error of a far node falls like accuracy ** -3).
    assert np.abs(tree.winding_number(X, 6.0) - w_brute).max() < 2e-3


def test_winding_number_bunny_against_brute_force():
    V, F = bunny()
    tree = TriangleTree(V, F)
    rng = np.random.default_rng(3)
    lo, hi = V.min(axis=0), V.max(axis=0)
    X = np.vstack([rng.uniform(lo, hi, (300, 3)),
                   V[rng.integers(0, len(V), 200)] + rng.normal(scale=0.01 * tree.diagonal, size=(200, 3))])
    X = X[tree.closest_points(X)[0] > 1e-3 * tree.diagonal]
    w_brute = winding_number(V, F, X)
    assert np.abs(tree.winding_number(X) - w_brute).max() < 1e-2
    assert np.abs(tree.winding_number(X, np.inf) - w_brute).max() < 1e-9
    inside = w_brute > 0.5
    assert inside.any() and (~inside).any()
    assert np.array_equal(tree.winding_number(X) > 0.5, inside)


def test_degenerate_triangles_add_nothing():
    # Zero-area faces (a repeated corner, three collinear corners) and unused NaN vertices.
    V = np.vstack([CUBE_V, [[0.5, 0.5, 2.0], [0.6, 0.5, 2.0], [0.7, 0.5, 2.0]], [[np.nan, 0, 0]]])
    F = np.vstack([CUBE_F, [[8, 9, 10], [0, 0, 6], [9, 9, 9]]])
    X = np.array([[0.5, 0.5, 0.5], [0.6, 0.5, 1.9], [2.0, 2.0, 2.0]])
    tree = TriangleTree(V, F, leaf_size=2)
    assert tree.degenerate.tolist() == [False] * 12 + [True] * 3
    w_brute = winding_number(CUBE_V, CUBE_F, X)
    np.testing.assert_allclose(tree.winding_number(X, np.inf), w_brute, atol=1e-12)
    np.testing.assert_allclose(tree.winding_number(X), w_brute, atol=1e-3)


def test_fast_winding_number_one_shot_matches_tree():
    rng = np.random.default_rng(2)
    V, F = random_soup(rng, 50)
    X = rng.normal(size=(40, 3))
    np.testing.assert_allclose(fast_winding_number(V, F, X, 3.0), TriangleTree(V, F).winding_number(X, 3.0))



def test_inside_classifies_as_the_exact_sum_on_faces_next_to_them_and_away():
    # The fast numbers decide where they are clear; points on a face, next to one or near the threshold
    # are summed exactly. Every point is classified as the brute-force sum classifies it (that sum checked
    # against libigl's away from the surface, where the number is not a convention).
    import igl

    from bbweights.examples import limb_3d

    ex = limb_3d()
    V, F = ex.vertices, ex.faces
    rng = np.random.default_rng(3)
    lo, hi = V.min(axis=0), V.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    faces = rng.choice(len(F), 40, replace=False)
    on_face = np.einsum("ij,ijk->ik", rng.dirichlet(np.ones(3), 40), V[F[faces]])
    normal = np.cross(V[F[faces, 1]] - V[F[faces, 0]], V[F[faces, 2]] - V[F[faces, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    X = np.vstack([rng.uniform(lo, hi, (400, 3)), on_face,
                   on_face + 1e-8 * diag * normal, on_face - 1e-8 * diag * normal,
                   on_face + 1e-3 * diag * normal, on_face - 1e-3 * diag * normal])
    exact = np.abs(winding_number(V, F, X)) > 0.5
    away = np.ones(len(X), bool)
    away[400:440] = False
    np.testing.assert_array_equal(exact[away], np.abs(igl.winding_number(V, F, X[away])) > 0.5)
    assert 60 < exact.sum() < len(X) - 60
    tree = TriangleTree(V, F)
    np.testing.assert_array_equal(tree.inside(X), exact)
    # The points on faces are where the single-precision numbers alone would disagree with the exact sum.
    assert ((np.abs(tree.winding_number(X)) > 0.5) != exact).any()
    assert tree.inside(np.zeros((0, 3))).shape == (0,)

# -------------------------------------------------------------------------------- closest points
def test_closest_points_voronoi_regions_of_one_triangle():
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0]])
    X = np.array([[-1.0, -1, 0.5],      # corner a
                  [3.0, -0.5, 0],       # corner b
                  [-0.2, 3, -1],        # corner c
                  [1.0, -1, 0],         # edge ab
                  [-1.0, 1, 2],         # edge ca
                  [2.0, 2, 0],          # edge bc
                  [0.5, 0.5, -3]])      # face
    P = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 0]])
    d, f, p = TriangleTree(V, [[0, 1, 2]]).closest_points(X)
    np.testing.assert_allclose(p, P, atol=1e-15)
    np.testing.assert_allclose(d, np.linalg.norm(X - P, axis=1), rtol=1e-15)
    assert f.tolist() == [0] * 7


@pytest.mark.parametrize("leaf_size", [1, 4, 8, 32])
def test_closest_points_random_soup_against_brute_force(leaf_size):
    rng = np.random.default_rng(11)
    V, F = random_soup(rng, 300)
    tree = TriangleTree(V, F, leaf_size=leaf_size)
    # Points anywhere, far away, and on the soup (random points of random faces).
    faces = rng.integers(0, len(F), 200)
    bary = rng.dirichlet([1, 1, 1], 200)
    on = np.einsum("kc,kci->ki", bary, V[F[faces]])
    X = np.vstack([rng.uniform(-2, 2, (300, 3)), 100 * rng.normal(size=(100, 3)), on])
    d, f, p = tree.closest_points(X)
    d_brute = brute_closest_distance(V, F, X)
    np.testing.assert_allclose(d, d_brute, rtol=1e-12, atol=1e-12 * tree.diagonal)
    assert np.all(d[-200:] <= 1e-12 * tree.diagonal)
    # The point is at that distance and lies on the face returned.
    np.testing.assert_allclose(np.linalg.norm(X - p, axis=1), d, rtol=1e-12, atol=1e-15)
    on_face = np.array([brute_closest_distance(V, F[fi:fi + 1], pi[None])[0] for fi, pi in zip(f[:50], p[:50])])
    assert np.all(on_face <= 1e-12 * tree.diagonal)


def test_closest_points_bunny_against_brute_force():
    V, F = bunny()
    tree = TriangleTree(V, F)
    rng = np.random.default_rng(5)
    lo, hi = V.min(axis=0), V.max(axis=0)
    X = np.vstack([rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (150, 3)),
                   V[rng.integers(0, len(V), 100)] + rng.normal(scale=1e-3 * tree.diagonal, size=(100, 3)),
                   V[rng.integers(0, len(V), 20)]])
    d, f, p = tree.closest_points(X)
    np.testing.assert_allclose(d, brute_closest_distance(V, F, X), rtol=1e-12, atol=1e-12 * tree.diagonal)
    assert np.all(d[-20:] <= 1e-12 * tree.diagonal)


def test_closest_points_on_collinear_soup_against_brute_force():
    rng = np.random.default_rng(4)
    start, direction = rng.normal(size=(200, 1, 3)), rng.normal(size=(200, 1, 3))
    V = (start + rng.uniform(-1, 1, (200, 3, 1)) * direction).reshape(-1, 3)   # corners on a line
    F = np.arange(600).reshape(-1, 3)
    X = 2 * rng.normal(size=(300, 3))
    tree = TriangleTree(V, F, leaf_size=4)
    assert tree.degenerate.all()
    d, f, p = tree.closest_points(X)
    np.testing.assert_allclose(d, brute_closest_distance(V, F, X), rtol=1e-12, atol=1e-12 * tree.diagonal)


def test_closest_points_on_degenerate_triangles():
    # A segment-like triangle (collinear corners) and a point-like one, beside a proper triangle.
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 5, 5], [0, 3, 0], [1, 3, 0], [0, 4, 0]])
    F = np.array([[0, 2, 1], [3, 3, 3], [4, 5, 6]])
    X = np.array([[1.5, -1.0, 0.0], [5.0, 5.0, 6.0], [3.0, 0.0, 0.0], [0.2, 3.2, 1.0]])
    d, f, p = TriangleTree(V, F).closest_points(X)
    np.testing.assert_allclose(d, [1.0, 1.0, 1.0, 1.0], rtol=1e-14)
    np.testing.assert_allclose(p, [[1.5, 0, 0], [5, 5, 5], [2, 0, 0], [0.2, 3.2, 0]], atol=1e-14)
    assert f.tolist() == [0, 1, 0, 2]


# -------------------------------------------------------------------------------- self-intersections
def test_separating_axis_predicate_on_constructions():
    T1 = [[0.0, 0, 0], [2, 0, 0], [0, 2, 0]]
    cases = [
        ([[0.5, 0.5, -1], [0.5, 0.5, 1], [3, 3, 1]], True),           # pierces T1
        ([[0.5, 0.5, 0], [0.5, 0.5, 1], [3, 3, 1]], False),           # a vertex on T1's face
        ([[0.2, 0.5, 0], [1.0, 0.5, 0], [0.5, 0.7, 1]], False),       # an edge lying on T1's face
        ([[0.0, 0, 0], [1, 1, 1], [1, 1, -1]], True),                 # shares a vertex, pokes through beyond it
        ([[0.0, 0, 0], [-1, -1, 1], [-1, -1, -1]], False),            # shares a vertex, meets only there
        ([[0.0, 0, 0], [2, 0, 0], [1, 0, 1]], False),                 # shares an edge at an angle
        ([[0.0, 0, 0], [2, 0, 0], [1, 1, 0]], True),                  # shares an edge, coplanar fold
        ([[0.0, 0, 0], [2, 0, 0], [1, -1, 0]], False),                # shares an edge, coplanar neighbour
        ([[0.0, 0, 0], [0, 2, 0], [2, 0, 0]], True),                  # the same face, flipped
        ([[0.5, 0.5, 0], [1.0, 0.5, 0], [0.5, 1.0, 0]], True),        # coplanar, inside T1
        ([[2.0, 0, 0], [3, 0, 0], [2, 1, 0]], False),                 # coplanar, touching at a vertex
        ([[0.5, 0.5, 1e-3], [1, 0.5, 1e-3], [0.5, 1, 1e-3]], False),  # parallel, apart
    ]
    A = np.array([T1] * len(cases))
    B = np.array([c for c, _ in cases])
    expected = [e for _, e in cases]
    assert triangles_intersect(A, B, 1e-9).tolist() == expected
    assert triangles_intersect(B, A, 1e-9).tolist() == expected    # symmetric


def test_self_intersections_random_soup_against_brute_force():
    rng = np.random.default_rng(9)
    V, F = random_soup(rng, 250)
    expected = brute_crossing_pairs(V, F)
    assert len(expected) > 50
    for leaf_size in (1, 4, 8):
        assert np.array_equal(TriangleTree(V, F, leaf_size=leaf_size).self_intersections(), expected)
    assert np.array_equal(self_intersecting_pairs(V, F), expected)


def test_self_intersections_interpenetrating_cubes():
    V, F = two_cubes()
    pairs = TriangleTree(V, F, leaf_size=2).self_intersections()
    assert np.array_equal(pairs, brute_crossing_pairs(V, F))
    assert len(pairs) > 0
    assert np.all((pairs[:, 0] < 12) & (pairs[:, 1] >= 12))             # none within one cube


def test_self_intersections_duplicated_face():
    F = np.vstack([CUBE_F, CUBE_F[2:4][:, ::-1]])                        # the top face again, flipped
    assert TriangleTree(CUBE_V, F).self_intersections().tolist() == [[2, 12], [3, 13]]
    assert TriangleTree(CUBE_V, CUBE_F).self_intersections().tolist() == []


def test_self_intersections_touching_is_not_crossing():
    # A tetrahedron resting on the cube's top face by its apex, and one lying on it by an edge (crossing
    # the face's diagonal); pushed into the cube by a little, both cross.
    apex = np.array([[0.3, 0.6, 1.0], [0.1, 0.9, 2.0], [0.6, 0.9, 2.0], [0.4, 0.2, 2.0]])
    edge = np.array([[0.2, 0.5, 1.0], [0.7, 0.4, 1.0], [0.45, 0.3, 1.5], [0.45, 0.8, 1.5]])
    tet_faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    for tet in (apex, edge):
        V = np.vstack([CUBE_V, tet])
        F = np.vstack([CUBE_F, tet_faces + 8])
        assert TriangleTree(V, F).self_intersections().shape == (0, 2)
        V[8:, 2] -= 0.01
        assert len(TriangleTree(V, F).self_intersections()) > 0


def test_self_intersections_skip_degenerate_faces():
    V = np.vstack([CUBE_V, [[0.5, 0.5, -1], [0.5, 0.5, 0.5], [0.5, 0.5, 2]]])
    F = np.vstack([CUBE_F, [[8, 9, 10]]])                                # a needle through the cube
    assert TriangleTree(V, F).self_intersections().shape == (0, 2)


@pytest.mark.slow
def test_self_intersections_bunny():
    V, F = bunny()
    tree = TriangleTree(V, F)
    assert tree.self_intersections().shape == (0, 2)
    # Two copies a tenth of the size apart (a direction off the axes: the bunny is mirror-symmetric, and a
    # shift along x makes mirrored edges meet exactly). The crossings are all between copies, and they are
    # the pairs that the generic-position oracle finds among all pairs of boxes that overlap.
    shift = 0.1 * tree.diagonal * np.array([0.98, 0.17, 0.1]) / np.linalg.norm([0.98, 0.17, 0.1])
    V2 = np.vstack([V, V + shift])
    F2 = np.vstack([F, F + len(V)])
    pairs = TriangleTree(V2, F2).self_intersections()
    assert len(pairs) > 500
    assert np.all((pairs[:, 0] < len(F)) & (pairs[:, 1] >= len(F)))
    T = V2[F2]
    lo, hi = T.min(axis=1), T.max(axis=1)
    I, J = [], []
    for s in range(0, len(F), 512):          # all (copy 1, copy 2) pairs, in blocks
        e = min(s + 512, len(F))
        a, b = np.nonzero(np.all((lo[s:e, None] <= hi[None, len(F):]) & (lo[None, len(F):] <= hi[s:e, None]),
                                 axis=2))
        I.append(s + a)
        J.append(len(F) + b)
    assert np.array_equal(pairs, brute_crossing_pairs(V2, F2, np.concatenate(I), np.concatenate(J)))


# -------------------------------------------------------------------------------- validation
def test_bad_soups_raise_mesh_error_naming_the_argument():
    with pytest.raises(MeshError, match="V must have shape"):
        TriangleTree(np.zeros((4, 2)), [[0, 1, 2]])
    with pytest.raises(MeshError, match="F refer to vertex 9"):
        TriangleTree(TET_V, [[0, 1, 9]])
    with pytest.raises(MeshError, match="F must hold integer"):
        TriangleTree(TET_V, [[0, 1, 2.5]])
    with pytest.raises(MeshError, match="F must have shape"):
        TriangleTree(TET_V, [[0, 1, 2, 3]])
    with pytest.raises(MeshError, match="at least one triangle"):
        TriangleTree(TET_V, np.zeros((0, 3), int))
    V = TET_V.copy()
    V[2, 1] = np.inf
    with pytest.raises(MeshError, match="vertex 2"):
        TriangleTree(V, TET_F)
    with pytest.raises(InputError, match="leaf_size"):
        TriangleTree(TET_V, TET_F, leaf_size=0)
    with pytest.raises(InputError, match="leaf_size"):
        TriangleTree(TET_V, TET_F, leaf_size=2.0)


def test_bad_queries_raise_input_error():
    tree = TriangleTree(TET_V, TET_F)
    for method in (tree.winding_number, tree.closest_points):
        with pytest.raises(InputError, match=r"X must have shape \(k, 3\)"):
            method(np.zeros((3, 2)))
        with pytest.raises(InputError, match="point 1"):
            method([[0, 0, 0], [np.nan, 0, 0]])
    for bad in (1.0, 0.5, -2, "x", np.nan):
        with pytest.raises(InputError, match="accuracy"):
            tree.winding_number([[0, 0, 0]], bad)
    for bad in (-1e-9, np.inf, "x"):
        with pytest.raises(InputError, match="tolerance"):
            tree.self_intersections(bad)


def test_inputs_are_not_mutated_and_empty_queries_work():
    V, F = CUBE_V.copy(), CUBE_F.copy()
    X = np.array([[0.5, 0.5, 0.5], [3.0, 0, 0]])
    tree = TriangleTree(V, F)
    tree.winding_number(X)
    tree.closest_points(X)
    tree.self_intersections()
    assert np.array_equal(V, CUBE_V) and np.array_equal(F, CUBE_F) and X[1, 0] == 3.0
    assert tree.winding_number(np.zeros((0, 3))).shape == (0,)
    d, f, p = tree.closest_points(np.zeros((0, 3)))
    assert d.shape == (0,) and f.shape == (0,) and p.shape == (0, 3)
