"""Measured properties of weights: the figures that ``bbw compare`` tabulates.

Every property function takes weights ``W (n, m)`` on a mesh ``(V (n, d),
T (t, d+1))`` and returns plain numbers or arrays, so any method's output can
be measured the same way. :func:`weight_properties` gathers them into one
:class:`WeightProperties` (a column of the table); :func:`compare_methods`
runs several methods on one shared domain and measures each
(:class:`Comparison`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from .geometry import mesh_edges, neighbor_range

if TYPE_CHECKING:
    from .domain import Domain
    from .rig import BoundaryConditions, Rig


def spurious_extrema(T: np.ndarray, W: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Where the weights have a local extremum away from the handles.

    A vertex that is not constrained by a handle is a spurious maximum of
    column ``j`` when ``W[i, j]`` exceeds every mesh-edge neighbour's weight by
    more than ``tol``, and a spurious minimum when it is below all of them by
    more than ``tol``. Flat regions are not extrema.

    Parameters
    ----------
    T : (t, d+1) int
        Triangles or tetrahedra.
    W : (n, m) float
        Weights, one column per handle.
    b : (k,) int
        Vertices on handles (their extrema are wanted, not spurious).
    tol : float
        Margin below which a difference counts as equality.

    Returns
    -------
    (n, m) bool
        True at the spurious extrema of each column.

    Examples
    --------
    >>> T = np.array([[0, 1, 2], [1, 3, 2]])
    >>> W = np.array([[0.0], [0.5], [0.4], [1.0]])   # vertex 1: between 0 and 1, not an extremum
    >>> spurious_extrema(T, W, b=[0, 3]).any()
    np.False_
    >>> spurious_extrema(T, np.array([[0.0], [0.9], [0.4], [0.5]]), b=[0, 3])[:, 0].tolist()
    [False, True, False, False]
    """
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = W[:, None]
    lo, hi = neighbor_range(mesh_edges(T), W)
    out = ((W > hi + tol) | (W < lo - tol)) & np.isfinite(hi)
    out[np.asarray(b, dtype=np.int64)] = False
    return out


# ---------------------------------------------------------------------- per-property functions
# Magnitudes below which a weight counts as zero (sparsity, support) or as negative.
ZERO = 1e-6
NEGATIVE = -1e-12
# Prominence an extremum needs to count in the table. Smaller bumps are invisible in any deformation
# and within what the bbw solver certifies (the energy to 1e-8 relative, not each weight); in the flat
# zero regions of bounded weights they come and go with the solver's rounding.
EXTREMUM_TOL = 1e-6
# Gradient ratio at or below which the weights count as smooth at the handles (see handle_gradient_ratio).
SMOOTH_RATIO = 0.75


def _columns(W) -> np.ndarray:
    W = np.asarray(W, dtype=float)
    return W[:, None] if W.ndim == 1 else W


def energy(V: np.ndarray, T: np.ndarray, W: np.ndarray, order: int = 2) -> np.ndarray:
    """The k-harmonic energy ``1/2 w_j' Q w_j`` of order ``order`` of each weight column.

    ``Q`` is :func:`bbweights.fem.k_harmonic_energy` (``Q_2 = L M^-1 L``,
    the Laplacian energy bounded biharmonic weights minimise per handle).

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles or tetrahedra.
    W : (n, m) float
        Weights, one column per handle.
    order : {1, 2, 3}
        Energy order (1 harmonic, 2 biharmonic, 3 triharmonic).

    Returns
    -------
    (m,) float

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])
    >>> T = np.array([[0, 1, 2], [0, 2, 3]])
    >>> energy(V, T, V[:, :1], order=1).round(12).tolist()   # Dirichlet energy of x on the unit square
    [0.5]
    """
    from .fem import k_harmonic_energy

    W = _columns(W)
    Q = k_harmonic_energy(V, T, order=order)
    return 0.5 * np.einsum("ij,ij->j", W, Q @ W)


def element_gradients(V: np.ndarray, T: np.ndarray, W: np.ndarray) -> np.ndarray:
    """(t, d, m) float: the gradient of each weight column, piecewise linear, on each element.

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [0, 1]])
    >>> element_gradients(V, np.array([[0, 1, 2]]), V @ [[2.0], [3.0]])[0, :, 0].tolist()
    [2.0, 3.0]
    """
    V = np.asarray(V, dtype=float)
    T = np.asarray(T, dtype=np.int64)
    W = _columns(W)
    E = V[T[:, 1:]] - V[T[:, :1]]                   # (t, d, d): rows are edges from corner 0
    dW = W[T[:, 1:]] - W[T[:, :1]]                  # (t, d, m)
    return np.linalg.solve(E, dW)                   # E g = dW: the gradient reproduces every edge's change


def _incidence(T: np.ndarray, n: int):
    """(n, t) sparse: 1 where vertex i is a corner of element e."""
    import scipy.sparse as sp

    t, s = T.shape
    return sp.csr_matrix((np.ones(t * s), (T.ravel(), np.repeat(np.arange(t), s))), shape=(n, t))


def handle_gradient_ratio(V: np.ndarray, T: np.ndarray, W: np.ndarray, sites) -> np.ndarray:
    """Whether each weight has a kink (cone, spike or crease) at its handle: a discrete test.

    For column ``j`` with site vertices ``S_j`` (see :func:`cusp_sites`),
    ring 1 is the elements with a corner in ``S_j`` and ring 2 the elements
    that share a corner with ring 1 but are not in it. On each ring, let the
    spread of an element be ``|g_e - mean(g)|``, the distance of its
    gradient from the ring's mean gradient. The figure is

        median spread on ring 1  /  median spread on ring 2

    A weight that is smooth at its handle has gradients that differ by the
    Hessian times the distance, so the spread grows with the distance and
    the ratio is about 1/3 to 1/2 (1 ring against 2 rings away); a cone or
    crease (a kink: gradients pointing away from the handle on every side,
    with the same size at every distance) gives 1 to 1.35 (its linear
    interpolant is exact on ring 1, whose edges run along rays, and flatter
    on ring 2); a spike (harmonic weights at a point handle: ``log r`` in
    2-D, ``1/r`` in 3-D) gives more, 1.5 and up. Medians
    keep a few steep elements (a bone's joints) from deciding. NaN where
    ``S_j`` is empty or the spread on ring 2 is zero.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles or tetrahedra.
    W : (n, m) float
        Weights.
    sites : sequence of m int arrays
        The vertices each column is tested around.

    Returns
    -------
    (m,) float

    Examples
    --------
    A paraboloid peak is smooth, a cone is not, on a fan around vertex 0:

    >>> a = np.linspace(0, 2 * np.pi, 13)[:-1]
    >>> V = np.vstack([[0, 0], np.c_[np.cos(a), np.sin(a)], 2 * np.c_[np.cos(a), np.sin(a)]])
    >>> i = np.arange(12); j = (i + 1) % 12
    >>> T = np.vstack([np.c_[0 * i, 1 + i, 1 + j], np.c_[1 + i, 13 + i, 13 + j], np.c_[1 + i, 13 + j, 1 + j]])
    >>> r = np.linalg.norm(V, axis=1)
    >>> handle_gradient_ratio(V, T, np.c_[1 - r ** 2 + V[:, 0], 1 - r], [[0], [0]]).round(2).tolist()
    [0.33, 1.0]
    """
    V = np.asarray(V, dtype=float)
    T = np.asarray(T, dtype=np.int64)
    W = _columns(W)
    G = element_gradients(V, T, W)                 # (t, d, m)
    A = _incidence(T, len(V))
    out = np.full(W.shape[1], np.nan)
    for j, sv in enumerate(sites):
        sv = np.asarray(sv, dtype=np.int64)
        if sv.size == 0:
            continue
        ring1 = np.asarray(A[sv].sum(axis=0)).ravel() > 0
        ring2 = (np.asarray(A[np.unique(T[ring1])].sum(axis=0)).ravel() > 0) & ~ring1
        if not ring1.any() or not ring2.any():
            continue
        s1, s2 = (np.median(np.linalg.norm(G[r, :, j] - G[r, :, j].mean(axis=0), axis=1))
                  for r in (ring1, ring2))
        if s2 > 0:
            out[j] = s1 / s2
    return out


def cusp_sites(V: np.ndarray, rig: Rig, conditions: BoundaryConditions) -> list:
    """Where :func:`handle_gradient_ratio` tests each column: the handle's vertices that can tell.

    A free point handle: its vertex. A bone: its vertices on the middle half
    of its length (at its ends the weight turns over to the neighbouring
    bones, steeply whatever the method). A cage vertex: none, since the
    boundary values along its cage edges are a hat function with a kink by
    construction.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    rig : Rig
        The handles.
    conditions : BoundaryConditions
        Their constraints on ``V``.

    Returns
    -------
    list of m int arrays (some empty)
    """
    V = np.asarray(V, dtype=float)
    C = rig.joints[:, :V.shape[1]]
    P = rig.point_handles
    on_cage = np.zeros(len(C), bool)
    on_cage[rig.cage_edges.ravel()] = True
    on_cage[rig.cage_faces.ravel()] = True
    hv = conditions.handle_vertices
    sites = [np.zeros(0, np.int64) if on_cage[P[i]] else np.asarray(hv[i], dtype=np.int64)
             for i in range(len(P))]
    for e, (a, c) in enumerate(rig.bones):
        verts = np.asarray(hv[len(P) + e], dtype=np.int64)
        ab = C[c] - C[a]
        t = (V[verts] - C[a]) @ ab / (ab @ ab)
        sites.append(verts[(t > 0.25) & (t < 0.75)])
    return sites


def gap_vertices(V: np.ndarray, T: np.ndarray, handle_vertices, near: float = 0.2, detour: float = 1.5,
                 margin: float = 0.05) -> np.ndarray:
    """Which vertices are across a gap from each handle: near it in space, far from it along the shape.

    For handle ``j`` with vertices ``H_j``, let ``e(v)`` be the Euclidean
    distance from vertex ``v`` to the nearest vertex of ``H_j`` and ``g(v)``
    the shortest path to ``H_j`` along mesh edges. With ``D`` the bounding-box
    diagonal, ``v`` is across a gap when

        e(v) < near * D   and   g(v) > detour * e(v) + margin * D

    Inside a convex part of a reasonable mesh edge paths are at most about
    1.3 times the straight distance (woody: 1.35 at most away from its legs),
    so a path half as long again plus 5% of the shape goes around something:
    the gap between two legs, a slot, a fold.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles or tetrahedra.
    handle_vertices : sequence of m int arrays
        The vertices on each handle (``BoundaryConditions.handle_vertices``).
    near, detour, margin : float
        The test's constants (``near`` and ``margin`` relative to ``D``).

    Returns
    -------
    (n, m) bool

    Examples
    --------
    A U of unit squares: vertex 14 at (2, 3) is 1 from the handle at vertex 13,
    (1, 3), across the slot, and 5 away along the shape.

    >>> x, y = np.meshgrid(np.arange(4.0), np.arange(4.0))
    >>> V = np.c_[x.ravel(), y.ravel()]
    >>> corners = [4 * cy + cx for cy in range(3) for cx in range(3) if not (cx == 1 and cy > 0)]
    >>> T = np.vstack([np.c_[corners, np.add(corners, 1), np.add(corners, 5)],
    ...                np.c_[corners, np.add(corners, 5), np.add(corners, 4)]])
    >>> np.flatnonzero(gap_vertices(V, T, [[13]], near=0.3)).tolist()
    [14]
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    from .geometry import bounding_box_diagonal

    V = np.asarray(V, dtype=float)
    E = mesh_edges(T)
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    G = sp.csr_matrix((length, (E[:, 0], E[:, 1])), shape=(len(V), len(V)))
    D = bounding_box_diagonal(V)
    out = np.zeros((len(V), len(handle_vertices)), bool)
    for j, hv in enumerate(handle_vertices):
        hv = np.asarray(hv, dtype=np.int64)
        if len(hv) == 0:
            continue
        e, _ = cKDTree(V[hv]).query(V)
        g = dijkstra(G, directed=False, indices=hv, min_only=True)
        out[:, j] = (e < near * D) & (g > detour * e + margin * D)
    return out


def shape_leak(V: np.ndarray, T: np.ndarray, W: np.ndarray, handle_vertices, **gap) -> np.ndarray:
    """How much weight each handle puts across a gap: ``max w_j`` over its :func:`gap_vertices`.

    0 for a handle with no vertex across a gap. Shape-aware weights (bbw,
    harmonic) keep it small, since their influence travels inside the shape;
    weights built from Euclidean distances do not.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    T : (t, d+1) int
        Triangles or tetrahedra.
    W : (n, m) float
        Weights.
    handle_vertices : sequence of m int arrays
        The vertices on each handle.
    **gap
        ``near``, ``detour``, ``margin`` for :func:`gap_vertices`.

    Returns
    -------
    (m,) float

    Examples
    --------
    The U of :func:`gap_vertices`, weights equal to x / 3:

    >>> x, y = np.meshgrid(np.arange(4.0), np.arange(4.0))
    >>> V = np.c_[x.ravel(), y.ravel()]
    >>> corners = [4 * cy + cx for cy in range(3) for cx in range(3) if not (cx == 1 and cy > 0)]
    >>> T = np.vstack([np.c_[corners, np.add(corners, 1), np.add(corners, 5)],
    ...                np.c_[corners, np.add(corners, 5), np.add(corners, 4)]])
    >>> shape_leak(V, T, V[:, :1] / 3, [[13]], near=0.3).round(3).tolist()
    [0.667]
    """
    W = _columns(W)
    mask = gap_vertices(V, T, handle_vertices, **gap)
    return np.where(mask, W, 0.0).max(axis=0, initial=0.0)


def sparsity(W: np.ndarray, zero: float = ZERO) -> float:
    """Fraction of the entries of ``W (n, m)`` with ``|w| < zero``.

    >>> sparsity(np.array([[1.0, 0.0], [0.5, 0.5]]))
    0.25
    """
    return float(np.mean(np.abs(_columns(W)) < zero))


def mean_support(V: np.ndarray, T: np.ndarray, W: np.ndarray, zero: float = ZERO) -> float:
    """Mean over handles of the fraction of the shape's area (volume) where ``|w_j| >= zero``.

    Each vertex counts with its lumped (barycentric) mass, so the figure does
    not depend on how finely a region is meshed; it is 1 for weights that are
    nowhere zero.

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [1, 1], [0, 1]])
    >>> T = np.array([[0, 1, 2], [0, 2, 3]])
    >>> round(mean_support(V, T, np.array([[1.0], [0.0], [0.0], [0.0]])), 12)   # 1/3 of each triangle
    0.333333333333
    """
    from .fem import mass_matrix

    W = _columns(W)
    m = mass_matrix(V, T, kind="barycentric").diagonal()
    return float(np.mean(m @ (np.abs(W) >= zero) / m.sum()))


def partition_error(W: np.ndarray) -> float:
    """``max_i |sum_j w_ij - 1|``: how far the rows are from summing to one.

    >>> round(partition_error(np.array([[0.5, 0.5], [0.2, 0.7]])), 12)
    0.1
    """
    return float(np.abs(_columns(W).sum(axis=1) - 1.0).max())


def interpolation_error(W: np.ndarray, b: np.ndarray, bc: np.ndarray) -> float:
    """``max |W[b] - bc|``: how far the weights are from their values on the handles (0 when ``b`` is empty).

    >>> interpolation_error(np.array([[1.0, 0.0], [0.4, 0.6]]), [0], [[0.9, 0.1]])
    0.1
    """
    W = _columns(W)
    b = np.asarray(b, dtype=np.int64)
    if b.size == 0:
        return 0.0
    return float(np.abs(W[b] - np.asarray(bc, dtype=float)).max())


def linear_precision_error(V: np.ndarray, W: np.ndarray, rig: Rig) -> float:
    """``max_i |sum_j w_ij h_j - x_i| / D``: how well the weights reproduce the identity from the handles' positions.

    ``h_j`` is the position of point handle ``j`` (cage vertices are point
    handles) and ``D`` the bounding-box diagonal of ``V``. Weights with
    linear precision (mean value coordinates, harmonic coordinates of a
    cage) give 0. Undefined (NaN) for a rig with bones: a bone has no single
    position, and skinning reproduces the rest pose with identity bone
    transforms whatever the weights.

    Parameters
    ----------
    V : (n, d) float
        Mesh vertices.
    W : (n, m) float
        Weights, columns in the rig's order.
    rig : Rig
        The handles (its joints' first d coordinates are used).

    Returns
    -------
    float

    Examples
    --------
    >>> from bbweights.rig import Rig
    >>> V = np.array([[0.0, 0.0], [0.25, 0.0], [1.0, 0.0]])
    >>> linear_precision_error(V, [[1, 0], [0.75, 0.25], [0, 1]], Rig(joints=V[[0, 2]]))
    0.0
    """
    from .geometry import bounding_box_diagonal

    if len(rig.bones):
        return float("nan")
    V = np.asarray(V, dtype=float)
    H = rig.joints[rig.point_handles][:, :V.shape[1]]
    D = bounding_box_diagonal(V)
    return float(np.linalg.norm(_columns(W) @ H - V, axis=1).max() / D)


def spurious_maxima_minima(T: np.ndarray, W: np.ndarray, b: np.ndarray, tol: float = 1e-9
                           ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`spurious_extrema` split into maxima and minima: two (n, m) bool arrays.

    Examples
    --------
    >>> T = np.array([[0, 1, 2], [1, 3, 2]])
    >>> hi, lo = spurious_maxima_minima(T, np.array([[0.0], [0.9], [0.4], [0.5]]), b=[0, 3])
    >>> hi[:, 0].tolist(), lo[:, 0].tolist()
    ([False, True, False, False], [False, False, False, False])
    """
    W = _columns(W)
    ext = spurious_extrema(T, W, b, tol)
    E = mesh_edges(T)
    # A strict extremum is above (or below) every neighbour, so one neighbour tells which it is.
    nb = np.zeros(len(W), dtype=np.int64)
    nb[E[:, 1]] = E[:, 0]
    nb[E[:, 0]] = E[:, 1]
    is_max = ext & (W > W[nb])
    return is_max, ext & ~is_max


# ---------------------------------------------------------------------- the table
@dataclass(frozen=True)
class WeightProperties:
    """The measured properties of one method's weights on one shape (``bbw compare``'s column).

    Attributes
    ----------
    energy : float
        ``sum_j 1/2 w_j' Q_2 w_j`` of the final (normalised) weights
        (:func:`energy` of order 2).
    handle_gradient_ratio : float
        The median of :func:`handle_gradient_ratio` over the handles it
        tests (:func:`cusp_sites`; NaN when there are none, e.g. a cage):
        about 0.4 where the weights are smooth at their handles, 1 at a kink,
        more at a spike. The median, because one handle on a thin, coarse
        limb can read high when its second ring reaches the boundary.
    smooth_at_handles : bool or None
        ``handle_gradient_ratio <= 0.75``, halfway between smooth and a kink
        (None where the ratio is NaN).
    min_weight : float
        The smallest entry of ``W``.
    negative_entries : int
        Entries below ``-1e-12``.
    shape_leak : float
        The largest :func:`shape_leak` over the handles (0, with a note,
        when no vertex is across a gap from any handle).
    sparsity : float
        :func:`sparsity` (entries with ``|w| < 1e-6``).
    mean_support : float
        :func:`mean_support` (area fraction where ``|w_j| >= 1e-6``).
    spurious_extrema : int
        Total over the columns of :func:`spurious_extrema` with the
        constrained vertices ``b`` excluded, counting extrema that stand out
        from every neighbour by more than ``tol`` (1e-6 by default).
    partition_error : float
        :func:`partition_error`.
    interpolation_error : float
        :func:`interpolation_error` against the boundary conditions.
    linear_precision_error : float
        :func:`linear_precision_error` (NaN for rigs with bones; see ``notes``).
    seconds : float
        The method's own run time (NaN when not given).
    notes : dict
        Why a figure is NaN, by its key.
    """

    energy: float
    handle_gradient_ratio: float
    smooth_at_handles: bool | None
    min_weight: float
    negative_entries: int
    shape_leak: float
    sparsity: float
    mean_support: float
    spurious_extrema: int
    partition_error: float
    interpolation_error: float
    linear_precision_error: float
    seconds: float
    notes: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The figures by name (the JSON keys of ``bbw compare``), NaN kept as NaN."""
        return {f.name: (dict(getattr(self, f.name)) if f.name == "notes" else getattr(self, f.name))
                for f in fields(self)}


def weight_properties(V: np.ndarray, T: np.ndarray, W: np.ndarray, rig: Rig, conditions: BoundaryConditions, *,
                      seconds: float = float("nan"), tol: float = EXTREMUM_TOL) -> WeightProperties:
    """Measure every property of :class:`WeightProperties` of weights ``W`` on a mesh.

    Parameters
    ----------
    V : (n, d) float
        The mesh the weights live on (the domain, handles embedded).
    T : (t, d+1) int
        Its triangles or tetrahedra.
    W : (n, m) float
        Weights, columns in the rig's order.
    rig : Rig
        The handles, in the mesh's dimension.
    conditions : BoundaryConditions
        The handle constraints on this mesh (``b``, ``bc``, ``handle_vertices``).
    seconds : float
        The time the weights took, recorded as is.
    tol : float
        Margin for :func:`spurious_extrema`: the default 1e-6 ignores bumps
        of solver accuracy in flat zero regions (bbw on woody: 23 extrema
        above 0, 9 above 1e-12, 2 above 1e-6).

    Returns
    -------
    WeightProperties

    Raises
    ------
    InputError
        ``W`` not (n, m) with n = len(V) and m = ``rig.n_handles``, or not finite.

    Examples
    --------
    Harmonic weights of two point handles at the ends of a strip are linear:

    >>> from bbweights.rig import Rig, boundary_conditions
    >>> V = np.array([[0., 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]])
    >>> T = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    >>> rig = Rig(joints=[[0., 0], [2, 0]])
    >>> W = np.c_[1 - V[:, 0] / 2, V[:, 0] / 2]
    >>> p = weight_properties(V, T, W, rig, boundary_conditions(V, rig))
    >>> p.negative_entries, p.spurious_extrema, p.partition_error, p.interpolation_error
    (0, 0, 0.0, 0.0)
    """
    from .errors import InputError

    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape != (len(V), rig.n_handles):
        raise InputError(f"W must have shape ({len(V)}, {rig.n_handles}) (vertices, handles), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError("W has NaN or infinite entries")
    hv = conditions.handle_vertices
    notes = {}
    sites = cusp_sites(V, rig, conditions)
    ratio = handle_gradient_ratio(V, T, W, sites)
    ratio = ratio[np.isfinite(ratio)]
    ratio_med = float(np.median(ratio)) if ratio.size else float("nan")
    if not ratio.size:
        notes["handle_gradient_ratio"] = ("no handle to test (cage vertices have a kink by construction)"
                                          if not any(len(s) for s in sites) else
                                          "the weights are flat around every handle")
    gaps = gap_vertices(V, T, hv)
    leak = np.where(gaps, W, 0.0).max(axis=0, initial=0.0)
    if not gaps.any():
        notes["shape_leak"] = "no vertex is across a gap from a handle (see analysis.gap_vertices)"
    lin = linear_precision_error(V, W, rig)
    if len(rig.bones):
        notes["linear_precision_error"] = "undefined for bones (a bone has no single position)"
    return WeightProperties(
        energy=float(energy(V, T, W, order=2).sum()),
        handle_gradient_ratio=ratio_med,
        smooth_at_handles=bool(ratio_med <= SMOOTH_RATIO) if ratio.size else None,
        min_weight=float(W.min()),
        negative_entries=int(np.count_nonzero(W < NEGATIVE)),
        shape_leak=float(leak.max()),
        sparsity=sparsity(W),
        mean_support=mean_support(V, T, W),
        spurious_extrema=int(spurious_extrema(T, W, conditions.b, tol).sum()),
        partition_error=partition_error(W),
        interpolation_error=interpolation_error(W, conditions.b, conditions.bc),
        linear_precision_error=lin,
        seconds=float(seconds),
        notes=notes,
    )


# ---------------------------------------------------------------------- several methods on one shape
@dataclass(frozen=True)
class Comparison:
    """Several methods' weights on one shared domain, and their measured properties.

    Attributes
    ----------
    domain : Domain
        The mesh every method ran on (handles embedded); weights and figures
        are on all its vertices.
    conditions : BoundaryConditions
        The handle constraints on it.
    properties : dict of str -> WeightProperties
        By method name, in the order run.
    weights : dict of str -> (N, m) float
        Each method's final weights on the domain (zero columns for handles
        with nothing in it; the properties are measured on the others).
    skipped : dict of str -> str
        Methods left out, with the reason (a handle kind they do not
        support, or the InputError they raised on this shape).
    """

    domain: Domain
    conditions: BoundaryConditions
    properties: dict
    weights: dict
    skipped: dict = field(default_factory=dict)

    @property
    def rig(self) -> Rig:
        """The rig, in the domain's dimension."""
        return self.domain.rig

    def as_dict(self) -> dict:
        """``{method: figures}`` (:meth:`WeightProperties.as_dict`); a skipped one maps to ``{"skipped": reason}``."""
        out = {name: p.as_dict() for name, p in self.properties.items()}
        out.update({name: {"skipped": why} for name, why in self.skipped.items()})
        return out


def compare_methods(mesh, rig, methods=None, *, meshing=None, tol: float = EXTREMUM_TOL, stage=None, progress=None,
                    remesh: bool | None = None, max_area: float | None = None, switches: str | None = None,
                    samples_per_bone: int | None = None, domain: str | None = None, resolution=None) -> Comparison:
    """Run several weight methods on one shape, meshed once, and measure each one's weights.

    The domain is prepared once (:func:`bbweights.pipeline.load_domain`) and
    each method runs on it once through
    :func:`bbweights.pipeline.compute_weights` with its defaults, so all are
    measured on the same vertices (:func:`weight_properties`; ``seconds`` is
    each method's own solve, without the shared meshing).

    Parameters
    ----------
    mesh : str, Path, MeshData or Domain
        The shape (see :func:`~bbweights.pipeline.compute_weights`).
    rig : Rig, str, Path or None
        The handles (None with a Domain that carries them).
    methods : sequence of str or None
        Registered method names, in table order. None: every registered
        method that supports the rig's handle kinds; the others, and any
        that raise an InputError on this shape, are listed in ``skipped``
        with the reason.
    meshing : MeshingOptions, dict or None
        Domain preparation, as for ``compute_weights`` (not with a Domain).
    tol : float
        Margin for counting spurious extrema (see :func:`weight_properties`).
    stage : callable(str) or None
        Called with a short description as each step starts.
    progress : callable(done, total, message) or None
        The solvers' progress.
    remesh, max_area, switches, samples_per_bone, domain, resolution
        The meshing options as keywords instead, as for ``compute_weights``.

    Returns
    -------
    Comparison

    Raises
    ------
    RigError
        A method named in ``methods`` that does not support the rig's handles
        (before any work).
    InputError, MeshError, FormatError, ConvergenceError
        As ``compute_weights`` (which refuses a missing rig, a rig given twice
        and meshing options with a Domain in the same words); an unknown or
        repeated method name, an empty list.

    Examples
    --------
    >>> from bbweights.examples import character_2d
    >>> from bbweights.domain import triangulate_outline
    >>> from bbweights.io import MeshData
    >>> ex = character_2d()
    >>> V, F = triangulate_outline(ex.outline, rig=ex.rig, max_area=0.01)
    >>> c = compare_methods(MeshData(V, F), ex.rig, ["harmonic", "biharmonic"])
    >>> c.properties["harmonic"].spurious_extrema
    0
    """
    from .errors import InputError, RigError
    from .methods import get_method, method_names
    from .pipeline import domain_of, given_rig, meshing_of, compute_weights, domain_conditions

    meshing = meshing_of(meshing, remesh=remesh, max_area=max_area, switches=switches,
                          samples_per_bone=samples_per_bone, domain=domain, resolution=resolution)
    # The same refusals, in the same words, as compute_weights (a Domain takes no meshing options).
    rig, check_rig = given_rig(mesh, rig, meshing)
    skipped = {}
    if methods is None:
        names = []
        for name in method_names():
            try:
                get_method(name).check(check_rig)
            except RigError as exc:
                skipped[name] = str(exc)
            else:
                names.append(name)
    else:
        names = list(methods)
        if not names:
            raise InputError("methods: give at least one method name (None: every method that applies)")
        if len(set(names)) != len(names):
            raise InputError(f"methods: each method once, got {names}")
        for name in names:
            get_method(name).check(check_rig)
    domain = domain_of(mesh, rig, meshing, stage)
    # Handles off the mesh are everyone's problem: find them once, before any method runs. (Each run
    # builds the same conditions again and warns about partly embedded bones itself.)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        domain_conditions(domain)
    properties, weights, conditions = {}, {}, None
    for name in names:
        try:
            rw = compute_weights(domain, None, name, progress=progress, stage=stage)
        except InputError as exc:
            if methods is not None:
                raise
            # Asked for "every method": one that cannot take this domain (e.g. a dimension it does not
            # support) is left out with the reason rather than ending the comparison.
            skipped[name] = f"cannot run on this shape: {exc}"
            continue
        conditions = rw.conditions
        if stage:
            stage(f"measuring {name}")
        W = rw.result.weights
        weights[name] = rw.domain_weights
        properties[name] = weight_properties(domain.vertices, domain.elements, W, rw.solved_rig, conditions,
                                             seconds=rw.timings["solve"], tol=tol)
    if conditions is None:
        raise InputError("no method could run on this shape: "
                         + "; ".join(f"{n}: {why}" for n, why in skipped.items()))
    return Comparison(domain=domain, conditions=conditions, properties=properties, weights=weights,
                      skipped=skipped)
