"""Mean value coordinates of cages: polygons in 2-D (Floater 2003), triangle meshes in 3-D (Ju et al. 2005)."""
from __future__ import annotations

import time

import numpy as np

from ..errors import MeshError, RigError
from ..geometry import bounding_box_diagonal, point_segment_distance, point_triangle_barycentric
from ..rig import Rig, joints_in
from .registry import Method, register
from .result import WeightsResult

CHUNK = 2048  # points per vectorised block in 3-D (bounds the (chunk, faces, 3, 3) temporaries)
# Faces seen under a smaller solid angle (steradians) are dropped: the point is in their plane, outside
# them, where the mean vector and the 3x3 system both vanish and their ratio is rounding noise.
SOLID_ANGLE_FLOOR = 1e-8


def mean_value_weights(V: np.ndarray, rig: Rig, tol: float = 1e-6) -> WeightsResult:
    """Mean value coordinates of the cage's vertices at the points ``V``.

    2-D: the cage is ``rig.cage_edges``, one or more simple closed polygons
    (every cage vertex on exactly two edges, no two edges meeting elsewhere),
    disjoint or nested. Each loop is ordered from its edges
    and oriented counter-clockwise, or clockwise where it lies inside an
    odd number of other loops (a hole), and Hormann and Floater's form of
    Floater's coordinates is used, ``w_i = (tan(a_{i-1}/2) + tan(a_i/2)) /
    |v_i - x|`` with the signed angles ``a_i`` the edge ``(v_i, v_{i+1})``
    subtends at ``x``, normalized to sum to one. ``tan(a/2)`` is evaluated
    as ``A / (r r' + D)`` where the edge is seen at less than 90 degrees and
    ``(r r' - D) / A`` otherwise (``A``, ``D`` the cross and dot products of
    ``v_i - x`` and ``v_{i+1} - x``), so neither form cancels. Defined
    everywhere off the cage, non-convex cages included (negative there).

    3-D: the cage is ``rig.cage_faces``, a closed, manifold, consistently
    oriented triangle mesh that does not intersect itself, and the weights
    are Ju, Schaefer and Warren's, one triangle at a time from the mean vector of its spherical triangle (see
    :func:`_face_weights` for why that form rather than their trigonometric
    one; a point in a face's plane but outside it ignores that face, as in
    their paper).

    Both reproduce constants and linear functions, ``sum_j w_j c_j = x``.
    Points within ``tol`` of the cage get the linear (barycentric)
    interpolation of the nearest cage edge (face) exactly, the values
    :func:`bbweights.rig.boundary_conditions` gives them; the closed forms
    are used only off the cage, so they never divide by zero.

    Parameters
    ----------
    V : (n, d) float
        Query points, usually mesh vertices (d = 2 or 3).
    rig : Rig
        Cage handles only: every point handle a cage vertex, no bones. In 2-D
        its cage edges, in 3-D its cage faces bound the cage (a 3-column rig
        on 2-D points uses its first two columns).
    tol : float
        Distance, relative to the bounding-box diagonal of ``V`` and the
        joints, within which a point counts as lying on the cage.

    Returns
    -------
    WeightsResult
        ``weights == raw`` of shape (n, p); ``energy`` NaN;
        ``info["on_cage"]``: how many points lie on the cage; in 2-D
        ``info["loops"]``: the number of polygons.

    Raises
    ------
    RigError
        Bones or point handles on no cage; in 2-D cage edges that do not form
        closed loops, or that cross (:meth:`~bbweights.rig.Rig.check_cage_edges`);
        in 3-D no cage faces, or faces that are not a closed, manifold,
        consistently oriented surface without self-intersections.

    Examples
    --------
    >>> square = Rig(joints=[[0, 0], [1, 0], [1, 1], [0, 1]], cage_edges=[[0, 1], [1, 2], [2, 3], [3, 0]])
    >>> r = mean_value_weights(np.array([[0.5, 0.5], [0.25, 0.0], [0.2, 0.7]]), square)
    >>> np.round(r.weights[:2], 6).tolist()
    [[0.25, 0.25, 0.25, 0.25], [0.75, 0.25, 0.0, 0.0]]
    >>> np.round(r.weights[2] @ square.joints, 12).tolist()
    [0.2, 0.7]
    """
    t0 = time.perf_counter()
    V = np.asarray(V, dtype=float)
    C = joints_in(V, rig)
    P = rig.point_handles
    if len(rig.bones):
        raise RigError("mean value coordinates take cage handles only, but the rig has bones")
    on_cage = np.zeros(len(C), bool)
    on_cage[rig.cage_edges.ravel()] = True
    on_cage[rig.cage_faces.ravel()] = True
    loose = P[~on_cage[P]]
    if len(loose):
        raise RigError(f"mean value coordinates take cage handles only, but point handle(s) at joint(s) "
                       f"{', '.join(map(str, loose[:5]))} are on no cage")
    column = np.full(len(C), -1)
    column[P] = np.arange(len(P))
    eps = tol * max(bounding_box_diagonal(np.vstack([V, C])), np.finfo(float).tiny)
    if V.shape[1] == 2:
        if len(rig.cage_faces):
            raise RigError("cage faces need 3-D points; a 2-D cage is given by its cage edges")
        loops = _oriented_loops(C, rig.cage_edges)
        rig.check_cage_edges(2)
        E = np.vstack([np.column_stack([loop, np.roll(loop, -1)]) for loop in loops])
        W, on = _mvc_2d(V, C, E, column, eps)
        info = {"loops": len(loops)}
    else:
        if not len(rig.cage_faces):
            raise RigError("3-D mean value coordinates need a cage of triangles (cage faces); the rig has "
                           "none (a .tgf file holds cage edges only)")
        _check_closed(C, rig.cage_faces)
        W, on = _mvc_3d(V, C, rig.cage_faces, column, eps)
        info = {}
    info["on_cage"] = int(on.sum())
    return WeightsResult(weights=W, raw=W, method="mvc", energy=np.full(len(P), np.nan),
                         seconds=time.perf_counter() - t0, info=info)


# ---------------------------------------------------------------------- 2-D
def _oriented_loops(C: np.ndarray, CE: np.ndarray) -> list:
    """The cage edges as closed loops of joint indices, outer loops counter-clockwise, holes clockwise."""
    if not len(CE):
        raise RigError("mean value coordinates need a cage, but the rig has no cage edges")
    degree = np.bincount(CE.ravel(), minlength=len(C))
    bad = np.flatnonzero((degree != 0) & (degree != 2))
    if len(bad):
        raise RigError(f"cage edges must form closed loops, but joint {int(bad[0])} is on "
                       f"{int(degree[bad[0]])} cage edge(s) instead of 2")
    neighbours: dict = {}
    for a, b in CE:
        neighbours.setdefault(int(a), []).append(int(b))
        neighbours.setdefault(int(b), []).append(int(a))
    loops, seen = [], set()
    for start in neighbours:  # a walk over the cage's vertices (few), not the mesh's
        if start in seen:
            continue
        loop, prev, cur = [start], None, start
        seen.add(start)
        while True:
            a, b = neighbours[cur]
            nxt = b if a == prev else a
            if nxt == start:
                break
            loop.append(nxt); seen.add(nxt)
            prev, cur = cur, nxt
        if len(loop) < 3:
            raise RigError(f"cage loop through joints {loop} has fewer than 3 vertices")
        loops.append(np.array(loop))
    for i, loop in enumerate(loops):
        depth = sum(_inside_polygon(C[loop[0]], C[other]) for k, other in enumerate(loops) if k != i)
        if (_signed_area(C[loop]) > 0) != (depth % 2 == 0):
            loops[i] = loop[::-1]
    return loops


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _inside_polygon(x: np.ndarray, poly: np.ndarray) -> bool:
    """Even-odd ray test of one point against one polygon."""
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = (a[:, 1] > x[1]) != (b[:, 1] > x[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (x[1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.sum(crosses & (xs > x[0])) % 2)


def _mvc_2d(V, C, E, column, eps):
    n, m = len(V), int(column.max()) + 1
    dist, t = point_segment_distance(V[:, None, :], C[E[:, 0]], C[E[:, 1]])
    near = np.argmin(dist, axis=1)
    on = dist[np.arange(n), near] <= eps
    W = np.zeros((n, m))
    rows = np.flatnonzero(on)
    tn = t[rows, near[rows]]
    W[rows, column[E[near[rows], 0]]] += 1 - tn
    W[rows, column[E[near[rows], 1]]] += tn
    free = np.flatnonzero(~on)
    X = V[free]
    Da = C[E[:, 0]][None] - X[:, None]          # (n, e, 2)
    Db = C[E[:, 1]][None] - X[:, None]
    ra, rb = np.linalg.norm(Da, axis=2), np.linalg.norm(Db, axis=2)
    A = Da[..., 0] * Db[..., 1] - Da[..., 1] * Db[..., 0]
    D = np.einsum("nek,nek->ne", Da, Db)
    with np.errstate(divide="ignore", invalid="ignore"):
        # Off the cage r, r' > 0, and A = 0 with D < 0 would put x on the edge, so both are safe.
        half_tan = np.where(D >= 0, A / (ra * rb + D), (ra * rb - D) / A)
    Wf = np.zeros((len(free), m))
    for end, r in ((0, ra), (1, rb)):  # each edge adds tan(a/2) / r to both its ends
        S = np.zeros((len(E), m))
        S[np.arange(len(E)), column[E[:, end]]] = 1.0
        Wf += (half_tan / r) @ S
    W[free] = Wf / Wf.sum(axis=1, keepdims=True)
    return W, on


# ---------------------------------------------------------------------- 3-D
def _check_closed(C: np.ndarray, F: np.ndarray) -> None:
    """Refuse faces that are not a closed, manifold, consistently oriented surface free of self-intersections."""
    from ..domain.triangle_tree import TriangleTree
    from ..domain.validate import check_closed_surface

    try:
        check_closed_surface(C, F)
    except MeshError as exc:
        raise RigError(f"cage faces must form a closed surface, manifold and consistently oriented, but "
                       f"{str(exc).partition(': ')[2]}") from None
    pairs = TriangleTree(C, F).self_intersections()
    if len(pairs):
        f, g = (int(k) for k in pairs[0])
        raise RigError(f"cage faces must form a closed surface that does not intersect itself, but cage faces {f} "
                       f"{F[f].tolist()} and {g} {F[g].tolist()} intersect ({len(pairs)} such pair"
                       f"{'s' if len(pairs) > 1 else ''})")


def _mvc_3d(V, C, F, column, eps):
    n, m = len(V), int(column.max()) + 1
    dist = np.empty((n, len(F)))
    bary = np.empty((n, len(F), 3))
    for f, face in enumerate(F):  # a loop over cage faces (few), vectorised over the points
        dist[:, f], bary[:, f] = point_triangle_barycentric(V, *C[face])
    near = np.argmin(dist, axis=1)
    on = dist[np.arange(n), near] <= eps
    W = np.zeros((n, m))
    cols = column[F]
    rows = np.flatnonzero(on)
    for k in range(3):
        np.add.at(W, (rows, cols[near[rows], k]), bary[rows, near[rows], k])
    free = np.flatnonzero(~on)
    for start in range(0, len(free), CHUNK):
        rows = free[start:start + CHUNK]
        Wf = _face_weights(V[rows], C[F], cols, m)
        W[rows] = Wf / Wf.sum(axis=1, keepdims=True)
    return W, on


def _face_weights(X: np.ndarray, T: np.ndarray, cols: np.ndarray, m: int) -> np.ndarray:
    """Unnormalized 3-D mean value weights ``(n, m)`` of the points ``X (n, 3)`` off the cage.

    ``T (f, 3, 3)`` holds the faces' corners, ``cols (f, 3)`` their columns.
    Ju, Schaefer and Warren's mean vector of each face's spherical triangle,
    ``mv = 1/2 sum_i theta_i n_i`` (``theta_i`` the arc opposite corner
    ``i``, ``n_i`` the unit normal of the plane through ``x`` and that edge),
    is written in the unit directions ``u_i`` to the corners, ``mv = sum_i
    a_i u_i``, and corner ``i`` gets ``a_i / |c_i - x|``. This 3x3 solve stays
    accurate up to the face (linear functions are reproduced to rounding at
    1e-9 of the cage's size from a face), where the paper's trigonometric
    closed form loses digits as ``1/distance^2``. A face whose solid angle
    at ``x`` is below ``SOLID_ANGLE_FLOOR`` (``x`` in its plane, outside it)
    adds nothing, as in the paper.
    """
    U = T[None] - X[:, None, None, :]                  # (n, f, 3 corners, 3): corner - x
    d = np.linalg.norm(U, axis=3)
    U = U / d[..., None]
    nxt, prv = [1, 2, 0], [2, 0, 1]
    theta = 2 * np.arcsin(np.clip(np.linalg.norm(U[:, :, nxt] - U[:, :, prv], axis=3) / 2, 0.0, 1.0))
    N = np.cross(U[:, :, nxt], U[:, :, prv])
    N /= np.linalg.norm(N, axis=3, keepdims=True)
    mean_vector = 0.5 * np.einsum("nfi,nfik->nfk", theta, N)
    # Van Oosterom and Strackee's solid angle of the spherical triangle.
    cosines = np.einsum("nfik,nfik->nf", U[:, :, nxt], U[:, :, prv])
    solid = 2 * np.arctan2(np.linalg.det(U), 1 + cosines)
    keep = np.abs(solid) > SOLID_ANGLE_FLOOR
    A = np.where(keep[..., None, None], np.swapaxes(U, 2, 3), np.eye(3))  # columns u_i
    a = np.linalg.solve(A, mean_vector[..., None])[..., 0]
    w = np.where(keep[..., None], a / d, 0.0)
    W = np.zeros((len(X), m))
    for k in range(3):
        S = np.zeros((len(cols), m))
        S[np.arange(len(cols)), cols[:, k]] = 1.0
        W += w[:, :, k] @ S
    return W


register(Method("mvc", lambda inp: mean_value_weights(inp.vertices, inp.rig),
                "mean value coordinates of a cage (Floater 2003; Ju et al. 2005 in 3-D)",
                handles=("cages",)))
