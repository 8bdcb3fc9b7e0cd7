"""Weights of a domain carried to points that are not its vertices.

A domain that does not keep the input's vertices (a carved volume, a surface
with pieces left out) gives them weights through a sparse matrix ``R`` with
barycentric rows: ``W_input = R @ W_domain``. Each row is the point's
barycentric coordinates in the tetrahedron that contains it, or in the
boundary triangle nearest to it, so the rows are non-negative and sum to one,
and weights in [0, 1] that sum to one stay so.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._arrays import concatenated_ranges, run_starts, runs


def triangle_barycentric(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(k, 3) barycentric coordinates of points ``P`` in the planes of triangles ``A, B, C`` (each (k, 3)).

    A degenerate triangle gives its first corner the whole weight.

    >>> triangle_barycentric(np.array([[0.25, 0.25, 0.0]]), np.zeros((1, 3)), np.array([[1., 0, 0]]),
    ...                      np.array([[0., 1, 0]])).tolist()
    [[0.5, 0.25, 0.25]]
    """
    v0, v1, v2 = B - A, C - A, P - A
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    ok = den > 1e-300
    den = np.where(ok, den, 1.0)
    v = np.where(ok, (d11 * d20 - d01 * d21) / den, 0.0)
    w = np.where(ok, (d00 * d21 - d01 * d20) / den, 0.0)
    return np.column_stack([1.0 - v - w, v, w])


#: :func:`locate_in_simplices` on triangles: the grid's cells grow until the triangles' boxes cover at most
#: this many cells on average.
BOX_CELLS = 16


def _boxed_candidates(P: np.ndarray, X: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """``(owner, simplex)``: for each point of ``X (k, d)``, every simplex of ``P (t, d + 1, d)`` whose box holds it.

    The boxes are grown by the barycentric slack ``tol`` (a point with no
    coordinate below ``-tol`` lies within ``tol`` times the simplex's
    altitude of it) and put on a uniform grid of cells about as large as the
    median box, or larger where the boxes would cover more than
    ``BOX_CELLS`` cells each on average; ``owner`` is sorted.
    """
    t, _, d = P.shape
    if t == 0 or len(X) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    lo, hi = P.min(axis=1), P.max(axis=1)
    extent = (hi - lo).max(axis=1)
    pad = (2.0 * tol) * extent[:, None] + 4.0 * np.finfo(float).eps * np.abs(P).max(axis=1)
    lo, hi = lo - pad, hi + pad
    origin, top = lo.min(axis=0), hi.max(axis=0)
    cell = float(np.median(extent))
    if not cell > 0:
        cell = float((top - origin).max()) or 1.0
    while True:
        a = np.floor((lo - origin) / cell).astype(np.int64)
        span = np.floor((hi - origin) / cell).astype(np.int64) - a + 1
        covered = np.prod(span, axis=1)
        if covered.sum() <= BOX_CELLS * t + 1024:
            break
        cell *= 2.0
    shape = tuple(int(v) for v in np.floor((top - origin) / cell).astype(np.int64) + 1)
    simplex = np.repeat(np.arange(t), covered)
    rest = concatenated_ranges(0, covered)
    coords, spans = a[simplex], span[simplex]
    for axis in range(d):  # each box's cells, counted through its span
        coords[:, axis] += rest % spans[:, axis]
        rest //= spans[:, axis]
    ids = np.ravel_multi_index(tuple(coords.T), shape)
    order = np.argsort(ids, kind="stable")
    ids, simplex = ids[order], simplex[order]
    q = np.floor((X - origin) / cell).astype(np.int64)
    on = ((q >= 0) & (q < np.array(shape)) & np.isfinite(X)).all(axis=1)
    qid = np.full(len(X), -1, dtype=np.int64)
    qid[on] = np.ravel_multi_index(tuple(q[on].T), shape)
    first = np.searchsorted(ids, qid, side="left")
    count = np.where(on, np.searchsorted(ids, qid, side="right") - first, 0)
    return np.repeat(np.arange(len(X)), count), simplex[concatenated_ranges(first, count)]


def locate_in_tetrahedra(V: np.ndarray, T: np.ndarray, X: np.ndarray, tol: float = 1e-10
                         ) -> tuple[np.ndarray, np.ndarray]:
    """The tetrahedron containing each point, and its barycentric coordinates: :func:`locate_in_simplices` in 3-D.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> tet, bary = locate_in_tetrahedra(V, np.array([[0, 1, 2, 3]]), np.array([[0.1, 0.2, 0.3], [2, 2, 2]]))
    >>> tet.tolist(), np.round(bary[0], 12).tolist()
    ([0, -1], [0.4, 0.1, 0.2, 0.3])
    """
    return locate_in_simplices(V, T, X, tol)


def locate_in_simplices(V: np.ndarray, T: np.ndarray, X: np.ndarray, tol: float = 1e-10
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The simplex (triangle in 2-D, tetrahedron in 3-D) containing each point, and the point's barycentrics in it.

    Candidates on triangles are every triangle whose bounding box holds the
    point (from a grid of the boxes); on tetrahedra, the tetrahedra around
    the point's nearest vertex (a tree of the vertices), then around its 4
    and 16 nearest, and last every tetrahedron. (The grid needs no tree,
    so no import of scipy.spatial, which costs more than locating a small
    mesh's points; tetrahedra's boxes cover more cells, and the tree is the
    faster there: docs/messy-meshes.md.) A point is in a simplex when no
    barycentric coordinate is below ``-tol``, and among several candidates
    (a point on a shared face) the one whose smallest coordinate is largest
    wins, the lowest index on ties. In one call the result
    depends on the points' positions only, so coincident points get the
    same answer.

    Parameters
    ----------
    V : (n, d) float
        Vertices (d = 2 or 3).
    T : (t, d + 1) int
        Non-degenerate simplices.
    X : (k, d) float
        Query points.
    tol : float
        Slack on the barycentric coordinates (points on shared faces).

    Returns
    -------
    simplex : (k,) int
        The containing simplex, -1 where none was found.
    bary : (k, d + 1) float
        Barycentric coordinates in it (zero where none was found).

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [0, 1], [1, 1]])
    >>> tri, bary = locate_in_simplices(V, np.array([[0, 1, 2], [1, 3, 2]]), np.array([[0.75, 0.5], [2, 2]]))
    >>> tri.tolist(), np.round(bary[0], 12).tolist()
    ([1, -1], [0.5, 0.25, 0.25])
    """
    X = np.asarray(X, dtype=float)
    T = np.asarray(T, dtype=np.int64)
    P = V[T]
    Minv = np.linalg.inv(np.transpose(P[:, 1:] - P[:, :1], (0, 2, 1)))  # rows: gradients of lambda_1..3
    corners = T.shape[1]
    tet = np.full(len(X), -1, dtype=np.int64)
    bary = np.zeros((len(X), corners))

    def settle(queries: np.ndarray, cand: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """Assign each query its best candidate; returns the queries left without one."""
        lam = np.einsum("kij,kj->ki", Minv[cand], X[queries[owner]] - P[cand, 0])
        lam = np.column_stack([1.0 - lam.sum(axis=1), lam])
        worst = lam.min(axis=1)
        # Per query (owner runs are contiguous and in order): the largest smallest coordinate, then the
        # lowest simplex index among the candidates that reach it.
        start, run = runs(owner)
        best = np.fmax.reduceat(worst, start) if len(start) else worst[:0]  # fmax: a NaN loses, as in a sort
        at_best = np.where(worst == best[run], cand, np.iinfo(np.int64).max)
        lowest = np.minimum.reduceat(at_best, start) if len(start) else cand[:0]
        chosen = np.flatnonzero((at_best == lowest[run]) & (worst == best[run]))
        first = chosen[run_starts(owner[chosen])]
        good = first[worst[first] >= -tol]
        tet[queries[owner[good]]] = cand[good]
        bary[queries[owner[good]]] = lam[good]
        found = np.zeros(len(queries), dtype=bool)
        found[owner[good]] = True
        return queries[~found]

    todo = np.arange(len(X))
    if corners == 3:
        # Every triangle whose bounding box (grown by the slack) holds the point: the best among all that
        # can hold it, so no later candidates.
        owner, cand = _boxed_candidates(P, X, tol)
        settle(todo, cand, owner)
        return tet, bary
    from scipy.spatial import cKDTree

    # Each vertex's simplices, a run of tet_of: the candidates around the nearest vertices.
    flat = T.ravel()
    tet_of = np.argsort(flat, kind="stable") // corners
    counts = np.bincount(flat, minlength=len(V))
    starts = np.cumsum(counts) - counts
    tree = cKDTree(V)
    for k in (1, 4, 16):
        if not todo.size:
            break
        kk = min(k, len(V))
        _, nn = tree.query(X[todo], k=kk)
        nn = np.asarray(nn).reshape(len(todo), kk)
        verts = nn.ravel()
        owner = np.repeat(np.repeat(np.arange(len(todo)), kk), counts[verts])
        cand = tet_of[concatenated_ranges(starts[verts], counts[verts])]
        todo = settle(todo, cand, owner)
    step = max(1, 2_000_000 // max(len(T), 1))
    for s0 in range(0, len(todo), step):  # the last few: every tetrahedron
        chunk = todo[s0:s0 + step]
        settle(chunk, np.tile(np.arange(len(T)), len(chunk)), np.repeat(np.arange(len(chunk)), len(T)))
    return tet, bary


def closest_point_rows(X: np.ndarray, V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest point of the triangles ``(V, F)`` to each point of ``X``, as barycentric rows.

    Returns
    -------
    cols : (k, 3) int
        The corners of each point's nearest triangle.
    vals : (k, 3) float
        Barycentric coordinates of the nearest point in it (non-negative, summing to one).
    distance : (k,) float
        Distance to that point.
    """
    from .triangle_tree import TriangleTree

    X = np.asarray(X, dtype=float)
    distance, face, point = TriangleTree(V, F).closest_points(X)
    tri = F[face]
    lam = np.clip(triangle_barycentric(point, V[tri[:, 0]], V[tri[:, 1]], V[tri[:, 2]]), 0.0, None)
    lam /= np.maximum(lam.sum(axis=1, keepdims=True), 1e-300)
    return tri, lam, distance


def rows_matrix(cols: np.ndarray, vals: np.ndarray, n: int) -> sp.csr_matrix:
    """``(k, n)`` CSR matrix with row ``i`` holding ``vals[i]`` at ``cols[i]`` (duplicates summed, zeros dropped)."""
    k, w = cols.shape
    M = sp.csr_matrix((vals.ravel(), (np.repeat(np.arange(k), w), cols.ravel())), shape=(k, n))
    M.sum_duplicates()
    M.eliminate_zeros()
    return M
