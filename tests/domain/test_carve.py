"""A volume for any triangle soup, carved by winding numbers: against TetGen on clean shapes, mess by mess.

Oracles: TetGen's volume of the clean closed surface (bounded biharmonic weights there), the clean
carve itself (the same shape made messy must give nearly the same weights), exact invariances
(scale, translation, face order, orientation), barycentric rows that reproduce linear functions,
and geometric constructions where the answer is known (a gap no weight may cross).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from bbweights.domain import prepare_domain
from bbweights.domain.carve import carve_volume, check_resolution
from bbweights.errors import InputError, MeshError, RigError
from bbweights.examples import limb_3d
from bbweights.geometry import simplex_signed_volumes
from bbweights.io import MeshData
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig

from ..conftest import shared_file


def capsule(a, b, r, n_around=16, n_rings=8):
    """A closed, outward capsule around segment a-b (UV-sphere caps on a cylinder), written here."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    L = np.linalg.norm(axis)
    z = axis / L
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    phi = np.arange(n_around) * 2 * np.pi / n_around
    rings = []
    for k in range(1, n_rings + 1):  # bottom cap, south pole excluded
        t = -np.pi / 2 + np.pi / 2 * k / n_rings
        rings.append((np.cos(t), np.sin(t), 0.0))
    for k in range(0, n_rings):  # top cap, equator to north pole excluded
        t = np.pi / 2 * k / n_rings
        rings.append((np.cos(t), np.sin(t), L))
    V = [a - r * z]
    for c, s, off in rings:
        V.extend(a + off * z + r * (c * (np.cos(p) * x + np.sin(p) * y)) + r * s * z for p in phi)
    V.append(b + r * z)
    V = np.array(V)
    F = []
    n = n_around
    for i in range(n):
        F.append([0, 1 + (i + 1) % n, 1 + i])
    for k in range(len(rings) - 1):
        for i in range(n):
            p, q = 1 + k * n + i, 1 + k * n + (i + 1) % n
            F += [[p, q, q + n], [p, q + n, p + n]]
    top = len(V) - 1
    base = 1 + (len(rings) - 1) * n
    for i in range(n):
        F.append([top, base + i, base + (i + 1) % n])
    return V, np.array(F)


def volume(V, F) -> float:
    X = V[F]
    return float(np.einsum("ij,ij->i", X[:, 0], np.cross(X[:, 1], X[:, 2])).sum() / 6.0)


RES = 2500  # the volumes' size in these tests (vertices)


@pytest.fixture(scope="module")
def limb():
    return limb_3d(n_around=20, n_along=28, n_cap=5)


def carve_weights(V, F, rig, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return compute_weights(MeshData(vertices=V, triangles=F), rig, domain="volume", **kw)


@pytest.fixture(scope="module")
def clean_carve(limb):
    return carve_weights(limb.vertices, limb.faces, limb.rig, resolution=RES)


def test_the_capsule_helper_is_closed_and_outward():
    from bbweights.domain import check_closed_surface

    V, F = capsule([0, 0, 0], [0, 0, 1], 0.25)
    check_closed_surface(V, F)
    exact = np.pi * 0.25 ** 2 * 1 + 4 / 3 * np.pi * 0.25 ** 3
    assert 0.9 * exact < volume(V, F) < exact


def test_carved_limb_against_tetgen(limb, clean_carve):
    rw = clean_carve
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = compute_weights(MeshData(vertices=limb.vertices, triangles=limb.faces), limb.rig, domain="tetgen",
                              switches="pq1.5Ya0.0003")
    assert rw.domain.source == "carved" and ref.domain.source == "tetrahedralized"
    d = np.abs(rw.weights - ref.weights)
    assert d.mean() < 0.015 and d.max() < 0.3, (d.mean(), d.max())
    # The carved volume lies inside the surface and fills most of it.
    from bbweights.geometry import boundary_faces

    carved = np.abs(simplex_signed_volumes(rw.domain.vertices, rw.domain.elements)).sum()
    assert 0.85 * volume(limb.vertices, limb.faces) < carved < 1.001 * volume(limb.vertices, limb.faces)
    assert len(boundary_faces(rw.domain.elements, rw.domain.vertices))


def test_rows_are_convex_and_reproduce_linear_functions(limb, clean_carve):
    R = clean_carve.domain.transfer
    assert R.shape == (len(limb.vertices), len(clean_carve.domain.vertices))
    assert R.min() >= 0
    np.testing.assert_allclose(np.asarray(R.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    # Vertices inside the volume are barycentric combinations: the coordinates themselves come back.
    X = R @ clean_carve.domain.vertices
    err = np.linalg.norm(X - limb.vertices, axis=1)
    # (The volume works on coordinates rounded to 2**-20 of the diagonal.)
    exact = err < 2.0 ** -20 * np.linalg.norm(np.ptp(limb.vertices, axis=0))
    # (Projected vertices that are samples on the boundary come back exactly too.)
    assert exact.sum() >= clean_carve.domain.report["interpolated"] > 0.5 * len(limb.vertices)
    # The others are projected onto the volume's boundary, which lies just inside the surface.
    assert err.max() < 0.05 * np.ptp(limb.vertices, axis=0).max()
    W = clean_carve.weights
    assert W.min() >= 0 and W.max() <= 1 + 1e-12
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)


def test_invariant_to_scale_translation_face_order_and_orientation(limb):
    V, F = limb.vertices, limb.faces
    base = carve_weights(V, F, limb.rig, resolution=1200).weights
    order = np.random.default_rng(0).permutation(len(F))
    cases = {
        "scaled up": (V * 1e12, F, 1e12, 0.0),
        "scaled down": (V * 1e-12, F, 1e-12, 0.0),
        "translated": (V + [1e3, -2e3, 5e2], F, 1.0, np.array([1e3, -2e3, 5e2])),
        "reordered": (V, F[order], 1.0, 0.0),
        "reversed": (V, F[:, ::-1], 1.0, 0.0),
    }
    for name, (Vc, Fc, s, t) in cases.items():
        rig = Rig(joints=limb.rig.joints * s + t, bones=limb.rig.bones)
        W = carve_weights(Vc, Fc, rig, resolution=1200).weights
        assert np.abs(W - base).max() < 1e-8, name


def messy_variants(V, F, rng):
    """Soups of one closed surface, one kind of mess each."""
    n = len(V)
    X = V[F].reshape(-1, 3)
    soup = np.arange(len(X)).reshape(-1, 3)
    flipped = F.copy()
    flip = rng.random(len(F)) < 0.15
    flipped[flip] = flipped[flip][:, [0, 2, 1]]
    holes = F[rng.random(len(F)) > 0.02]
    duplicated = np.vstack([F, F[:40], F[40:80, ::-1]])
    degenerate = np.vstack([F, [[0, 0, 1], [2, 3, 2]]])
    fin = np.vstack([F, [[F[0, 0], F[0, 1], n]]])
    inner, inner_F = capsule(V[F[0, 0]] * 0 + [0.4, 0, 0], [0.7, 0, 0], 0.06)  # an eye: enclosed, touching nothing
    shifted = V + 0.03 * np.ptp(V, axis=0).max() * np.array([0.0, 1.0, 0.0])  # a copy through the body
    return {
        "unwelded": (X, soup, np.arange(len(X)), F.ravel()),
        "flipped": (V, flipped, None, None),
        "holes": (V, holes, None, None),
        "duplicate faces": (V, duplicated, None, None),
        "degenerate": (V, degenerate, None, None),
        "non-manifold fin": (np.vstack([V, V[F[0, 0]] + [0.0, 0.0, 0.1]]), fin, None, None),
        "part inside": (np.vstack([V, inner]), np.vstack([F, inner_F + n]), None, None),
        "self-intersecting copy": (np.vstack([V, shifted]), np.vstack([F, F + n]), None, None),
    }


MESSES = ("unwelded", "flipped", "holes", "duplicate faces", "degenerate", "non-manifold fin", "part inside",
          "self-intersecting copy")


@pytest.mark.parametrize("name", MESSES)
def test_each_kind_of_mess_gives_nearly_the_clean_weights(limb, clean_carve, name):
    base = clean_carve.weights
    Vm, Fm, rows, orig = messy_variants(limb.vertices, limb.faces, np.random.default_rng(1))[name]
    rw = carve_weights(Vm, Fm, limb.rig, resolution=RES)
    W = rw.weights
    assert W.shape == (len(Vm), limb.rig.n_handles)
    assert W.min() >= 0 and np.allclose(W.sum(axis=1), 1, atol=1e-9)
    # Compare on the original vertices (an unwelded soup's copies of vertex v are rows where orig == v).
    if rows is None:
        Wv = W[:len(limb.vertices)]
    else:
        Wv = np.zeros_like(base)
        Wv[orig] = W[rows]
        for v in (0, 10, 100):  # coincident copies get identical rows
            copies = rows[orig == v]
            assert np.abs(W[copies] - W[copies[0]]).max() == 0
    # (A mess that changes the shape's area may change the volume's spacing by a step, which moves weights
    # near the joints as any other discretization would.)
    d = np.abs(Wv - base)
    limit = 0.15 if name == "self-intersecting copy" else 0.1
    assert d.mean() < limit / 10 and np.percentile(d.max(axis=1), 95) < limit, (d.mean(), d.max())
    if name in ("unwelded", "flipped", "duplicate faces", "degenerate"):
        assert d.max() < 1e-9  # the cleaned soup is the clean one, in the same order
    if name == "self-intersecting copy":
        assert rw.domain.report["self_intersections"] > 0


def test_a_part_no_handle_reaches_takes_the_weights_where_it_sits(limb, clean_carve):
    # A floating part (a hat) beyond the hand's tip: left out of the volume, its vertices take the
    # weights of the nearest point of the rest.
    tip = limb.rig.joints[-1]
    hat, hat_F = capsule(tip + [0.15, 0, 0.15], tip + [0.3, 0, 0.3], 0.05)
    n = len(limb.vertices)
    rw = carve_weights(np.vstack([limb.vertices, hat]), np.vstack([limb.faces, hat_F + n]), limb.rig, resolution=RES)
    assert rw.domain.report["dropped_pieces"] == 1
    W = rw.weights
    np.testing.assert_allclose(W[n:].sum(axis=1), 1.0)
    assert W[n:, 2].min() > 0.9  # the hand's bone, as at the tip


def test_every_method_runs_on_a_carved_volume(limb):
    from bbweights.methods import get_method, method_names

    V, F = limb.vertices, limb.faces
    X = V[F].reshape(-1, 3)  # an unwelded soup: not for TetGen
    soup = np.arange(len(X)).reshape(-1, 3)
    points = Rig(joints=limb.rig.joints[[0, 1, 2]])
    ran = set()
    for name in method_names():
        spec = get_method(name)
        rig = limb.rig if "bones" in spec.handles else points if "points" in spec.handles else None
        if rig is None:
            continue
        rw = carve_weights(X, soup, rig, method=name, resolution=1000)
        W = rw.weights
        assert W.shape == (len(X), rig.n_handles), name
        assert np.allclose(W.sum(axis=1), 1, atol=1e-8), name
        if spec.bounded:
            assert W.min() >= -1e-12 and W.max() <= 1 + 1e-12, name
        ran.add(name)
    assert {"bbw", "harmonic", "biharmonic", "monotonic", "shepard", "natural-neighbors"} <= ran


def test_report_says_what_was_repaired(limb):
    V, F = limb.vertices, limb.faces
    X = V[F].reshape(-1, 3)
    G = np.arange(len(X)).reshape(-1, 3)
    G[:30] = G[:30][:, [0, 2, 1]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = prepare_domain(MeshData(vertices=X, triangles=G[5:]), limb.rig, resolution=3000)
    r = d.report
    assert d.source == "carved" and r["domain"] == "volume" and "tetgen_refused" in r
    assert r["welded_vertices"] == len(X) - len(V)
    assert r["flipped_faces"] == 25 and r["holes"] >= 1 and r["parts"] == 1
    assert r["volume_vertices"] == len(d.vertices) and r["volume_tetrahedra"] == len(d.elements)
    assert r["interpolated"] + r["projected"] == len(X)


def test_shape_awareness_across_a_narrow_gap():
    # Two fingers 0.02 apart (surface to surface), joined by a palm at one end: a soup of three
    # interpenetrating capsules, coarser than the gap. Only the left finger and the palm carry bones:
    # the right finger must take its weight from the palm, not across the gap from the left finger.
    r, gap = 0.1, 0.02
    x = r + gap / 2
    parts = [capsule([-x, 0, 0], [-x, 0, 1.0], r), capsule([x, 0, 0], [x, 0, 1.0], r),
             capsule([-x - 0.1, 0, -0.1], [x + 0.1, 0, -0.1], 0.15)]
    V = np.vstack([p[0] for p in parts])
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])
    F = np.vstack([p[1] + o for p, o in zip(parts, offsets)])
    rig = Rig(joints=[[-x, 0, 0.15], [-x, 0, 0.95], [-x - 0.1, 0, -0.1], [x + 0.1, 0, -0.1]], bones=[[0, 1], [2, 3]])
    rw = carve_weights(V, F, rig, resolution=2000)
    h = rw.domain.report["spacing"] * np.linalg.norm(np.ptp(V, axis=0))
    assert h > 2 * gap  # the volume is coarser than the gap
    index = np.arange(len(V))
    right_tip = (V[:, 2] > 0.6) & (index >= offsets[1]) & (index < offsets[2])
    assert right_tip.sum() > 20
    W = rw.weights
    assert W[right_tip, 0].max() < 0.05, W[right_tip, 0].max()  # the left finger's bone, across the gap
    assert W[right_tip, 1].min() > 0.95  # the palm's
    assert rw.domain.report["gap_tetrahedra"] > 0  # tetrahedra across the gap were found and left out


def test_handles_outside_the_volume(limb):
    V, F = limb.vertices, limb.faces
    far = np.array([10.0, 10, 10])
    C = np.vstack([limb.rig.joints, [far, far + 1]])
    rig = Rig(joints=C, bones=np.vstack([limb.rig.bones, [[4, 5]]]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rw = compute_weights(MeshData(vertices=V, triangles=F), rig, domain="volume", resolution=3000)
    messages = [str(w.message) for w in caught]
    assert any("bone 3 (joints 4 -> 5) lies entirely outside the volume: its weight column is zero" in m
               for m in messages), messages
    assert rw.weights.shape[1] == 4 and np.all(rw.weights[:, 3] == 0)
    np.testing.assert_allclose(rw.weights.sum(axis=1), 1, atol=1e-12)
    with pytest.raises(RigError, match="every handle lies outside the volume"):
        carve_volume(V, F, Rig(joints=[far, far + 1], bones=[[0, 1]]), resolution=3000)


def test_no_volume_and_bad_input():
    plane = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0.001], [0, 1, 0]])
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    with pytest.raises(MeshError, match="enclose no volume.*--domain surface"):
        carve_volume(plane, quad, Rig(joints=[[0.5, 0.5, 0.0]]))
    with pytest.raises(MeshError, match="NaN"):
        carve_volume(np.array([[0.0, 0, 0], [1, 0, 0], [np.inf, 1, 0]]), [[0, 1, 2]])
    with pytest.raises(MeshError, match="positive area"):
        carve_volume(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), [[0, 1, 2]])
    for bad in (0.0, 0.9, 50, 1e9, -3, float("nan"), "0.02", True):
        with pytest.raises(InputError, match="resolution"):
            check_resolution(bad)


def test_resolution_sets_the_size(limb):
    V, F = limb.vertices, limb.faces
    sizes = {}
    for res in (1500, 4000):
        cv = carve_volume(V, F, resolution=res)
        sizes[res] = len(cv.vertices)
        assert 0.6 * res < len(cv.vertices) < 1.4 * res, (res, len(cv.vertices))
    coarse, fine = carve_volume(V, F, resolution=0.05), carve_volume(V, F, resolution=0.03)
    assert len(fine.vertices) > 2 * len(coarse.vertices)
    assert coarse.spacing == pytest.approx(0.05 * np.linalg.norm(np.ptp(V, axis=0)))


@pytest.mark.slow
def test_messy_bunny_gives_nearly_the_clean_bunnys_weights():
    from bbweights.io import read_mesh

    mesh = read_mesh(shared_file("big-buck-bunny.obj"))
    rig = Rig.from_file(shared_file("big-buck-bunny.tgf"))
    V, F = mesh.vertices, mesh.triangles
    rng = np.random.default_rng(7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clean = compute_weights(mesh, rig)
        assert clean.domain.source == "tetrahedralized"
        # Unwelded, a tenth of the faces flipped, 1 % removed, a shrunken copy of the whole inside the body.
        X = V[F].reshape(-1, 3)
        G = np.arange(len(X)).reshape(-1, 3)
        flip = rng.random(len(G)) < 0.1
        G[flip] = G[flip][:, [0, 2, 1]]
        G = G[rng.random(len(G)) > 0.01]
        inner = (V - V.mean(axis=0)) * 0.5 + V.mean(axis=0)
        Vm = np.vstack([X, inner])
        Fm = np.vstack([G, F + len(X)])
        messy = compute_weights(MeshData(vertices=Vm, triangles=Fm), rig, resolution=4000)
    assert messy.domain.source == "carved"
    W = messy.weights[:len(X)]
    ref = clean.weights[F.ravel()]
    d = np.abs(W - ref)
    assert d.mean() < 0.015 and np.percentile(d.max(axis=1), 95) < 0.25, (d.mean(), np.percentile(d.max(axis=1), 95))


def test_a_surface_too_fine_for_tetgen_is_carved_and_its_intersections_counted(limb):
    # More surface vertices than half the budget: carved for its size; a copy pushed through the body
    # makes the soup self-intersect, and the carve's soup stage counts the crossing pairs.
    V, F = limb.vertices, limb.faces
    X = np.vstack([V, V + [0.05 * np.ptp(V[:, 0]), 0.0, 0.0]])
    G = np.vstack([F, F + len(V)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clean = prepare_domain(MeshData(vertices=V, triangles=F), limb.rig, resolution=len(V))
        crossed = prepare_domain(MeshData(vertices=X, triangles=G), limb.rig, resolution=len(V))
    for d in (clean, crossed):
        assert d.source == "carved" and "would all be volume vertices" in d.report["tetgen_refused"]
    assert clean.report["self_intersections"] == 0 and crossed.report["self_intersections"] > 100
