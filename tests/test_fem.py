"""Tests of bbweights.fem: exact tiny cases, invariants, libigl agreement, a closed-form solve."""
from __future__ import annotations

from itertools import permutations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from bbweights.errors import InputError, MeshError
from bbweights.fem import (
    DEGENERACY_RTOL,
    FEMOperators,
    cotangent_laplacian,
    k_harmonic_energy,
    mass_matrix,
)

from tests.conftest import DATA


def rel_err(A, B) -> float:
    """Largest entry of |A - B| over the largest entry of |B| (dense or sparse)."""
    A = sp.csc_matrix(A) if sp.issparse(A) else np.asarray(A)
    B = sp.csc_matrix(B) if sp.issparse(B) else np.asarray(B)
    D = A - B
    num = abs(D).max() if sp.issparse(D) else np.abs(D).max()
    den = abs(B).max() if sp.issparse(B) else np.abs(B).max()
    return float(num / den)


def cot(angle):
    return 1.0 / np.tan(angle)


def corner_angle(P, i, j, k):
    """Angle at P[i] of the triangle (P[i], P[j], P[k]), by arctan2 (independent of fem's formulas)."""
    u, w = P[j] - P[i], P[k] - P[i]
    return np.arctan2(np.linalg.norm(np.cross(np.append(u, 0)[:3], np.append(w, 0)[:3])), u @ w)


# --------------------------------------------------------------------------- fixtures


def strip_mesh(max_area=0.002):
    """The rectangle [0, 1] x [0, 0.2] meshed by Triangle (unstructured, quality)."""
    triangle = pytest.importorskip("triangle")
    P = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.2], [0.0, 0.2]])
    S = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    out = triangle.triangulate({"vertices": P, "segments": S}, f"pqa{max_area}")
    return out["vertices"], out["triangles"].astype(np.int64)


def cube_tets(m=3, jitter=0.15, seed=0):
    """[0, 1]^3 cut into m^3 cubes of 6 tets each (Kuhn), interior vertices jittered."""
    g = np.linspace(0.0, 1.0, m + 1)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange((m + 1) ** 3).reshape(m + 1, m + 1, m + 1)
    corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)])
    T = []
    for i in range(m):
        for j in range(m):
            for k in range(m):
                cube = {tuple(c): idx[i + c[0], j + c[1], k + c[2]] for c in corners}
                for perm in permutations(range(3)):  # path 000 -> 111 along the axes in this order
                    p = np.zeros(3, int)
                    tet = [cube[tuple(p)]]
                    for ax in perm:
                        p[ax] = 1
                        tet.append(cube[tuple(p)])
                    T.append(tet)
    T = np.array(T, dtype=np.int64)
    rng = np.random.default_rng(seed)
    interior = np.all((V > 0) & (V < 1), axis=1)
    V[interior] += jitter / m * rng.uniform(-1, 1, (interior.sum(), 3))
    return V, T


def small_meshes():
    Vs, Ts = strip_mesh(0.01)
    rng = np.random.default_rng(1)
    Vw = Vs * [1.0, 5.0] + 0.01 * rng.uniform(-1, 1, Vs.shape)  # a wider strip, perturbed: obtuse triangles
    return {
        "tri2d": (Vw, Ts),
        "tri2d-as-3d": (np.column_stack([Vw, np.full(len(Vw), 7.0)]), Ts),
        "tet": cube_tets(),
    }


SMALL = small_meshes()


def boundary_vertices(T):
    """Vertices on facets (edges of triangles, faces of tets) that belong to one element only."""
    s = T.shape[1]
    facets = np.concatenate([np.delete(T, m, axis=1) for m in range(s)])
    facets = np.sort(facets, axis=1)
    uniq, count = np.unique(facets, axis=0, return_counts=True)
    return np.unique(uniq[count == 1])


def measure(V, T):
    if T.shape[1] == 3:
        P = V[T][:, :, :2]
        u, w = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
        return np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]).sum() / 2
    E = V[T[:, 1:]] - V[T[:, :1]]
    return np.abs(np.linalg.det(E)).sum() / 6


# --------------------------------------------------------------------------- exact tiny cases


def test_right_triangle_exact():
    a, b = 2.0, 3.0  # legs; right angle at vertex 0
    V = np.array([[0.0, 0.0], [a, 0.0], [0.0, b]])
    T = np.array([[0, 1, 2]])
    L = cotangent_laplacian(V, T).toarray()
    # Opposite edge 12: the right angle (cot 0); edge 02: angle at 1, cot = a/b; edge 01: cot = b/a.
    expected = np.array([
        [0.0, b / a / 2, a / b / 2],
        [b / a / 2, 0.0, 0.0],
        [a / b / 2, 0.0, 0.0],
    ])
    expected -= np.diag(expected.sum(axis=1))
    np.testing.assert_allclose(L, expected, rtol=1e-14, atol=1e-15)
    area = a * b / 2
    np.testing.assert_allclose(mass_matrix(V, T, "voronoi").diagonal(), [area / 2, area / 4, area / 4], rtol=1e-14)
    np.testing.assert_allclose(mass_matrix(V, T, "default").diagonal(), [area / 2, area / 4, area / 4], rtol=1e-14)
    np.testing.assert_allclose(mass_matrix(V, T, "barycentric").diagonal(), np.full(3, area / 3), rtol=1e-14)


def test_acute_triangle_against_angles():
    V = np.array([[0.0, 0.0], [1.0, 0.1], [0.4, 0.9]])
    T = np.array([[0, 1, 2]])
    ang = [corner_angle(V, i, (i + 1) % 3, (i + 2) % 3) for i in range(3)]
    assert max(ang) < np.pi / 2
    L = cotangent_laplacian(V, T).toarray()
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        assert L[j, k] == pytest.approx(cot(ang[i]) / 2, rel=1e-13)
    # Meyer et al.: A_i = (|e_ij|^2 cot(angle_k) + |e_ik|^2 cot(angle_j)) / 8 for acute triangles.
    M = mass_matrix(V, T, "voronoi").diagonal()
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        want = (np.sum((V[j] - V[i]) ** 2) * cot(ang[k]) + np.sum((V[k] - V[i]) ** 2) * cot(ang[j])) / 8
        assert M[i] == pytest.approx(want, rel=1e-13)


def test_obtuse_triangle_mass():
    V = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.3]])  # obtuse at vertex 2
    T = np.array([[0, 1, 2]])
    area = 0.3
    np.testing.assert_allclose(mass_matrix(V, T, "voronoi").diagonal(), [area / 4, area / 4, area / 2], rtol=1e-14)
    L = cotangent_laplacian(V, T).toarray()
    assert L[0, 1] < 0  # the obtuse angle's cotangent is negative, opposite edge 01
    assert L[0, 1] == pytest.approx(cot(corner_angle(V, 2, 0, 1)) / 2, rel=1e-13)


def test_equilateral_triangle_exact():
    V = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.5, np.sqrt(3) / 2, 1.0]])
    T = np.array([[0, 2, 1]])  # clockwise: orientation must not matter
    L = cotangent_laplacian(V, T).toarray()
    off = 1 / (2 * np.sqrt(3))
    np.testing.assert_allclose(L, off * (np.ones((3, 3)) - 3 * np.eye(3)), rtol=1e-14)
    area = np.sqrt(3) / 4
    np.testing.assert_allclose(mass_matrix(V, T).diagonal(), np.full(3, area / 3), rtol=1e-14)


def test_right_corner_tet_exact():
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    T = np.array([[0, 1, 2, 3]])
    L = cotangent_laplacian(V, T).toarray()
    # Edge 0j is opposite edge kl (length sqrt 2) whose dihedral angle is
    # arccos(1/sqrt 3): (1/6) sqrt(2) cot = 1/6. Edge jk is opposite an edge
    # from the corner, where faces meet at a right angle: 0.
    expected = np.zeros((4, 4))
    expected[0, 1:] = expected[1:, 0] = 1 / 6
    expected -= np.diag(expected.sum(axis=1))
    np.testing.assert_allclose(L, expected, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(mass_matrix(V, T).diagonal(), np.full(4, 1 / 24), rtol=1e-14)
    np.testing.assert_allclose(mass_matrix(V, T, "barycentric").diagonal(), np.full(4, 1 / 24), rtol=1e-14)
    # The circumcenter (1/2, 1/2, 1/2) lies outside; moved to the centroid of
    # the far face, the corner's cell is 1/12 and the others' 1/36 each.
    np.testing.assert_allclose(mass_matrix(V, T, "voronoi").diagonal(), [1 / 12, 1 / 36, 1 / 36, 1 / 36], rtol=1e-13)


def test_regular_tet_exact():
    V = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]) * 0.7
    T = np.array([[0, 1, 2, 3]])
    l = 0.7 * 2 * np.sqrt(2)
    vol = l ** 3 / (6 * np.sqrt(2))
    off = l * cot(np.arccos(1 / 3)) / 6
    L = cotangent_laplacian(V, T).toarray()
    np.testing.assert_allclose(L, off * (np.ones((4, 4)) - 4 * np.eye(4)), rtol=1e-13)
    for kind in ("voronoi", "barycentric", "default"):
        np.testing.assert_allclose(mass_matrix(V, T, kind).diagonal(), np.full(4, vol / 4), rtol=1e-13)


def dihedral_oracle(V, T):
    """Tet Laplacian from the dihedral-angle formula, computed the slow way with arccos."""
    n = len(V)
    L = np.zeros((n, n))
    for tet in T:
        for a in range(4):
            for b in range(a + 1, 4):
                k, l = [tet[x] for x in range(4) if x not in (a, b)]
                i, j = tet[a], tet[b]
                e = V[l] - V[k]
                # normals of faces (k, l, i) and (k, l, j), projected orthogonal to e
                pi = V[i] - V[k] - (V[i] - V[k]) @ e / (e @ e) * e
                pj = V[j] - V[k] - (V[j] - V[k]) @ e / (e @ e) * e
                theta = np.arccos(pi @ pj / np.linalg.norm(pi) / np.linalg.norm(pj))
                w = np.linalg.norm(e) * cot(theta) / 6
                L[i, j] += w
                L[j, i] += w
    return L - np.diag(L.sum(axis=1))


def test_tets_against_dihedral_angles():
    rng = np.random.default_rng(3)
    V = rng.normal(size=(5, 3))
    T = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    np.testing.assert_allclose(cotangent_laplacian(V, T).toarray(), dihedral_oracle(V, T), rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- invariants


@pytest.mark.parametrize("name", sorted(SMALL))
def test_laplacian_invariants(name):
    V, T = SMALL[name]
    L = cotangent_laplacian(V, T)
    assert isinstance(L, sp.csc_matrix) and L.shape == (len(V), len(V))
    scale = abs(L).max()
    assert np.abs(L @ np.ones(len(V))).max() <= 1e-13 * scale
    assert abs(L - L.T).max() == 0
    eig = np.linalg.eigvalsh(L.toarray())
    assert eig.max() <= 1e-12 * scale
    assert np.sum(eig > -1e-10 * scale) == 1  # connected: only the constants in the kernel
    # P1 elements reproduce linear functions: L x vanishes at interior vertices.
    boundary = np.zeros(len(V), bool)
    boundary[boundary_vertices(T)] = True
    assert np.abs((L @ V)[~boundary]).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", sorted(SMALL))
@pytest.mark.parametrize("kind", ["default", "voronoi", "barycentric"])
def test_mass_invariants(name, kind):
    V, T = SMALL[name]
    M = mass_matrix(V, T, kind)
    assert isinstance(M, sp.csc_matrix) and M.shape == (len(V), len(V))
    assert abs(M - sp.diags(M.diagonal())).max() == 0
    assert M.diagonal().sum() == pytest.approx(measure(V, T), rel=1e-12)
    assert M.diagonal().min() > 0


@pytest.mark.parametrize("name", sorted(SMALL))
@pytest.mark.parametrize("k", [1, 2, 3])
def test_energy_invariants(name, k):
    V, T = SMALL[name]
    Q = k_harmonic_energy(V, T, k)
    assert isinstance(Q, sp.csc_matrix)
    assert abs(Q - Q.T).max() == 0
    scale = abs(Q).max()
    assert np.abs(Q @ np.ones(len(V))).max() <= 1e-11 * scale
    eig = np.linalg.eigvalsh(Q.toarray())
    assert eig.min() >= -1e-11 * scale
    # Against the dense formula (-L M^-1)^(k-1) (-L).
    L = cotangent_laplacian(V, T).toarray()
    Mi = np.diag(1 / mass_matrix(V, T).diagonal())
    want = -L
    for _ in range(k - 1):
        want = want @ Mi @ -L
    assert rel_err(Q, want) < 1e-12


def test_planar_mesh_with_z_column_matches_2d():
    V2, T = SMALL["tri2d"]
    V3, _ = SMALL["tri2d-as-3d"]
    assert rel_err(cotangent_laplacian(V3, T), cotangent_laplacian(V2, T)) < 1e-14
    for kind in ("voronoi", "barycentric"):
        assert rel_err(mass_matrix(V3, T, kind), mass_matrix(V2, T, kind)) < 1e-14


@pytest.mark.parametrize("name", ["tri2d", "tet"])
def test_orientation_and_rigid_motion_do_not_matter(name):
    V, T = SMALL[name]
    flipped = T.copy()
    flipped[::2, [0, 1]] = flipped[::2, [1, 0]]  # invert every other element
    rng = np.random.default_rng(5)
    R = np.linalg.qr(rng.normal(size=(V.shape[1],) * 2))[0]
    moved = V @ R.T + 3.0
    L = cotangent_laplacian(V, T)
    for V_, T_ in ((V, flipped), (moved, T)):
        assert rel_err(cotangent_laplacian(V_, T_), L) < 1e-12
        for kind in ("voronoi", "barycentric"):
            assert rel_err(mass_matrix(V_, T_, kind), mass_matrix(V, T, kind)) < 1e-12


def test_scaling():
    V, T = SMALL["tet"]
    s = 3.0  # L scales like length^(d-2), M like length^d
    assert rel_err(cotangent_laplacian(s * V, T), s * cotangent_laplacian(V, T)) < 1e-13
    assert rel_err(mass_matrix(s * V, T, "voronoi"), s ** 3 * mass_matrix(V, T, "voronoi")) < 1e-13


def test_unreferenced_vertex_is_decoupled():
    V, T = SMALL["tri2d"]
    V = np.vstack([V, [[10.0, 10.0]]])
    for k in (1, 2, 3):
        Q = k_harmonic_energy(V, T, k)
        assert np.isfinite(Q.data).all()
        assert abs(Q[-1]).sum() == 0 and abs(Q[:, -1]).sum() == 0
    assert mass_matrix(V, T).diagonal()[-1] == 0


def test_precomputed_operators_and_dataclass():
    V, T = SMALL["tet"]
    L = cotangent_laplacian(V, T)
    M = mass_matrix(V, T, "voronoi")
    ops = FEMOperators.from_mesh(V, T, mass="voronoi")
    assert ops.n == len(V)
    assert abs(ops.L - L).max() == 0 and abs(ops.M - M).max() == 0
    Q = k_harmonic_energy(None, None, 2, L=L, M=M)
    assert abs(ops.energy(2) - Q).max() == 0
    assert abs(k_harmonic_energy(V, T, 2, M=M) - Q).max() == 0
    assert abs(k_harmonic_energy(V, T, 2) - Q).max() > 0  # default mass for tets is barycentric
    assert abs(k_harmonic_energy(None, None, 1, L=L) + L).max() == 0
    with pytest.raises(AttributeError):
        ops.L = L  # frozen


# --------------------------------------------------------------------------- closed-form solve


def test_harmonic_on_strip_is_linear():
    V, T = strip_mesh()
    L = cotangent_laplacian(V, T)
    b = np.flatnonzero((V[:, 0] < 1e-12) | (V[:, 0] > 1 - 1e-12))
    bc = V[b, 0]
    free = np.setdiff1d(np.arange(len(V)), b)
    assert len(free) > 10 and np.sum(V[b, 0] < 0.5) >= 2
    A = -L[free][:, free]
    rhs = L[free][:, b] @ bc
    u = np.empty(len(V))
    u[b] = bc
    u[free] = spla.spsolve(A.tocsc(), rhs)
    np.testing.assert_allclose(u, V[:, 0], atol=1e-9)


# --------------------------------------------------------------------------- validation


def test_degenerate_triangle_is_named():
    V = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0]])
    T = np.array([[0, 1, 2], [0, 1, 3]])  # element 1 is collinear
    for f in (cotangent_laplacian, mass_matrix, lambda V, T: k_harmonic_energy(V, T, 2)):
        with pytest.raises(MeshError, match=r"element 1 \[0, 1, 3\]"):
            f(V, T)


def test_repeated_vertex_in_element():
    V = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(MeshError, match="degenerate"):
        cotangent_laplacian(V, [[0, 1, 1]])


def test_degenerate_tet_is_named():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]])
    T = np.array([[0, 1, 2, 3], [0, 1, 2, 4]])  # element 1 is flat
    with pytest.raises(MeshError, match="element 1 .*volume"):
        cotangent_laplacian(V, T)
    with pytest.raises(MeshError, match="element 1"):
        mass_matrix(V, T, "voronoi")


def test_degeneracy_is_relative_to_size():
    # A sliver whose height is a tiny fraction of the mesh size, at two scales.
    for s in (1e-6, 1e6):
        V = s * np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.1 * DEGENERACY_RTOL]])
        with pytest.raises(MeshError):
            cotangent_laplacian(V, [[0, 1, 2]])
        V[2, 1] = s * 1e-6
        assert np.isfinite(cotangent_laplacian(V, [[0, 1, 2]]).data).all()


@pytest.mark.parametrize("V, T, match", [
    (np.zeros((3, 4)), [[0, 1, 2]], "V must be"),
    (np.zeros(6), [[0, 1, 2]], "V must be"),
    ([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]], [[0, 1, 2]], "vertex 1"),
    ([[0.0, 0.0], [1.0, np.inf], [0.0, 1.0]], [[0, 1, 2]], "finite"),
    ([["a", "b"]] * 3, [[0, 1, 2]], "real numbers"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[0, 1, 3]], r"element 0 is \[0, 1, 3\]"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[0, -1, 2]], "element 0"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[0, 1]], "T must be"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], np.zeros((0, 3), int), "at least one element"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[0, 1, 2.5]], "integer"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [[0, 1, 2, 3]], "3 columns"),
])
def test_bad_mesh_input(V, T, match):
    for f in (cotangent_laplacian, mass_matrix, k_harmonic_energy):
        with pytest.raises(MeshError, match=match):
            f(V, T)


def test_inputs_not_mutated():
    for V, T in SMALL.values():
        V0, T0 = V.copy(), T.copy()
        cotangent_laplacian(V, T)
        mass_matrix(V, T, "voronoi")
        k_harmonic_energy(V, T, 3)
        assert np.array_equal(V, V0) and np.array_equal(T, T0)


def test_integral_float_indices_accepted():
    V = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert abs(cotangent_laplacian(V, np.array([[0.0, 1.0, 2.0]])) - cotangent_laplacian(V, [[0, 1, 2]])).max() == 0


def test_bad_mass_kind():
    V, T = SMALL["tri2d"]
    for kind in ("full", "Voronoi", None):
        with pytest.raises(InputError, match="kind must be one of"):
            mass_matrix(V, T, kind)


@pytest.mark.parametrize("order", [0, 4, -1, 2.0, True, "2"])
def test_bad_order(order):
    V, T = SMALL["tri2d"]
    with pytest.raises(InputError, match="order must be 1, 2 or 3"):
        k_harmonic_energy(V, T, order)


def test_bad_precomputed_operators():
    V, T = SMALL["tri2d"]
    n = len(V)
    L = cotangent_laplacian(V, T)
    M = mass_matrix(V, T)
    with pytest.raises(InputError, match=r"L must be a \(%d, %d\)" % (n, n)):
        k_harmonic_energy(V, T, 2, L=L[:-1, :-1])
    with pytest.raises(InputError, match="M must be a"):
        k_harmonic_energy(None, None, 2, L=L, M=M[:-1, :-1])
    with pytest.raises(InputError, match="diagonal"):
        k_harmonic_energy(None, None, 2, L=L, M=M + 1e-3 * abs(L))
    zero = M.tolil()
    zero[5, 5] = 0.0
    with pytest.raises(InputError, match="vertex 5"):
        k_harmonic_energy(None, None, 2, L=L, M=zero.tocsc())
    bad = L.copy()
    bad.data[0] = np.nan
    with pytest.raises(InputError, match="finite"):
        k_harmonic_energy(None, None, 1, L=bad)
    with pytest.raises(MeshError, match="None"):
        k_harmonic_energy(None, None, 2, L=L)  # M is needed and cannot be built


# --------------------------------------------------------------------------- libigl agreement


@pytest.fixture(scope="module")
def igl():
    return pytest.importorskip("igl", reason="libigl (the test oracle) is not installed")


_MESHES = {}


def load(igl, name):
    path = DATA / name
    if not path.exists():
        pytest.skip(f"shared test data {path} is absent")
    if name not in _MESHES:
        if name.endswith(".obj"):
            V, F = igl.read_triangle_mesh(str(path))
        else:
            V, F, _ = igl.readMESH(str(path))
        _MESHES[name] = (np.asarray(V, float), np.asarray(F, np.int64))
    return _MESHES[name]


SHARED = ["woody.obj", "woody-cage.obj", "hand.mesh", "bunny.mesh"]


@pytest.mark.parametrize("name", SHARED)
def test_laplacian_matches_igl(igl, name):
    V, T = load(igl, name)
    assert rel_err(cotangent_laplacian(V, T), igl.cotmatrix(V, T)) < 1e-9


@pytest.mark.parametrize("name", SHARED)
@pytest.mark.parametrize("kind", ["voronoi", "barycentric", "default"])
def test_mass_matches_igl(igl, name, kind):
    V, T = load(igl, name)
    igl_kind = {"voronoi": igl.MASSMATRIX_TYPE_VORONOI, "barycentric": igl.MASSMATRIX_TYPE_BARYCENTRIC,
                "default": igl.MASSMATRIX_TYPE_DEFAULT}[kind]
    ours = mass_matrix(V, T, kind).diagonal()
    theirs = igl.massmatrix(V, T, igl_kind).diagonal()
    # Entrywise relative: every vertex's mass, not just the big ones.
    assert np.max(np.abs(ours - theirs) / np.abs(theirs)) < 1e-9


def test_tet_voronoi_is_igl_voronoi_mass(igl):
    V, T = load(igl, "hand.mesh")
    theirs = igl.voronoi_mass(V, T)
    assert np.max(np.abs(mass_matrix(V, T, "voronoi").diagonal() - theirs) / np.abs(theirs)) < 1e-9


# k = 3 on the 2-D meshes only, to keep the run fast (its assembly is the same code as k = 2).
@pytest.mark.parametrize("name, k", [(name, k) for name in SHARED for k in (1, 2)]
                         + [("woody.obj", 3), ("woody-cage.obj", 3)])
def test_energy_matches_igl(igl, name, k):
    V, T = load(igl, name)
    L = igl.cotmatrix(V, T)
    M = igl.massmatrix(V, T, igl.MASSMATRIX_TYPE_DEFAULT)
    assert rel_err(k_harmonic_energy(V, T, k), igl.harmonic_integrated_from_laplacian_and_mass(L, M, k)) < 1e-9


def test_biharmonic_solve_matches_igl_harmonic(igl):
    V, T = load(igl, "woody.obj")
    b = np.array([0, 500, 1000, 1500, 2000, 2500], dtype=np.int64)
    bc = np.eye(len(b))
    W_igl = igl.harmonic(V, T, b, bc, 2)
    Q = k_harmonic_energy(V, T, 2)
    free = np.setdiff1d(np.arange(len(V)), b)
    W = np.zeros((len(V), len(b)))
    W[b] = bc
    W[free] = spla.splu(Q[free][:, free].tocsc()).solve(-(Q[free][:, b] @ bc))
    assert np.abs(W - W_igl).max() < 1e-8
