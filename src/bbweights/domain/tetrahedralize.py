"""3-D meshing: tetrahedralize a closed surface with the handles embedded, through TetGen.

The rig's point handles and samples along its bones and cage edges are given
to TetGen as isolated points of the piecewise linear complex, so each becomes a
vertex of the tetrahedral mesh at its exact coordinates. Input surface
vertices keep their indices (the first ``n_surface`` output vertices).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .._arrays import run_starts
from .._optional import require
from ..errors import InputError, MeshError, RigError
from ..geometry import (boundary_faces, bounding_box_diagonal, close_pairs, enclosed_volume,
                        simplex_signed_volumes)
from .embed import clip_to_inside, handle_samples
from .tetgen_call import run_tetgen
from .validate import DEGENERATE_TOLERANCE, check_vertices, check_closed_surface, validate_mesh

# Handle points closer than this fraction of the diagonal to a vertex, or to each other, are
# merged (TetGen would otherwise drop one as a duplicate and renumber its vertices).
MERGE_TOLERANCE = 1e-8
# Output vertices must reproduce the input to this fraction of the diagonal.
EXACT_TOLERANCE = 1e-12
# TetGen makes about this many tetrahedra per enclosed volume over its volume bound ('a'), and takes
# about this many bytes per tetrahedron at its peak (measured on big-buck-bunny, 20,000 to 3,300,000).
TETRAHEDRA_PER_BOUND = 1.25
TETGEN_BYTES_PER_TETRAHEDRON = 200
# TetGen sees coordinates rounded to multiples of this fraction of the diagonal (see _canonical).
SNAP = 2.0 ** -20


@dataclass(frozen=True)
class TetMesh:
    """A tetrahedral mesh made from a surface, with its handle points embedded.

    Attributes
    ----------
    vertices : (n, 3) float
        Vertex positions; the first ``n_surface`` are the input surface
        vertices, in input order.
    tetrahedra : (t, 4) int
        Positively oriented tetrahedra (``simplex_signed_volumes > 0``).
    n_surface : int
        Number of input surface vertices.
    embedded : (k,) int
        Vertices that are the embedded handle points, in this order: the
        point handles (joint order), the kept bone samples (in the order of
        :meth:`Rig.bone_samples`: bone joints, then interior samples bone by
        bone), then the kept cage-edge samples (edge by edge). A point that
        coincides with a surface vertex or another handle point shares its
        vertex.
    lost : (m,) bool
        The rig's weight columns with no point inside the surface (their
        weights are zero); empty without a rig.
    """

    vertices: np.ndarray
    tetrahedra: np.ndarray
    n_surface: int
    embedded: np.ndarray
    lost: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


def _merge_points(V: np.ndarray, X: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Map points X onto surface vertices or onto one representative among themselves.

    Returns the new points to add and, for each row of X, its vertex index in
    ``vstack([V, new])``.
    """
    index = np.full(len(X), -1, dtype=np.int64)
    if len(X) == 0:
        return np.zeros((0, 3)), index
    i, j, d = close_pairs(X, V, tol)
    if len(i):  # each point on its nearest vertex within tol
        first = np.lexsort((d, i))
        first = first[run_starts(i[first])]
        index[i[first]] = j[first]
    rest = np.flatnonzero(index < 0)
    rep = np.arange(len(rest))
    if len(rest) > 1:
        i, j, _ = close_pairs(X[rest], X[rest], tol)
        # Few pairs (points shared by handles): in increasing order, each later point
        # goes to the representative of its partner, which is final by then.
        for a, b in zip(*(k[i < j] for k in (i, j))):
            rep[b] = rep[a]
    keep = rep == np.arange(len(rest))
    new_index = np.cumsum(keep) - 1 + len(V)
    index[rest] = new_index[rep]
    return X[rest[keep]], index


# TetGen crashes the process on some switches (no 'p', 'h', 'H'), prints to stderr, writes files
# ('k', 'g') or needs inputs we do not give ('r', 'w', 'i', 'm'). Accepted: p (mesh the surface),
# q[ratio[/angle]], a[volume], Y, A, M, O[level], S[count], T[tolerance], V, Q, C; numbers as in
# 1.2, 0.5/10, 1e-8.
_TETGEN_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_TETGEN_SWITCHES = re.compile(rf"^(?:[pqaYAMOSTVQC](?:{_TETGEN_NUMBER}(?:/{_TETGEN_NUMBER})?)?)+$")


def check_tetgen_switches(switches: str) -> None:
    """Raise :class:`InputError` unless ``switches`` are TetGen switches that are safe to run here."""
    if not isinstance(switches, str) or not _TETGEN_SWITCHES.match(switches) or "p" not in switches:
        raise InputError(f"TetGen switches {switches!r}: expected switches including 'p', made of "
                         "p, q[ratio[/angle]], a[volume], Y, A, M, O[level], S[count], T[tolerance], V, Q "
                         "and C (e.g. the default 'pq2Y')")


def tetrahedralize_surface(V: np.ndarray, F: np.ndarray, rig=None, switches: str = "pq2Y",
                           samples_per_bone: int = 10, max_volume: float | None = None,
                           quiet: bool = True, check_intersections: bool = True) -> TetMesh:
    """Fill a closed triangle surface with tetrahedra, with the rig's handles embedded.

    TetGen runs in a child process (:func:`~.tetgen_call.run_tetgen`), on the
    surface normalized to a unit diagonal, rounded to multiples of ``2**-20``
    of it and put in a canonical order: the same shape scaled, moved, with its
    vertices or faces reordered or its faces reversed gets the same volume
    (to rounding), and noise far below ``2**-20`` of the diagonal changes
    nothing. Flat tetrahedra that TetGen makes are left out.

    Parameters
    ----------
    V : (n, 3) float
        Surface vertices.
    F : (f, 3) int
        Surface triangles: closed and consistently oriented.
    rig : Rig or None
        Handles to embed. Every point handle, every bone joint,
        ``samples_per_bone`` points inside every bone and inside every cage
        edge become vertices. Points outside the surface (winding number
        ``|w| <= 0.5``) are dropped, with a ``UserWarning`` per bone or cage
        edge naming how many; a handle with no point inside is named in a
        warning and listed in ``lost`` (see :func:`~.embed.clip_to_inside`). Points within ``1e-8 diag`` of a surface vertex
        are that vertex; points elsewhere on the surface are best avoided
        (TetGen would have to split the surface there). None embeds nothing.
    switches : str
        TetGen switches. ``p`` (mesh a PLC) is needed, ``q`` refines for
        quality, ``Y`` keeps the surface as is (no Steiner points on it).
        ``Q`` is added when ``quiet``.
    samples_per_bone : int
        Points strictly inside each bone and cage edge (>= 0).
    max_volume : float or None
        Largest tetrahedron volume (switch ``a``; TetGen's smoothing after
        refinement may exceed it a little); None means no bound. With
        ``Y`` TetGen cannot split the surface, so the bound is only met where
        the surface is finer than it.
    quiet : bool
        Silence TetGen's printing.
    check_intersections : bool
        Refuse a surface whose triangles intersect (checked with
        :class:`~.triangle_tree.TriangleTree`) before TetGen sees it; False
        where the caller has checked already.

    Returns
    -------
    TetMesh
        ``vertices[:n] == V``; the embedded points are vertices at their
        exact coordinates; tetrahedra are positively oriented.

    Raises
    ------
    MeshError
        An invalid, open or self-intersecting surface (see
        :func:`validate_mesh`, :func:`check_closed_surface`), TetGen failing
        or crashing, or TetGen moving input points (e.g. switches without
        ``Y`` on a surface it has to split).
    RigError
        A rig that is not 3-D, or every handle outside the surface.
    InputError
        Switches that TetGen cannot run safely (see :func:`check_tetgen_switches`).

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    >>> from bbweights.rig import Rig
    >>> mesh = tetrahedralize_surface(V, F, Rig(joints=[[0.1, 0.2, 0.3]]))
    >>> mesh.vertices[mesh.embedded].tolist(), mesh.n_surface
    ([[0.1, 0.2, 0.3]], 4)
    """
    check_tetgen_switches(switches)
    tetgen = require("tetgen", feature="tetrahedralizing a surface")
    V = check_vertices(V)
    if V.shape[1] != 3:
        raise MeshError(f"V must have shape (n, 3) for a surface in space, got {V.shape}")
    validate_mesh(V, F)
    try:
        check_closed_surface(V, F)
    except MeshError as exc:
        # Keep the argument name in front ("F: ..."), where callers expect it.
        name, _, detail = str(exc).partition(": ")
        raise MeshError(f"{name}: a 3-D surface must be closed to be filled with tetrahedra (or give a tet "
                        f"mesh); {detail}") from exc
    F = np.asarray(F, dtype=np.int64)
    if int(samples_per_bone) != samples_per_bone or samples_per_bone < 0:
        raise RigError(f"samples_per_bone must be a non-negative integer, got {samples_per_bone}")
    samples_per_bone = int(samples_per_bone)
    diag = bounding_box_diagonal(V)

    X = np.zeros((0, 3))
    lost = np.zeros(0, dtype=bool)
    if rig is not None:
        X, lost = _handle_points(V, F, rig, samples_per_bone)
    new, embedded = _merge_points(V, X, MERGE_TOLERANCE * diag)
    points = np.vstack([V, new])

    switches = str(switches)
    if quiet and "Q" not in switches:
        switches += "Q"
    if max_volume is not None:
        if not max_volume > 0:
            raise MeshError(f"max_volume must be positive, got {max_volume}")
        switches += "a" + np.format_float_positional(float(max_volume), trim="-")
    switches, bound = _unit_volume_bound(switches, diag)
    if bound is not None:
        _check_memory(V, F, diag, bound)
    if check_intersections:
        _check_no_intersections(V, F)
    P, faces, order, centre = _canonical(points, F, diag)
    nodes, T = run_tetgen(P, faces, switches, "the surface", quiet=quiet)
    if len(T) == 0 or T.shape[1] != 4:
        raise MeshError(f"TetGen produced no linear tetrahedra (elements of shape {T.shape}); "
                        f"switches '{switches}'")
    if len(nodes) < len(points) or np.abs(nodes[:len(points)] - P).max() > EXACT_TOLERANCE:
        raise MeshError(f"TetGen moved or dropped input points (switches '{switches}'); "
                        f"use 'Y' to keep the surface and avoid points on or near it")
    # Back to the input's order and coordinates: canonical vertex i is input point order[i].
    steiner = nodes[len(points):] * diag + centre
    on_surface = np.setdiff1d(boundary_faces(T), np.arange(len(points))) - len(points)
    if len(on_surface):
        steiner[on_surface] = _onto_input_faces(nodes[len(points):][on_surface], P, faces, points[order])
    index = np.concatenate([order, np.arange(len(points), len(nodes))])
    T = index[T]
    nodes = np.vstack([points, steiner])
    # Make every tetrahedron positive (libigl's convention) whatever TetGen's order is.
    vol = simplex_signed_volumes(nodes, T)
    neg = vol < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]
    flat = np.abs(vol) <= DEGENERATE_TOLERANCE * diag ** 3
    if flat.any():
        T = _without_flat(T, flat, len(nodes), switches)
    validate_mesh(nodes, T)
    return TetMesh(vertices=nodes, tetrahedra=T, n_surface=len(V), embedded=embedded, lost=lost)


def _unit_volume_bound(switches: str, diag: float) -> tuple[str, float | None]:
    """``switches`` with their volume bound (``a``, in the input's units) for the unit diagonal TetGen sees.

    Returns the switches and the smallest bound in those units (None without one).
    """
    bounds = []

    def scaled(match):
        bounds.append(float(match.group(1)) / diag ** 3)
        return "a" + np.format_float_positional(bounds[-1], trim="-")

    switches = re.sub(rf"a({_TETGEN_NUMBER})", scaled, switches)
    return switches, (min(bounds) if bounds else None)


def _check_memory(V: np.ndarray, F: np.ndarray, diag: float, bound: float) -> None:
    """Refuse a volume bound that would make TetGen use more memory than this machine has."""
    from ..resources import require_memory

    tetrahedra = TETRAHEDRA_PER_BOUND * enclosed_volume(V, F) / diag ** 3 / bound
    require_memory(TETGEN_BYTES_PER_TETRAHEDRON * tetrahedra,
                   f"TetGen's volume of about {tetrahedra:,.0f} tetrahedra (a volume bound of "
                   f"{bound * diag ** 3:.3g})",
                   "use a larger volume bound (the 'a' of the TetGen switches, max_volume, or --resolution)")


def _onto_input_faces(X: np.ndarray, P: np.ndarray, faces: np.ndarray, original: np.ndarray) -> np.ndarray:
    """Points ``X`` that TetGen put on the canonical surface ``(P, faces)``, on the input's surface.

    Each keeps its barycentric coordinates in the face it lies on, so a point that TetGen added to
    the surface lies on the input's (not rounded) face, to rounding.
    """
    from .transfer import triangle_barycentric
    from .triangle_tree import TriangleTree

    _, face, Q = TriangleTree(P, faces).closest_points(X)
    bary = triangle_barycentric(Q, *(P[faces[face, i]] for i in range(3)))
    return np.einsum("ki,kij->kj", bary, original[faces[face]])


def _check_no_intersections(V: np.ndarray, F: np.ndarray) -> None:
    """Raise MeshError where triangles of the surface intersect (TetGen crashes or fails on such input)."""
    from .triangle_tree import TriangleTree

    pairs = TriangleTree(V, F).self_intersections()
    if len(pairs):
        a, b = (int(x) for x in pairs[0])
        raise MeshError(f"F: {len(pairs):,} pairs of the surface's triangles intersect (triangles {a} and {b}, "
                        "for one), so TetGen cannot fill it; a volume carved by winding numbers takes such "
                        "surfaces (domain 'volume', or the default 'auto')")


def _canonical(points: np.ndarray, F: np.ndarray, diag: float):
    """What TetGen sees: the same for the same shape, whatever its scale, position, vertex or face order.

    The points are centred on their bounding box, divided by ``diag``
    (a unit diagonal) and rounded to multiples of :data:`SNAP` (unless that would merge two of them),
    then sorted by coordinates; each face's vertices are sorted (TetGen does not use their orientation)
    and the faces too. TetGen's interior depends on the order and the last bits of its input, so without
    this a reversed, reordered, scaled or slightly perturbed surface gets another volume and weights
    that differ by far more than the change.

    Returns ``(P, faces, order, centre)``: canonical point ``i`` is input point ``order[i]``, and
    input coordinates are ``P * diag + centre``.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = (lo + hi) / 2.0
    P = (points - centre) / diag
    snapped = np.round(P / SNAP) * SNAP
    if len(np.unique(snapped, axis=0)) == len(P):
        P = snapped
    order = np.lexsort(P.T[::-1])
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    faces = np.sort(rank[F], axis=1)
    faces = faces[np.lexsort(faces.T[::-1])]
    return P[order], faces, order, centre


def _without_flat(T: np.ndarray, flat: np.ndarray, n: int, switches: str) -> np.ndarray:
    """TetGen's tetrahedra without the flat ones it made (no volume, so no part of the shape).

    A flat tetrahedron (four nearly coplanar vertices) adds nothing to the volume but makes the
    Laplacian's cotangents blow up; its neighbours cover the same region. Raises MeshError when a
    vertex would be left in no tetrahedron.
    """
    kept = T[~flat]
    if len(np.unique(kept)) < n:
        raise MeshError(f"TetGen made {int(flat.sum())} flat tetrahedra (switches '{switches}') and a vertex "
                        "lies in nothing else; try other switches, or the carved volume (domain 'volume')")
    return kept


def _handle_points(V: np.ndarray, F: np.ndarray, rig, samples_per_bone: int) -> tuple[np.ndarray, np.ndarray]:
    """The rig's points to embed that lie inside the surface, and the handle columns left with none."""
    from .triangle_tree import TriangleTree

    samples = handle_samples(rig, samples_per_bone)
    X = samples.points
    inside = TriangleTree(V, F).inside(X)  # as the exact winding number decides, fast
    # Points at a surface vertex belong to the shape (their winding number is ill-defined).
    inside[close_pairs(X, V, MERGE_TOLERANCE * bounding_box_diagonal(V))[0]] = True
    lost = clip_to_inside(rig, samples, inside, "surface", stacklevel=4)
    return X[inside], lost
