"""Linear finite-element operators: cotangent Laplacian, lumped mass, k-harmonic energy.

Shapes follow the package glossary: ``V (n, d)`` vertex positions (d = 2, or
3 for tetrahedra and for triangle meshes given with a z column, planar or
not) and ``T (t, 3)`` triangles or ``T (t, 4)`` tetrahedra.

Sign conventions are libigl's: the cotangent Laplacian ``L`` is symmetric,
negative semi-definite, with rows summing to zero (``L = -K`` where ``K`` is
the P1 stiffness matrix); the k-harmonic energy ``Q`` is positive
semi-definite: ``x.T @ Q @ x`` is the discrete energy that harmonic
(order 1, Dirichlet ``int |grad x|^2``), biharmonic (order 2,
``int (Delta x)^2``) and triharmonic (order 3, ``int |grad Delta x|^2``)
weights minimise.

Every operator treats an element and its mirror image alike (unsigned areas
and volumes), so inverted elements are no error here; elements whose area or
volume is zero relative to the mesh size are (:class:`MeshError`), because
their cotangents are infinite.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import permutations

import numpy as np
import scipy.sparse as sp

from .errors import InputError, MeshError
from .geometry import bounding_box_diagonal

__all__ = [
    "DEGENERACY_RTOL",
    "FEMOperators",
    "cotangent_laplacian",
    "k_harmonic_energy",
    "mass_matrix",
]

#: An element is degenerate when its area (volume) is at most this times
#: ``bounding_box_diagonal(V) ** 2`` (``** 3``): such a size is at the level of
#: the coordinates' round-off, and its cotangents are meaningless or infinite.
DEGENERACY_RTOL = 1e-12

_MASS_KINDS = ("default", "voronoi", "barycentric")


# --------------------------------------------------------------------------- validation


def _validate_mesh(V, T) -> tuple[np.ndarray, np.ndarray]:
    """Return ``V`` as (n, d) float and ``T`` as (t, s) int64, or raise MeshError."""
    if V is None or T is None:
        raise MeshError("V and T are needed to build the FEM operators, got None")
    V = np.asarray(V)
    if V.ndim != 2 or V.shape[1] not in (2, 3) or V.shape[0] == 0:
        raise MeshError(f"V must be an (n, 2) or (n, 3) float array with n >= 1, got shape {V.shape}")
    if not (np.issubdtype(V.dtype, np.floating) or np.issubdtype(V.dtype, np.integer)):
        raise MeshError(f"V must hold real numbers, got dtype {V.dtype}")
    V = V.astype(float, copy=False)
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise MeshError(f"V must be finite; {len(rows)} vertices hold NaN or inf, the first is vertex {rows[0]}")
    T = np.asarray(T)
    if T.ndim != 2 or T.shape[1] not in (3, 4):
        raise MeshError(f"T must be a (t, 3) triangle or (t, 4) tetrahedron index array, got shape {T.shape}")
    if T.shape[0] == 0:
        raise MeshError("T must hold at least one element, got none")
    if not np.issubdtype(T.dtype, np.integer):
        if not np.issubdtype(T.dtype, np.floating) or not np.all(np.isfinite(T)) or np.any(T != np.round(T)):
            raise MeshError(f"T must hold integer vertex indices, got dtype {T.dtype} with non-integer values")
    T = T.astype(np.int64, copy=False)
    lo, hi = T.min(), T.max()
    if lo < 0 or hi >= len(V):
        where = np.flatnonzero(((T < 0) | (T >= len(V))).any(axis=1))[0]
        raise MeshError(
            f"T indexes vertices 0..{len(V) - 1} (V has {len(V)} rows), "
            f"but element {where} is {T[where].tolist()}"
        )
    if T.shape[1] == 4 and V.shape[1] != 3:
        raise MeshError(f"tetrahedra (T with 4 columns) need V with 3 columns, got V of shape {V.shape}")
    return V, T


def _check_nondegenerate(measure: np.ndarray, V: np.ndarray, T: np.ndarray) -> None:
    """Raise MeshError naming the elements whose unsigned area/volume is zero relative to the mesh."""
    d = T.shape[1] - 1
    tol = DEGENERACY_RTOL * bounding_box_diagonal(V) ** d
    bad = np.flatnonzero(~(measure > tol))  # also catches NaN
    if len(bad):
        what = "area" if d == 2 else "volume"
        e = bad[0]
        raise MeshError(
            f"T has {len(bad)} degenerate element(s) of zero {what}: element {e} {T[e].tolist()} has "
            f"{what} {measure[e]:.3g}, expected more than {tol:.3g} "
            f"({DEGENERACY_RTOL:g} x bounding-box diagonal^{d})"
        )


def _triangle_double_areas(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(t,) unsigned doubled areas of triangles in 2-D or 3-D."""
    u = V[T[:, 1]] - V[T[:, 0]]
    w = V[T[:, 2]] - V[T[:, 0]]
    if V.shape[1] == 2:
        return np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
    return np.linalg.norm(np.cross(u, w), axis=1)


def _tet_cofactors(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cofactor vectors ``c (t, 4, 3)`` and determinants ``det (t,)`` of the tets.

    ``c[:, m] / det`` is the gradient of the m-th barycentric coordinate (the
    rows of the inverse of the edge matrix), and ``det / 6`` the signed volume.
    """
    E = V[T[:, 1:]] - V[T[:, :1]]  # (t, 3, 3): rows are the edges from vertex 0
    c = np.empty((len(T), 4, 3))
    c[:, 1] = np.cross(E[:, 1], E[:, 2])
    c[:, 2] = np.cross(E[:, 2], E[:, 0])
    c[:, 3] = np.cross(E[:, 0], E[:, 1])
    c[:, 0] = -(c[:, 1] + c[:, 2] + c[:, 3])
    det = np.einsum("ij,ij->i", E[:, 0], c[:, 1])
    return c, det


def _symmetric_from_pairs(n: int, I: np.ndarray, J: np.ndarray, W: np.ndarray) -> sp.csc_matrix:
    """Symmetric (n, n) matrix with off-diagonal sums of ``W`` at (I, J), diagonal minus row sums."""
    A = sp.coo_matrix((W, (I, J)), shape=(n, n)).tocsc()
    # Adding the transpose (rather than assembling both triangles) makes the
    # result exactly symmetric whatever order scipy sums duplicates in.
    A = (A + A.T).tocsc()
    A = A - sp.diags(np.asarray(A.sum(axis=1)).ravel(), format="csc")
    A.sort_indices()
    return sp.csc_matrix(A)


# --------------------------------------------------------------------------- operators


def cotangent_laplacian(V: np.ndarray, T: np.ndarray) -> sp.csc_matrix:
    """Cotangent Laplacian ``L (n, n)`` of a triangle or tetrahedron mesh, libigl's sign.

    For triangles ``L[i, j] = (cot a_ij + cot b_ij) / 2`` summed over the
    (one or two) triangles sharing edge ij, with ``a_ij, b_ij`` the angles
    opposite it. For tetrahedra ``L[i, j] = (1/6) sum l_kl cot(theta_kl)``
    over the tets containing edge ij, where kl is the opposite edge of length
    ``l_kl`` and ``theta_kl`` the dihedral angle at it. The diagonal makes the
    rows sum to zero. ``L`` equals minus the P1 finite-element stiffness
    matrix: symmetric and negative semi-definite, with constant functions in
    its kernel (its nullity is the number of connected pieces).

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertex positions. Triangles may come with a z column (planar with
        constant z, or a surface); tetrahedra need 3 columns.
    T : (t, 3) or (t, 4) int
        Triangles or tetrahedra, 0-based indices into ``V``; either orientation.

    Returns
    -------
    L : (n, n) scipy.sparse.csc_matrix
        Nonzeros on the mesh edges and the diagonal; a vertex in no element
        gets an empty row and column.

    Raises
    ------
    MeshError
        Bad shapes or indices, non-finite ``V``, or an element whose area
        (volume) is at most ``DEGENERACY_RTOL`` times the bounding-box diagonal
        squared (cubed); the message names the first one.

    See Also
    --------
    mass_matrix, k_harmonic_energy

    Examples
    --------
    A right isosceles triangle: the right angle's cotangent is 0, the others 1.

    >>> L = cotangent_laplacian([[0., 0.], [1., 0.], [0., 1.]], [[0, 1, 2]])
    >>> L.toarray()
    array([[-1. ,  0.5,  0.5],
           [ 0.5, -0.5,  0. ],
           [ 0.5,  0. , -0.5]])
    """
    V, T = _validate_mesh(V, T)
    n = len(V)
    if T.shape[1] == 3:
        dblA = _triangle_double_areas(V, T)
        _check_nondegenerate(0.5 * dblA, V, T)
        I, J, W = [], [], []
        for i in range(3):  # the three corners, each weighting its opposite edge
            j, k = (i + 1) % 3, (i + 2) % 3
            u = V[T[:, j]] - V[T[:, i]]
            w = V[T[:, k]] - V[T[:, i]]
            # cot = (u . w) / |u x w| and |u x w| is the doubled area.
            I.append(T[:, j])
            J.append(T[:, k])
            W.append(0.5 * np.einsum("ij,ij->i", u, w) / dblA)
    else:
        c, det = _tet_cofactors(V, T)
        _check_nondegenerate(np.abs(det) / 6.0, V, T)
        # -vol * grad(phi_a) . grad(phi_b) = -(c_a . c_b) / (6 |det|), which is
        # the (1/6) l cot(theta) formula written without angles.
        I, J, W = [], [], []
        for a in range(4):
            for b in range(a + 1, 4):
                I.append(T[:, a])
                J.append(T[:, b])
                W.append(-np.einsum("ij,ij->i", c[:, a], c[:, b]) / (6.0 * np.abs(det)))
    return _symmetric_from_pairs(n, np.concatenate(I), np.concatenate(J), np.concatenate(W))


def _triangle_voronoi_mass(V: np.ndarray, T: np.ndarray, dblA: np.ndarray) -> np.ndarray:
    """(t, 3) mixed Voronoi areas of each triangle's corners (Meyer et al. 2003)."""
    # l2[:, i] is the squared length of the edge opposite corner i.
    l2 = np.stack([np.sum((V[T[:, (i + 2) % 3]] - V[T[:, (i + 1) % 3]]) ** 2, axis=1) for i in range(3)], axis=1)
    # 2 l_j l_k cos(angle_i): its sign says whether corner i is obtuse.
    cosine = l2[:, [1, 2, 0]] + l2[:, [2, 0, 1]] - l2
    # Barycentric coordinates of the circumcenter are proportional to
    # l_i^2 (l_j^2 + l_k^2 - l_i^2); part[:, i] is the area of the triangle it
    # spans with the edge opposite corner i.
    bary = l2 * cosine
    part = 0.5 * dblA[:, None] * bary / bary.sum(axis=1, keepdims=True)
    # Each corner's Voronoi region is half of the two parts touching it.
    area = 0.5 * (part[:, [1, 2, 0]] + part[:, [2, 0, 1]])
    obtuse = cosine < 0
    any_obtuse = obtuse.any(axis=1)
    # Obtuse triangles: half the area to the obtuse corner, a quarter to the others.
    area[any_obtuse] = np.where(obtuse[any_obtuse], 0.25, 0.125) * dblA[any_obtuse, None]
    return area


def _snapped_circumcenters(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Face circumcenters ``CF (t, 4, 3)`` (face m opposite vertex m) and tet circumcenters ``CT (t, 3)``.

    As in libigl's hybrid Voronoi mass: a face circumcenter outside its face
    (obtuse face) moves to the midpoint of the edge opposite the obtuse
    corner; a tet circumcenter outside its tet moves to the (moved)
    circumcenter of the face opposite the vertex whose barycentric
    coordinate is most negative.
    """
    P = V[T]  # (t, 4, 3)
    CF = np.empty_like(P)
    for m in range(4):
        face = [(m + 1) % 4, (m + 2) % 4, (m + 3) % 4]
        Q = P[:, face]  # (t, 3, 3)
        l2 = np.stack([np.sum((Q[:, (i + 2) % 3] - Q[:, (i + 1) % 3]) ** 2, axis=1) for i in range(3)], axis=1)
        bary = l2 * (l2[:, [1, 2, 0]] + l2[:, [2, 0, 1]] - l2)
        center = np.einsum("ti,tij->tj", bary, Q) / bary.sum(axis=1, keepdims=True)
        worst = np.argmin(bary, axis=1)
        out = bary[np.arange(len(T)), worst] < 0
        rows = np.flatnonzero(out)
        w = worst[out]
        center[out] = 0.5 * (Q[rows, (w + 1) % 3] + Q[rows, (w + 2) % 3])
        CF[:, m] = center
    c, det = _tet_cofactors(V, T)
    E = P[:, 1:] - P[:, :1]
    sq = np.sum(E * E, axis=2)  # (t, 3)
    CT = P[:, 0] + np.einsum("ti,tij->tj", sq, c[:, 1:]) / (2.0 * det[:, None])
    lam = np.einsum("tmj,tj->tm", c, CT - P[:, 0]) / det[:, None]
    lam[:, 0] += 1.0  # lambda_0 = 1 - sum of the others, and c_0 = -(c_1 + c_2 + c_3)
    worst = np.argmin(lam, axis=1)
    out = lam[np.arange(len(T)), worst] < 0
    CT[out] = CF[np.flatnonzero(out), worst[out]]
    return CF, CT


def _tet_voronoi_mass(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(t, 4) hybrid Voronoi volumes of each tet's vertices, libigl's ``voronoi_mass``.

    The cell of vertex i is cut into six tets (v_i, midpoint of edge ij,
    circumcenter of face ijk, tet circumcenter), one per ordered pair (j, k);
    their signed volumes, oriented by the parity of (i, j, k, l), add up to
    the cell's and over the four vertices to the tet's volume.
    """
    P = V[T]
    CF, CT = _snapped_circumcenters(V, T)
    _, det = _tet_cofactors(V, T)
    vol = np.zeros((len(T), 4))
    for perm in permutations(range(4)):
        i, j, k, l = perm
        parity = 1.0 if sum(a > b for x, a in enumerate(perm) for b in perm[x + 1:]) % 2 == 0 else -1.0
        A = 0.5 * (P[:, j] - P[:, i])
        B = CF[:, l] - P[:, i]  # face ijk is the one opposite l
        C = CT - P[:, i]
        vol[:, i] += parity * np.einsum("ij,ij->i", A, np.cross(B, C)) / 6.0
    # Mirror-image tets get the same (positive) masses.
    return vol * np.sign(det)[:, None]


def mass_matrix(V: np.ndarray, T: np.ndarray, kind: str = "default") -> sp.csc_matrix:
    """Lumped (diagonal) mass matrix ``M (n, n)`` of a triangle or tetrahedron mesh.

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertex positions (see :func:`cotangent_laplacian`).
    T : (t, 3) or (t, 4) int
        Triangles or tetrahedra, 0-based indices into ``V``.
    kind : {"default", "voronoi", "barycentric"}
        ``"barycentric"``: a third of each triangle's area (a quarter of each
        tet's volume) to each of its vertices. ``"voronoi"``: for triangles the
        mixed Voronoi area of Meyer et al. 2003 (Voronoi regions of the
        circumcenter; an obtuse triangle gives half its area to the obtuse
        corner and a quarter to each other corner), as libigl's
        ``MASSMATRIX_TYPE_VORONOI``; for tets libigl's hybrid Voronoi volume
        (``igl.voronoi_mass``, which ``igl.massmatrix`` uses for tets with
        ``MASSMATRIX_TYPE_VORONOI``): each vertex's cell is bounded by edge
        midpoints, face circumcenters and the tet circumcenter; a face
        circumcenter outside its face moves to the midpoint of the edge
        opposite the obtuse corner, a tet circumcenter outside its tet to the
        (moved) circumcenter of the face opposite the vertex with the most
        negative barycentric coordinate. On badly shaped tets a vertex's
        share can be tiny or even negative (so can its total, in principle). ``"default"``:
        voronoi for triangles, barycentric for tets (libigl's defaults).

    Returns
    -------
    M : (n, n) scipy.sparse.csc_matrix
        Diagonal; its entries sum to the total area (volume). A vertex in no
        element gets 0.

    Raises
    ------
    InputError
        ``kind`` is not one of the three names.
    MeshError
        As :func:`cotangent_laplacian`.

    See Also
    --------
    cotangent_laplacian, k_harmonic_energy

    Examples
    --------
    >>> V, T = [[0., 0.], [1., 0.], [0., 1.]], [[0, 1, 2]]
    >>> mass_matrix(V, T).diagonal()  # right triangle: the right-angle corner gets half
    array([0.25 , 0.125, 0.125])
    >>> mass_matrix(V, T, kind="barycentric").diagonal().round(4)
    array([0.1667, 0.1667, 0.1667])
    """
    if not isinstance(kind, str) or kind not in _MASS_KINDS:
        raise InputError(f"kind must be one of {', '.join(map(repr, _MASS_KINDS))}, got {kind!r}")
    V, T = _validate_mesh(V, T)
    n = len(V)
    if T.shape[1] == 3:
        dblA = _triangle_double_areas(V, T)
        _check_nondegenerate(0.5 * dblA, V, T)
        if kind == "barycentric":
            per = np.repeat(dblA[:, None] / 6.0, 3, axis=1)
        else:
            per = _triangle_voronoi_mass(V, T, dblA)
    else:
        _, det = _tet_cofactors(V, T)
        _check_nondegenerate(np.abs(det) / 6.0, V, T)
        if kind == "voronoi":
            per = _tet_voronoi_mass(V, T)
        else:
            per = np.repeat(np.abs(det)[:, None] / 24.0, 4, axis=1)
    diag = np.bincount(T.ravel(), weights=per.ravel(), minlength=n)
    return sp.csc_matrix(sp.diags(diag, format="csc"))


def _as_square(A, name: str, n: int | None) -> sp.csc_matrix:
    if not (sp.issparse(A) or isinstance(A, np.ndarray)):
        A = np.asarray(A)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or (n is not None and A.shape[0] != n):
        want = f"({n}, {n})" if n is not None else "square"
        raise InputError(f"{name} must be a {want} matrix, got shape {A.shape}")
    A = sp.csc_matrix(A, dtype=float)
    if not np.isfinite(A.data).all():
        raise InputError(f"{name} must be finite, but it holds NaN or inf")
    return A


def k_harmonic_energy(V: np.ndarray | None, T: np.ndarray | None, order: int = 2,
                      L: sp.spmatrix | None = None, M: sp.spmatrix | None = None) -> sp.csc_matrix:
    """Quadratic form ``Q (n, n)`` of the discrete k-harmonic energy ``x.T @ Q @ x`` of order ``order``.

    ``Q_1 = -L`` (Dirichlet energy), ``Q_2 = L M^-1 L`` (biharmonic, Laplacian
    energy) and ``Q_3 = -L M^-1 L M^-1 L``; in general
    ``Q_order = (-L M^-1)^(order-1) (-L)``, the operator libigl's ``harmonic`` and
    ``bbw`` minimise (``igl.harmonic_integrated_from_laplacian_and_mass``).
    The result is symmetrised exactly, ``(Q + Q.T) / 2``.

    Parameters
    ----------
    V : (n, d) float or None
        Vertex positions; may be None when ``L`` (and for order > 1 ``M``) are given.
    T : (t, 3) or (t, 4) int or None
        Elements; may be None under the same condition.
    order : {1, 2, 3}
        Order of the energy (1 harmonic, 2 biharmonic, 3 triharmonic).
    L : (n, n) sparse or None
        Precomputed cotangent Laplacian; None means ``cotangent_laplacian(V, T)``.
    M : (n, n) sparse diagonal or None
        Precomputed lumped mass matrix (only its diagonal is used; unused for
        order 1); None means ``mass_matrix(V, T, "default")``.

    Returns
    -------
    Q : (n, n) scipy.sparse.csc_matrix
        Symmetric positive semi-definite, ``Q @ ones == 0``. Vertices in no
        element (zero mass, empty row of ``L``) get empty rows and columns.

    Raises
    ------
    InputError
        ``order`` not 1, 2 or 3; ``L`` or ``M`` of the wrong shape, non-finite,
        ``M`` not diagonal or with a non-positive mass at a vertex that ``L``
        couples to others.
    MeshError
        ``V`` or ``T`` is needed and missing or invalid (see
        :func:`cotangent_laplacian`).

    See Also
    --------
    cotangent_laplacian, mass_matrix, FEMOperators

    Examples
    --------
    >>> V = [[0., 0.], [1., 0.], [1., 1.], [0., 1.]]
    >>> T = [[0, 1, 2], [0, 2, 3]]
    >>> Q = k_harmonic_energy(V, T, order=2)
    >>> bool(abs(Q @ [1., 1., 1., 1.]).max() < 1e-12), bool((abs(Q - Q.T)).max() == 0)
    (True, True)
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order not in (1, 2, 3):
        raise InputError(f"order must be 1, 2 or 3 (harmonic, biharmonic, triharmonic), got {order!r}")
    n = None
    if L is None or (order > 1 and M is None):
        V, T = _validate_mesh(V, T)
        n = len(V)
    if L is None:
        L = cotangent_laplacian(V, T)
    else:
        L = _as_square(L, "L", n)
        n = L.shape[0]
    negL = -L
    if order == 1:
        return sp.csc_matrix(negL)
    if M is None:
        M = mass_matrix(V, T, "default")
    else:
        M = _as_square(M, "M", n)
        offdiag = M - sp.diags(M.diagonal())
        if offdiag.count_nonzero():
            raise InputError("M must be a diagonal (lumped) mass matrix, but it has off-diagonal nonzeros")
    mass = M.diagonal()
    # Vertices in no element have zero mass and an empty row of L: they are
    # decoupled, so their (infinite) inverse mass never enters the product.
    coupled = np.asarray(abs(L).sum(axis=0)).ravel() > 0
    bad = coupled & ~(mass > 0)
    if bad.any():
        v = np.flatnonzero(bad)[0]
        raise InputError(
            f"M must have positive masses where L has entries; vertex {v} has mass {mass[v]:.3g}"
        )
    inv_mass = np.zeros(n)
    inv_mass[coupled] = 1.0 / mass[coupled]
    Mi = sp.diags(inv_mass, format="csc")
    Q = negL
    for _ in range(order - 1):
        Q = Q @ Mi @ negL
    Q = 0.5 * (Q + Q.T)
    return sp.csc_matrix(Q)


@dataclass(frozen=True)
class FEMOperators:
    """The cotangent Laplacian and lumped mass matrix of one mesh, with its energies.

    Attributes
    ----------
    L : (n, n) scipy.sparse.csc_matrix
        Cotangent Laplacian (:func:`cotangent_laplacian`).
    M : (n, n) scipy.sparse.csc_matrix
        Diagonal mass matrix (:func:`mass_matrix`).

    Examples
    --------
    >>> ops = FEMOperators.from_mesh([[0., 0.], [1., 0.], [0., 1.]], [[0, 1, 2]])
    >>> ops.n, float(ops.M.sum())
    (3, 0.5)
    >>> bool(abs(ops.energy(2) @ [1., 1., 1.]).max() < 1e-12)
    True
    """

    L: sp.csc_matrix
    M: sp.csc_matrix

    @classmethod
    def from_mesh(cls, V: np.ndarray, T: np.ndarray, mass: str = "default") -> "FEMOperators":
        """Build ``L`` and ``M`` (of kind ``mass``, see :func:`mass_matrix`) for ``V (n, d)``, ``T (t, d+1)``."""
        return cls(cotangent_laplacian(V, T), mass_matrix(V, T, mass))

    @property
    def n(self) -> int:
        """Number of vertices."""
        return self.L.shape[0]

    def energy(self, order: int = 2) -> sp.csc_matrix:
        """``Q (n, n)`` of order ``order``, see :func:`k_harmonic_energy`."""
        return k_harmonic_energy(None, None, order=order, L=self.L, M=self.M)
