"""The measured properties of weights, each on a case whose answer is known in closed form.

Oracles: exact values on structured grids (masses, supports, linear and
bilinear functions), constructed weights with a known number of bumps,
negative entries and row sums, libigl's operators for the energy, the
singularities of harmonic (log r) and biharmonic (r^2 log r) functions at a
point in 2-D, and a U-shaped strip across whose slot Euclidean weights leak
while shape-aware ones do not.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bbweights.analysis import (Comparison, WeightProperties, compare_methods, cusp_sites, element_gradients,
                                energy, gap_vertices, handle_gradient_ratio, interpolation_error,
                                linear_precision_error, mean_support, partition_error, shape_leak, sparsity,
                                spurious_extrema, spurious_maxima_minima, weight_properties)
from bbweights.domain import tetrahedralize_surface, triangulate_outline
from bbweights.errors import InputError, RigError
from bbweights.io import MeshData
from bbweights.methods import registry
from bbweights.pipeline import compute_weights
from bbweights.rig import Rig, boundary_conditions
from tests.conftest import igl_or_skip

TABLE_KEYS = ["energy", "min_weight", "negative_entries", "shape_leak", "sparsity", "spurious_extrema",
              "partition_error", "interpolation_error", "linear_precision_error", "seconds"]


# ---------------------------------------------------------------------- meshes
def grid(n: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The unit square as an n x n grid of squares, each cut along the same diagonal."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    V = np.column_stack([x.ravel(), y.ravel()])
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    T = np.vstack([np.column_stack([a, a + 1, a + n + 2]), np.column_stack([a, a + n + 2, a + n + 1])])
    return V, T


def vertex_at(V: np.ndarray, p) -> int:
    d = np.linalg.norm(V - np.asarray(p, float), axis=1)
    assert d.min() < 1e-9, f"test input: no vertex at {p}"
    return int(np.argmin(d))


@pytest.fixture(scope="module")
def disk():
    """A fine Delaunay disk of radius 1 with a vertex at its centre."""
    a = np.linspace(0, 2 * np.pi, 97)[:-1]
    V, F = triangulate_outline(np.column_stack([np.cos(a), np.sin(a)]), rig=Rig(joints=[[0.0, 0.0]]),
                               max_area=0.0015)
    return V, F, vertex_at(V, [0, 0])


# The U: arms 1.3 wide, a slot 0.4 wide and 2.2 deep between them.
U_OUTLINE = np.array([[0, 0], [3, 0], [3, 3], [1.7, 3], [1.7, 0.8], [1.3, 0.8], [1.3, 3], [0, 3]], float)
U_JOINTS = np.array([[0.9, 2.6], [2.1, 2.6], [1.5, 0.3]])     # left arm, right arm, bottom


@pytest.fixture(scope="module")
def u_shape():
    rig = Rig(joints=U_JOINTS)
    V, F = triangulate_outline(U_OUTLINE, rig=rig, max_area=0.004)
    return V, F, rig, boundary_conditions(V, rig)


# ---------------------------------------------------------------------- energy, gradients
def test_energy_is_half_w_L_Minv_L_w_with_libigls_operators(u_shape):
    igl = igl_or_skip()
    V, F, rig, bcs = u_shape
    W = compute_weights(MeshData(V, F), rig, "harmonic").weights
    V3 = np.column_stack([V, np.zeros(len(V))])
    L = igl.cotmatrix(V3, F)
    M = igl.massmatrix(V3, F, igl.MASSMATRIX_TYPE_VORONOI)
    LW = L @ W
    expected = 0.5 * np.einsum("ij,ij->j", LW, LW / M.diagonal()[:, None])
    np.testing.assert_allclose(energy(V, F, W, order=2), expected, rtol=1e-10)
    # Order 1: the Dirichlet energy of x on the unit square is 1/2 (area times |grad x|^2, halved).
    Vg, Tg = grid(6)
    assert energy(Vg, Tg, Vg[:, 0], order=1)[0] == pytest.approx(0.5, rel=1e-12)


def test_element_gradients_of_linear_functions_are_exact():
    rng = np.random.default_rng(1)
    V, T = grid(4)
    A = rng.normal(size=(2, 3))
    G = element_gradients(V, T, V @ A + 0.7)
    np.testing.assert_allclose(G, np.broadcast_to(A, (len(T), 2, 3)), atol=1e-12)
    from scipy.spatial import Delaunay

    P = rng.random((30, 3))
    tets = Delaunay(P).simplices
    A3 = rng.normal(size=(3, 2))
    np.testing.assert_allclose(element_gradients(P, tets, P @ A3), np.broadcast_to(A3, (len(tets), 3, 2)),
                               atol=1e-9)


# ---------------------------------------------------------------------- kinks at handles
def test_gradient_ratio_tells_smooth_from_cone_and_spike(disk):
    V, F, c = disk
    r = np.linalg.norm(V - V[c], axis=1)
    eps = 1e-3
    fields = np.column_stack([
        1 - r ** 2,                                           # smooth peak
        1 - r ** 2 + 0.3 * V[:, 0],                           # smooth and tilted: no peak at all
        1 - r,                                                # cone
        1 - np.log1p(r / eps) / np.log1p(1 / eps),            # spike, like log r
    ])
    ratio = handle_gradient_ratio(V, F, fields, [[c]] * 4)
    assert ratio[0] < 0.6 and ratio[1] < 0.6, ratio
    # A cone's interpolant is exact on ring 1 (edges along rays) but flatter on ring 2 (edges across them).
    assert 0.9 < ratio[2] < 1.3, ratio
    assert ratio[3] > 1.5, ratio


def test_gradient_ratio_of_harmonic_and_biharmonic_weights(disk):
    """At a point handle harmonic weights have a log r spike, biharmonic ones r^2 log r (smooth); along a
    bone harmonic weights have a crease (a constant slope away on both sides), biharmonic ones are C^1."""
    V, F, c = disk
    rig = Rig(joints=[[0.6, 0.0], [-0.3, 0.5], [-0.4, -0.5], [0.3, -0.5]], bones=[[2, 3]])
    V2, F2 = triangulate_outline(V[:96], rig=rig, max_area=0.0015)
    sites = cusp_sites(V2, rig, boundary_conditions(V2, rig))
    ratio = {m: handle_gradient_ratio(V2, F2, compute_weights(MeshData(V2, F2), rig, m).weights, sites)
             for m in ("harmonic", "biharmonic")}
    assert ratio["harmonic"][:2].min() > 1.5 and 0.85 < ratio["harmonic"][2] < 1.3, ratio
    assert ratio["biharmonic"].max() < 0.75, ratio


def test_gradient_ratio_in_3d_cone_is_one_and_a_paraboloid_is_smooth():
    from tests.cli.test_cli import sphere_surface

    S, F = sphere_surface(200)
    # The cone's ratio depends on the few tetrahedra around the handle: 1.25 to 1.52 over TetGen's meshes
    # of 1,900 to 8,000 vertices; this one gives 1.25.
    tm = tetrahedralize_surface(S, F, Rig(joints=[[0.0, 0.0, 0.0]]), max_volume=0.0002)
    V, T = tm.vertices, tm.tetrahedra
    c = vertex_at(V, [0, 0, 0])
    r = np.linalg.norm(V - V[c], axis=1)
    ratio = handle_gradient_ratio(V, T, np.column_stack([1 - r ** 2, 1 - r]), [[c], [c]])
    assert ratio[0] < 0.7 and 0.9 < ratio[1] < 1.45, ratio


def test_cusp_sites_middle_half_of_bones_and_none_at_cage_vertices():
    V, F = grid(20)
    rig = Rig(joints=[[0.2, 0.5], [0.9, 0.5], [0.5, 0.1]], bones=[[0, 1]])
    bcs = boundary_conditions(V, rig)
    sites = cusp_sites(V, rig, bcs)
    assert sites[0].tolist() == [vertex_at(V, [0.5, 0.1])]
    # The middle half of the bone: x from 0.2 + 0.7 / 4 to 0.9 - 0.7 / 4.
    on_bone = np.flatnonzero((np.abs(V[:, 1] - 0.5) < 1e-9) & (V[:, 0] > 0.375) & (V[:, 0] < 0.725))
    assert sorted(sites[1].tolist()) == on_bone.tolist()
    cage = Rig(joints=[[0, 0], [1, 0], [1, 1], [0, 1]], cage_edges=[[0, 1], [1, 2], [2, 3], [3, 0]])
    assert all(len(s) == 0 for s in cusp_sites(V, cage, boundary_conditions(V, cage)))


# ---------------------------------------------------------------------- shape awareness
def test_gap_vertices_are_across_the_slot(u_shape):
    V, F, rig, bcs = u_shape
    gaps = gap_vertices(V, F, bcs.handle_vertices)
    left = gaps[:, 0]
    assert left.sum() >= 3
    # Every vertex across the slot from the left arm's handle is in the right arm, above the slot's floor ...
    assert np.all(V[left, 0] >= 1.7 - 1e-9) and np.all(V[left, 1] > 0.8)
    # ... and the right arm's edge of the slot nearest to the handle is among them.
    edge = np.flatnonzero(np.abs(V[:, 0] - 1.7) < 1e-9)
    assert left[edge[np.argmin(np.linalg.norm(V[edge] - U_JOINTS[0], axis=1))]]
    assert np.all(V[gaps[:, 1], 0] <= 1.3 + 1e-9)      # and the other way round
    assert not gaps[:, 2].any()                        # the bottom handle sees the whole U directly


def test_shape_leak_small_for_shape_aware_weights_large_for_euclidean_ones(u_shape):
    V, F, rig, bcs = u_shape
    inv = 1.0 / np.maximum(np.linalg.norm(V[:, None, :] - U_JOINTS[None], axis=2), 1e-12) ** 2
    shepard = inv / inv.sum(axis=1, keepdims=True)     # Euclidean inverse-distance weights
    leak = {"shepard": shape_leak(V, F, shepard, bcs.handle_vertices)}
    for method in ("harmonic", "bbw"):
        leak[method] = shape_leak(V, F, compute_weights(MeshData(V, F), rig, method).weights, bcs.handle_vertices)
    # Shepard: about 0.24 on both arms; harmonic 0.03; bbw 0.
    assert leak["shepard"][:2].min() > 0.2, leak
    assert leak["harmonic"].max() < 0.05 and leak["bbw"].max() < 0.05, leak
    # The figure is the largest weight on the gap vertices.
    gaps = gap_vertices(V, F, bcs.handle_vertices)
    assert leak["shepard"][0] == shepard[gaps[:, 0], 0].max()


# ---------------------------------------------------------------------- sparsity, support, errors
def test_sparsity_and_mean_support_on_a_grid():
    V, T = grid(10)
    half = (V[:, 0] <= 0.5 + 1e-9).astype(float)
    W = np.column_stack([half, 1 - half, np.full(len(V), 1e-7)])
    assert sparsity(W) == pytest.approx(((1 - half).sum() + half.sum() + len(V)) / W.size)
    # Barycentric mass: the column x = 0 holds half of its strip, the columns x = 0.1 ... 0.5 a full strip each.
    assert mean_support(V, T, W[:, :1]) == pytest.approx(0.05 + 5 * 0.1, abs=1e-12)
    assert mean_support(V, T, W[:, 1:2]) == pytest.approx(0.45, abs=1e-12)
    assert mean_support(V, T, W[:, 2:]) == 0.0
    assert mean_support(V, T, np.ones((len(V), 2))) == pytest.approx(1.0)


def test_partition_and_interpolation_errors():
    W = np.array([[0.3, 0.7], [0.5, 0.6], [0.2, 0.75], [1.0, 0.0]])
    assert partition_error(W) == pytest.approx(0.1, abs=1e-15)
    assert interpolation_error(W, [3, 0], [[0.98, 0.0], [0.3, 0.7]]) == pytest.approx(0.02, abs=1e-15)
    assert interpolation_error(W, [], np.zeros((0, 2))) == 0.0


def test_linear_precision_of_bilinear_corner_weights():
    V, T = grid(8)
    x, y = V.T
    corners = Rig(joints=[[0, 0], [1, 0], [1, 1], [0, 1]])
    W = np.column_stack([(1 - x) * (1 - y), x * (1 - y), x * y, (1 - x) * y])
    assert linear_precision_error(V, W, corners) < 1e-15
    # Moving weight d from corner 0 to corner 1 at one vertex moves its image by d (h1 - h0) = (d, 0).
    W[40, 0] -= 0.01
    W[40, 1] += 0.01
    assert linear_precision_error(V, W, corners) == pytest.approx(0.01 / np.sqrt(2), rel=1e-12)
    assert np.isnan(linear_precision_error(V, W[:, :2], Rig(joints=[[0.2, 0.5], [0.8, 0.5]], bones=[[0, 1]])))


# ---------------------------------------------------------------------- extrema
def test_spurious_extrema_of_known_bumps():
    V, T = grid(20)
    # Compactly supported bumps (radius 0.1, two grid rings): the weight is flat elsewhere.
    bump = lambda p: np.maximum(0.0, 1 - np.sum((V - p) ** 2, axis=1) / 0.01) ** 3  # noqa: E731
    p1, p2, p3 = [0.25, 0.25], [0.75, 0.3], [0.5, 0.75]
    w = 0.2 + 0.5 * bump(p1) + 0.3 * bump(p2) - 0.1 * bump(p3)
    W = np.column_stack([w, 1 - w])
    hi, lo = spurious_maxima_minima(T, W, b=[0])
    i1, i2, i3 = (vertex_at(V, p) for p in (p1, p2, p3))
    assert sorted(np.flatnonzero(hi[:, 0])) == sorted([i1, i2]) and np.flatnonzero(lo[:, 0]).tolist() == [i3]
    assert np.flatnonzero(hi[:, 1]).tolist() == [i3] and sorted(np.flatnonzero(lo[:, 1])) == sorted([i1, i2])
    assert spurious_extrema(T, W, b=[0]).sum() == 6
    assert spurious_extrema(T, W, b=[i1]).sum() == 4      # a handle's own extremum is not spurious
    # A bump lower than the tolerance does not count.
    assert spurious_extrema(T, 0.2 + 1e-8 * bump(p1)[:, None], b=[0], tol=1e-6).sum() == 0


# ---------------------------------------------------------------------- the table
def test_weight_properties_of_constructed_weights():
    V, T = grid(10)
    x, y = V.T
    rig = Rig(joints=[[0, 0], [1, 0], [1, 1], [0, 1]])
    bcs = boundary_conditions(V, rig)
    W = np.column_stack([(1 - x) * (1 - y), x * (1 - y), x * y, (1 - x) * y])
    W[21] += [-0.02, 0.01, 0.0, 0.0]          # at (1, 0.1): one negative entry, a row summing to 0.99
    p = weight_properties(V, T, W, rig, bcs, seconds=1.5)
    assert isinstance(p, WeightProperties)
    d = p.as_dict()
    assert set(TABLE_KEYS) <= set(d)
    assert d["min_weight"] == W.min() and d["negative_entries"] == 1
    assert d["partition_error"] == pytest.approx(0.01)
    assert d["interpolation_error"] == 0.0
    assert d["linear_precision_error"] == pytest.approx(np.linalg.norm(W[21] @ rig.joints - V[21]) / np.sqrt(2))
    assert d["energy"] == pytest.approx(energy(V, T, W).sum())
    assert d["spurious_extrema"] == spurious_extrema(T, W, bcs.b, tol=1e-6).sum() > 0
    assert d["seconds"] == 1.5 and d["shape_leak"] == 0.0 and "shape_leak" in d["notes"]
    assert d["smooth_at_handles"] is True        # bilinear weights are smooth at the corners
    with pytest.raises(InputError, match="shape"):
        weight_properties(V, T, W[:, :3], rig, bcs)


def test_weight_properties_say_why_a_figure_is_undefined():
    V, T = grid(10)
    rig = Rig(joints=[[0.2, 0.5], [0.8, 0.5]], bones=[[0, 1]])
    bcs = boundary_conditions(V, rig)
    p = weight_properties(V, T, np.ones((len(V), 1)), rig, bcs)
    assert np.isnan(p.linear_precision_error) and "bones" in p.notes["linear_precision_error"]
    assert np.isnan(p.handle_gradient_ratio) and p.smooth_at_handles is None
    assert "flat" in p.notes["handle_gradient_ratio"]


# ---------------------------------------------------------------------- several methods
@pytest.fixture(scope="module")
def square_mesh():
    rig = Rig(joints=[[0.25, 0.5], [0.75, 0.5], [0.5, 0.15], [0.5, 0.85]], bones=[[2, 3]])
    V, F = triangulate_outline(np.array([[0., 0], [1, 0], [1, 1], [0, 1]]), rig=rig, max_area=0.004)
    return MeshData(V, F), rig


def test_compare_methods_measures_each_method_on_one_domain(square_mesh):
    mesh, rig = square_mesh
    c = compare_methods(mesh, rig, ["biharmonic", "bbw"])
    assert isinstance(c, Comparison) and list(c.properties) == ["biharmonic", "bbw"] and not c.skipped
    for name in ("biharmonic", "bbw"):
        rw = compute_weights(mesh, rig, name)
        np.testing.assert_allclose(c.weights[name], rw.result.weights, atol=1e-7)
        direct = weight_properties(rw.domain.vertices, rw.domain.elements, c.weights[name], rw.rig,
                                   rw.conditions).as_dict()
        got = c.properties[name].as_dict()
        for key in TABLE_KEYS[:-1]:
            assert got[key] == pytest.approx(direct[key], rel=1e-12, nan_ok=True), key
        assert got["seconds"] > 0
    out = c.as_dict()
    assert list(out) == ["biharmonic", "bbw"] and set(TABLE_KEYS) <= set(out["bbw"])
    assert c.properties["biharmonic"].negative_entries > 0 == c.properties["bbw"].negative_entries


def _points_only(inp):
    raise AssertionError("a skipped method must not run")


def test_compare_methods_skips_methods_that_do_not_support_the_rig(square_mesh, monkeypatch):
    mesh, rig = square_mesh
    fake = registry.Method("points-only", _points_only, "test method", handles=("points",))
    monkeypatch.setitem(registry._REGISTRY, "points-only", fake)
    c = compare_methods(mesh, rig)
    # Every registered method that takes this rig (bones) is measured; the others are skipped, with why.
    assert list(c.properties) + list(c.skipped) == list(registry.method_names())
    assert {"bbw", "harmonic", "biharmonic"} <= set(c.properties)
    assert "bones" in c.skipped["points-only"]
    assert c.as_dict()["points-only"] == {"skipped": c.skipped["points-only"]}
    with pytest.raises(RigError, match="points-only"):
        compare_methods(mesh, rig, ["harmonic", "points-only"])
    # A method that refuses the shape when it runs is left out of "every method", and fails when named.
    def refuses(inp):
        raise InputError("this method needs a 3-D shape")

    monkeypatch.setitem(registry._REGISTRY, "points-only", registry.Method("points-only", refuses, "test method"))
    c = compare_methods(mesh, rig)
    assert "needs a 3-D shape" in c.skipped["points-only"] and "harmonic" in c.properties
    with pytest.raises(InputError, match="3-D"):
        compare_methods(mesh, rig, ["points-only"])
    with pytest.raises(InputError):
        compare_methods(mesh, rig, [])
    with pytest.raises(InputError):
        compare_methods(mesh, rig, ["harmonic", "harmonic"])


def test_compute_weights_reuses_a_prepared_domain(square_mesh):
    mesh, rig = square_mesh
    rw = compute_weights(mesh, rig, "harmonic")
    again = compute_weights(rw.domain, None, "biharmonic")
    assert again.domain is rw.domain
    np.testing.assert_array_equal(again.weights, compute_weights(mesh, rig, "biharmonic").weights)
    with pytest.raises(InputError, match="already carries"):
        compute_weights(rw.domain, rig, "harmonic")
    with pytest.raises(InputError, match="rig"):
        compute_weights(mesh, None, "harmonic")


def test_compare_methods_refuses_what_compute_weights_refuses_in_the_same_words(square_mesh, tmp_path):
    # One set of rig and domain checks (pipeline.given_rig) for both entry points.
    mesh, rig = square_mesh
    domain = compute_weights(mesh, rig, "harmonic").domain
    bare = dataclasses.replace(domain, rig=None)
    cases = [
        (mesh, None, {}),                       # no rig at all
        (domain, rig, {}),                      # a Domain with a rig, and a rig too
        (bare, None, {}),                       # a Domain without a rig, and none given
        (domain, None, {"max_area": 0.01}),     # meshing options with a Domain
        (domain, None, {"remesh": True, "domain": "surface"}),
    ]
    said = []
    for m, r, meshing in cases:
        with pytest.raises(InputError) as single:
            compute_weights(m, r, "harmonic", **meshing)
        with pytest.raises(InputError) as several:
            compare_methods(m, r, ["harmonic"], **meshing)
        assert str(several.value) == str(single.value), meshing
        said.append(str(single.value))
    assert said[3].startswith("max_area: meshing options do not apply to a Domain")
    assert said[4].startswith("remesh, domain: meshing options do not apply")
    # A rig file is read by both alike.
    bad = tmp_path / "bad.tgf"
    bad.write_text("1 0 0 0\n#\n1 2\n#\n")
    messages = []
    for call in (lambda: compute_weights(mesh, bad, "harmonic"), lambda: compare_methods(mesh, bad, ["harmonic"])):
        with pytest.raises(Exception) as err:
            call()
        messages.append((type(err.value), str(err.value)))
    assert messages[0] == messages[1]
