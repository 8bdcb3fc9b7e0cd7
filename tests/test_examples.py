"""Tests of the built-in example shapes: valid geometry, rigs inside, determinism."""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from bbweights.errors import InputError
from bbweights.examples import Example, character_2d, example_names, get_example, limb_3d
from bbweights.rig import Rig


# ---------------------------------------------------------------- oracles written here

def _segments_cross(P: np.ndarray) -> np.ndarray:
    """Pairs (i, j) of non-adjacent edges of the closed polygon P that touch or cross."""
    A, B = P, np.roll(P, -1, axis=0)

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    def on_segment(p, q, r):
        # r collinear with p-q: does it lie within the segment's box?
        return ((np.minimum(p[..., 0], q[..., 0]) <= r[..., 0]) & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]))
                & (np.minimum(p[..., 1], q[..., 1]) <= r[..., 1]) & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1])))

    a, b = A[:, None], B[:, None]
    c, d = A[None, :], B[None, :]
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    hit = ((o1 * o2 < 0) & (o3 * o4 < 0)
           | (o1 == 0) & on_segment(a, b, c) | (o2 == 0) & on_segment(a, b, d)
           | (o3 == 0) & on_segment(c, d, a) | (o4 == 0) & on_segment(c, d, b))
    k = len(P)
    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))          # edge 0 and edge k-1 share a point
    i, j = i[keep], j[keep]
    bad = hit[i, j]
    return np.column_stack([i[bad], j[bad]])


def _distance_to_polyline(X: np.ndarray, P: np.ndarray) -> np.ndarray:
    A, B = P, np.roll(P, -1, axis=0)
    AB = B - A
    t = np.clip(np.einsum("xkd,kd->xk", X[:, None] - A[None], AB) / np.sum(AB * AB, axis=1), 0, 1)
    Q = A[None] + t[..., None] * AB[None]
    return np.linalg.norm(X[:, None] - Q, axis=2).min(axis=1)


def _winding_numbers(X: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Generalised winding numbers by the solid-angle formula of van Oosterom and Strackee."""
    a = V[F[:, 0]][None] - X[:, None]
    b = V[F[:, 1]][None] - X[:, None]
    c = V[F[:, 2]][None] - X[:, None]
    la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
    det = np.einsum("xfd,xfd->xf", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("xfd,xfd->xf", a, b) * lc
           + np.einsum("xfd,xfd->xf", b, c) * la + np.einsum("xfd,xfd->xf", c, a) * lb)
    return (2 * np.arctan2(det, den)).sum(axis=1) / (4 * np.pi)


def _bone_points(rig: Rig, per_bone: int = 20) -> np.ndarray:
    t = np.linspace(0, 1, per_bone)[:, None, None]
    C, BE = rig.joints, rig.bones
    pts = (1 - t) * C[BE[:, 0]][None] + t * C[BE[:, 1]][None]
    return np.vstack([pts.reshape(-1, C.shape[1]), C])


def _assert_tree(rig: Rig) -> None:
    BE = rig.bones
    nodes = np.unique(BE.ravel())
    assert len(BE) == len(nodes) - 1, "a tree on k joints has k-1 bones"
    # Connected: grow the set of reached joints from one end.
    reached = {int(BE[0, 0])}
    for _ in range(len(BE)):
        for a, b in BE:
            if a in reached or b in reached:
                reached |= {int(a), int(b)}
    assert reached == set(nodes.tolist())
    # Every joint is the tip of at most one bone: each bone has at most one parent.
    assert np.bincount(BE[:, 1]).max() == 1
    roots = np.flatnonzero(rig.bone_parents() < 0)
    assert len(np.unique(BE[roots, 0])) == 1, "all root bones start at the same joint"


def test_oracles_detect_what_they_should():
    bow_tie = np.array([[0, 0], [1, 1], [1, 0], [0, 1.0]])
    touching = np.array([[0, 0], [2, 0], [2, 2], [1, 0], [0, 2.0]])
    collinear_run = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1.0]])
    assert len(_segments_cross(bow_tie)) and len(_segments_cross(touching))
    assert len(_segments_cross(collinear_run)) == 0
    # Unit cube, outward: winding number 1 inside, 0 outside.
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    np.testing.assert_allclose(_winding_numbers(np.array([[0.5, 0.5, 0.5], [2, 0.5, 0.5]]), V, F),
                               [1, 0], atol=1e-12)


# ---------------------------------------------------------------- 2-D character

def test_character_outline_is_simple_ccw_polygon():
    ex = character_2d()
    P = ex.outline
    assert ex.dim == 2 and ex.name == "character-2d"
    assert P.shape == (400, 2) and np.all(np.isfinite(P))
    assert 200 <= len(P) <= 1000
    x, y = P[:, 0], P[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area > 0, "counter-clockwise"
    # Its area lies between the areas of the parts' unions' crude bounds: torso alone and bounding box.
    assert 0.62 * 0.54 < area < np.ptp(x) * np.ptp(y)
    assert len(_segments_cross(P)) == 0, "no two non-adjacent edges meet"
    edges = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    assert edges.min() > 0.5 * edges.mean() and edges.max() < 1.5 * edges.mean(), "evenly spaced"
    assert ex.outline_edges.shape == (400, 2)
    assert ex.outline_edges[-1].tolist() == [399, 0]


def test_character_rig_inside_with_clearance():
    ex = character_2d()
    rig = ex.rig
    size = np.linalg.norm(np.ptp(ex.outline, axis=0))
    X = _bone_points(rig)
    assert MplPath(ex.outline).contains_points(X).all()
    clearance = _distance_to_polyline(X, ex.outline)
    assert clearance.min() > 0.025 * size
    # Documented: every joint and bone at least 0.08 inside.
    assert clearance.min() >= 0.08


def test_character_skeleton_is_a_tree_with_one_point_handle():
    rig = character_2d().rig
    assert rig.dim == 2
    assert rig.bones.shape == (10, 2)
    assert rig.point_handles.tolist() == [11]
    assert rig.n_handles == 11
    _assert_tree(rig)
    # Arms start at the chest (the spine's tip), legs at the pelvis (the spine's tail).
    spine_tail, chest = rig.bones[0]
    assert sum(1 for a, _ in rig.bones if a == chest) == 3          # head and two arms
    assert sum(1 for a, _ in rig.bones if a == spine_tail) == 3     # spine and two legs
    # Left-right symmetric joints.
    C = rig.joints
    for left, right in ((3, 5), (4, 6), (7, 9), (8, 10)):
        np.testing.assert_allclose(C[left] * [-1, 1], C[right])


def test_character_is_symmetric_and_deterministic():
    a, b = character_2d(), character_2d()
    np.testing.assert_array_equal(a.outline, b.outline)
    np.testing.assert_array_equal(a.rig.joints, b.rig.joints)
    # The silhouette is left-right symmetric: its mirror lies on itself.
    mirrored = a.outline * [-1, 1]
    size = np.linalg.norm(np.ptp(a.outline, axis=0))
    assert _distance_to_polyline(mirrored, a.outline).max() < 0.005 * size


def test_character_meshes_with_triangle():
    triangle = pytest.importorskip("triangle")
    ex = character_2d()
    t = triangle.triangulate({"vertices": ex.outline, "segments": ex.outline_edges}, "pq30a0.01")
    V, F = t["vertices"], t["triangles"]
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    x, y = ex.outline.T
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    np.testing.assert_allclose(0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum(), area, rtol=1e-9)


def test_character_n_boundary():
    assert character_2d(150).outline.shape == (150, 2)
    with pytest.raises(InputError, match="n_boundary"):
        character_2d(50)
    with pytest.raises(InputError, match="n_boundary"):
        character_2d(200.5)


# ---------------------------------------------------------------- 3-D limb

def test_limb_surface_is_closed_and_consistently_oriented():
    ex = limb_3d()
    V, F = ex.vertices, ex.faces
    assert ex.dim == 3 and ex.name == "limb-3d" and ex.outline is None
    assert 1000 <= len(V) <= 3000
    assert F.min() == 0 and F.max() == len(V) - 1
    assert len(np.unique(F.ravel())) == len(V), "no unused vertices"
    # Directed half-edges: each must occur exactly once and its reverse exactly once.
    H = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = H[:, 0] * len(V) + H[:, 1]
    rev = H[:, 1] * len(V) + H[:, 0]
    assert len(np.unique(key)) == len(key), "an oriented edge repeats: faces overlap or flip"
    assert np.isin(rev, key).all(), "an edge lacks its opposite half-edge: the surface is open"
    # Euler characteristic of a sphere: V - E + F = 2.
    assert len(V) - len(key) // 2 + len(F) == 2
    # No degenerate faces.
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    assert area.min() > 1e-4 * area.mean()


def test_limb_is_outward_with_plausible_volume():
    ex = limb_3d()
    V, F = ex.vertices, ex.faces
    volume = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    assert volume > 0, "outward normals give a positive enclosed volume"
    # Bounds: a tube of the thinnest and of the thickest radius (0.095 and 0.21) over the length.
    length = np.linalg.norm(np.diff(ex.rig.joints, axis=0), axis=1).sum()
    assert np.pi * 0.09 ** 2 * length < volume < np.pi * 0.21 ** 2 * (length + 0.5)


def test_limb_rig_inside():
    ex = limb_3d()
    V, F = ex.vertices, ex.faces
    X = _bone_points(ex.rig, 8)
    np.testing.assert_allclose(_winding_numbers(X, V, F), 1.0, atol=1e-6)
    outside = np.array([[0.0, 0.0, 1.0], [3.0, 0.0, 0.0], [1.0, 0.5, 0.0]])
    np.testing.assert_allclose(_winding_numbers(outside, V, F), 0.0, atol=1e-6)
    size = np.linalg.norm(np.ptp(V, axis=0))
    clearance = np.linalg.norm(X[:, None] - V[None], axis=2).min(axis=1)
    assert clearance.min() > 0.03 * size


def test_limb_winding_numbers_match_libigl():
    igl = pytest.importorskip("igl")
    ex = limb_3d()
    X = np.vstack([ex.rig.joints, [[0.0, 0.0, 1.0], [1.0, 0.5, 0.0]]])
    np.testing.assert_allclose(_winding_numbers(X, ex.vertices, ex.faces),
                               igl.winding_number(ex.vertices, ex.faces, X), atol=1e-9)


def test_limb_skeleton_and_tetgen():
    ex = limb_3d()
    rig = ex.rig
    assert rig.bones.tolist() == [[0, 1], [1, 2], [2, 3]]
    assert rig.n_handles == 3 and len(rig.point_handles) == 0
    _assert_tree(rig)
    tetgen = pytest.importorskip("tetgen")
    # TetGen refuses self-intersecting or open input surfaces.
    nodes, elems = tetgen.TetGen(ex.vertices, ex.faces).tetrahedralize()[:2]
    assert len(elems) > len(ex.faces)


def test_limb_resolution_and_validation():
    ex = limb_3d(n_around=16, n_along=20, n_cap=4)
    assert ex.vertices.shape == (16 * (20 + 2 * 3) + 2, 3)
    assert ex.faces.shape == (2 * (len(ex.vertices) - 2), 3)
    np.testing.assert_array_equal(limb_3d().vertices, limb_3d().vertices)
    for kwargs in ({"n_around": 4}, {"n_along": 3}, {"n_cap": 1}, {"n_around": 12.5}):
        with pytest.raises(InputError, match=next(iter(kwargs))):
            limb_3d(**kwargs)


# ---------------------------------------------------------------- registry and dataclass

def test_get_example_and_names():
    assert example_names() == ["character-2d", "limb-3d"]
    for name in example_names():
        assert get_example(name).name == name
    with pytest.raises(InputError, match="unknown example 'woody'"):
        get_example("woody")


def test_example_validation():
    rig2 = Rig(joints=[[0.0, 0.0], [1.0, 0.0]], bones=[[0, 1]])
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    ex = Example(name="square", outline=square, rig=rig2)
    assert ex.outline.dtype == float and ex.dim == 2
    with pytest.raises(InputError, match="either outline"):
        Example(name="none", rig=rig2)
    with pytest.raises(InputError, match="either outline"):
        Example(name="both", outline=square, vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], rig=rig2)
    with pytest.raises(InputError, match="outline must have shape"):
        Example(name="bad", outline=[[0, 0, 0]], rig=rig2)
    with pytest.raises(InputError, match="both vertices and faces"):
        Example(name="bad", vertices=np.zeros((3, 3)), rig=rig2)
    with pytest.raises(InputError, match="2-D but the shape is 3-D"):
        Example(name="bad", vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], rig=rig2)
    with pytest.raises(InputError, match="no outline"):
        limb_3d().outline_edges
    with pytest.raises(AttributeError):
        ex.name = "other"          # frozen


# ---------------------------------------------------------------- the picture

def test_gingerbread_image_is_the_character_with_its_rig_inside():
    from bbweights.examples import gingerbread_image

    ex = gingerbread_image(200)
    img = ex.image
    assert img.shape == (200, 200, 4) and img.dtype == np.uint8
    alpha = img[:, :, 3]
    assert alpha[0].max() == 0 and alpha[-1].max() == 0 and alpha[:, 0].max() == 0  # transparent border
    assert np.isin(alpha, [0, 255]).mean() > 0.97   # a one-pixel anti-aliased rim, no more
    # The same figure as character_2d: its outline, mapped to pixels, encloses the opaque pixels.
    s = 200 / 2.8
    outline = np.column_stack([(character_2d().outline[:, 0] + 1.4) * s, (1.55 - character_2d().outline[:, 1]) * s])
    yy, xx = np.mgrid[0:200, 0:200]
    centres = np.column_stack([xx.ravel() + 0.5, yy.ravel() + 0.5])
    inside = MplPath(outline).contains_points(centres).reshape(200, 200)
    assert (inside == (alpha >= 128)).mean() > 0.995
    # Every joint and bone sample sits on an opaque pixel; the pose is unit quaternions about z.
    pts, _ = ex.rig.bone_samples(8)
    assert alpha[pts[:, 1].astype(int), pts[:, 0].astype(int)].min() == 255
    assert ex.rig.n_handles == 10 and ex.pose.shape == (10, 4)
    np.testing.assert_allclose(np.linalg.norm(ex.pose, axis=1), 1.0)
    assert np.all(ex.pose[:, :2] == 0)
    # Deformation shows: several distinct colours inside (stripes, icing, buttons).
    opaque = img[alpha == 255][:, :3]
    assert len(np.unique(opaque // 32, axis=0)) >= 6
    assert np.array_equal(gingerbread_image(200).image, img)   # deterministic
    with pytest.raises(InputError, match="size"):
        gingerbread_image(20)
