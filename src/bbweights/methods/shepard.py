"""Shepard's inverse-distance weights for point handles, bones and cages (Shepard 1968)."""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import InputError, RigError
from ..geometry import bounding_box_diagonal, point_segment_distance, point_triangle_barycentric
from ..rig import Rig, joints_in
from .registry import Method, MethodInput, register
from .result import WeightsResult

DEFAULT_POWER = 2.0


def shepard_weights(V: np.ndarray, rig: Rig, power: float = DEFAULT_POWER, tol: float = 1e-6) -> WeightsResult:
    """Inverse-distance weights ``w_j(x) = sum_e d_e(x)^-p phi_ej(x) / sum_e d_e(x)^-p``.

    The rig is split into *elements* ``e``, each with a distance ``d_e(x)``
    and the weight row ``phi_e(x)`` it stands for:

    - a point handle that is on no cage: ``d_e = |x - c_j|``, ``phi_e`` the
      indicator of its column;
    - a bone: ``d_e`` the distance to the segment, ``phi_e`` the indicator
      of the bone's column;
    - a cage edge ``(a, b)`` (a cage face ``(a, b, c)`` in 3-D): ``d_e`` the
      distance to the segment (triangle), ``phi_e`` the linear (barycentric)
      interpolation of the corners' columns at the closest point. Cage
      vertices are point handles, but enter only through their edges and
      faces (a cage edge that is a side of a cage face is not counted again).

    For point handles and bones alone this is Shepard's formula
    ``w_j = d_j^-p / sum_k d_k^-p``. The weights lie in [0, 1] and sum to
    one. Vertices within ``tol`` of an element get the mean of the ``phi_e``
    of the elements they are on, which is exactly
    :func:`bbweights.rig.boundary_conditions`: 1 on a point handle or a bone,
    split evenly where bones meet, linear along cage edges (so the weights
    interpolate the cage). With ``p <= 1`` the weights have cusps at the
    handles; with ``p > 1`` they are flat there (zero gradient), the
    well-known plateaus of Shepard's method.

    Parameters
    ----------
    V : (n, d) float
        Query points, usually mesh vertices (d = 2 or 3).
    rig : Rig
        The handles (any mix of points, bones and cages); a 3-column rig on
        2-D points uses its first two columns.
    power : float
        The exponent ``p > 0``.
    tol : float
        Distance, relative to the bounding-box diagonal of ``V`` and the
        joints, within which a point counts as lying on a handle (as in
        :func:`~bbweights.rig.boundary_conditions`).

    Returns
    -------
    WeightsResult
        ``weights == raw`` of shape (n, m), m = ``rig.n_handles``; ``energy``
        is NaN; ``info["power"]`` is ``p``.

    Raises
    ------
    InputError
        ``power`` not a finite positive number.
    RigError
        Cage faces with 2-D points; a rig of another dimension.

    Examples
    --------
    >>> V = np.array([[0.0], [1.0], [3.0]]) * [1, 0]
    >>> r = shepard_weights(V, Rig(joints=[[0, 0], [3, 0]]), power=1)
    >>> np.round(r.weights, 6).tolist()
    [[1.0, 0.0], [0.666667, 0.333333], [0.0, 1.0]]
    """
    t0 = time.perf_counter()
    p = check_power(power)
    V = np.asarray(V, dtype=float)
    C = joints_in(V, rig)
    if len(rig.cage_faces) and V.shape[1] != 3:
        raise RigError("cage faces need 3-D points")
    eps = tol * max(bounding_box_diagonal(np.vstack([V, C])), np.finfo(float).tiny)
    dist, phi = _elements(V, C, rig)
    D = np.column_stack(dist) if dist else np.zeros((len(V), 0))
    dmin = D.min(axis=1)
    on = dmin <= eps
    # Scaled by the nearest distance, so that the largest factor is one (no overflow near handles);
    # rows on a handle weigh the elements they are on equally.
    F = (D <= eps).astype(float)
    off = ~on
    F[off] = (dmin[off, None] / D[off]) ** p
    W = np.zeros((len(V), rig.n_handles))
    start = 0
    for cols, coef in phi:  # per element kind: k elements, each spread over c columns
        k, c = cols.shape
        for s in range(c):
            S = np.zeros((k, rig.n_handles))
            S[np.arange(k), cols[:, s]] = 1.0
            W += (F[:, start:start + k] * coef[:, :, s]) @ S
        start += k
    W /= F.sum(axis=1, keepdims=True)
    return WeightsResult(weights=W, raw=W, method="shepard", energy=np.full(rig.n_handles, np.nan),
                         seconds=time.perf_counter() - t0,
                         info={"power": p, "on_handles": int(on.sum())})


def check_power(power) -> float:
    """``power`` as a float, or :class:`InputError` unless it is a finite number > 0."""
    try:
        p = float(power)
    except (TypeError, ValueError):
        raise InputError(f"power must be a positive number, got {power!r}") from None
    if not (math.isfinite(p) and p > 0):
        raise InputError(f"power must be a finite number > 0, got {power!r}")
    return p


def _elements(V: np.ndarray, C: np.ndarray, rig: Rig) -> tuple[list, list]:
    """Distances of every element, and per element kind the columns and coefficients of ``phi``.

    Returns ``dist`` (one (n,) array per element, kind after kind) and
    ``phi``: per kind, ``cols (k, c)`` int and ``coef (n, k, c)`` float, so
    that element i of the kind has ``phi[cols[i, s]] = coef[:, i, s]``.
    """
    n = len(V)
    P, BE, CE, CF = rig.point_handles, rig.bones, rig.cage_edges, rig.cage_faces
    column = np.full(len(C), -1)
    column[P] = np.arange(len(P))
    on_cage = np.zeros(len(C), bool)
    on_cage[CE.ravel()] = True
    on_cage[CF.ravel()] = True
    dist, phi = [], []

    free = P[~on_cage[P]]
    if len(free):
        dist += list(np.linalg.norm(V[:, None, :] - C[free][None], axis=2).T)
        phi.append((column[free][:, None], np.ones((n, len(free), 1))))
    if len(BE):
        d, _ = point_segment_distance(V[:, None, :], C[BE[:, 0]], C[BE[:, 1]])
        dist += list(d.T)
        phi.append(((len(P) + np.arange(len(BE)))[:, None], np.ones((n, len(BE), 1))))
    if len(CF):
        sides = {tuple(sorted(e)) for f in CF for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
        CE = np.array([e for e in CE if tuple(sorted(e)) not in sides], dtype=np.int64).reshape(-1, 2)
    if len(CE):
        d, t = point_segment_distance(V[:, None, :], C[CE[:, 0]], C[CE[:, 1]])
        dist += list(d.T)
        phi.append((column[CE], np.stack([1 - t, t], axis=2)))
    if len(CF):
        coef = np.zeros((n, len(CF), 3))
        for f, face in enumerate(CF):  # a loop over cage faces (few), vectorised over the points
            d, coef[:, f] = point_triangle_barycentric(V, *C[face])
            dist.append(d)
        phi.append((column[CF], coef))
    return dist, phi


def _run(inp: MethodInput) -> WeightsResult:
    return shepard_weights(inp.vertices, inp.rig, power=inp.options.get("power", DEFAULT_POWER))


register(Method("shepard", _run, "Shepard's inverse-distance weights: d^-p to points, bones and cage edges, "
                "normalized", bounded=True, options=("power",)))
