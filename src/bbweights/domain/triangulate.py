"""2-D meshing with the handles embedded, through Shewchuk's Triangle.

Every point handle becomes a mesh vertex at its exact coordinates and every
bone and cage edge becomes a chain of mesh edges (Triangle may split a chain
with Steiner points that lie on it). Input points always keep their indices:
they are the first vertices of the output, in input order, so values computed
on the new mesh map back to the input one-to-one.
"""
from __future__ import annotations

import warnings
from typing import Callable

import numpy as np

from .._arrays import unique_rows
from .._optional import require
from ..errors import MeshError, RigError
from ..geometry import bounding_box_diagonal, close_pairs, point_segment_distance
from .inside import even_odd_inside_2d, winding_number_2d
from .validate import check_vertices, boundary_edges, orient_triangles_2d, validate_mesh

# Points closer than this fraction of the shape's diagonal to a vertex are that vertex (handle
# files often round vertex coordinates to about 1e-7 of the size);
# that close to a boundary segment they are on it.
SNAP_TOLERANCE = 1e-6

# Default largest triangle area: (diagonal / DEFAULT_AREA_DIVISOR) ** 2.
DEFAULT_AREA_DIVISOR = 40.0

# Triangle's quality meshes (30 degrees) with an area bound hold about this many triangles per
# ``area / max_area`` (1.58 on a square at 1e5 to 2.5e6 times its area), and take about this many bytes
# per triangle at their peak (Triangle's own structures, the arrays it returns and their checks:
# 490 to 370 from 158,000 to 4,000,000 triangles). The memory check before meshing uses both.
TRIANGLES_PER_AREA_BOUND = 1.6
MESHING_BYTES_PER_TRIANGLE = 450


def _number(x: float) -> str:
    # Triangle's switch parser reads digits and '.', not exponents.
    return np.format_float_positional(float(x), trim="-")


def _joints_2d(rig, diag: float) -> np.ndarray:
    """The rig's joints in the plane; a third column must be constant."""
    C = rig.joints
    if C.shape[1] == 3:
        spread = float(np.ptp(C[:, 2]))
        if spread > SNAP_TOLERANCE * max(diag, bounding_box_diagonal(C)):
            raise RigError(f"rig: a 2-D shape needs planar joints, but the joints' z ranges over "
                           f"{spread:.6g}")
        C = C[:, :2]
    return C


class _PSLG:
    """A planar straight-line graph being grown with handle vertices and segments."""

    def __init__(self, points: np.ndarray, segments: np.ndarray,
                 inside: Callable[[np.ndarray], np.ndarray], diag: float):
        self.points = [np.asarray(points, dtype=float)]
        self.n = len(points)
        self.boundary = np.asarray(segments, dtype=np.int64).reshape(-1, 2)
        self.P = self.points[0][self.boundary[:, 0]]
        self.Q = self.points[0][self.boundary[:, 1]]
        self.inside = inside
        self.tol = SNAP_TOLERANCE * diag
        self.segments: list[tuple[int, int]] = []

    def _all_points(self) -> np.ndarray:
        if len(self.points) > 1:
            self.points = [np.vstack(self.points)]
        return self.points[0]

    def boundary_distance(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        if len(self.boundary) == 0:
            return np.full(len(X), np.inf)
        d, _ = point_segment_distance(X[:, None, :], self.P[None], self.Q[None])
        return d.min(axis=1)

    def vertex(self, x: np.ndarray, force: bool = False) -> int | None:
        """Index of the vertex at ``x``: an existing one within tolerance, or a new one.

        Points outside the shape (and not on its boundary) give None unless ``force``.
        """
        X = self._all_points()
        dist = np.linalg.norm(X - x, axis=1)
        i = int(np.argmin(dist))
        if dist[i] <= self.tol:
            return i
        if not force and self.boundary_distance(x)[0] > self.tol \
                and not bool(self.inside(x[None, :])[0]):
            return None
        self.points.append(np.asarray(x, dtype=float)[None, :])
        self.n += 1
        return self.n - 1

    def add_chain(self, A: np.ndarray, B: np.ndarray, what: str) -> None:
        """Add the parts of segment A-B inside the shape as constrained segments."""
        r = B - A
        length = float(np.linalg.norm(r))
        q = self.Q - self.P
        w = self.P - A
        denom = r[0] * q[:, 1] - r[1] * q[:, 0]
        cw_q = w[:, 0] * q[:, 1] - w[:, 1] * q[:, 0]
        cw_r = w[:, 0] * r[1] - w[:, 1] * r[0]
        scale = length * np.linalg.norm(q, axis=1)
        crossing = np.abs(denom) > 1e-12 * scale
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(crossing, cw_q / denom, np.nan)
            u = np.where(crossing, cw_r / denom, np.nan)
        hits = [t[crossing & (u >= -1e-12) & (u <= 1 + 1e-12)]]
        # Boundary segments along the bone: their end points bound the pieces.
        along = ~crossing & (np.abs(cw_r) <= self.tol * length)
        if along.any():
            hits += [(w[along] @ r) / length ** 2, ((self.Q[along] - A) @ r) / length ** 2]
        ts = np.concatenate([[0.0, 1.0], *hits])
        ts = np.unique(np.clip(ts[np.isfinite(ts)], 0.0, 1.0))
        ts = ts[np.concatenate([[True], np.diff(ts) * length > self.tol])]
        if ts[-1] != 1.0:
            ts[-1] = 1.0
        mids = A + 0.5 * (ts[:-1] + ts[1:])[:, None] * r
        keep = (self.boundary_distance(mids) <= self.tol) | self.inside(mids)
        if not keep.any():
            raise RigError(f"rig: {what} lies entirely outside the shape")
        if not keep.all():
            frac = float(np.sum(np.diff(ts)[keep]))
            warnings.warn(f"{what} leaves the shape: only {100 * frac:.1f}% of its length lies "
                          f"inside, so it is clipped to the inside part", UserWarning, stacklevel=4)
        for k in np.flatnonzero(keep):
            i = self.vertex(A + ts[k] * r, force=True)
            j = self.vertex(A + ts[k + 1] * r, force=True)
            if i != j:
                self.segments.append((i, j))

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """All points and segments: the boundary's then the handles', split at points on them."""
        X = self._all_points()
        S = self.boundary
        if self.segments:
            S = np.vstack([S, np.array(self.segments, dtype=np.int64)])
        S = _split_at_points(X, S, self.tol)
        S = S[S[:, 0] != S[:, 1]]
        _, first = unique_rows(np.sort(S, axis=1), return_index=True)
        return X, S[np.sort(first)]


def _split_at_points(X: np.ndarray, S: np.ndarray, tol: float) -> np.ndarray:
    """Split segments at the points lying on them (within ``tol``), keeping their order.

    Triangle can loop forever refining around a vertex a hair's breadth off a
    segment; running the segment through the vertex removes the sliver.
    """
    from scipy.spatial import cKDTree

    if len(S) == 0:
        return S
    A, B = X[S[:, 0]], X[S[:, 1]]
    radius = 0.5 * np.linalg.norm(B - A, axis=1) + tol
    near = cKDTree(X).query_ball_point(0.5 * (A + B), radius, return_sorted=False)
    counts = np.fromiter((len(c) for c in near), dtype=np.int64, count=len(S))
    seg = np.repeat(np.arange(len(S)), counts)
    k = np.fromiter((i for c in near for i in c), dtype=np.int64, count=int(counts.sum()))
    d, t = point_segment_distance(X[k], A[seg], B[seg])
    hit = (d <= tol) & (k != S[seg, 0]) & (k != S[seg, 1]) & (t > 0) & (t < 1)
    if not hit.any():
        return S
    seg, k, t = seg[hit], k[hit], t[hit]
    order = np.lexsort((t, seg))
    seg, k = seg[order], k[order]
    first = np.concatenate([[True], seg[1:] != seg[:-1]])
    last = np.concatenate([seg[1:] != seg[:-1], [True]])
    prev = np.where(first, S[seg, 0], np.roll(k, 1))
    pieces = np.vstack([np.column_stack([prev, k]), np.column_stack([k[last], S[seg[last], 1]])])
    untouched = np.ones(len(S), bool)
    untouched[seg] = False
    return np.vstack([S[untouched], pieces])


def _embed_rig(pslg: _PSLG, rig) -> None:
    if rig is None:
        return
    diag = pslg.tol / SNAP_TOLERANCE
    C = _joints_2d(rig, diag)
    names = rig.handle_names()
    for col, j in enumerate(rig.point_handles):
        if pslg.vertex(C[j]) is None:
            raise RigError(f"rig: {names[col]} at {C[j].tolist()} lies outside the shape")
    for e, (a, b) in enumerate(rig.bones):
        pslg.add_chain(C[a], C[b], f"bone {e} (joints {int(a)} -> {int(b)})")
    for e, (a, b) in enumerate(rig.cage_edges):
        pslg.add_chain(C[a], C[b], f"cage edge {e} (joints {int(a)} -> {int(b)})")


def _triangulate(points: np.ndarray, segments: np.ndarray, holes: np.ndarray | None,
                 inside: Callable[[np.ndarray], np.ndarray], max_area: float | None,
                 min_angle: float | None) -> tuple[np.ndarray, np.ndarray]:
    triangle = require("triangle", feature="2-D meshing")
    pslg = {"vertices": points, "segments": segments}
    area = None
    if holes is None:
        # Seed a hole in every triangle of a plain constrained triangulation that lies
        # outside the shape: Triangle then eats exactly the holes.
        coarse = triangle.triangulate(pslg, "p")
        tri = coarse.get("triangles", np.zeros((0, 3), np.int64))
        centroids = coarse["vertices"][tri].mean(axis=1) if len(tri) else np.zeros((0, 2))
        kept = inside(centroids) if len(centroids) else np.zeros(0, bool)
        holes = centroids[~kept]
        area = _area(coarse["vertices"], np.asarray(tri)[kept]) if len(tri) else 0.0
    if len(holes):
        pslg["holes"] = np.asarray(holes, dtype=float)
    opts = "p"
    if min_angle:
        if not 0 < min_angle <= 34:
            raise MeshError(f"min_angle must be in (0, 34] degrees (Triangle may not terminate "
                            f"beyond), got {min_angle}")
        opts += "q" + _number(min_angle)
    if max_area is not None:
        if not max_area > 0:
            raise MeshError(f"max_area must be positive, got {max_area}")
        opts += "a" + _number(max_area)
        if area is None:  # the region's area, from the plain constrained triangulation Triangle keeps
            coarse = triangle.triangulate(pslg, "p")
            area = _area(coarse["vertices"], np.asarray(coarse.get("triangles", np.zeros((0, 3), np.int64))))
        _check_meshing_memory(area, max_area)
    out = triangle.triangulate(pslg, opts)
    V = np.asarray(out["vertices"], dtype=float)
    F = np.asarray(out.get("triangles", np.zeros((0, 3))), dtype=np.int64)
    if len(F) == 0:
        raise MeshError("the outline encloses no area: Triangle produced no triangles")
    if len(V) < len(points) or not np.array_equal(V[:len(points)], points):
        raise MeshError("Triangle moved or dropped input points; check for coincident points")
    validate_mesh(V, F)
    return V, orient_triangles_2d(V, F)


def _area(V: np.ndarray, F: np.ndarray) -> float:
    """Total (unsigned) area of triangles ``F (f, 3)`` over ``V (n, 2)``."""
    if len(F) == 0:
        return 0.0
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(0.5 * np.abs((B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])).sum())


def _check_meshing_memory(area: float, max_area: float) -> None:
    """Refuse (ResourceError) a mesh of ``area`` at ``max_area`` whose triangles would not fit in memory."""
    from ..resources import require_memory

    triangles = TRIANGLES_PER_AREA_BOUND * area / max_area
    require_memory(triangles * MESHING_BYTES_PER_TRIANGLE,
                   f"meshing about {triangles:,.0f} triangles (an area of {area:.6g} at max_area {max_area:g})",
                   f"use a larger max_area (--max-area; {area / 1e6:.3g} gives about 1.6 million triangles)")


def _check_unique(P: np.ndarray, tol: float, name: str) -> None:
    """Raise if two points coincide (Triangle would drop one, leaving it unused)."""
    i, j, _ = close_pairs(P, P, max(tol, 0.0))
    i, j = i[i < j], j[i < j]
    if len(i):
        raise MeshError(f"{name}: {len(i)} pair(s) of coincident points; first: points {int(i[0])} and "
                        f"{int(j[0])} at {P[i[0]].tolist()}")


def triangulate_outline(outline: np.ndarray, segments: np.ndarray | None = None,
                        holes: np.ndarray | None = None, rig=None,
                        max_area: float | None = None, min_angle: float | None = 30.0
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate the region bounded by an outline, with the rig's handles embedded.

    Parameters
    ----------
    outline : (k, 2) float
        Points of the outline (and of hole boundaries). They are the first
        ``k`` output vertices, in this order.
    segments : (s, 2) int or None
        Boundary segments as pairs of ``outline`` indices, forming closed loops
        (the outer outline and the boundaries of holes). None means one closed
        polygon through the points in order.
    holes : (h, 2) float or None
        A point inside each hole. None means holes are found by the even-odd
        rule: a region enclosed by an even number of loops is outside (a loop
        inside the outline bounds a hole). Pass an empty ``(0, 2)`` array to
        keep every region enclosed by segments, e.g. when segments do not
        form closed loops.
    rig : Rig or None
        Handles to embed: each point handle becomes a vertex at its exact
        coordinates (or the existing vertex within ``1e-6 diag`` of it), each
        bone and cage edge a chain of mesh edges. Parts of bones and cage
        edges outside the shape are clipped off, with a ``UserWarning``.
        Joints may have a third, constant column (it is ignored). None
        embeds nothing.
    max_area : float or None
        Largest triangle area. None means ``(diag / 40) ** 2`` with ``diag``
        the outline's bounding-box diagonal.
    min_angle : float or None
        Smallest angle in degrees for Triangle's quality refinement (switch
        ``q``), at most 34. None or 0 turns refinement off.

    Returns
    -------
    V : (n, 2) float
        Vertices: ``outline`` first, then handle points, then Steiner points.
    F : (f, 3) int
        Counter-clockwise triangles.

    Raises
    ------
    MeshError
        Malformed outline or segments, coincident outline points, an outline
        enclosing no area, bad ``max_area`` or ``min_angle``.
    RigError
        A point handle, or a whole bone or cage edge, outside the shape;
        non-planar joints.
    ResourceError
        Before meshing, where the triangles that ``max_area`` asks for
        (about ``TRIANGLES_PER_AREA_BOUND`` times the area over it) would not
        fit in the memory available.

    See Also
    --------
    remesh_2d : the same for a given triangle mesh.

    Examples
    --------
    >>> from bbweights.geometry import simplex_signed_volumes
    >>> square = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])
    >>> V, F = triangulate_outline(square, max_area=0.1)
    >>> V[:4].tolist() == square.tolist(), bool(np.isclose(
    ...     np.sum(simplex_signed_volumes(V, F)), 1.0))
    (True, True)
    """
    P = np.asarray(outline, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 3:
        raise MeshError(f"outline must have shape (k, 2) with k >= 3, got {P.shape}")
    P = check_vertices(P, "outline")
    if segments is None:
        S = np.column_stack([np.arange(len(P)), np.roll(np.arange(len(P)), -1)])
    else:
        S = np.asarray(segments)
        if S.ndim != 2 or S.shape[1] != 2 or len(S) == 0:
            raise MeshError(f"segments must have shape (s, 2) with s >= 1, got {S.shape}")
        if not np.issubdtype(S.dtype, np.integer):
            raise MeshError(f"segments must hold integer point indices, got dtype {S.dtype}")
        S = S.astype(np.int64)
        if S.min() < 0 or S.max() >= len(P):
            raise MeshError(f"segments refer to point {int(S.min() if S.min() < 0 else S.max())}, "
                            f"but the outline has points 0..{len(P) - 1}")
        if np.any(S[:, 0] == S[:, 1]):
            raise MeshError(f"segments: segment {int(np.flatnonzero(S[:, 0] == S[:, 1])[0])} "
                            f"joins a point to itself")
    diag = bounding_box_diagonal(P)
    _check_unique(P, SNAP_TOLERANCE * diag, "outline")
    if holes is None:
        inside = lambda X: even_odd_inside_2d(P, S, X)  # noqa: E731
    else:
        # Explicit hole points: the region is what Triangle keeps around them.
        holes = np.asarray(holes, dtype=float).reshape(-1, 2)
        inside = _region_test(P, S, holes)
    pslg = _PSLG(P, S, inside, diag)
    _embed_rig(pslg, rig)
    points, segs = pslg.result()
    if max_area is None:
        max_area = (diag / DEFAULT_AREA_DIVISOR) ** 2
    return _triangulate(points, segs, holes, inside, max_area, min_angle)


def _region_test(P: np.ndarray, S: np.ndarray, holes: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Inside test for the region Triangle keeps given explicit hole points."""
    triangle = require("triangle", feature="2-D meshing")
    pslg = {"vertices": P, "segments": S}
    if len(holes):
        pslg["holes"] = holes
    out = triangle.triangulate(pslg, "p")
    F = np.asarray(out.get("triangles", np.zeros((0, 3))), dtype=np.int64)
    if len(F) == 0:
        raise MeshError("the outline encloses no area once the holes are removed")
    W = np.asarray(out["vertices"], dtype=float)
    E = boundary_edges(orient_triangles_2d(W, F))
    return lambda X: np.abs(winding_number_2d(W, E, X)) > 0.5


def remesh_2d(V: np.ndarray, F: np.ndarray, rig, max_area: float | None = None,
              min_angle: float | None = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Re-triangulate a 2-D triangle mesh so that every handle is embedded in it.

    All input vertices are kept, as the first ``n`` output vertices in input
    order, so per-vertex values on the new mesh restrict to the input mesh by
    taking the first ``n`` rows. The boundary of the input (outer outline and
    holes) is kept as constrained segments, which Triangle may split; holes
    stay holes. Interior connectivity is rebuilt (constrained Delaunay).

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertices; a third column must be constant and is dropped.
    F : (f, 3) int
        Triangles, all of one orientation.
    rig : Rig
        Handles to embed, as in :func:`triangulate_outline`.
    max_area : float or None
        Largest triangle area; None means no area bound (the input's
        resolution is kept).
    min_angle : float or None
        Smallest angle in degrees for quality refinement (at most 34); None
        or 0 turns it off.

    Returns
    -------
    V2 : (n2, 2) float
        ``V2[:n] == V[:, :2]`` exactly, then handle points, then Steiner points.
    F2 : (f2, 3) int
        Counter-clockwise triangles.

    Raises
    ------
    MeshError
        Invalid input mesh (see :func:`validate_mesh`), non-planar ``V``,
        coincident vertices.
    RigError
        Handles outside the shape, as in :func:`triangulate_outline`.
    ResourceError
        As in :func:`triangulate_outline`, for a ``max_area`` too small.

    Examples
    --------
    >>> from bbweights.rig import Rig
    >>> V = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])
    >>> V2, F2 = remesh_2d(V, np.array([[0, 1, 2], [0, 2, 3]]), Rig(joints=[[0.3, 0.4]]))
    >>> V2[:4].tolist() == V.tolist(), [0.3, 0.4] in V2.tolist()
    (True, True)
    """
    V, F = _planar_mesh(V, F)
    diag = bounding_box_diagonal(V)
    _check_unique(V, 0.0, "V")
    E = boundary_edges(F)
    inside = lambda X: winding_number_2d(V, E, X) > 0.5  # noqa: E731
    pslg = _PSLG(V, E, inside, diag)
    _embed_rig(pslg, rig)
    points, segs = pslg.result()
    return _triangulate(points, segs, None, inside, max_area, min_angle)


def retriangulate_boundary(V: np.ndarray, F: np.ndarray, keep: np.ndarray, max_area: float,
                           min_angle: float | None = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate the region of a 2-D mesh anew from its boundary and the vertices ``keep`` alone.

    Unlike :func:`remesh_2d`, the other vertices are not kept: with a
    ``max_area`` larger than the mesh's triangles the result is a coarser
    mesh of the same region (holes stay holes).

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertices; a third column must be constant and is dropped.
    F : (f, 3) int
        Triangles of a valid mesh.
    keep : (k,) int
        Vertices to keep besides the boundary's.
    max_area, min_angle : float
        As in :func:`triangulate_outline`.

    Returns
    -------
    V2 : (n2, 2) float
        The boundary vertices (in increasing index), then the other kept
        vertices, then Steiner points.
    F2 : (f2, 3) int
        Counter-clockwise triangles.
    kept : (k,) int
        The vertex of ``V2`` at each ``keep`` vertex, in the order given.

    Raises
    ------
    MeshError
        As :func:`remesh_2d`.

    Examples
    --------
    >>> x = np.linspace(0, 1, 9)
    >>> V = np.column_stack([np.tile(x, 9), np.repeat(x, 9)])
    >>> i = np.arange(81).reshape(9, 9)
    >>> a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    >>> T = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    >>> V2, F2, kept = retriangulate_boundary(V, T, np.array([40]), max_area=0.05)
    >>> len(V2) < len(V), V2[kept].tolist()
    (True, [[0.5, 0.5]])
    """
    V, F = _planar_mesh(V, F)
    E = boundary_edges(F)
    keep = np.asarray(keep, dtype=np.int64)
    ring = np.unique(E)
    points = np.concatenate([ring, np.setdiff1d(np.unique(keep), ring)])
    where = np.full(len(V), -1, dtype=np.int64)
    where[points] = np.arange(len(points))
    inside = lambda X: winding_number_2d(V, E, X) > 0.5  # noqa: E731
    V2, F2 = _triangulate(V[points], where[E], None, inside, max_area, min_angle)
    return V2, F2, where[keep]


def _planar_mesh(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V (n, 2), F)`` of a valid 2-D mesh, counter-clockwise; a constant third column of ``V`` is dropped.

    Raises
    ------
    MeshError
        Non-planar ``V``, or an invalid mesh (:func:`validate_mesh`).
    """
    V = check_vertices(V)
    if V.shape[1] == 3:
        spread = float(np.ptp(V[:, 2]))
        if spread > SNAP_TOLERANCE * bounding_box_diagonal(V):
            raise MeshError(f"V: a 2-D mesh needs constant z, but z ranges over {spread:.6g}")
        V = V[:, :2]
    V = np.ascontiguousarray(V)
    validate_mesh(V, F)
    return V, orient_triangles_2d(V, F)
