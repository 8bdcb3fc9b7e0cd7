"""Small vectorised geometric queries shared by the rig, meshing and FEM stages.

Shapes follow the package glossary: ``V (n, d)`` vertex positions, ``T (t, d+1)``
simplices (triangles for d = 2, tetrahedra for d = 3).
"""
from __future__ import annotations

import numpy as np

from ._arrays import concatenated_ranges, index_array, run_starts, unique_rows
from .errors import MeshError

# Faces of a positively oriented tet (a, b, c, d), each turning counter-clockwise seen from outside.
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def bounding_box_diagonal(V: np.ndarray) -> float:
    """Length of the diagonal of the axis-aligned bounding box of ``V (n, d)``.

    This is the shape's size: every tolerance in bbweights is relative to it.

    >>> bounding_box_diagonal(np.array([[0., 0.], [3., 4.]]))
    5.0
    """
    V = np.asarray(V, dtype=float)
    if len(V) == 0:
        return 0.0
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def simplex_signed_volumes(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(t,) signed areas (triangles in 2-D) or volumes (tetrahedra in 3-D).

    Positive for counter-clockwise triangles and for tetrahedra whose first
    three vertices turn counter-clockwise seen from the fourth's opposite side
    (``det[v1-v0, v2-v0, v3-v0] / 6 > 0``, libigl's convention).
    """
    V = np.asarray(V, dtype=float)
    T = np.asarray(T)
    E = V[T[:, 1:]] - V[T[:, :1]]
    if T.shape[1] == 3:
        return 0.5 * (E[:, 0, 0] * E[:, 1, 1] - E[:, 0, 1] * E[:, 1, 0])
    return np.linalg.det(E) / 6.0


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotation matrices of unit quaternions ``q (k, 4)``, stored ``x y z w``.

    The textbook formula, for unit quaternions (no normalization, no checks:
    :func:`bbweights.deform.quaternions_to_matrices` validates user input).

    >>> (quaternion_matrices(np.array([[0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]])).round(12)[0] + 0.0).tolist()
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    x, y, z, w = np.asarray(q, dtype=float).T
    R = np.empty((len(x), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def point_segment_distance(X: np.ndarray, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances from points to segments, with the closest point's parameter.

    Parameters
    ----------
    X : (n, d) float
        Query points.
    A, B : (d,) or (n, d) float
        Segment end points (broadcast against ``X``).

    Returns
    -------
    dist : (n,) float
        Euclidean distance from each point to its segment.
    t : (n,) float
        Parameter in [0, 1] of the closest point ``A + t (B - A)``.
    """
    X = np.asarray(X, dtype=float)
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    AB = B - A
    denom = np.maximum(np.sum(AB * AB, axis=-1), np.finfo(float).tiny)
    t = np.clip(np.sum((X - A) * AB, axis=-1) / denom, 0.0, 1.0)
    P = A + t[..., None] * AB
    return np.linalg.norm(X - P, axis=-1), t


def point_triangle_barycentric(X: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray]:
    """Distances from points to a triangle's plane region, with barycentric coordinates.

    Parameters
    ----------
    X : (n, 3) float
        Query points.
    A, B, C : (3,) float
        Triangle corners.

    Returns
    -------
    dist : (n,) float
        Distance from each point to the closest point of the (closed) triangle.
    bary : (n, 3) float
        Barycentric coordinates (clamped to the triangle) of that closest point.
    """
    X = np.asarray(X, dtype=float)
    A, B, C = (np.asarray(p, dtype=float) for p in (A, B, C))
    e0, e1 = B - A, C - A
    G = np.array([[e0 @ e0, e0 @ e1], [e0 @ e1, e1 @ e1]])
    rhs = np.stack([(X - A) @ e0, (X - A) @ e1], axis=1)
    uv = np.linalg.solve(G, rhs.T).T
    bary = np.column_stack([1 - uv.sum(axis=1), uv])
    inside = np.all(bary >= 0, axis=1)
    dist = np.full(len(X), np.inf)
    P = bary @ np.stack([A, B, C])
    dist[inside] = np.linalg.norm(X[inside] - P[inside], axis=1)
    # Outside the triangle the closest point lies on an edge.
    out = ~inside
    if out.any():
        best = np.full(out.sum(), np.inf)
        best_bary = np.zeros((out.sum(), 3))
        for (i, j, p, q) in ((0, 1, A, B), (1, 2, B, C), (2, 0, C, A)):
            d, t = point_segment_distance(X[out], p, q)
            better = d < best
            best[better] = d[better]
            nb = np.zeros((better.sum(), 3))
            nb[:, i] = 1 - t[better]
            nb[:, j] = t[better]
            best_bary[better] = nb
        dist[out] = best
        bary[out] = best_bary
    return dist, bary


# Shewchuk's bound on the rounding error of the float orientation determinant, relative to
# |l| + |r| (its two products): beyond it the float sign is the exact sign.
_ORIENTATION_ERROR = (3.0 + 16.0 * 2.0 ** -53) * 2.0 ** -53
# Candidate segment pairs tested at once by segment_intersections (bounds its temporaries).
_PAIR_BLOCK = 1 << 18


def orientation_signs(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(n,) int: the exact sign of the turn ``A -> B -> C`` of 2-D points.

    +1 for a left (counter-clockwise) turn, -1 for a right turn, 0 when the
    three points are collinear. The float determinant decides where its
    rounding cannot have flipped the sign (Shewchuk's first error bound);
    the rest, few in practice, are evaluated in exact rational arithmetic.

    Parameters
    ----------
    A, B, C : (n, 2) float
        The points, row by row.

    >>> orientation_signs([[0., 0], [0, 0]], [[1., 0], [1, 1]], [[0., 1], [2, 2]]).tolist()
    [1, 0]
    """
    from fractions import Fraction

    A, B, C = (np.asarray(p, dtype=float).reshape(-1, 2) for p in (A, B, C))
    left = (B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1])
    right = (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])
    det = left - right
    with np.errstate(invalid="ignore"):
        sign = np.where(det > 0, 1, np.where(det < 0, -1, 0)).astype(np.int64)
        unsure = ~(np.abs(det) > _ORIENTATION_ERROR * (np.abs(left) + np.abs(right)))
    for k in np.flatnonzero(unsure):
        ax, ay, bx, by, cx, cy = (Fraction(float(v)) for v in (*A[k], *B[k], *C[k]))
        exact = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        sign[k] = (exact > 0) - (exact < 0)
    return sign


def segment_intersections(X: np.ndarray, E: np.ndarray) -> np.ndarray:
    """(k, 2) int: the pairs of 2-D segments that meet anywhere but at a shared end.

    Segment ``e`` runs from ``X[E[e, 0]]`` to ``X[E[e, 1]]``. A pair is
    reported when the closed segments share a point, by crossing, touching
    (an end on the other segment) or overlapping, unless they share an end
    index and meet only there; two segments joining the same two indices are
    reported. The segments of a simple polygon give no pair.

    Candidates come from a sweep along x (the pairs whose x-extents overlap,
    in blocks), filtered by their y-extents; each is then decided by exact
    orientation tests (:func:`orientation_signs`), so the answer carries no
    tolerance: segments ``1e-300`` apart do not meet. Cost ``O(e log e)``
    plus the candidates, at most ``e**2 / 2``.

    Parameters
    ----------
    X : (n, 2) float
        Points.
    E : (e, 2) int
        Segments, as index pairs into ``X``.

    Returns
    -------
    pairs : (k, 2) int
        Segment index pairs ``i < j``, sorted lexicographically.

    Examples
    --------
    >>> X = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])
    >>> segment_intersections(X, [[0, 1], [1, 2], [2, 3], [3, 0]]).tolist()  # a square
    []
    >>> segment_intersections(X, [[0, 1], [1, 3], [3, 2], [2, 0]]).tolist()  # a bow tie
    [[1, 3]]
    """
    X = np.asarray(X, dtype=float)
    E = index_array(E, "E", 2, len(X), error=MeshError)
    n = len(E)
    A, B = X[E[:, 0]], X[E[:, 1]]
    lo, hi = np.minimum(A, B), np.maximum(A, B)
    order = np.argsort(lo[:, 0], kind="stable")
    # Sorted by their left ends, segment order[p] overlaps in x exactly order[p + 1:stop[p]].
    stop = np.searchsorted(lo[order, 0], hi[order, 0], side="right")
    count = np.maximum(stop - np.arange(n) - 1, 0)
    found = [np.zeros((0, 2), dtype=np.int64)]
    first = 0
    total = np.cumsum(count)
    while first < n:
        last = max(int(np.searchsorted(total, total[first] - count[first] + _PAIR_BLOCK, side="right")), first + 1)
        p = np.repeat(np.arange(first, last), count[first:last])
        q = concatenated_ranges(np.arange(first, last) + 1, count[first:last])
        i, j = order[p], order[q]
        keep = (lo[i, 1] <= hi[j, 1]) & (lo[j, 1] <= hi[i, 1])
        i, j = i[keep], j[keep]
        found.append(np.column_stack([i, j])[_segments_meet(X, E[i], E[j])])
        first = last
    pairs = np.sort(np.vstack(found), axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _segments_meet(X: np.ndarray, Ei: np.ndarray, Ej: np.ndarray) -> np.ndarray:
    """(k,) bool: whether segments ``Ei`` and ``Ej`` (rows of index pairs, bounding boxes overlapping) meet
    anywhere but at a shared end."""
    same = Ei[:, :, None] == Ej[:, None, :]                      # (k, 2 ends of i, 2 ends of j)
    shared = same.sum(axis=(1, 2))
    meet = shared >= 2
    # No shared end: the classic test, exact; with overlapping boxes, collinear segments meet.
    free = np.flatnonzero(shared == 0)
    a, b, c, d = (X[Ei[free, 0]], X[Ei[free, 1]], X[Ej[free, 0]], X[Ej[free, 1]])
    meet[free] = ((orientation_signs(a, b, c) * orientation_signs(a, b, d) <= 0)
                  & (orientation_signs(c, d, a) * orientation_signs(c, d, b) <= 0))
    # One shared end s: two straight segments from s meet again only when they run along each other.
    one = np.flatnonzero(shared == 1)
    k_i, k_j = np.nonzero(same[one].reshape(-1, 2, 2).any(axis=2))[1], np.nonzero(same[one].any(axis=1))[1]
    s = X[Ei[one, k_i]]
    p = X[Ei[one, 1 - k_i]]
    q = X[Ej[one, 1 - k_j]]
    meet[one] = (orientation_signs(s, p, q) == 0) & (np.einsum("ij,ij->i", p - s, q - s) > 0)
    return meet


def mesh_edges(T: np.ndarray) -> np.ndarray:
    """(e, 2) int: the unique edges of triangles or tetrahedra ``T (t, s)``, each as ``i < j``, sorted.

    >>> mesh_edges(np.array([[0, 1, 2], [0, 2, 3]])).tolist()
    [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    """
    T = np.asarray(T, dtype=np.int64)
    s = T.shape[1]
    a, b = np.triu_indices(s, k=1)
    E = np.sort(np.stack([T[:, a].ravel(), T[:, b].ravel()], axis=1), axis=1)
    return unique_rows(E)


def connected_parts(T: np.ndarray, n: int) -> tuple[int, np.ndarray]:
    """The connected parts of a mesh of ``n`` vertices joined by the edges of its elements ``T (t, s)``.

    Returns ``(count, label)``, ``label (n,)`` the part of each vertex (a vertex in no element is a part
    of its own).

    >>> connected_parts(np.array([[0, 1, 2], [3, 4, 5]]), 7)[0]
    3
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    E = mesh_edges(T)
    A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    count, label = connected_components(A, directed=False)
    return int(count), label


# Columns that neighbor_range reduces at once: its work array holds (2 edges, this many) values, which stays
# in the processor's caches where all of a rig's columns at once would not.
NEIGHBOR_COLUMNS = 8


def neighbor_range(E: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest value among each vertex's edge neighbours, per column.

    Parameters
    ----------
    E : (e, 2) int
        Undirected edges (e.g. :func:`mesh_edges`).
    W : (n, m) float
        Values at the vertices, one column per function.

    Returns
    -------
    lo, hi : (n, m) float
        ``min`` and ``max`` of ``W[u]`` over the neighbours ``u`` of each
        vertex; ``+inf`` and ``-inf`` for a vertex without neighbours.

    >>> lo, hi = neighbor_range(np.array([[0, 1], [1, 2]]), np.array([[0.0], [5.0], [2.0]]))
    >>> lo.ravel().tolist(), hi.ravel().tolist()
    ([5.0, 0.0, 5.0], [5.0, 2.0, 5.0])
    """
    E = np.asarray(E, dtype=np.int64).reshape(-1, 2)
    W = np.asarray(W)
    cols = W[:, None] if W.ndim == 1 else W
    i = np.concatenate([E[:, 0], E[:, 1]])
    j = np.concatenate([E[:, 1], E[:, 0]])
    lo = np.full(cols.shape, np.inf)
    hi = np.full(cols.shape, -np.inf)
    if len(i):
        # Each vertex's neighbours side by side, reduced run by run (ufunc.at is several times slower), a
        # few columns at a time.
        order = np.argsort(i, kind="stable")
        i, j = i[order], j[order]
        starts = run_starts(i)
        at = i[starts]
        for c in range(0, cols.shape[1], NEIGHBOR_COLUMNS):
            values = cols[j, c:c + NEIGHBOR_COLUMNS]
            lo[at, c:c + NEIGHBOR_COLUMNS] = np.minimum.reduceat(values, starts, axis=0)
            hi[at, c:c + NEIGHBOR_COLUMNS] = np.maximum.reduceat(values, starts, axis=0)
    return lo.reshape(W.shape), hi.reshape(W.shape)


def reached_vertices(A, start: np.ndarray, rings: int | None = None) -> np.ndarray:
    """(n,) bool: the vertices joined to any of ``start`` through the stored entries of ``A`` (``start`` included).

    A breadth-first search, one numpy pass per ring, over the graph of the
    sparse ``A (n, n)`` (symmetric, e.g. a mesh's Laplacian), to the end or
    for at most ``rings`` rings (0: ``start`` alone). It tells
    whether every part of a mesh holds a constrained vertex without
    ``scipy.sparse.csgraph``, whose import (it imports ``scipy.sparse.linalg``
    and ``scipy.linalg``) costs 60 ms, a tenth of a ``bbw weights`` run's
    start-up.

    >>> import scipy.sparse as sp
    >>> A = sp.csr_matrix(np.array([[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1]]))
    >>> reached_vertices(A, np.array([1])).tolist()
    [True, True, False, False]
    >>> P = sp.diags([1.0, 1.0], [-1, 1], shape=(5, 5), format="csr")  # a path
    >>> reached_vertices(P, np.array([0]), rings=2).tolist()
    [True, True, True, False, False]
    """
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    indptr, nbr = A.indptr.astype(np.int64), A.indices
    reached = np.zeros(A.shape[0], dtype=bool)
    frontier = np.unique(np.asarray(start, dtype=np.int64))
    reached[frontier] = True
    for _ in range(A.shape[0] if rings is None else int(rings)):
        if not frontier.size:
            break
        ring = nbr[concatenated_ranges(indptr[frontier], indptr[frontier + 1] - indptr[frontier])]
        ring = ring[~reached[ring]]
        reached[ring] = True
        frontier = np.unique(ring)
    return reached


def close_pairs(A: np.ndarray, B: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair of points ``A[i]``, ``B[j]`` at most ``r`` apart: ``(i, j, distance)``, sorted by ``(i, j)``.

    For small radii (points merged or found coincident within a tolerance):
    the points are binned in a grid of cells at least ``r`` wide, and only
    the 3 ** d cells around each point of ``A`` are searched; a radius near
    the points' spacing or above would make the candidates many. Plain
    numpy, so that meshing a surface needs no ``scipy.spatial`` (80 ms to
    import, with ``scipy.linalg``).

    Parameters
    ----------
    A : (p, d) float
        Points, d = 2 or 3.
    B : (q, d) float
        Points.
    r : float
        The largest distance, ``r >= 0``.

    >>> i, j, dist = close_pairs(np.array([[0.0, 0], [1, 1]]), np.array([[1, 1.1], [0, 0], [5, 5]]), 0.2)
    >>> i.tolist(), j.tolist(), np.round(dist, 12).tolist()
    ([0, 1], [1, 0], [0.0, 0.1])
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    none = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if len(A) == 0 or len(B) == 0:
        return none
    d = A.shape[1]
    lo = np.minimum(A.min(axis=0), B.min(axis=0))
    extent = float(np.max(np.maximum(A.max(axis=0), B.max(axis=0)) - lo))
    # Cells of at least r, and few enough per axis (2**20) that a cell's code fits one int64.
    h = max(float(r), extent / 2.0**20, np.finfo(float).tiny)
    cA = np.floor((A - lo) / h).astype(np.int64) + 1  # from 1, so that the neighbouring cells' stay >= 0
    cB = np.floor((B - lo) / h).astype(np.int64) + 1
    K = int(max(cA.max(), cB.max())) + 2

    def code(c):
        return np.ravel_multi_index(tuple(c.T), (K,) * d)

    codes = code(cB)
    order = np.argsort(codes, kind="stable")
    sorted_codes = codes[order]
    ii, jj = [], []
    for off in np.stack(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij"), -1).reshape(-1, d):
        q = code(cA + off)
        first = np.searchsorted(sorted_codes, q, "left")
        count = np.searchsorted(sorted_codes, q, "right") - first
        if not count.any():
            continue
        ii.append(np.repeat(np.arange(len(A)), count))
        jj.append(order[concatenated_ranges(first, count)])
    if not ii:
        return none
    i, j = np.concatenate(ii), np.concatenate(jj)
    dist = np.linalg.norm(A[i] - B[j], axis=1)
    keep = dist <= r
    i, j, dist = i[keep], j[keep], dist[keep]
    key = np.lexsort((j, i))
    return i[key], j[key], dist[key]


def enclosed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """The volume a closed, consistently oriented triangle surface ``(V (n, 3), F (f, 3))`` encloses.

    The divergence theorem over the triangles, with the vertices centred first (the sum is the same
    for a closed surface, with less cancellation); the absolute value, so either orientation will do.

    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> enclosed_volume(V, np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]))
    0.16666666666666666
    """
    X = np.asarray(V, dtype=float)
    X = (X - X.mean(axis=0))[np.asarray(F)]
    return abs(float(np.einsum("ij,ij->i", X[:, 0], np.cross(X[:, 1], X[:, 2])).sum())) / 6.0


def boundary_faces(T: np.ndarray, V: np.ndarray | None = None) -> np.ndarray:
    """Boundary triangles of a tet mesh: faces used by exactly one tet, oriented outward.

    Parameters
    ----------
    T : (t, 4) int
        Tetrahedra (0-based vertex indices).
    V : (n, 3) float or None
        Vertex positions. When given, each tet's orientation is read from its
        signed volume, so inverted tets still give outward faces; None assumes
        every tet is positively oriented (``det[v1-v0, v2-v0, v3-v0] > 0``).

    Returns
    -------
    (f, 3) int
        Boundary faces, counter-clockwise seen from outside, in the order of
        the tets they come from. Faces shared by three or more tets
        (non-manifold) are interior and left out.

    Raises
    ------
    MeshError
        ``T`` not of shape (t, 4) with valid indices, or ``V`` not (n, 3).

    Examples
    --------
    >>> boundary_faces([[0, 1, 2, 3]]).tolist()
    [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]
    """
    if V is not None:
        V = np.asarray(V, dtype=float)
        if V.ndim != 2 or V.shape[1] != 3:
            raise MeshError(f"V must have shape (n, 3), got {V.shape}")
    if T is None or np.asarray(T).ndim != 2:
        raise MeshError(f"T must have shape (k, 4), got {np.shape(T)}")
    T = index_array(T, "T", 4, None if V is None else len(V), error=MeshError)
    if V is not None and len(T):
        E = V[T[:, 1:]] - V[T[:, :1]]
        inverted = np.linalg.det(E) < 0
        T = T.copy()
        T[inverted] = T[inverted][:, [0, 2, 1, 3]]
    faces = T[:, _TET_FACES].reshape(-1, 3)
    if len(faces) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    _, first, counts = unique_rows(np.sort(faces, axis=1), return_index=True, return_counts=True)
    return faces[np.sort(first[counts == 1])]
