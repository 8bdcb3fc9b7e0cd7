"""Natural-neighbour (Sibson) coordinates of point handles, exact in 2-D and 3-D (Sibson 1980)."""
from __future__ import annotations

import time

import numpy as np

from ..errors import InputError, RigError
from ..geometry import bounding_box_diagonal
from ..rig import Rig, joints_in
from .registry import Method, register
from .result import WeightsResult

CHUNK = 2048  # points per vectorised block (bounds the (chunk, facets, d) temporaries)


def natural_neighbor_weights(V: np.ndarray, rig: Rig, margin: float = 10.0, tol: float = 1e-6) -> WeightsResult:
    """Sibson's coordinates of the point handles: the share of each handle's Voronoi cell a point steals.

    Insert ``x`` into the Voronoi diagram of the handles ``p_j``: its cell
    ``V(x)`` is made of the pieces ``V(x) & V_j`` it takes from the handles'
    cells, and ``w_j(x) = |V(x) & V_j| / |V(x)|`` (areas in 2-D, volumes in
    3-D). Inside ``V_j`` the nearest handle is ``p_j``, so the piece is
    ``V_j & {y : |y - x| <= |y - p_j|}``: one convex cell cut by one
    bisector. The cells are built once (scipy's ``HalfspaceIntersection``
    and ``ConvexHull``); the cut measure, for every point at once, is
    ``1/d sum_f h_f |f & H|`` over the cell's facets ``f``, with ``h_f`` the
    signed height of the midpoint of ``x`` and ``p_j`` over ``f``'s plane
    (that point lies on the cut, so the new facet adds nothing) and
    ``|f & H|`` the part of the simplex facet on ``x``'s side, in closed form.
    The result is exact up to rounding, in 2-D and 3-D alike, with no loop
    over the points.

    Cells are clipped to a box ``B``: the bounding box of ``V`` and the
    handles grown by ``margin`` times its diagonal on every side. Outside the
    convex hull of the handles ``V(x)`` is unbounded and Sibson's weights are
    not defined; there these are the weights of the clipped diagram,
    ``|V(x) & V_j & B| / |V(x) & B|``, which still lie in [0, 1] and sum to
    one over the real handles, and depend (mildly) on ``margin``. Inside the
    hull they are Sibson's exactly wherever ``V(x)`` lies in ``B`` (all but
    points very close to the hull's boundary, whose cells reach far out);
    there they reproduce linear functions, ``sum_j w_j p_j = x``.

    Parameters
    ----------
    V : (n, d) float
        Query points, usually mesh vertices (d = 2 or 3).
    rig : Rig
        Point handles only (distinct positions); a 3-column rig on 2-D points
        uses its first two columns.
    margin : float
        How far the clipping box extends beyond the points and handles, in
        units of their bounding-box diagonal (> 0).
    tol : float
        Distance, relative to that diagonal, within which a point counts as
        lying on a handle (it gets that handle's column exactly).

    Returns
    -------
    WeightsResult
        ``weights == raw`` of shape (n, p); ``energy`` NaN;
        ``info["outside_hull"]``: how many points lie outside the handles'
        convex hull (their weights depend on the box).

    Raises
    ------
    RigError
        Bones or cages in the rig, two handles at one position, a rig of
        another dimension.
    InputError
        ``margin <= 0``.

    Examples
    --------
    >>> square = Rig(joints=[[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> r = natural_neighbor_weights(np.array([[0.5, 0.5], [1.0, 1.0]]), square)
    >>> np.round(r.weights, 6).tolist()
    [[0.25, 0.25, 0.25, 0.25], [0.0, 0.0, 1.0, 0.0]]
    """
    t0 = time.perf_counter()
    V = np.asarray(V, dtype=float)
    if len(rig.bones) or len(rig.cage_edges) or len(rig.cage_faces):
        raise RigError("natural-neighbour coordinates take point handles only, but the rig has "
                       + ", ".join(k for k, a in (("bones", rig.bones), ("cage edges", rig.cage_edges),
                                                  ("cage faces", rig.cage_faces)) if len(a)))
    if not margin > 0:
        raise InputError(f"margin must be > 0, got {margin!r}")
    Cp = joints_in(V, rig)[rig.point_handles]
    n, d = V.shape
    p = len(Cp)
    both = np.vstack([V, Cp])
    diag = max(bounding_box_diagonal(both), np.finfo(float).tiny)
    eps = tol * diag
    gap = np.linalg.norm(Cp[:, None] - Cp[None], axis=2)
    np.fill_diagonal(gap, np.inf)
    if p > 1 and gap.min() <= eps:
        i, j = np.unravel_index(np.argmin(gap), gap.shape)
        raise RigError(f"point handles {min(i, j)} and {max(i, j)} are at the same position; "
                       "natural-neighbour coordinates need distinct handles")
    lo, hi = both.min(axis=0) - margin * diag, both.max(axis=0) + margin * diag

    dh = np.linalg.norm(V[:, None] - Cp[None], axis=2)
    on = dh.min(axis=1) <= eps
    W = np.zeros((n, p))
    W[np.flatnonzero(on), np.argmin(dh[on], axis=1)] = 1.0
    off = np.flatnonzero(~on)
    if p == 1:
        W[off] = 1.0
    elif len(off):
        cells = [_cell(Cp, j, lo, hi) for j in range(p)]
        for start in range(0, len(off), CHUNK):
            rows = off[start:start + CHUNK]
            X = V[rows]
            stolen = np.column_stack([_stolen(X, Cp[j], *cells[j]) for j in range(p)])
            W[rows] = stolen / stolen.sum(axis=1, keepdims=True)
    return WeightsResult(weights=W, raw=W, method="natural-neighbors", energy=np.full(p, np.nan),
                         seconds=time.perf_counter() - t0,
                         info={"outside_hull": _outside_hull(V, Cp), "box": (lo, hi)})


def _cell(C: np.ndarray, j: int, lo: np.ndarray, hi: np.ndarray) -> tuple:
    """The Voronoi cell of ``C[j]`` clipped to the box, as simplex facets.

    Returns ``corners (f, d, d)`` (each facet's vertices), ``normals (f, d)``
    and ``offsets (f,)`` (the cell is ``normals @ y + offsets <= 0``) and
    ``sizes (f,)`` (facet lengths in 2-D, areas in 3-D).
    """
    from scipy.spatial import ConvexHull, HalfspaceIntersection

    d = C.shape[1]
    others = np.delete(C, j, axis=0)
    # Bisectors (y - (c_j + c_k)/2) . (c_k - c_j) <= 0, unit normals for conditioning, then the box.
    a = others - C[j]
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = -np.einsum("kd,kd->k", a, (others + C[j]) / 2)
    eye = np.eye(d)
    halfspaces = np.vstack([np.column_stack([a, b]), np.column_stack([eye, -hi]), np.column_stack([-eye, lo])])
    corners = HalfspaceIntersection(halfspaces, C[j]).intersections
    hull = ConvexHull(corners)
    F = corners[hull.simplices]
    E = F[:, 1:] - F[:, :1]
    if d == 2:
        sizes = np.linalg.norm(E[:, 0], axis=1)
    else:
        sizes = 0.5 * np.linalg.norm(np.cross(E[:, 0], E[:, 1]), axis=1)
    return F, hull.equations[:, :d], hull.equations[:, d], sizes


def _stolen(X: np.ndarray, c: np.ndarray, corners, normals, offsets, sizes) -> np.ndarray:
    """(n,) measure of ``cell & {y : |y - x| <= |y - c|}`` for every point ``x`` of ``X``."""
    d = X.shape[1]
    a = c - X                        # the cut is s(y) = (y - mid) . a <= 0
    mid = (X + c) / 2
    s = np.einsum("fkd,nd->nfk", corners, a) - np.einsum("nd,nd->n", mid, a)[:, None, None]
    height = -(mid @ normals.T + offsets)
    return (height * sizes * _negative_fraction(s)).sum(axis=1) / d


def _negative_fraction(s: np.ndarray) -> np.ndarray:
    """Share of each segment (``s (..., 2)``) or triangle (``s (..., 3)``) where the linear ``s`` is < 0.

    ``s`` holds the values at the corners. A segment with one corner below
    zero keeps ``s0 / (s0 - s1)`` of its length; a triangle with one corner
    below zero keeps the corner's small triangle, ``t1 t2`` with
    ``t = s0 / (s0 - s_i)``; with two, all but the other corner's one.
    """
    s = np.sort(s, axis=-1)
    below = (s < 0).sum(axis=-1)
    k = s.shape[-1]
    out = (below == k).astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        if k == 2:
            part = s[..., 0] / (s[..., 0] - s[..., 1])
            out = np.where(below == 1, part, out)
        else:
            one = (s[..., 0] / (s[..., 0] - s[..., 1])) * (s[..., 0] / (s[..., 0] - s[..., 2]))
            two = 1 - (s[..., 2] / (s[..., 2] - s[..., 0])) * (s[..., 2] / (s[..., 2] - s[..., 1]))
            out = np.where(below == 1, one, np.where(below == 2, two, out))
    return out


def _outside_hull(V: np.ndarray, C: np.ndarray) -> int:
    """How many points of ``V`` lie outside the convex hull of ``C`` (all of them if it is flat)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        eq = ConvexHull(C).equations
    except (QhullError, ValueError):
        return len(V)
    scale = max(bounding_box_diagonal(C), np.finfo(float).tiny)
    return int(np.sum((V @ eq[:, :-1].T + eq[:, -1]).max(axis=1) > 1e-9 * scale))


register(Method("natural-neighbors", lambda inp: natural_neighbor_weights(inp.vertices, inp.rig),
                "natural-neighbour (Sibson) coordinates of point handles: Voronoi areas stolen",
                handles=("points",), bounded=True))
