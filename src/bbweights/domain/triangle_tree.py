"""A bounding-volume hierarchy over a triangle soup: winding numbers, closest points, self-intersections.

The soup may hold anything a character mesh holds: self-intersections,
interpenetrating parts, open sheets, holes, flipped and duplicated faces,
duplicated vertices and zero-area triangles. :class:`TriangleTree` is built
once and answers three queries for many points at a time:

- :meth:`TriangleTree.winding_number`: the fast generalized winding number of
  Barill, Dickson, Schmidt, Levin and Jacobson (2018), far clusters by a
  second-order Taylor expansion, near leaves exactly (Van Oosterom-Strackee);
- :meth:`TriangleTree.closest_points`: the exact closest point of the soup, by
  branch and bound;
- :meth:`TriangleTree.self_intersections`: the pairs of faces that cross or
  overlap, by a separating-axis test with a tolerance.

The tree is a complete binary tree in heap order (node ``g`` has children
``2g + 1`` and ``2g + 2``) built by median splits of the triangle centroids
along the longest axis, level by level, so every leaf sits at the same depth
and holds a contiguous run of at most ``leaf_size`` triangles. Traversals keep
a frontier of (query, node) pairs for a chunk of queries at a time, one level
at a time, in pieces that bound memory.
"""
from __future__ import annotations

import itertools

import numpy as np

from .._arrays import index_array, run_starts, runs, unique_rows
from ..errors import InputError, MeshError
from .inside import solid_angles, winding_number as exact_winding_number

# A triangle is degenerate when twice its area is at most this times its longest edge squared (its corners
# are collinear to rounding). Degenerate triangles add nothing to winding numbers and take part in no
# self-intersection; for closest points they count as the segments they are.
_DEGENERATE = 1e-12

# Queries per chunk, (query, node) pairs per piece of a frontier and (query, triangle) entries per block
# of a leaf evaluation: large enough that numpy's per-call cost is spread thin, small enough to bound
# memory (tuned on 2 cores: 1,024 / 8,192 pairs took twice as long as these).
_CHUNK = 4096
_PIECE = 65536
_ENTRIES = 65536
# TriangleTree.inside sums exactly the points whose fast winding number lies this close to 0.5 (the
# expansion's error is a few 1e-3: at most 4.9e-3 on big-buck-bunny's bone samples) or that lie this close to
# the soup, as a fraction of its diagonal (single precision rounds at about 1e-7 of it).
INSIDE_RECHECK = 0.05
SURFACE_RECHECK = 1e-5
# Rounds of nearest-first leaf searches per query before the remaining leaves are searched together.
_ROUNDS = 2

# Columns of the far-field coefficients: 0 constant, 1-3 linear, 4-9 quadratic, 10-12 linear, 13-22 cubic.
_QUADRATIC = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]
_CUBIC = [(0, 0, 0), (1, 1, 1), (2, 2, 2), (0, 0, 1), (0, 0, 2), (0, 1, 1), (1, 1, 2), (0, 2, 2), (1, 2, 2),
          (0, 1, 2)]
_PAIR_J = np.array([j for j, _ in _QUADRATIC])
_PAIR_K = np.array([k for _, k in _QUADRATIC])


# ------------------------------------------------------------------------------------------------ inputs
def _soup(V, F) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(V)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"V must have shape (n, 3), got {V.shape}")
    if not (np.issubdtype(V.dtype, np.integer) or np.issubdtype(V.dtype, np.floating)):
        raise MeshError(f"V must hold real coordinates, got dtype {V.dtype}")
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = index_array(F, "F", 3, len(V), error=MeshError)
    if len(F) == 0:
        raise MeshError("F must hold at least one triangle, got none")
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    bad = used & ~np.all(np.isfinite(V), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise MeshError(f"V must hold finite coordinates where F uses it, but vertex {i} is {V[i].tolist()}")
    return V, F


def _queries(X, name: str = "X") -> np.ndarray:
    X = np.asarray(X)
    if X.ndim == 1 and X.shape[0] == 3:
        X = X[None, :]
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"{name} must have shape (k, 3), got {X.shape}")
    if not (np.issubdtype(X.dtype, np.integer) or np.issubdtype(X.dtype, np.floating)):
        raise InputError(f"{name} must hold real coordinates, got dtype {X.dtype}")
    X = np.ascontiguousarray(X, dtype=np.float64)
    bad = ~np.all(np.isfinite(X), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name} must hold finite coordinates, but point {i} is {X[i].tolist()}")
    return X


def _morton_order(X: np.ndarray) -> np.ndarray:
    """Permutation sorting points along a Z-order curve of their bounding box (10 bits per axis)."""
    lo = X.min(axis=0)
    span = np.maximum(X.max(axis=0) - lo, np.finfo(float).tiny)
    Q = np.minimum((X - lo) / span * 1024.0, 1023.0).astype(np.int64)
    code = np.zeros(len(X), dtype=np.int64)
    for bit in range(10):
        for axis in range(3):
            code |= ((Q[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(code, kind="stable")


def _children(node: np.ndarray) -> np.ndarray:
    """(2 p,) the two children of each node, interleaved (pairs stay in the order of their parents)."""
    out = np.empty(2 * len(node), dtype=np.int64)
    np.multiply(node, 2, out=out[0::2])
    out[0::2] += 1
    np.add(out[0::2], 1, out=out[1::2])
    return out


def _twice(q: np.ndarray) -> np.ndarray:
    out = np.empty(2 * len(q), dtype=q.dtype)
    out[0::2] = q
    out[1::2] = q
    return out


def _pieces(q: np.ndarray, node: np.ndarray, stack: list) -> None:
    """Push a frontier on the stack in pieces of at most ``_PIECE`` pairs (last piece on top)."""
    for s in range(((len(q) - 1) // _PIECE) * _PIECE, -1, -_PIECE):
        stack.append((q[s:s + _PIECE], node[s:s + _PIECE]))


# ------------------------------------------------------------------------------------------------ kernels
def _far_field(K: np.ndarray, rx, ry, rz, r2) -> np.ndarray:
    """(P,) far-field winding numbers from node coefficients ``K (23, P)`` at offsets ``r = p - q``."""
    s = 1.0 / r2
    t = s * np.sqrt(s)
    xx, yy, zz = rx * rx, ry * ry, rz * rz
    xy, yz, zx = rx * ry, ry * rz, rz * rx
    lin = K[0] + K[1] * rx + K[2] * ry + K[3] * rz
    quad = (K[4] * xx + K[5] * yy + K[6] * zz + K[7] * xy + K[8] * yz + K[9] * zx
            + K[10] * rx + K[11] * ry + K[12] * rz)
    cub = (rx * (K[13] * xx + K[16] * xy + K[17] * zx + K[18] * yy + K[20] * zz + K[22] * yz)
           + ry * (K[14] * yy + K[19] * yz + K[21] * zz) + rz * K[15] * zz)
    return t * (lin + s * (quad + s * cub))


def _exact_leaves(leaf, qx, qy, qz, q, lf) -> np.ndarray:
    """(P,) float64: the exact winding numbers of the triangles of leaves ``lf`` seen from queries ``q``.

    ``leaf`` holds the nine (S, L) corner-coordinate tables.
    """
    S = leaf[0].shape[0]
    out = np.empty(len(lf))
    step = max(1, _ENTRIES // S)
    for s in range(0, len(lf), step):
        ls, qq = lf[s:s + step], q[s:s + step]
        px, py, pz = np.take(qx, qq), np.take(qy, qq), np.take(qz, qq)
        g = [np.take(T, ls, axis=1) for T in leaf]
        omega = solid_angles(g[0] - px, g[1] - py, g[2] - pz, g[3] - px, g[4] - py, g[5] - pz,
                              g[6] - px, g[7] - py, g[8] - pz)
        out[s:s + step] = omega.sum(axis=0, dtype=np.float64) * (1.0 / (2.0 * np.pi))
    return out


def _closest_on_triangles(px, py, pz, a, b, c, degenerate):
    """Closest points of triangles to points, elementwise (Ericson's Voronoi-region cases).

    ``px, py, pz`` are the query coordinates and ``a, b, c`` the corners as
    three coordinate arrays each, all broadcasting together. Returns the
    squared distance and the weights ``(v, w)`` of the closest point
    ``a + v (b - a) + w (c - a)``. Triangles marked ``degenerate`` (collinear
    corners, where the regions' signed areas are rounding noise) take the
    closest of their three edges instead.
    """
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    acx, acy, acz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    apx, apy, apz = px - a[0], py - a[1], pz - a[2]
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    # (p - b) . e = (p - a) . e - (b - a) . e, and likewise for c.
    ab_ab = abx * abx + aby * aby + abz * abz
    ab_ac = abx * acx + aby * acy + abz * acz
    ac_ac = acx * acx + acy * acy + acz * acz
    d3, d4 = d1 - ab_ab, d2 - ab_ac
    d5, d6 = d1 - ab_ac, d2 - ac_ac
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / denom
        v, w = vb * inv, vc * inv                                   # the face
        e43, e56 = d4 - d3, d5 - d6
        on = (va <= 0) & (e43 >= 0) & (e56 >= 0)                   # edge bc
        taken = on
        t = e43 / (e43 + e56)
        v, w = np.where(on, 1.0 - t, v), np.where(on, t, w)
        on = (vb <= 0) & (d2 >= 0) & (d6 <= 0)                     # edge ac
        taken = taken | on
        v, w = np.where(on, 0.0, v), np.where(on, d2 / (d2 - d6), w)
        on = (d6 >= 0) & (d5 <= d6)                                # corner c
        taken |= on
        v, w = np.where(on, 0.0, v), np.where(on, 1.0, w)
        on = (vc <= 0) & (d1 >= 0) & (d3 <= 0)                     # edge ab
        taken |= on
        v, w = np.where(on, d1 / (d1 - d3), v), np.where(on, 0.0, w)
        on = (d3 >= 0) & (d4 <= d3)                                # corner b
        taken |= on
        v, w = np.where(on, 1.0, v), np.where(on, 0.0, w)
        on = (d1 <= 0) & (d2 <= 0)                                 # corner a
        taken |= on
        v, w = np.where(on, 0.0, v), np.where(on, 0.0, w)
    # The face case of a triangle without area, or a division by zero on a degenerate edge.
    flat = degenerate | (~taken & ~(denom > 0)) | ~np.isfinite(v) | ~np.isfinite(w)
    if flat.any():   # collinear corners: the closest of the three edges
        shape = flat.shape
        P = [np.broadcast_to(x, shape)[flat] for x in (px, py, pz)]
        Cs = [[np.broadcast_to(x, shape)[flat] for x in corner] for corner in (a, b, c)]
        best = np.full(len(P[0]), np.inf)
        bv, bw = np.zeros_like(best), np.zeros_like(best)
        for i, j, vi, wi, vj, wj in ((0, 1, 0, 0, 1, 0), (1, 2, 1, 0, 0, 1), (0, 2, 0, 0, 0, 1)):
            S, E = Cs[i], [Cs[j][k] - Cs[i][k] for k in range(3)]
            ee = E[0] * E[0] + E[1] * E[1] + E[2] * E[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                tt = ((P[0] - S[0]) * E[0] + (P[1] - S[1]) * E[1] + (P[2] - S[2]) * E[2]) / ee
            tt = np.where(ee > 0, np.clip(tt, 0.0, 1.0), 0.0)
            dd = sum((P[k] - S[k] - tt * E[k]) ** 2 for k in range(3))
            better = dd < best
            best = np.where(better, dd, best)
            bv = np.where(better, vi + tt * (vj - vi), bv)
            bw = np.where(better, wi + tt * (wj - wi), bw)
        v, w = v.copy(), w.copy()
        v[flat], w[flat] = bv, bw
    dx = px - (a[0] + v * abx + w * acx)
    dy = py - (a[1] + v * aby + w * acy)
    dz = pz - (a[2] + v * abz + w * acz)
    return dx * dx + dy * dy + dz * dz, v, w


def _unit(x, y, z):
    n = np.sqrt(x * x + y * y + z * z)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(n > 0, 1.0 / n, 0.0)
    return x * inv, y * inv, z * inv, n


def _depth(axis, A, B):
    """How far 0 lies inside the projection of ``A - B`` on an axis; ``inf`` for a zero axis.

    ``axis`` is three arrays (its length is divided out), ``A`` and ``B``
    three corners of three coordinate arrays each.
    """
    ux, uy, uz, n = _unit(*axis)
    pa = [ux * P[0] + uy * P[1] + uz * P[2] for P in A]
    pb = [ux * P[0] + uy * P[1] + uz * P[2] for P in B]
    amin, amax = np.minimum(np.minimum(pa[0], pa[1]), pa[2]), np.maximum(np.maximum(pa[0], pa[1]), pa[2])
    bmin, bmax = np.minimum(np.minimum(pb[0], pb[1]), pb[2]), np.maximum(np.maximum(pb[0], pb[1]), pb[2])
    return np.where(n > 0, np.minimum(amax - bmin, bmax - amin), np.inf)


def _cross3(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def triangles_intersect(A: np.ndarray, B: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Whether triangles intersect their partners by more than a tolerance, pair by pair.

    A pair intersects when the origin lies deeper than ``tol`` inside the
    Minkowski difference ``A - B``: on every separating axis of the two
    triangles (their normals and the nine cross products of their edges; for
    a coplanar pair, the six edge normals in its plane) the projections
    overlap by more than ``tol``. So pairs that only touch (a shared edge or
    vertex at an angle, a vertex or an edge lying on the other face) come out
    false, and coplanar pairs (one within ``tol`` of the other's plane) true
    exactly when they overlap over an area (duplicated faces, folds).

    Parameters
    ----------
    A, B : (m, 3, 3) float
        The pairs' triangles, corners along the second axis.
    tol : float, optional
        Absolute tolerance (length).

    Returns
    -------
    hit : (m,) bool

    Examples
    --------
    >>> A = np.array([[[0., 0, 0], [2, 0, 0], [0, 2, 0]]] * 3)
    >>> B = np.array([[[0.5, 0.5, -1], [0.5, 0.5, 1], [3, 3, 1]],     # pierces A
    ...               [[0.5, 0.5, 0], [0.5, 0.5, 1], [3, 3, 1]],      # touches A at a vertex
    ...               [[0., 0, 0], [0, 2, 0], [2, 0, 0]]])            # A itself, flipped
    >>> triangles_intersect(A, B, 1e-12).tolist()
    [True, False, True]
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    return _triangles_cross([[A[:, c, i] for i in range(3)] for c in range(3)],
                            [[B[:, c, i] for i in range(3)] for c in range(3)], float(tol))


def _triangles_cross(A, B, tol: float) -> np.ndarray:
    """:func:`triangles_intersect` on corners given as three corners of three coordinate arrays."""
    m = len(A[0][0])
    hit = np.zeros(m, bool)
    if m == 0:
        return hit
    eA = [[A[(i + 1) % 3][c] - A[i][c] for c in range(3)] for i in range(3)]
    eB = [[B[(i + 1) % 3][c] - B[i][c] for c in range(3)] for i in range(3)]
    nA = _unit(*_cross3(eA[0], eA[1]))[:3]
    nB = _unit(*_cross3(eB[0], eB[1]))[:3]
    dB = [nA[0] * (P[0] - A[0][0]) + nA[1] * (P[1] - A[0][1]) + nA[2] * (P[2] - A[0][2]) for P in B]
    dA = [nB[0] * (P[0] - B[0][0]) + nB[1] * (P[1] - B[0][1]) + nB[2] * (P[2] - B[0][2]) for P in A]
    lo_b, hi_b = np.minimum(np.minimum(dB[0], dB[1]), dB[2]), np.maximum(np.maximum(dB[0], dB[1]), dB[2])
    lo_a, hi_a = np.minimum(np.minimum(dA[0], dA[1]), dA[2]), np.maximum(np.maximum(dA[0], dA[1]), dA[2])
    b_flat = np.maximum(-lo_b, hi_b) <= tol          # B lies in A's plane
    a_flat = np.maximum(-lo_a, hi_a) <= tol          # A lies in B's plane
    coplanar = b_flat | a_flat
    # Otherwise each must cross the other's plane by more than tol on both sides (the normals' margins).
    crossing = ~coplanar & (lo_b < -tol) & (hi_b > tol) & (lo_a < -tol) & (hi_a > tol)

    idx = np.flatnonzero(crossing)
    if len(idx):
        a = [[x[idx] for x in P] for P in A]
        b = [[x[idx] for x in P] for P in B]
        ea = [[x[idx] for x in e] for e in eA]
        eb = [[x[idx] for x in e] for e in eB]
        depth = np.full(len(idx), np.inf)
        for u in ea:
            for v in eb:
                depth = np.minimum(depth, _depth(_cross3(u, v), a, b))
        hit[idx] = depth > tol

    idx = np.flatnonzero(coplanar)
    if len(idx):
        a = [[x[idx] for x in P] for P in A]
        b = [[x[idx] for x in P] for P in B]
        ref = b_flat[idx]
        n = [np.where(ref, nA[c][idx], nB[c][idx]) for c in range(3)]
        depth = np.full(len(idx), np.inf)
        for e in eA + eB:
            depth = np.minimum(depth, _depth(_cross3(n, [x[idx] for x in e]), a, b))
        hit[idx] = depth > tol
    return hit


# ------------------------------------------------------------------------------------------------ the tree
class TriangleTree:
    """A bounding-volume hierarchy over the triangles of a soup, and the queries it answers.

    Built once by median splits of the triangle centroids (level by level,
    vectorised). Each node stores its bounding box; a slab (the range of its
    corners along its mean normal) for closest-point bounds; and for winding
    numbers the area-weighted centre ``p``, the radius ``r`` of the ball about
    ``p`` holding its triangles, and the moments ``N_i = int n_i``,
    ``M_ij = int n_i (x - p)_j`` and ``C_ijk = int n_i (x - p)_j (x - p)_k``
    of its area-weighted normal field, integrated exactly over the triangles.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions. Vertices no face uses are ignored (and may be NaN).
    F : (f, 3) int
        Triangles, any orientation, at least one. Duplicated, flipped,
        intersecting and zero-area triangles are all allowed.
    leaf_size : int, optional
        Most triangles in a leaf (at least 1); leaves hold between about half
        of this and this many.

    Attributes
    ----------
    vertices : (n, 3) float
    faces : (f, 3) int
    degenerate : (f,) bool
        Faces whose corners are collinear to rounding (twice the area at most
        ``1e-12`` times the longest edge squared).
    diagonal : float
        Length of the bounding-box diagonal of the faces.
    depth : int
        Levels below the root; the tree has ``2 ** depth`` leaves.

    Raises
    ------
    MeshError
        ``V`` not ``(n, 3)`` real, a used vertex not finite, ``F`` not
        ``(f, 3)`` integer indices into ``V``, or no triangles.
    InputError
        ``leaf_size`` not a positive integer.

    See Also
    --------
    fast_winding_number, self_intersecting_pairs : one-shot forms.
    bbweights.domain.inside.winding_number : the brute-force winding number.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    >>> tree = TriangleTree(V, F)
    >>> np.round(tree.winding_number([[0.1, 0.1, 0.1], [2, 2, 2]]), 6).tolist()
    [1.0, 0.0]
    >>> distance, face, point = tree.closest_points([[0.2, 0.2, -1.0]])
    >>> distance.tolist(), face.tolist(), np.round(point, 12).tolist()
    ([1.0], [0], [[0.2, 0.2, 0.0]])
    >>> tree.self_intersections().shape
    (0, 2)
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, leaf_size: int = 8):
        V, F = _soup(V, F)
        if isinstance(leaf_size, bool) or not isinstance(leaf_size, (int, np.integer)) or leaf_size < 1:
            raise InputError(f"leaf_size must be a positive integer, got {leaf_size!r}")
        self.vertices, self.faces, self.leaf_size = V, F, int(leaf_size)
        f = len(F)
        # Everything inside works in units of the bounding box: centred on it, scaled by its diagonal.
        A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        lo = np.minimum(np.minimum(A, B), C).min(axis=0)
        hi = np.maximum(np.maximum(A, B), C).max(axis=0)
        self.diagonal = float(np.linalg.norm(hi - lo))
        self._shift = 0.5 * (lo + hi)
        self._scale = self.diagonal if self.diagonal > 0 else 1.0
        U = (V - self._shift) / self._scale
        self._unit_vertices = U
        A, B, C = U[F[:, 0]], U[F[:, 1]], U[F[:, 2]]
        lo = np.minimum(np.minimum(A, B), C)
        hi = np.maximum(np.maximum(A, B), C)
        an = 0.5 * np.cross(B - A, C - A)                                    # area vectors
        twice_area = 2.0 * np.sqrt(np.einsum("ij,ij->i", an, an))
        longest = np.maximum(np.maximum(np.einsum("ij,ij->i", B - A, B - A), np.einsum("ij,ij->i", C - B, C - B)),
                             np.einsum("ij,ij->i", A - C, A - C))
        self.degenerate = twice_area <= _DEGENERATE * longest
        an[self.degenerate] = 0.0
        # Depth: leaves of at most leaf_size triangles, and never an empty one.
        depth = 0
        while -(-f >> depth) > self.leaf_size and (2 << depth) <= f:
            depth += 1
        self.depth = depth
        n_leaves = 1 << depth
        self.n_nodes = 2 * n_leaves - 1

        # ---- median splits, level by level: perm orders the triangles so that every node is a run.
        centroid = (A + B + C) / 3.0
        perm = np.arange(f)
        counts = np.array([f])
        levels = []                                   # (starts, counts, owner of each position)
        for level in range(depth + 1):
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            owner = np.repeat(np.arange(len(counts)), counts)
            levels.append((starts, counts, owner))
            if level == depth:
                break
            c = np.take(centroid, perm, axis=0)
            cmin = np.minimum.reduceat(c, starts, axis=0)
            extent = np.maximum.reduceat(c, starts, axis=0) - cmin
            axis = np.argmax(extent, axis=1)
            span = extent[np.arange(len(counts)), axis]
            with np.errstate(divide="ignore", invalid="ignore"):
                scale = np.where(span > 0, 0.5 / span, 0.0)
            key = (c[np.arange(f), axis[owner]] - cmin[owner, axis[owner]]) * scale[owner] + owner
            perm = perm[np.argsort(key, kind="stable")]
            counts = np.stack([(counts + 1) // 2, counts // 2], axis=1).ravel()
        self._perm = perm
        leaf_starts, leaf_counts, leaf_owner = levels[depth]
        S = int(leaf_counts.max())
        slot = np.minimum(np.arange(S)[None, :], leaf_counts[:, None] - 1)
        self._leaf_faces = perm[leaf_starts[:, None] + slot]             # (L, S), short leaves repeat
        self._leaf_valid = np.arange(S)[None, :] < leaf_counts[:, None]  # real slots, not repeats

        # ---- boxes: leaves from their triangles, parents from their children.
        first = n_leaves - 1
        box_lo = np.empty((self.n_nodes, 3))
        box_hi = np.empty((self.n_nodes, 3))
        box_lo[first:] = np.minimum.reduceat(lo[perm], leaf_starts, axis=0)
        box_hi[first:] = np.maximum.reduceat(hi[perm], leaf_starts, axis=0)
        for level in range(depth - 1, -1, -1):
            g = np.arange((1 << level) - 1, (2 << level) - 1)
            box_lo[g] = np.minimum(box_lo[2 * g + 1], box_lo[2 * g + 2])
            box_hi[g] = np.maximum(box_hi[2 * g + 1], box_hi[2 * g + 2])
        self._box_lo, self._box_hi = box_lo, box_hi
        self._box = [np.ascontiguousarray(x) for x in (*box_lo.T, *box_hi.T)]

        self._build_expansions(A, B, C, an, centroid, levels)

        # ---- leaf triangles, one (L, S) array per corner coordinate. For winding numbers the repeated
        # slots and the degenerate faces collapse to a point (solid angle exactly 0).
        # Stored (S, L), slot-major, so that a gathered (S, P) block has the pairs along its contiguous axis.
        corner = U[F[self._leaf_faces.T]]                                 # (S, L, 3 corners, 3)
        keep = (self._leaf_valid & ~self.degenerate[self._leaf_faces]).T
        self._leaf_corners = [[np.ascontiguousarray(corner[:, :, c, i]) for i in range(3)] for c in range(3)]
        self._leaf_degenerate = np.ascontiguousarray(self.degenerate[self._leaf_faces.T])
        wind = [np.where(keep, corner[:, :, c, i], corner[:, :, 0, i]) for c in range(3) for i in range(3)]
        # Winding numbers with a finite accuracy run in single precision (its rounding, about 1e-7 of the
        # diagonal, is far below the expansion's error); with the expansion off, in double precision.
        self._wind = {
            np.float64: (self._centre, self._coef, wind),
            np.float32: ([x.astype(np.float32) for x in self._centre], self._coef.astype(np.float32),
                         [x.astype(np.float32) for x in wind]),
        }

    def _build_expansions(self, A, B, C, an, centroid, levels) -> None:
        depth, perm = self.depth, self._perm
        first = (1 << depth) - 1
        n = self.n_nodes
        area = np.sqrt(np.einsum("ij,ij->i", an, an))
        leaf_starts, leaf_counts, leaf_owner = levels[depth]
        centre = np.empty((n, 3))
        node_area = np.empty(n)
        mid = 0.5 * (self._box_lo + self._box_hi)
        # Leaves: area-weighted centroid (box centre when the area is zero), moments about it.
        ap = area[perm]
        node_area[first:] = np.add.reduceat(ap, leaf_starts)
        weighted = np.add.reduceat(ap[:, None] * centroid[perm], leaf_starts, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            centre[first:] = np.where(node_area[first:, None] > 0, weighted / node_area[first:, None], mid[first:])
        p = centre[first:][leaf_owner]
        Y = [A[perm] - p, B[perm] - p, C[perm] - p]
        s = Y[0] + Y[1] + Y[2]
        # The second moment of a triangle about p: int y y^T = area / 12 (sum y_c y_c^T + s s^T), 6 entries.
        J, K = _PAIR_J, _PAIR_K
        second = (Y[0][:, J] * Y[0][:, K] + Y[1][:, J] * Y[1][:, K] + Y[2][:, J] * Y[2][:, K]
                  + s[:, J] * s[:, K]) / 12.0
        a = an[perm]
        N = np.empty((n, 3))
        M = np.empty((n, 3, 3))       # M[i, j] = int n_i y_j
        Cm = np.empty((n, 3, 6))      # Cm[i, (j, k)] = int n_i y_j y_k
        N[first:] = np.add.reduceat(a, leaf_starts, axis=0)
        M[first:] = np.add.reduceat(a[:, :, None] * (s[:, None, :] / 3.0), leaf_starts, axis=0)
        Cm[first:] = np.add.reduceat(a[:, :, None] * second[:, None, :], leaf_starts, axis=0)
        # Parents: moments of the children shifted to the parent's centre (y = y' + d, d = child - parent).
        for level in range(depth - 1, -1, -1):
            g = np.arange((1 << level) - 1, (2 << level) - 1)
            kids = (2 * g + 1, 2 * g + 2)
            node_area[g] = node_area[kids[0]] + node_area[kids[1]]
            weighted = node_area[kids[0], None] * centre[kids[0]] + node_area[kids[1], None] * centre[kids[1]]
            with np.errstate(divide="ignore", invalid="ignore"):
                centre[g] = np.where(node_area[g, None] > 0, weighted / node_area[g, None], mid[g])
            N[g], M[g], Cm[g] = 0.0, 0.0, 0.0
            for k in kids:
                d = centre[k] - centre[g]
                Nk, Mk = N[k], M[k]
                N[g] += Nk
                M[g] += Mk + Nk[:, :, None] * d[:, None, :]
                Cm[g] += (Cm[k] + Mk[:, :, J] * d[:, None, K] + Mk[:, :, K] * d[:, None, J]
                          + Nk[:, :, None] * (d[:, J] * d[:, K])[:, None, :])
        # Radii (farthest corner from the centre) and slabs (corners' range along the mean normal), exactly.
        radius2 = np.empty(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            axis = np.where(np.linalg.norm(N, axis=1)[:, None] > 0, N / np.linalg.norm(N, axis=1)[:, None],
                            np.array([1.0, 0.0, 0.0]))
        slab_lo, slab_hi = np.empty(n), np.empty(n)
        corners = [[np.take(X[:, i], perm) for i in range(3)] for X in (A, B, C)]
        centre_t, axis_t = np.ascontiguousarray(centre.T), np.ascontiguousarray(axis.T)
        for level, (starts, counts, owner) in enumerate(levels):
            g = (1 << level) - 1 + owner
            px, py, pz = (np.take(x, g) for x in centre_t)
            ux, uy, uz = (np.take(x, g) for x in axis_t)
            d2 = h_lo = h_hi = None
            for x, y, z in corners:
                e = (x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2
                h = x * ux + y * uy + z * uz
                d2 = e if d2 is None else np.maximum(d2, e)
                h_lo = h if h_lo is None else np.minimum(h_lo, h)
                h_hi = h if h_hi is None else np.maximum(h_hi, h)
            g0 = (1 << level) - 1
            radius2[g0:g0 + len(counts)] = np.maximum.reduceat(d2, starts)
            slab_lo[g0:g0 + len(counts)] = np.minimum.reduceat(h_lo, starts)
            slab_hi[g0:g0 + len(counts)] = np.maximum.reduceat(h_hi, starts)
        self._centre = [np.ascontiguousarray(x) for x in centre.T]
        self._radius2 = radius2
        self._slab = [np.ascontiguousarray(x) for x in axis.T] + [slab_lo, slab_hi]
        # Coefficients of w(q) = t (lin + s (quad + s cub)) with r = p - q, s = 1/|r|^2, t = s^1.5 (the
        # kernel r / (4 pi |r|^3) and its first two derivatives contracted with N, M and C):
        #   term 0: N.r / |r|^3
        #   term 1: tr M / |r|^3 - 3 r.M.r / |r|^5
        #   term 2: -3/2 (2 u + v).r / |r|^5 + 15/2 C[r, r, r] / |r|^7,  u_k = C_iik, v_i = C_ijj
        coef = np.zeros((23, n))
        k4 = 1.0 / (4.0 * np.pi)
        coef[0] = (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2]) * k4
        coef[1:4] = N.T * k4
        for col, (i, j) in enumerate(_QUADRATIC):
            coef[4 + col] = -3.0 * k4 * (M[:, i, i] if i == j else M[:, i, j] + M[:, j, i])
        col_of_pair = {pair: c for c, pair in enumerate(_QUADRATIC)}

        def c3(i, j, k):     # C_ijk from the stored symmetric (j, k) columns
            return Cm[:, i, col_of_pair[(min(j, k), max(j, k))]]

        u = np.stack([sum(c3(i, i, k) for i in range(3)) for k in range(3)])
        v = np.stack([sum(c3(i, j, j) for j in range(3)) for i in range(3)])
        coef[10:13] = -1.5 * k4 * (2.0 * u + v)
        col_of = {m: c for c, m in enumerate(_CUBIC)}
        for i, j, k in itertools.product(range(3), repeat=3):
            coef[13 + col_of[tuple(sorted((i, j, k)))]] += 7.5 * k4 * c3(i, j, k)
        self._coef = coef

    # -------------------------------------------------------------------------------------- winding number
    def winding_number(self, X: np.ndarray, accuracy: float = 2.0) -> np.ndarray:
        """Generalized winding numbers of points, fast (Barill et al. 2018).

        A node whose ball (centre ``p``, radius ``r``) is far from the query,
        ``|q - p| > accuracy * r``, adds the second-order Taylor expansion of
        the solid-angle kernel about ``p`` contracted with its moments; other
        nodes are opened, and leaves that are not far add their triangles'
        exact solid angles (Van Oosterom-Strackee). The result approaches
        :func:`~bbweights.domain.inside.winding_number` as ``accuracy`` grows
        and equals it, to rounding, at ``inf``. The error of one far node
        falls like ``accuracy ** -3``.

        With a finite ``accuracy`` the sums run in single precision, in the
        tree's units (centred on the bounding box, scaled by its diagonal):
        their rounding, a few 1e-6 at most, stays far below the expansion's
        error. With ``inf`` everything runs in double precision.

        Parameters
        ----------
        X : (k, 3) float
            Query points (a single ``(3,)`` point is accepted).
        accuracy : float, optional
            The far-field ratio ``beta``, above 1; ``numpy.inf`` turns the
            expansion off and sums every triangle exactly.

        Returns
        -------
        w : (k,) float
            About 1 inside a closed outward-oriented surface, 0 outside, -1
            inside an inward-oriented one, fractional near holes and open
            sheets; ``|w| > 0.5`` means inside.

        Raises
        ------
        InputError
            ``X`` not ``(k, 3)`` finite; ``accuracy`` not a number above 1.

        Examples
        --------
        >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        >>> F = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]])        # inward
        >>> np.round(TriangleTree(V, F).winding_number([0.1, 0.1, 0.1]), 6).tolist()
        [-1.0]
        """
        X = _queries(X)
        try:
            beta = float(accuracy)
        except (TypeError, ValueError):
            raise InputError(f"accuracy must be a number above 1 (or inf), got {accuracy!r}") from None
        if not beta > 1.0:
            raise InputError(f"accuracy must be a number above 1 (or inf), got {accuracy!r}")
        k = len(X)
        w = np.zeros(k)
        if k == 0:
            return w
        order = _morton_order(X)
        exact = not np.isfinite(beta)
        dtype = np.float64 if exact else np.float32
        centre, coef, leaf = self._wind[dtype]
        Xu = (X[order] - self._shift) / self._scale
        if not exact:
            # Single precision would overflow the cubic terms past about 1e12 diagonals: points beyond 1e6
            # are moved in along their direction to 1e6, where any winding number is below about 1e-12.
            r = np.sqrt(np.einsum("ij,ij->i", Xu, Xu))
            Xu[r > 1e6] *= (1e6 / r[r > 1e6])[:, None]
        Q = [np.ascontiguousarray(x, dtype=dtype) for x in Xu.T]
        far_r2 = np.full(self.n_nodes, np.inf) if exact else (self._radius2 * (beta * beta)).astype(dtype)
        first_leaf = (1 << self.depth) - 1
        cx, cy, cz = centre
        out = np.empty(k)
        for base in range(0, k, _CHUNK):
            qx, qy, qz = (x[base:base + _CHUNK] for x in Q)
            m = len(qx)
            acc = np.zeros(m)
            stack = [(np.arange(m), np.zeros(m, dtype=np.int64))]
            while stack:
                q, node = stack.pop()
                rx = np.take(cx, node) - np.take(qx, q)
                ry = np.take(cy, node) - np.take(qy, q)
                rz = np.take(cz, node) - np.take(qz, q)
                r2 = rx * rx + ry * ry + rz * rz
                far = r2 > np.take(far_r2, node)
                f = np.flatnonzero(far)
                if len(f):
                    K = np.take(coef, np.take(node, f), axis=1)
                    acc += np.bincount(np.take(q, f), minlength=m,
                                       weights=_far_field(K, np.take(rx, f), np.take(ry, f), np.take(rz, f),
                                                          np.take(r2, f)))
                if len(f) == len(q):
                    continue
                near = np.flatnonzero(~far)
                q, node = np.take(q, near), np.take(node, near)
                if node[0] >= first_leaf:          # the pairs of a piece all sit on one level
                    near_w = _exact_leaves(leaf, qx, qy, qz, q, node - first_leaf)
                    acc += np.bincount(q, minlength=m, weights=near_w)
                else:
                    _pieces(_twice(q), _children(node), stack)
            out[base:base + m] = acc
        w[order] = out
        return w

    def inside(self, X: np.ndarray) -> np.ndarray:
        """Whether each point is inside (``|w| > 0.5``), as the exact winding number decides, fast.

        The fast winding numbers (:meth:`winding_number`, accuracy 2, in single
        precision: within a few 1e-3 of the exact sum) decide where they are
        clear. Points they leave within ``INSIDE_RECHECK`` of 0.5, and points
        within ``SURFACE_RECHECK`` of the diagonal from the soup (where the
        number jumps, and where a point on a face sits on one side or the
        other once rounded to single precision), are summed exactly
        (:func:`~bbweights.domain.inside.winding_number`), so every point is
        classified as the exact sum classifies it, on a face included. That
        sum visits every triangle for each such point: meant for points mostly
        away from the soup (handle samples), not for points in bulk on it.

        Parameters
        ----------
        X : (k, 3) float
            Query points.

        Returns
        -------
        inside : (k,) bool

        Raises
        ------
        InputError
            ``X`` not ``(k, 3)`` finite.

        Examples
        --------
        >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        >>> F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
        >>> TriangleTree(V, F).inside([[0.1, 0.1, 0.1], [2, 2, 2]]).tolist()
        [True, False]
        """
        X = _queries(X)
        if not len(X):
            return np.zeros(0, dtype=bool)
        w = np.abs(self.winding_number(X))
        near = self.closest_points(X)[0] <= SURFACE_RECHECK * self.diagonal
        unsure = np.flatnonzero(near | (np.abs(w - 0.5) < INSIDE_RECHECK))
        if len(unsure):
            w[unsure] = np.abs(exact_winding_number(self.vertices, self.faces, X[unsure]))
        return w > 0.5

    # -------------------------------------------------------------------------------------- closest points
    def closest_points(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The closest point of the soup to each query point, exactly.

        Branch and bound over the tree, one level at a time for a chunk of
        queries: a node is opened while its lower bound (the larger of the
        distance to its box and to its slab, the range of its corners along
        its mean normal) is at most the query's upper bound. That bound starts
        as the distance to the leaf reached by a greedy descent (towards the
        child with the smaller lower bound), and is tightened on the way down
        by each node's MINMAXDIST (every face of a tight box touches the soup)
        and at the leaves, which each query searches nearest-bounded first,
        by the best distance found. Leaves are searched with the exact
        point-triangle closest point (the Voronoi-region cases of Ericson's
        Real-Time Collision Detection, 5.1.5). Zero-area triangles count as
        the segments or points they are.

        Parameters
        ----------
        X : (k, 3) float
            Query points (a single ``(3,)`` point is accepted).

        Returns
        -------
        distance : (k,) float
            Euclidean distance to the soup.
        face : (k,) int
            Index into ``F`` of a triangle holding the closest point (any one
            of them on ties).
        point : (k, 3) float
            The closest point.

        Raises
        ------
        InputError
            ``X`` not ``(k, 3)`` finite.

        Examples
        --------
        >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
        >>> d, f, p = TriangleTree(V, [[0, 1, 2]]).closest_points([[2.0, 0, 0], [0.25, 0.25, 0.5]])
        >>> d.tolist(), f.tolist(), np.round(p, 12).tolist()
        ([1.0, 0.5], [0, 0], [[1.0, 0.0, 0.0], [0.25, 0.25, 0.0]])
        """
        X = _queries(X)
        k = len(X)
        if k == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
        order = _morton_order(X)
        Q = [np.ascontiguousarray(x) for x in ((X[order] - self._shift) / self._scale).T]
        first_leaf = (1 << self.depth) - 1
        best = np.empty(k)
        best_face = np.empty(k, dtype=np.int64)
        best_vw = np.empty((k, 2))
        for base in range(0, k, _CHUNK):
            qx, qy, qz = (x[base:base + _CHUNK] for x in Q)
            sl = slice(base, base + len(qx))
            # First upper bounds from a greedy descent: the child with the nearer lower bound.
            q = np.arange(len(qx))
            node = np.zeros(len(qx), dtype=np.int64)
            for _ in range(self.depth):
                kids = _children(node)
                lb = self._lower_bound2(qx, qy, qz, _twice(q), kids)
                node = np.where(lb[0::2] <= lb[1::2], kids[0::2], kids[1::2])
            best[sl], best_face[sl], best_vw[sl] = self._closest_in_leaves(qx, qy, qz, q, node - first_leaf)
            self._search(qx, qy, qz, best[sl].copy(), best[sl], best_face[sl], best_vw[sl])
        # The point from the original coordinates, and its distance.
        F, V = self.faces, self.vertices
        face = np.empty(k, dtype=np.int64)
        vw = np.empty((k, 2))
        face[order], vw[order] = best_face, best_vw
        a, b, c = V[F[face, 0]], V[F[face, 1]], V[F[face, 2]]
        point = a + vw[:, :1] * (b - a) + vw[:, 1:] * (c - a)
        distance = np.sqrt(np.einsum("ij,ij->i", X - point, X - point))
        return distance, face, point

    def _search(self, qx, qy, qz, bound, best, best_face, best_vw) -> None:
        """Branch and bound for one chunk of queries, updating ``bound`` and the ``best*`` views in place."""
        first_leaf = (1 << self.depth) - 1
        m = len(qx)
        stack = [(np.arange(m), np.zeros(m, dtype=np.int64))]
        while stack:
            q, node = stack.pop()
            keep = np.flatnonzero(self._lower_bound2(qx, qy, qz, q, node) <= np.take(bound, q))
            q, node = np.take(q, keep), np.take(node, keep)
            if len(q) == 0:
                continue
            if node[0] < first_leaf:
                # MINMAXDIST bounds a distance that exists; the slack keeps rounding from pruning its node.
                np.minimum.at(bound, q, self._minmax2(qx, qy, qz, q, node) * (1.0 + 1e-9) + 1e-30)
                _pieces(_twice(q), _children(node), stack)
                continue
            # Leaves: each query's nearest-bounded leaf first, a few rounds, then all that are left.
            lb = self._lower_bound2(qx, qy, qz, q, node)
            o = np.lexsort((lb, q))
            q, node, lb = q[o], node[o], lb[o]
            start, run = runs(q)
            rank = np.arange(len(q)) - start[run]  # each pair's place among its query's
            for r in range(_ROUNDS + 1):
                pick = np.flatnonzero(((rank == r) if r < _ROUNDS else (rank >= r)) & (lb <= np.take(bound, q)))
                if len(pick):
                    self._update(qx, qy, qz, q[pick], node[pick] - first_leaf, bound, best, best_face, best_vw)

    def _update(self, qx, qy, qz, q, leaf, bound, best, best_face, best_vw) -> None:
        """Search ``leaf`` for query ``q`` (pairs) and keep each query's best, tightening ``bound``."""
        d2, face, vw = self._closest_in_leaves(qx, qy, qz, q, leaf)
        # The best pair of each query: sort by (query, distance), keep each query's first.
        o = np.lexsort((d2, q))
        o = o[run_starts(q[o])]
        o = o[d2[o] < best[q[o]]]
        g = q[o]
        best[g], best_face[g], best_vw[g] = d2[o], face[o], vw[o]
        np.minimum.at(bound, g, d2[o])

    def _lower_bound2(self, qx, qy, qz, q, node) -> np.ndarray:
        """(P,) squared lower bound on the distance from query ``q`` to the triangles of ``node``."""
        lx, ly, lz, hx, hy, hz = self._box
        x, y, z = np.take(qx, q), np.take(qy, q), np.take(qz, q)
        dx = np.maximum(np.maximum(np.take(lx, node) - x, x - np.take(hx, node)), 0.0)
        dy = np.maximum(np.maximum(np.take(ly, node) - y, y - np.take(hy, node)), 0.0)
        dz = np.maximum(np.maximum(np.take(lz, node) - z, z - np.take(hz, node)), 0.0)
        nx, ny, nz, s_lo, s_hi = self._slab
        h = np.take(nx, node) * x + np.take(ny, node) * y + np.take(nz, node) * z
        dh = np.maximum(np.maximum(np.take(s_lo, node) - h, h - np.take(s_hi, node)), 0.0)
        return np.maximum(dx * dx + dy * dy + dz * dz, dh * dh)

    def _minmax2(self, qx, qy, qz, q, node) -> np.ndarray:
        """(P,) squared MINMAXDIST of query ``q`` to the box of ``node``: an upper bound on its distance."""
        lx, ly, lz, hx, hy, hz = self._box
        near2, far2 = [], []
        for qc, lc, hc in ((qx, lx, hx), (qy, ly, hy), (qz, lz, hz)):
            x, lo, hi = np.take(qc, q), np.take(lc, node), np.take(hc, node)
            a, b = (x - lo) ** 2, (x - hi) ** 2
            near2.append(np.minimum(a, b))
            far2.append(np.maximum(a, b))
        total = far2[0] + far2[1] + far2[2]
        return total - np.maximum(np.maximum(far2[0] - near2[0], far2[1] - near2[1]), far2[2] - near2[2])

    def _closest_in_leaves(self, qx, qy, qz, q, leaf):
        """For pairs (query ``q``, ``leaf``): squared distance, face and weights (v, w) of the best triangle."""
        (Ax, Ay, Az), (Bx, By, Bz), (Cx, Cy, Cz) = self._leaf_corners
        S = Ax.shape[0]
        n = len(q)
        d2_out = np.empty(n)
        face_out = np.empty(n, dtype=np.int64)
        vw_out = np.empty((n, 2))
        step = max(1, _ENTRIES // S)
        for s in range(0, n, step):
            lf, qq = leaf[s:s + step], q[s:s + step]
            px, py, pz = np.take(qx, qq), np.take(qy, qq), np.take(qz, qq)
            g = [np.take(T, lf, axis=1) for T in (Ax, Ay, Az, Bx, By, Bz, Cx, Cy, Cz)]
            d2, v, w = _closest_on_triangles(px, py, pz, g[0:3], g[3:6], g[6:9],
                                             np.take(self._leaf_degenerate, lf, axis=1))
            j = np.argmin(d2, axis=0)
            r = np.arange(len(lf))
            d2_out[s:s + step] = d2[j, r]
            face_out[s:s + step] = self._leaf_faces[lf, j]
            vw_out[s:s + step, 0] = v[j, r]
            vw_out[s:s + step, 1] = w[j, r]
        return d2_out, face_out, vw_out

    # -------------------------------------------------------------------------------------- self-intersections
    def self_intersections(self, tolerance: float = 1e-9) -> np.ndarray:
        """Pairs of faces that intersect each other, beyond touching.

        Broad phase: a simultaneous descent of the tree against itself keeps
        the node pairs whose boxes overlap, then the face pairs of overlapping
        leaves whose boxes overlap. Narrow phase: :func:`triangles_intersect`
        with ``tol = tolerance * diagonal``, so that

        - faces that cross each other, with or without a shared vertex, are
          reported when they meet beyond that vertex by more than ``tol``;
        - faces that only touch (a shared edge or vertex at an angle, a vertex
          or an edge lying on the other face) are not;
        - coplanar faces (one within ``tol`` of the other's plane) are
          reported when they overlap over an area: exactly duplicated faces,
          in either orientation, and coplanar folds over a shared edge;
          coplanar neighbours that only share an edge or a vertex are not.

        Degenerate faces (collinear corners) take part in no pair.

        Parameters
        ----------
        tolerance : float, optional
            The touching tolerance relative to the diagonal of the soup's
            bounding box, non-negative.

        Returns
        -------
        pairs : (p, 2) int
            Face index pairs ``i < j``, sorted lexicographically.

        Raises
        ------
        InputError
            ``tolerance`` negative or not a finite number.

        Examples
        --------
        >>> V = np.array([[0., 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [3, 3, 1]])
        >>> TriangleTree(V, [[0, 1, 2], [3, 4, 5]]).self_intersections().tolist()
        [[0, 1]]
        """
        try:
            rel = float(tolerance)
        except (TypeError, ValueError):
            raise InputError(f"tolerance must be a non-negative finite number, got {tolerance!r}") from None
        if not (rel >= 0 and np.isfinite(rel)):
            raise InputError(f"tolerance must be a non-negative finite number, got {tolerance!r}")
        tol = rel * self.diagonal / self._scale          # in the tree's units of the diagonal
        lo, hi = self._box_lo, self._box_hi
        first_leaf = (1 << self.depth) - 1
        a = np.zeros(1, dtype=np.int64)
        b = np.zeros(1, dtype=np.int64)
        for _ in range(self.depth):
            same = a == b
            s, d = a[same], np.flatnonzero(~same)
            da, db = _children(a[d]), _children(b[d])
            ka = np.concatenate([_children(s), 2 * s + 1, np.repeat(da, 2)])
            kb = np.concatenate([_children(s), 2 * s + 2, np.tile(db.reshape(-1, 2), 2).ravel()])
            keep = (ka == kb) | _boxes_overlap(lo[ka], hi[ka], lo[kb], hi[kb], tol)
            a, b = ka[keep], kb[keep]
        la, lb = a - first_leaf, b - first_leaf
        # Face pairs of the leaf pairs: slots (s, t) with overlapping boxes, s < t within one leaf.
        LF = self._leaf_faces
        valid = self._leaf_valid & ~self.degenerate[LF]
        S = LF.shape[1]
        T = self._unit_vertices[self.faces]                              # (f, 3 corners, 3)
        cols = [[np.ascontiguousarray(T[:, c, x]) for x in range(3)] for c in range(3)]
        box_lo = [T[:, :, x].min(axis=1)[LF] - tol for x in range(3)]      # (L, S) per axis
        box_hi = [T[:, :, x].max(axis=1)[LF] + tol for x in range(3)]
        upper = np.triu(np.ones((S, S), bool), 1)
        found = []
        step = max(1, (8 * _PIECE) // (S * S))
        for s in range(0, len(la), step):
            pa, pb = la[s:s + step], lb[s:s + step]
            ok = np.take(valid, pa, axis=0)[:, :, None] & np.take(valid, pb, axis=0)[:, None, :]
            ok &= (pa != pb)[:, None, None] | upper[None]
            for x in range(3):
                ok &= np.take(box_lo[x], pa, axis=0)[:, :, None] <= np.take(box_hi[x], pb, axis=0)[:, None, :]
                ok &= np.take(box_lo[x], pb, axis=0)[:, None, :] <= np.take(box_hi[x], pa, axis=0)[:, :, None]
            p, i, j = np.nonzero(ok)
            fi, fj = LF[pa[p], i], LF[pb[p], j]
            A = [[np.take(cols[c][x], fi) for x in range(3)] for c in range(3)]
            B = [[np.take(cols[c][x], fj) for x in range(3)] for c in range(3)]
            hit = _triangles_cross(A, B, tol)
            found.append(np.stack([fi[hit], fj[hit]], axis=1))
        pairs = np.sort(np.concatenate(found), axis=1)
        if len(pairs):
            pairs = unique_rows(pairs)
        return pairs.reshape(-1, 2).astype(np.int64)


def _boxes_overlap(lo1, hi1, lo2, hi2, tol: float) -> np.ndarray:
    return np.all((lo1 <= hi2 + tol) & (lo2 <= hi1 + tol), axis=1)


# ------------------------------------------------------------------------------------------------ one-shots
def fast_winding_number(V: np.ndarray, F: np.ndarray, X: np.ndarray, accuracy: float = 2.0) -> np.ndarray:
    """Generalized winding numbers of points with respect to a triangle soup, fast.

    ``TriangleTree(V, F).winding_number(X, accuracy)``: build the tree once
    and call the method instead when several batches of points are queried.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (f, 3) int
        Triangles (outward orientation gives ``w = 1`` inside).
    X : (k, 3) float
        Query points.
    accuracy : float, optional
        The far-field ratio, above 1; ``numpy.inf`` sums every triangle exactly.

    Returns
    -------
    w : (k,) float

    Raises
    ------
    MeshError
        Bad ``V`` or ``F`` (see :class:`TriangleTree`).
    InputError
        Bad ``X`` or ``accuracy``.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    >>> np.round(fast_winding_number(V, F, [[0.1, 0.1, 0.1], [2, 2, 2]]), 6).tolist()
    [1.0, 0.0]
    """
    return TriangleTree(V, F).winding_number(X, accuracy)


def self_intersecting_pairs(V: np.ndarray, F: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Pairs of faces of a triangle soup that intersect each other, beyond touching.

    ``TriangleTree(V, F).self_intersections(tolerance)``; see there for what
    counts as intersecting.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (f, 3) int
        Triangles.
    tolerance : float, optional
        Touching tolerance relative to the bounding-box diagonal.

    Returns
    -------
    pairs : (p, 2) int
        Face index pairs ``i < j``, sorted.

    Raises
    ------
    MeshError
        Bad ``V`` or ``F`` (see :class:`TriangleTree`).
    InputError
        Bad ``tolerance``.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> self_intersecting_pairs(V, [[0, 1, 2], [0, 2, 1]]).tolist()   # a duplicated face, flipped
    [[0, 1]]
    """
    return TriangleTree(V, F).self_intersections(tolerance)
