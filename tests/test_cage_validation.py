"""Cages that are not simple (issue 23, item 7) and duplicated triangles in 2-D as in 3-D (item 8).

A 2-D cage is one or more simple polygons, disjoint or nested: edges that
cross, touch or overlap are refused by every method (through the boundary
conditions) and by mean value coordinates; a 3-D cage's faces must be a
closed, manifold, consistently oriented surface that does not intersect
itself. A triangle repeated (same vertices, any order) is refused with the
same words in a 2-D mesh, a 3-D surface and a tet mesh.
"""
from __future__ import annotations

import itertools
import re
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from bbweights.domain import prepare_domain
from bbweights.domain.validate import check_closed_surface, validate_mesh
from bbweights.errors import MeshError, RigError
from bbweights.geometry import orientation_signs, segment_intersections
from bbweights.io import read_mesh, read_tgf
from bbweights.methods import mean_value_weights
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig, boundary_conditions
from tests.conftest import shared_file

SQUARE = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])


def loop(indices) -> np.ndarray:
    """Cage edges joining ``indices`` in order, the last back to the first."""
    indices = np.asarray(indices)
    return np.column_stack([indices, np.roll(indices, -1)])


def crossed_woody_edges() -> np.ndarray:
    """woody-cage.tgf's 23-gon visited 2, 1, 0, 3, 4, ..., 22 (0-based): edges 0 -> 3 and 22 -> 2 cross."""
    return loop([2, 1, 0, *range(3, 23)])


# ---------------------------------------------------------------------- the geometric test
def exact_sign(a, b, c) -> int:
    a, b, c = ([Fraction(float(v)) for v in p] for p in (a, b, c))
    d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return (d > 0) - (d < 0)


def test_orientation_signs_are_exact_where_the_float_determinant_is_not():
    # Points along y = x, nudged by an ulp or two: the float determinant's sign is noise there.
    rng = np.random.default_rng(3)
    t = rng.uniform(0.1, 10.0, size=(300, 3))
    P = np.stack([t, t], axis=-1) + rng.integers(-2, 3, size=(300, 3, 2)) * np.spacing(t)[..., None]
    got = orientation_signs(P[:, 0], P[:, 1], P[:, 2])
    want = [exact_sign(*p) for p in P]
    assert got.tolist() == want and 0 in want and 1 in want and -1 in want


def brute_force_intersections(X, E) -> list:
    """Every pair that meets beyond a shared end, by exact tests one pair at a time."""
    def on(a, b, c):  # c, collinear with a-b, within its box
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    out = []
    for i, j in itertools.combinations(range(len(E)), 2):
        shared = set(E[i].tolist()) & set(E[j].tolist())
        a, b, c, d = X[E[i, 0]], X[E[i, 1]], X[E[j, 0]], X[E[j, 1]]
        if len(shared) == 2:
            hit = True
        elif len(shared) == 1:
            s = shared.pop()
            p, q = X[E[i][E[i] != s][0]], X[E[j][E[j] != s][0]]
            hit = exact_sign(X[s], p, q) == 0 and float(np.dot(p - X[s], q - X[s])) > 0
        else:
            o = exact_sign(a, b, c), exact_sign(a, b, d), exact_sign(c, d, a), exact_sign(c, d, b)
            hit = (o[0] * o[1] < 0 and o[2] * o[3] < 0) or any(
                o[k] == 0 and on(*seg, pt) for k, (seg, pt) in enumerate(
                    (((a, b), c), ((a, b), d), ((c, d), a), ((c, d), b))))
        if hit:
            out.append([i, j])
    return out


def test_segment_intersections_exact_cases():
    X = np.array([[0., 0], [1, 0], [1, 1], [0, 1], [0.5, 0], [2, 0], [0.5, 1e-300]])
    assert segment_intersections(X, loop([0, 1, 2, 3])).tolist() == []
    assert segment_intersections(X, [[0, 1], [1, 3], [3, 2], [2, 0]]).tolist() == [[1, 3]]  # a bow tie
    assert segment_intersections(X, [[0, 1], [4, 2]]).tolist() == [[0, 1]]      # an end on the other
    assert segment_intersections(X, [[0, 1], [6, 2]]).tolist() == []            # 1e-300 above it: apart
    assert segment_intersections(X, [[0, 1], [1, 4]]).tolist() == [[0, 1]]      # folding back along it
    assert segment_intersections(X, [[0, 4], [4, 1], [1, 5]]).tolist() == []    # a straight run of edges
    assert segment_intersections(X, [[0, 1], [1, 0]]).tolist() == [[0, 1]]      # the same edge twice
    assert segment_intersections(X, [[0, 5], [4, 1]]).tolist() == [[0, 1]]      # collinear, overlapping


def test_segment_intersections_match_a_brute_force_on_grid_points():
    # Integer points in a 4 x 4 grid: many collinear, touching and overlapping pairs.
    rng = np.random.default_rng(7)
    for _ in range(150):
        X = rng.integers(0, 4, size=(int(rng.integers(3, 10)), 2)).astype(float)
        E = rng.integers(0, len(X), size=(int(rng.integers(2, 14)), 2))
        E = E[E[:, 0] != E[:, 1]]
        assert segment_intersections(X, E).tolist() == brute_force_intersections(X, E), (X, E)


# ---------------------------------------------------------------------- 2-D cages
def test_crossing_woody_cage_is_refused_by_every_method_and_the_valid_one_passes():
    mesh = read_mesh(shared_file("woody-cage.obj"))
    t = read_tgf(shared_file("woody-cage.tgf"))
    V = mesh.vertices[:, :2]
    good = Rig(joints=t.joints, cage_edges=t.cage_edges)
    W = mean_value_weights(V, good).weights
    assert -0.07 < W.min() < -0.06 and W.max() == pytest.approx(1.0)
    crossed = Rig(joints=t.joints, cage_edges=crossed_woody_edges())  # a rig may hold it (a posed cage folds)
    named = r"cage edges cross: cage edge 2 \(joints 0 -> 3\) and cage edge 22 \(joints 22 -> 2\) meet .*1 such pair"
    with pytest.raises(RigError, match=named):
        mean_value_weights(V, crossed)
    with pytest.raises(RigError, match=named):
        boundary_conditions(V, crossed)
    for method in ("mvc", "bbw", "harmonic", "shepard"):
        with pytest.raises(RigError, match=named):
            compute_weights(mesh, crossed, method=method)


def test_nested_and_disjoint_loops_pass_touching_or_overlapping_ones_do_not():
    inner = 0.25 + 0.5 * SQUARE
    right = SQUARE + [2.0, 0.0]
    X = np.vstack([SQUARE, inner, right])
    nested_and_apart = np.vstack([loop([0, 1, 2, 3]), loop([4, 5, 6, 7]), loop([8, 9, 10, 11])])
    rig = Rig(joints=X, cage_edges=nested_and_apart)
    rig.check_cage_edges()
    P = np.array([[0.1, 0.5], [0.5, 0.5], [2.5, 0.5]])  # in the ring, in the hole, in the other square
    W = mean_value_weights(P, rig).weights
    np.testing.assert_allclose(W @ X, P, atol=1e-12)
    # An open chain is no polygon but crosses nothing: a fine constraint for bbw; mvc wants loops.
    chain = Rig(joints=SQUARE, cage_edges=[[0, 1], [1, 2], [2, 3]])
    chain.check_cage_edges()
    with pytest.raises(RigError, match="closed loops"):
        mean_value_weights(P[:1], chain)
    # The inner square's corner 4 moved onto the outer square's bottom edge: the loops touch.
    touching = X.copy()
    touching[4] = [0.25, 0.0]
    with pytest.raises(RigError, match=r"cage edge 0 \(joints 0 -> 1\) and cage edge 4 \(joints 4 -> 5\)"):
        Rig(joints=touching, cage_edges=nested_and_apart).check_cage_edges()
    # A square whose last edge doubles back along the first.
    with pytest.raises(RigError, match="cage edges cross"):
        Rig(joints=np.vstack([SQUARE, [[0.5, 0.0]]]),
            cage_edges=[[0, 1], [1, 2], [2, 3], [3, 4], [4, 0]]).check_cage_edges()
    # A planar 3-column rig (a .tgf) is seen in 2-D where the domain is 2-D, and names its joints.
    bow = Rig(joints=np.column_stack([SQUARE, np.zeros(4)]), cage_edges=[[0, 1], [1, 3], [3, 2], [2, 0]],
              joint_names=["a", "b", "c", "d"])
    bow.check_cage_edges(3)  # segments in space: not checked
    with pytest.raises(RigError, match=r"cage edge 1 \(joints b -> d\) and cage edge 3 \(joints c -> a\)"):
        bow.check_cage_edges(2)


# ---------------------------------------------------------------------- 3-D cages
def outward(V, F):
    F = np.asarray(F).copy()
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", n, V[F].mean(axis=1) - V.mean(axis=0)) < 0
    F[flip] = F[flip][:, ::-1]
    return F


OCTA = np.array([[1., 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
OCTA_F = outward(OCTA, ConvexHull(OCTA).simplices)


def test_broken_3d_cages_are_refused():
    X = np.array([[0.1, 0.2, 0.05]])
    W = mean_value_weights(X, Rig(joints=OCTA, cage_faces=OCTA_F)).weights
    np.testing.assert_allclose(W @ OCTA, X, atol=1e-12)
    # Two octahedra through each other: closed, manifold and oriented, but the surface intersects itself.
    two = Rig(joints=np.vstack([OCTA, OCTA + [0.5, 0.3, 0.2]]), cage_faces=np.vstack([OCTA_F, OCTA_F + 6]))
    with pytest.raises(RigError, match=r"does not intersect itself.*cage faces \d+ \[.*\] and \d+ .*intersect"):
        mean_value_weights(X, two)
    # A hole (one face missing), a duplicated face, a fin (an edge of three faces).
    with pytest.raises(RigError, match="closed.*used by one triangle only"):
        mean_value_weights(X, Rig(joints=OCTA, cage_faces=OCTA_F[1:]))
    with pytest.raises(RigError, match="not manifold.*repeats element 0"):
        mean_value_weights(X, Rig(joints=OCTA, cage_faces=np.vstack([OCTA_F, OCTA_F[:1, ::-1]])))
    # A tetrahedron outside, on the octahedron's edge 0-2 only: that edge has four faces.
    tet = np.array([OCTA[0], OCTA[2], [1.5, 1.5, 0.3], [1.5, 1.5, -0.3]])
    tet_F = np.array([0, 2, 6, 7])[outward(tet, ConvexHull(tet).simplices)]
    fin = Rig(joints=np.vstack([OCTA, tet[2:]]), cage_faces=np.vstack([OCTA_F, tet_F]))
    with pytest.raises(RigError, match=r"more than two triangles \(non-manifold\); first: edge \(0, 2\)"):
        mean_value_weights(X, fin)


# ---------------------------------------------------------------------- duplicated and overlapping triangles
CUBE = np.array([[x, y, z] for x in (0., 1) for y in (0., 1) for z in (0., 1)])
CUBE_F = outward(CUBE, ConvexHull(CUBE).simplices)
CUBE_T = np.array([[0, 1, 2, 4], [1, 3, 2, 7], [1, 2, 4, 7], [1, 4, 5, 7], [2, 4, 6, 7]])


def shape_of(message: str) -> str:
    """The message with its numbers and index lists blanked, to compare wordings."""
    return re.sub(r"\[[^\]]*\]|\d+", "#", message)


def test_a_duplicated_triangle_is_refused_in_2d_as_in_3d():
    F2 = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1]])  # the first triangle again, flipped
    with pytest.raises(MeshError) as flat:
        prepare_domain(SimpleNamespace(vertices=SQUARE, triangles=F2, tetrahedra=None), Rig(joints=SQUARE))
    assert re.search(r"not manifold: 1 element\(s\) repeat.*duplicated.*element 2 \[0, 2, 1\] repeats element 0 "
                     r"\[0, 1, 2\]", str(flat.value)), str(flat.value)
    F3 = np.vstack([CUBE_F, CUBE_F[5:6, [1, 2, 0]]])
    with pytest.raises(MeshError) as surface:
        check_closed_surface(CUBE, F3)
    with pytest.raises(MeshError) as space:  # with --domain tetgen (the default carves, dropping the copy)
        prepare_domain(SimpleNamespace(vertices=CUBE, triangles=F3, tetrahedra=None), Rig(joints=[[0.5, 0.5, 0.5]]),
                       domain="tetgen")
    X = CUBE[CUBE_T]
    negative = np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), X[:, 3] - X[:, 0]) < 0
    T = CUBE_T.copy()
    T[negative] = T[negative][:, [0, 2, 1, 3]]
    validate_mesh(CUBE, T)
    with pytest.raises(MeshError) as tets:
        validate_mesh(CUBE, np.vstack([T, T[3:4, ::-1]]))
    got = {shape_of(str(e.value).partition(": ")[2]) for e in (flat, surface, space, tets)}
    assert len(got) == 1, got


def test_overlapping_2d_triangles_are_refused():
    V = np.array([[0., 0], [1, 0], [0.5, 1], [0.5, -1], [0.5, 0.5]])
    F = np.array([[0, 1, 2], [1, 0, 3]])
    validate_mesh(V[:4], F)
    # A third triangle on the edge (0, 1), on the first one's side: it overlaps it.
    with pytest.raises(MeshError, match=r"not manifold: 1 edge\(s\) are used by more than two triangles "
                                        r"\(non-manifold\); first: edge \(0, 1\)"):
        validate_mesh(V, np.vstack([F, [[0, 1, 4]]]))
    # Without the triangle below: the edge is used twice, both times on the same side.
    with pytest.raises(MeshError, match=r"not manifold: 1 edge\(s\) are used twice in the same direction "
                                        r"\(overlapping triangles\); first: edge \(0, 1\)"):
        validate_mesh(V[[0, 1, 2, 4]], np.array([[0, 1, 2], [0, 1, 3]]))
