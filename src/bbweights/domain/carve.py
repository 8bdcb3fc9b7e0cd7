"""A tetrahedral volume for any triangle soup, carved by generalized winding numbers.

For soups that TetGen cannot fill (self-intersections, interpenetrating
parts, open sheets, holes, flipped faces), after Jacobson, Kavan and
Sorkine-Hornung (SIGGRAPH 2013), with a point set of our own instead of a
constrained Delaunay tetrahedralization of the input facets:

1. the soup is scaled to a unit diagonal, rounded to ``2 ** -SNAP_BITS``,
   sorted (so that scale, translation and order change nothing) and cleaned
   (:func:`~.soup.clean_soup`: welded, degenerate and duplicate faces
   dropped, parts oriented);
2. **points**: the handles' samples (:func:`~.embed.handle_samples`, at
   most ``h / 2`` apart), samples of the surface (the soup subdivided to
   edges of at most ``h / 2``, its vertices grouped by cell of that size, by
   facing direction (six, by the normal's largest component) and by piece of
   surface connected inside the cell, one sample per group, so thin parts
   and narrow gaps keep samples on both sides; samples buried inside the
   shape left out), and the points of a body-centred cubic lattice of
   spacing ``h`` inside the soup, away from the other points;
3. their Delaunay tetrahedralization inside a box, refined for quality
   (TetGen, ``TETGEN_SWITCHES``);
4. **carving**: a tetrahedron is kept when the winding number of the soup at
   its centroid exceeds 1/2 and none of its edges leaves the shape (an edge
   whose midpoint has winding number below ``GAP_WINDING`` and lies off the
   soup by more than ``GAP_TOLERANCE * h`` crosses a gap between parts: such
   tetrahedra would join fingers or legs that do not touch); slivers are
   peeled off the boundary;
5. handle samples outside the kept volume are dropped (a handle left with
   none gets a zero column), and pieces that hold no handle are dropped;
6. **transfer**: each input vertex gets its weights from the volume: itself
   where it is a volume vertex, interpolated in the tetrahedron that contains
   it, or on the volume's boundary triangle nearest to it when it lies
   outside the volume (open sheets, thin shells, dropped pieces). The rows of
   the transfer matrix are barycentric, so transferred weights stay in
   [0, 1] and sum to one.

``h`` comes from ``resolution``: an edge length relative to the diagonal, or
a budget of volume vertices, from which ``h`` is estimated with the soup's
enclosed volume and outer area (and rounded, so that a slightly different
soup keeps its spacing).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp

from .._arrays import index_array, run_starts, unique_rows
from ..errors import InputError, MeshError
from ..geometry import close_pairs, simplex_signed_volumes
from .embed import clip_to_inside, handle_samples
from .soup import Soup, clean_soup
from .transfer import closest_point_rows, locate_in_tetrahedra, rows_matrix
from .validate import check_vertices

#: The default size of the volume: this many vertices, or fewer for a small soup (``default_budget``).
DEFAULT_BUDGET = 12_000
#: The smallest default size, and the default's vertices per soup vertex below ``DEFAULT_BUDGET``.
DEFAULT_BUDGET_LEAST, DEFAULT_BUDGET_PER_VERTEX = 3_000, 1.5


def default_budget(n_vertices: int) -> int:
    """The default volume size for a soup of ``n_vertices`` (used ones, welded).

    >>> default_budget(60), default_budget(4_400), default_budget(25_000)
    (3000, 6600, 12000)
    """
    return int(min(DEFAULT_BUDGET, max(DEFAULT_BUDGET_LEAST, DEFAULT_BUDGET_PER_VERTEX * n_vertices)))
#: Budgets (vertex counts) accepted, and edge lengths (fractions of the diagonal).
BUDGET_RANGE = (100, 2_000_000)
EDGE_RANGE = (1e-4, 0.5)
#: An edge crosses a gap between parts when its midpoint's winding number is below GAP_WINDING (well
#: outside: the gap between closed parts has 0, a hole in a part about 1/2) and it lies farther than
#: GAP_TOLERANCE times h from the soup.
GAP_WINDING, GAP_TOLERANCE = 0.25, 0.05
#: Lattice points closer than this times h to a surface or handle sample are left out.
LATTICE_CLEARANCE = 0.5
#: Surface samples closer than this times h to a handle sample are left out (a thin part, a finger, keeps
#: its surface around its bone).
HANDLE_CLEARANCE = 0.05
#: The winding numbers' accuracy (the far field's opening ratio, see TriangleTree.winding_number): about
#: 0.05 of error, well within the margins of the tests it serves (1/2 inside, 1 buried, 1/4 across gaps).
WINDING_ACCURACY = 1.5
#: TetGen's switches for the volume's points: Delaunay inside a box, refined to a radius-edge ratio of 3
#: (Steiner points). Unrefined, the Delaunay tetrahedra of a surface's samples include slivers whose
#: negative cotangent weights spoil harmonic weights and slow the solves down.
TETGEN_SWITCHES = "pq3Q"
#: The share of the volume's vertices that the refinement adds, for sizing the samples to a budget.
REFINEMENT_SHARE = 0.1
#: Normalized coordinates are rounded to multiples of 2 ** -SNAP_BITS of the diagonal.
SNAP_BITS = 20
#: Surface samples closer than this times h to another are merged (tiny tetrahedra would be ill-conditioned).
SAMPLE_MERGE = 0.02
#: A kept volume of at most this (the diagonal is 1) is no volume.
NO_VOLUME = 1e-9
#: Kept tetrahedra of lower quality (:func:`tet_quality`) are peeled off the volume's boundary.
SLIVER_QUALITY = 0.02
#: Surface samples are clustered in cells of this times h.
SURFACE_SPACING = 0.5
#: With a vertex budget, the surface samples take at most this share of it.
SURFACE_SHARE = 0.8
#: Surface samples where the winding number is at least this are buried inside the shape.
BURIED = 1.0


@dataclass(frozen=True)
class CarvedVolume:
    """A tetrahedral volume of a soup, its handle vertices and the map from it to the soup's vertices.

    Attributes
    ----------
    vertices : (N, 3) float
        Volume vertices, in the soup's coordinates.
    tetrahedra : (t, 4) int
        Positively oriented tetrahedra.
    embedded : (k,) int
        The vertices that are the kept handle samples, in
        :class:`~.embed.HandleSamples` order (samples outside left out).
    lost : (m,) bool
        Handle columns with no sample in the volume (zero weight columns).
    transfer : (n_input, N) scipy.sparse.csr_matrix
        Row ``i`` gives input vertex ``i`` as a convex combination of volume
        vertices: ``W_input = transfer @ W_volume``.
    spacing : float
        The lattice spacing ``h``, in the soup's units.
    report : dict
        What was repaired and built (see :func:`carve_volume`).
    """

    vertices: np.ndarray
    tetrahedra: np.ndarray
    embedded: np.ndarray
    lost: np.ndarray
    transfer: sp.csr_matrix
    spacing: float
    report: dict = field(default_factory=dict)


def check_resolution(resolution) -> None:
    """Raise :class:`InputError` unless ``resolution`` is None, an edge length or a vertex budget.

    An edge length is a float in ``EDGE_RANGE`` (a fraction of the bounding-box
    diagonal); a budget an integer in ``BUDGET_RANGE``.
    """
    if resolution is None:
        return
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float, np.integer, np.floating)) \
            or not np.isfinite(resolution):
        raise InputError(f"resolution must be an edge length relative to the diagonal (e.g. 0.02) or a vertex "
                         f"budget (e.g. 20000), got {resolution!r}")
    r = float(resolution)
    if EDGE_RANGE[0] <= r <= EDGE_RANGE[1]:
        return
    if r == round(r) and BUDGET_RANGE[0] <= r <= BUDGET_RANGE[1]:
        return
    raise InputError(f"resolution must be an edge length from {EDGE_RANGE[0]:g} to {EDGE_RANGE[1]:g} of the "
                     f"diagonal or a whole number of vertices from {BUDGET_RANGE[0]:,} to {BUDGET_RANGE[1]:,}, "
                     f"got {resolution!r}")


def _bcc_lattice(lo: np.ndarray, hi: np.ndarray, h: float) -> np.ndarray:
    """Body-centred cubic lattice points of cube edge ``h`` covering the box ``[lo, hi]``."""
    n = np.maximum(np.ceil((hi - lo) / h).astype(np.int64), 1) + 1
    axes = [lo[i] + h * np.arange(n[i]) for i in range(3)]
    corners = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    axes = [lo[i] + h * (np.arange(n[i] - 1) + 0.5) for i in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return np.vstack([corners, centres])


def _subdivide(V: np.ndarray, F: np.ndarray, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Split triangles into four until every edge is at most ``max_edge`` (T-junctions allowed)."""
    while True:
        X = V[F]
        longest = np.max(np.linalg.norm(X[:, [1, 2, 0]] - X, axis=2), axis=1)
        big = longest > max_edge
        if not big.any():
            return V, F
        B = F[big]
        E = np.sort(B[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        keys, inverse = unique_rows(E, return_inverse=True)
        mid = len(V) + inverse.reshape(-1, 3)  # midpoints of edges 01, 12, 20
        V = np.vstack([V, 0.5 * (V[keys[:, 0]] + V[keys[:, 1]])])
        a, b, c = B[:, 0], B[:, 1], B[:, 2]
        ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
        children = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1), np.stack([ca, bc, c], 1),
                                   np.stack([ab, bc, ca], 1)])
        F = np.vstack([F[~big], children])


def _surface_samples(tree, V: np.ndarray, F: np.ndarray, h: float) -> np.ndarray:
    """Points on the soup's outer surface about ``h`` apart, keeping both sides of thin parts and narrow gaps.

    The soup is subdivided to edges of at most ``h``; its vertices are grouped
    by cell (size ``h``), facing direction and piece connected inside the
    cell; each group gives the member nearest its mean. Samples buried inside
    the shape (winding number above 1, such as where parts interpenetrate)
    are left out.
    """
    from scipy.sparse.csgraph import connected_components

    n_soup = len(V)
    V, F = _subdivide(V, F, h)
    used = np.unique(F)
    N = np.zeros_like(V)
    face_n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    for c in range(3):
        np.add.at(N, F[:, c], face_n)
    axis = np.argmax(np.abs(N), axis=1)
    bucket = 2 * axis + (N[np.arange(len(N)), axis] < 0)
    cell = np.floor(V / h).astype(np.int64)
    cell -= cell.min(axis=0)
    key = np.column_stack([cell, bucket])
    _, group = unique_rows(key, return_inverse=True)
    E = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    E = unique_rows(E)
    same = group[E[:, 0]] == group[E[:, 1]]
    n = len(V)
    graph = sp.coo_matrix((np.ones(int(same.sum())), (E[same, 0], E[same, 1])), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    piece = piece[used]
    P = V[used]
    _, label = np.unique(piece, return_inverse=True)
    label = label.ravel()
    k = int(label.max()) + 1
    mean = np.stack([np.bincount(label, weights=P[:, c], minlength=k) for c in range(3)], 1)
    mean /= np.bincount(label, minlength=k)[:, None]
    d = np.linalg.norm(P - mean[label], axis=1)
    # The soup's own vertices first (they are the surface's corners, subdivision points lie on its flat
    # faces), then the member nearest its piece's mean (ties: the smallest coordinates): independent of the
    # input's order.
    added = used >= n_soup
    order = np.lexsort((P[:, 2], P[:, 1], P[:, 0], d, added, label))
    first = order[run_starts(label[order])]
    S = P[first]
    return S[tree.winding_number(S, WINDING_ACCURACY) < BURIED]


def _enclosed_volume(tree, Y: np.ndarray) -> float:
    """The volume where the winding number exceeds 1/2, from a lattice of about 20,000 points."""
    lo, hi = Y.min(axis=0), Y.max(axis=0)
    box = float(np.prod(np.maximum(hi - lo, 1e-6)))
    h0 = (2.0 * box / 20_000) ** (1.0 / 3.0)
    inside = tree.winding_number(_bcc_lattice(lo, hi, h0), WINDING_ACCURACY) > 0.5
    return float(inside.sum()) * h0 ** 3 / 2.0


def _outer_area(tree, Y: np.ndarray, F: np.ndarray, samples: int = 4000) -> float:
    """Area of the soup's triangles that are not buried inside the shape (from at most ``samples`` of them)."""
    X = Y[F]
    area = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)
    step = max(1, len(F) // samples)
    pick = np.arange(0, len(F), step)
    outer = tree.winding_number(X[pick].mean(axis=1), WINDING_ACCURACY) < BURIED
    return float(area.sum() * (area[pick] * outer).sum() / max(area[pick].sum(), 1e-300))


def _spacings(tree, Y, F, enclosed: float, resolution, n_handles: int):
    """(h, surface samples): the lattice spacing and the surface's samples for ``resolution``.

    An edge length gives ``h`` and surface cells of ``SURFACE_SPACING * h``.
    A budget of vertices is shared: the surface samples first (cells sized so
    that they take at most ``SURFACE_SHARE`` of it), the lattice the rest
    (``h`` between one and ``1 / SURFACE_SPACING ** 2`` surface cells).
    """
    if resolution is not None and float(resolution) <= EDGE_RANGE[1]:
        h = float(resolution)
        return h, _surface_samples(tree, Y, F, SURFACE_SPACING * h)
    budget = int((resolution or default_budget(len(np.unique(F)))) * (1.0 - REFINEMENT_SHARE))
    area = _outer_area(tree, Y, F)
    # About 2 lattice points per cube of h inside, and 1.5 surface samples per cell face.
    def count(h):
        return 2.0 * enclosed / h ** 3 + 1.5 * area / (SURFACE_SPACING * h) ** 2

    a, b = 1e-4, 1.0
    for _ in range(60):
        m = np.sqrt(a * b)
        a, b = (m, b) if count(m) > budget else (a, m)
    cell = _rounded(SURFACE_SPACING * np.sqrt(a * b))
    S = _surface_samples(tree, Y, F, cell)
    if len(S) > SURFACE_SHARE * budget:
        cell = _rounded(cell * np.sqrt(len(S) / (SURFACE_SHARE * budget)))
        S = _surface_samples(tree, Y, F, cell)
    rest = max(budget - len(S) - n_handles, 0.05 * budget)
    h = _rounded(float(np.clip((2.0 * enclosed / rest) ** (1.0 / 3.0), cell, cell / SURFACE_SPACING ** 2)))
    return h, S


def _rounded(h: float) -> float:
    """``h`` rounded to a power of ``2 ** (1 / 8)``: a slightly different soup gets the same spacing."""
    return float(2.0 ** (np.round(8.0 * np.log2(h)) / 8.0))


def _tetgen_points(P: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Delaunay tetrahedralization of points ``P`` inside a box ``margin`` larger: (nodes, tets); box corners first."""
    from .tetgen_call import run_tetgen

    lo, hi = P.min(axis=0) - margin, P.max(axis=0) + margin
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    box = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                    [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int32)
    points = np.vstack([corners, P])
    nodes, elems = run_tetgen(points, box, TETGEN_SWITCHES, "the volume's points")
    T = elems
    if len(nodes) < len(points) or np.abs(nodes[:len(points)] - points).max() > 1e-12:
        raise MeshError("TetGen moved or dropped points of the volume")
    neg = simplex_signed_volumes(nodes, T) < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]
    return nodes, T


def carve_volume(V, F, rig=None, resolution=None, samples_per_bone: int = 10,
                 stage: Callable[[str], None] | None = None) -> CarvedVolume:
    """Tetrahedralize the region a triangle soup encloses, with the rig's handles embedded.

    Parameters
    ----------
    V : (n, 3) float
        Soup vertices.
    F : (f, 3) int
        Soup triangles: any orientation, open, non-manifold, self-intersecting.
    rig : Rig or None
        3-D handles to embed (see :func:`~.embed.handle_samples`; bones get at
        least ``samples_per_bone`` samples and at most ``h / 2`` between them).
    resolution : float, int or None
        Lattice spacing ``h`` as a fraction of the bounding-box diagonal (e.g.
        0.02), or a budget of volume vertices (e.g. 20000); None means
        :func:`default_budget` of the soup's vertex count.
    samples_per_bone : int
        The least number of samples inside each bone and cage edge.
    stage : callable(str) or None
        Called with a line describing each step.

    Returns
    -------
    CarvedVolume
        ``report`` holds :func:`~.soup.clean_soup`'s report and
        ``self_intersections`` (pairs of crossing triangles), ``spacing``
        (h relative to the diagonal), ``surface_samples``, ``lattice_points``,
        ``volume_vertices``, ``volume_tetrahedra``, ``dropped_pieces``,
        ``interpolated`` and ``projected`` (input vertices inside the volume,
        and outside it), ``clipped_samples`` and ``lost_handles``, and
        ``seconds`` per step.

    Raises
    ------
    MeshError
        A soup with no triangle of positive area, NaN or infinite
        coordinates, or one that encloses no volume (suggesting the surface
        domain).
    RigError
        A rig that is not 3-D, or every handle outside the volume.
    InputError
        A resolution out of range (see :func:`check_resolution`).
    """
    from .triangle_tree import TriangleTree

    say = stage or (lambda s: None)
    check_resolution(resolution)
    seconds = {}
    t0 = time.perf_counter()
    # Everything below works in coordinates centred on the triangles' bounding box, scaled to a unit
    # diagonal and rounded to a grid of 2**-20: the same shape scaled, moved or rounded differently
    # gives the same numbers, so the same volume.
    V = check_vertices(V)
    if V.shape[1] != 3:
        raise MeshError(f"V must have shape (n, 3) for a surface in space, got {V.shape}")
    F = index_array(F, "F", 3, len(V), error=MeshError)
    if len(F) == 0:
        raise MeshError("F is empty: the mesh has no triangles")
    used_pos = V[np.unique(F)]
    lo, hi = used_pos.min(axis=0), used_pos.max(axis=0)
    centre = 0.5 * (lo + hi)
    diag = float(np.linalg.norm(hi - lo))
    if not diag > 0:
        raise MeshError("V: the soup's triangles have no extent")
    # The same soup in another vertex or face order gives the same numbers too: both are sorted.
    Yin = _snapped((V - centre) / diag)
    perm = np.lexsort(Yin.T[::-1])
    rank = np.empty_like(perm)
    rank[perm] = np.arange(len(perm))
    Fs = rank[F]
    first = np.argmin(Fs, axis=1)  # each face from its smallest index, keeping its orientation
    Fs = np.take_along_axis(Fs, (first[:, None] + np.arange(3)) % 3, axis=1)
    soup = clean_soup(Yin[perm], Fs[np.lexsort(Fs.T[::-1])])
    input_rows = soup.vertex_map[rank]  # input vertex -> clean vertex
    Y = soup.vertices
    tree = TriangleTree(Y, soup.faces)
    report = dict(soup.report)
    report["self_intersections"] = int(len(tree.self_intersections()))
    r = report
    say(f"soup: {r['input_faces']:,} triangles in {r['parts']} part(s), {r['open_parts']} open, "
        f"{r['holes']} boundary loop(s), {r['self_intersections']:,} pairs of triangles intersecting; merged "
        f"{r['welded_vertices']:,} duplicate vertices, dropped {r['degenerate_faces']:,} degenerate and "
        f"{r['duplicate_faces']:,} duplicate faces, turned {r['flipped_faces']:,}")
    seconds["soup"] = time.perf_counter() - t0

    t = time.perf_counter()
    enclosed = _enclosed_volume(tree, Y)
    if not enclosed > 0:
        raise MeshError("F: the triangles enclose no volume (generalized winding number below 1/2 everywhere); "
                        "for sheets, cloth or cards use the surface domain (--domain surface)")
    n_handles_est = 0 if rig is None else len(handle_samples(rig, samples_per_bone).points)
    h, S = _spacings(tree, Y, soup.faces, enclosed, resolution, n_handles_est)
    samples = None
    H = np.zeros((0, 3))
    if rig is not None:
        samples = handle_samples(rig, samples_per_bone, spacing=0.5 * h * diag)
        H = _snapped((samples.points - centre) / diag)
    from scipy.spatial import cKDTree

    if len(H):
        far = cKDTree(H).query(S, distance_upper_bound=HANDLE_CLEARANCE * h)[0] > HANDLE_CLEARANCE * h
        S = S[far]
    S = _thinned(S, SAMPLE_MERGE * h)  # also sorts them: TetGen's ties then do not depend on the input's order
    L = _bcc_lattice(lo=Y.min(axis=0) - h, hi=Y.max(axis=0) + h, h=h)
    near = cKDTree(np.vstack([S, H])).query(L, distance_upper_bound=LATTICE_CLEARANCE * h)[0]
    L = L[near > LATTICE_CLEARANCE * h]
    L = L[tree.winding_number(L, WINDING_ACCURACY) > 0.5]
    seconds["points"] = time.perf_counter() - t
    say(f"volume points: {len(H):,} handle samples, {len(S):,} surface samples, {len(L):,} interior lattice "
        f"points (spacing {h:.3g} of the diagonal)")

    t = time.perf_counter()
    # Handle samples first, each at its own vertex (coincident ones share one).
    Hu, h_index = _unique_points(H, 1e-9)
    points = np.vstack([Hu, S, L])
    nodes, T = _tetgen_points(points, margin=2.0 * h)
    n_box = 8
    seconds["tetrahedralize"] = time.perf_counter() - t

    t = time.perf_counter()
    real = (T >= n_box).all(axis=1)
    keep = np.zeros(len(T), dtype=bool)
    cand = np.flatnonzero(real)
    keep[cand] = tree.winding_number(nodes[T[cand]].mean(axis=1), WINDING_ACCURACY) > 0.5
    # Edges that leave the shape across a gap.
    K = T[keep]
    pairs = np.sort(np.stack([K[:, [0, 0, 0, 1, 1, 2]], K[:, [1, 2, 3, 2, 3, 3]]], axis=2).reshape(-1, 2), axis=1)
    E, inv = unique_rows(pairs, return_inverse=True)
    test = np.arange(len(E))
    mid = 0.5 * (nodes[E[test, 0]] + nodes[E[test, 1]])
    out = tree.winding_number(mid, WINDING_ACCURACY) < GAP_WINDING
    crossing = np.zeros(len(E), dtype=bool)
    if out.any():
        dist = tree.closest_points(mid[out])[0]
        crossing[test[out]] = dist > GAP_TOLERANCE * h
    bad = crossing[inv].reshape(-1, 6).any(axis=1)
    kept = np.flatnonzero(keep)
    keep[kept[bad]] = False
    report["gap_tetrahedra"] = int(bad.sum())
    seconds["carve"] = time.perf_counter() - t

    keep, peeled = _peel_slivers(nodes, T, keep)
    report["peeled_slivers"] = peeled

    K = T[keep]
    n_nodes = len(nodes)
    if len(K) == 0 or np.abs(simplex_signed_volumes(nodes, K)).sum() <= NO_VOLUME:
        raise MeshError("F: the triangles enclose no volume (no tetrahedron is inside them by their winding "
                        "number); for sheets, cloth or cards use the surface domain (--domain surface)")
    in_volume = np.zeros(n_nodes, dtype=bool)
    in_volume[K.ravel()] = True
    handle_nodes = n_box + np.arange(len(Hu))
    lost = np.zeros(0, dtype=bool)
    if samples is not None:
        sample_node = handle_nodes[h_index]
        inside = in_volume[sample_node]
        lost = clip_to_inside(rig, samples, inside, "volume", stacklevel=3)  # RigError if nothing is left
        report["clipped_samples"] = int((~inside).sum())
        report["lost_handles"] = [name for name, gone in zip(rig.handle_names(), lost) if gone]
    # Pieces (sharing vertices) without a handle sample are dropped.
    from scipy.sparse.csgraph import connected_components

    rows = np.repeat(np.arange(len(K)), 4)
    inc = sp.coo_matrix((np.ones(K.size), (K.ravel(), rows)), shape=(n_nodes, len(K))).tocsr()
    _, piece = connected_components(inc @ inc.T, directed=False)
    dropped = 0
    if len(Hu):
        held = np.unique(piece[handle_nodes[in_volume[handle_nodes]]])
        tet_piece = piece[K[:, 0]]
        good = np.isin(tet_piece, held)
        dropped = len(np.unique(tet_piece[~good]))
        K = K[good]
        keep[np.flatnonzero(keep)[~good]] = False
        in_volume[:] = False
        in_volume[K.ravel()] = True
    report["dropped_pieces"] = int(dropped)
    embedded = np.zeros(0, dtype=np.int64)
    if samples is not None:
        embedded = sample_node[in_volume[sample_node]]

    # Compact the kept vertices; handle samples keep their exact coordinates.
    used = np.flatnonzero(in_volume)
    new = np.full(n_nodes, -1, dtype=np.int64)
    new[used] = np.arange(len(used))
    X = nodes[used] * diag + centre
    if samples is not None:
        exact = np.zeros((n_nodes, 3))
        exact[sample_node] = samples.points
        is_sample = np.zeros(n_nodes, dtype=bool)
        is_sample[sample_node] = True
        X[is_sample[used]] = exact[used[is_sample[used]]]
    TK = new[K]
    embedded = new[embedded]

    t = time.perf_counter()
    transfer, n_in = _transfer(nodes, T, keep, new, soup, TK, (X - centre) / diag, input_rows)
    seconds["transfer"] = time.perf_counter() - t
    report.update(spacing=h, surface_samples=int(len(S)), lattice_points=int(len(L)),
                  volume_vertices=int(len(X)), volume_tetrahedra=int(len(TK)),
                  interpolated=int(n_in), projected=int(len(V) - n_in), seconds=seconds)
    say(f"volume: {len(X):,} vertices, {len(TK):,} tetrahedra; {n_in:,} input vertices inside it, "
        f"{len(V) - n_in:,} projected onto it")
    return CarvedVolume(vertices=X, tetrahedra=TK, embedded=embedded, lost=lost, transfer=transfer,
                        spacing=h * diag, report=report)


def tet_quality(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(t,) volume over that of the regular tetrahedron with the same longest edge (1 regular, 0 flat)."""
    P = V[T]
    L = np.linalg.norm(P[:, [0, 0, 0, 1, 1, 2]] - P[:, [1, 2, 3, 2, 3, 3]], axis=2).max(axis=1)
    return np.abs(simplex_signed_volumes(V, T)) * 6.0 * np.sqrt(2.0) / np.maximum(L, 1e-300) ** 3


def _peel_slivers(V: np.ndarray, T: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, int]:
    """Drop kept slivers (quality below ``SLIVER_QUALITY``) from the volume's boundary, repeatedly.

    Slivers join nearly coplanar samples of the surface; on the boundary they
    add no volume, only ill-conditioned stiffness. Inside, where removing one
    would open a crack, only degenerate ones go (zero volume to rounding).
    """
    keep = keep.copy()
    q = np.ones(len(T))
    q[keep] = tet_quality(V, T[keep])
    bad = keep & (q < SLIVER_QUALITY)
    faces = np.sort(T[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1)
    _, face_id = unique_rows(faces, return_inverse=True)
    face_id = face_id.reshape(-1, 4)
    peeled = 0
    for _ in range(20):
        if not bad.any():
            break
        uses = np.bincount(face_id[keep].ravel(), minlength=int(face_id.max()) + 1)
        on_boundary = (uses[face_id] == 1).any(axis=1)
        drop = bad & on_boundary
        if not drop.any():
            break
        keep &= ~drop
        bad &= ~drop
        peeled += int(drop.sum())
    flat = keep & (q < 1e-9)
    keep &= ~flat
    return keep, peeled + int(flat.sum())


def _snapped(X: np.ndarray) -> np.ndarray:
    """``X`` rounded to multiples of ``2 ** -SNAP_BITS`` (normalized coordinates; see :func:`carve_volume`)."""
    return np.round(X * 2.0 ** SNAP_BITS) / 2.0 ** SNAP_BITS


def _thinned(X: np.ndarray, r: float) -> np.ndarray:
    """``X`` without the points closer than ``r`` to an earlier kept one (in lexicographic order: order-free)."""
    if len(X) < 2:
        return X
    X = X[np.lexsort(X.T[::-1])]
    i, j, _ = close_pairs(X, X, r)
    later = i > j
    if not later.any():
        return X
    # Greedy in order: a point goes when a kept earlier point is within r.
    drop = np.zeros(len(X), dtype=bool)
    i, j = i[later], j[later]
    order = np.argsort(i, kind="stable")
    i, j = i[order], j[order]
    for a, b in zip(i.tolist(), j.tolist()):  # only the few close pairs
        if not drop[b]:
            drop[a] = True
    return X[~drop]


def _unique_points(X: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Points within ``tol`` of an earlier one merged: (unique points, index of each input point)."""
    index = np.arange(len(X))
    if len(X) > 1:
        i, j, _ = close_pairs(X, X, tol)
        earlier = i > j
        np.minimum.at(index, i[earlier], j[earlier])
        index = index[index]  # chains are short: coincident points
    keep, inverse = np.unique(index, return_inverse=True)
    return X[keep], inverse.ravel()


def _transfer(nodes, T, kept, new, soup: Soup, TK, Xn, rows) -> tuple[sp.csr_matrix, int]:
    """Rows of barycentric weights giving each input vertex from the volume (see the module docstring).

    ``nodes`` and ``soup`` are in the normalized coordinates, ``Xn`` the kept vertices there too;
    ``rows`` maps the input's vertices to the soup's.
    """
    from scipy.spatial import cKDTree

    from ..geometry import boundary_faces

    Q = soup.vertices
    nW = len(Q)
    cols = np.zeros((nW, 4), dtype=np.int64)
    vals = np.zeros((nW, 4))
    # Soup vertices that are vertices of the volume (its surface samples) are themselves.
    at, node = cKDTree(Xn).query(Q, distance_upper_bound=1e-12)
    inside = np.isfinite(at)
    cols[inside, 0] = node[inside]
    vals[inside, 0] = 1.0
    rest = np.flatnonzero(~inside)
    tet, bary = locate_in_tetrahedra(nodes, T, Q[rest])
    found = tet >= 0
    found[found] = kept[tet[found]]
    hit = rest[found]
    inside[hit] = True
    cols[hit] = new[T[tet[found]]]
    vals[hit] = np.clip(bary[found], 0.0, None)
    out = np.flatnonzero(~inside)
    if len(out):
        tri, lam, _ = closest_point_rows(Q[out], Xn, boundary_faces(TK, Xn))
        cols[out, :3] = tri
        vals[out, :3] = lam
        cols[out, 3] = tri[:, 0]
    vals /= vals.sum(axis=1, keepdims=True)
    # ``rows``: input vertex -> welded vertex, so coincident vertices share their row.
    M = rows_matrix(cols, vals, len(Xn))
    return sp.csr_matrix(M[rows]), int(inside[rows].sum())
