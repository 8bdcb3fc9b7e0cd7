"""Triangle soups as artists make them: welded, cleaned and oriented part by part, with what was repaired.

A soup is any ``V (n, 3)``, ``F (f, 3)``: self-intersecting, made of parts
that interpenetrate, open, non-manifold, with duplicated faces, degenerate
triangles, unwelded seams and flipped faces. :func:`clean_soup` makes the
version that the volume mesher (:mod:`.carve`) and the surface domain work
on, and says what it changed:

1. **weld**: vertices closer than ``WELD_TOLERANCE`` times the bounding-box
   diagonal become one (UV seams, split normals);
2. **drop** triangles that collapse (a repeated vertex after welding), have
   zero area, or repeat another triangle's three vertices (either
   orientation: the first is kept);
3. **orient** each connected part consistently across its manifold edges,
   and turn closed-looking parts so that they enclose positive volume
   (generalized winding numbers count a flipped face against its part).

The input's vertices keep their identity through ``vertex_map``: input
vertex ``i`` is clean vertex ``vertex_map[i]``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .._arrays import index_array, unique_rows
from ..errors import MeshError
from ..geometry import bounding_box_diagonal, close_pairs
from .validate import check_vertices, boundary_edges

#: Vertices closer than this fraction of the bounding-box diagonal are one vertex.
WELD_TOLERANCE = 1e-7
#: Triangles whose area is at most this fraction of ``diag ** 2`` are degenerate and dropped.
AREA_TOLERANCE = 1e-14


@dataclass(frozen=True)
class Soup:
    """A cleaned triangle soup and the map back to the input.

    Attributes
    ----------
    vertices : (n, 3) float
        Welded vertex positions (each the position of its first input vertex).
    faces : (f, 3) int
        Triangles kept, oriented part by part (see the module docstring).
    vertex_map : (n_input,) int
        Input vertex ``i`` is ``vertices[vertex_map[i]]``; vertices used by no
        kept triangle still map to their welded vertex.
    part : (f,) int
        Connected part of each triangle (parts share no vertex), numbered by
        size, largest first.
    used : (n,) bool
        Vertices used by a kept triangle.
    report : dict
        What was found and repaired (see :func:`clean_soup`).
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_map: np.ndarray
    part: np.ndarray
    used: np.ndarray
    report: dict = field(default_factory=dict)

    @property
    def n_parts(self) -> int:
        """Number of connected parts."""
        return int(self.part.max()) + 1 if len(self.part) else 0


def weld_vertices(V: np.ndarray, tol: float) -> np.ndarray:
    """(n,) int: a representative for each vertex, the same for vertices within ``tol`` (transitively).

    Representatives are numbered ``0..k-1`` in the order of their first vertex.

    >>> weld_vertices(np.array([[0., 0, 0], [1, 0, 0], [0, 0, 1e-9]]), 1e-6).tolist()
    [0, 1, 0]
    """
    from scipy.sparse.csgraph import connected_components

    n = len(V)
    i, j, _ = close_pairs(V, V, tol)
    keep = i < j
    graph = sp.coo_matrix((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    # Renumber by first occurrence, so that the result does not depend on the labelling's order.
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.ravel()]


def _face_graph(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Manifold edges' face pairs: ``(f1, f2, same_direction, edge_count)``.

    ``same_direction[k]`` is True when faces ``f1[k]`` and ``f2[k]`` traverse
    their shared edge the same way (inconsistent orientation).
    ``edge_count`` is the number of faces on each undirected edge, per half edge.
    """
    H = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    face = np.repeat(np.arange(len(F)), 3)
    key = np.sort(H, axis=1)
    _, inv, counts = unique_rows(key, return_inverse=True, return_counts=True)
    per_half = counts[inv]
    two = np.flatnonzero(per_half == 2)
    order = two[np.argsort(inv[two], kind="stable")]
    a, b = order[0::2], order[1::2]
    same = H[a, 0] == H[b, 0]
    return face[a], face[b], same, per_half


def _orient_parts(V: np.ndarray, F: np.ndarray, part: np.ndarray, n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    """Flip faces so that each part is consistent across manifold edges and encloses positive volume.

    Returns ``(F, flipped (f,) bool)``.
    """
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    f = len(F)
    f1, f2, same, _ = _face_graph(F)
    pairs = sp.coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(f, f)).tocsr()
    ncomp, comp = connected_components(pairs, directed=False)
    # One breadth-first search from a virtual root (node f) joined to the first face of every patch; a
    # face's flip is its predecessor's, toggled where the two traverse their edge the same way.
    roots = np.unique(comp, return_index=True)[1]
    a = np.r_[f1, f2, np.full(len(roots), f)]
    b = np.r_[f2, f1, roots]
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(f + 1, f + 1)).tocsr()
    order, pred = breadth_first_order(graph, f, directed=True, return_predecessors=True)
    toggle = sp.coo_matrix((np.r_[same, same].astype(float) + 1.0, (np.r_[f1, f2], np.r_[f2, f1])),
                           shape=(f, f)).tocsr()
    pred = pred[:f]
    depth = np.zeros(f + 1, dtype=np.int64)
    flag = np.zeros(f, dtype=bool)
    inner = np.flatnonzero(pred < f)
    if len(inner):
        flag[inner] = np.asarray(toggle[inner, pred[inner]]).ravel() == 2.0
    # Depths follow the search order: each face comes after its predecessor.
    ordered = order[1:]
    for _ in range(f):
        new_depth = depth[pred[ordered]] + 1
        if np.array_equal(new_depth, depth[ordered]):
            break
        depth[ordered] = new_depth
    flip = np.zeros(f + 1, dtype=bool)
    for level in range(2, int(depth.max()) + 1):
        at = np.flatnonzero(depth[:f] == level)
        flip[at] = flip[pred[at]] ^ flag[at]
    flip = flip[:f]
    G = np.where(flip[:, None], F[:, [0, 2, 1]], F)
    # Each part as a whole: positive enclosed volume (open parts: the side most of their faces had).
    X = V[G]
    vol6 = np.einsum("ij,ij->i", X[:, 0], np.cross(X[:, 1], X[:, 2]))
    part_vol = np.bincount(part, weights=vol6, minlength=n_parts)
    # Patches within a part (split by non-manifold edges) are oriented independently, each by its volume.
    patch_vol = np.bincount(comp, weights=vol6, minlength=ncomp)
    scale = np.bincount(comp, weights=np.abs(vol6), minlength=ncomp)
    patch_part = np.zeros(ncomp, dtype=np.int64)
    patch_part[comp] = part
    sign = np.where(np.abs(patch_vol) > 1e-9 * np.maximum(scale, 1e-300), np.sign(patch_vol),
                    np.sign(part_vol[patch_part]))
    # A patch with no volume of its own (a flat sheet): keep the orientation most of its faces came with.
    flat = sign == 0
    if flat.any():
        kept = np.bincount(comp, weights=np.where(flip, -1.0, 1.0), minlength=ncomp)
        sign[flat] = np.where(kept[flat] >= 0, 1.0, -1.0)
    turn = sign[comp] < 0
    flip ^= turn
    G = np.where(flip[:, None], F[:, [0, 2, 1]], F)
    return G, flip


def clean_soup(V, F, weld_tolerance: float = WELD_TOLERANCE) -> Soup:
    """Weld, drop degenerate and duplicate triangles, and orient a triangle soup part by part.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (f, 3) int
        Triangles, any orientation, possibly self-intersecting or non-manifold.
    weld_tolerance : float
        Vertices closer than this times the bounding-box diagonal become one.

    Returns
    -------
    Soup
        ``report`` holds: ``input_vertices``, ``input_faces``, ``welded_vertices``
        (input vertices merged into another), ``degenerate_faces``,
        ``duplicate_faces``, ``flipped_faces``, ``faces``, ``vertices``
        (used clean vertices), ``parts``, ``open_parts`` (parts with
        boundary edges), ``boundary_edges``, ``holes`` (boundary loops),
        ``non_manifold_edges`` (edges of three or more triangles),
        ``unused_vertices`` (input vertices of no kept triangle).

    Raises
    ------
    MeshError
        Bad shapes, NaN or infinite coordinates, indices out of range, no
        triangle, or no triangle left with a positive area.

    Examples
    --------
    Two copies of one triangle, one flipped and unwelded, and a collapsed one:

    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0], [0, 0, 0]])
    >>> s = clean_soup(V, [[0, 1, 2], [3, 4, 5], [0, 0, 1]])
    >>> s.faces.tolist(), s.vertex_map.tolist()
    ([[0, 1, 2]], [0, 1, 2, 2, 1, 0])
    >>> {k: s.report[k] for k in ("welded_vertices", "degenerate_faces", "duplicate_faces")}
    {'welded_vertices': 3, 'degenerate_faces': 1, 'duplicate_faces': 1}
    """
    from scipy.sparse.csgraph import connected_components

    V = check_vertices(V)
    if V.shape[1] != 3:
        raise MeshError(f"V must have shape (n, 3) for a surface in space, got {V.shape}")
    F0 = index_array(F, "F", 3, len(V), error=MeshError)  # repeated indices allowed: those faces are dropped
    if len(F0) == 0:
        raise MeshError("F is empty: the mesh has no triangles")
    diag = bounding_box_diagonal(V)
    rep = weld_vertices(V, weld_tolerance * diag)
    first = np.zeros(int(rep.max()) + 1, dtype=np.int64)
    first[rep[::-1]] = np.arange(len(V))[::-1]
    W = V[first]
    G = rep[F0]
    S = np.sort(G, axis=1)
    collapsed = (S[:, 1:] == S[:, :-1]).any(axis=1)
    X = W[G]
    area = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)
    degenerate = collapsed | ~(area > AREA_TOLERANCE * diag * diag)
    keep = np.flatnonzero(~degenerate)
    _, firsts = unique_rows(S[keep], return_index=True)
    unique_keep = keep[np.sort(firsts)]
    n_duplicate = len(keep) - len(unique_keep)
    G = G[unique_keep]
    if len(G) == 0:
        raise MeshError(f"F: none of the {len(F0)} triangles has a positive area (all are degenerate or "
                        "collapse when coincident vertices are merged)")
    used = np.zeros(len(W), dtype=bool)
    used[G.ravel()] = True
    # Parts: triangles joined through shared vertices.
    nv = len(W)
    face_of = np.repeat(np.arange(len(G)), 3)
    inc = sp.coo_matrix((np.ones(G.size), (G.ravel(), face_of)), shape=(nv, len(G))).tocsr()
    ncomp, vlabel = connected_components(inc @ inc.T, directed=False)
    flabel = vlabel[G[:, 0]]
    sizes = np.bincount(flabel, minlength=ncomp)
    order = np.argsort(-sizes, kind="stable")
    rank = np.empty(ncomp, dtype=np.int64)
    rank[order] = np.arange(ncomp)
    part = rank[flabel]
    n_parts = int(part.max()) + 1
    G, flipped = _orient_parts(W, G, part, n_parts)

    B = boundary_edges(G)
    H = np.sort(G[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = unique_rows(H, return_counts=True)
    open_part = np.zeros(n_parts, dtype=bool)
    if len(B):
        # Boundary edges' part: that of a face on them (both ends are in it).
        open_part[np.unique(rank[vlabel[B[:, 0]]])] = True
    holes = 0
    if len(B):
        _, blabel = connected_components(sp.coo_matrix((np.ones(len(B)), (B[:, 0], B[:, 1])), shape=(nv, nv)),
                                         directed=False)
        holes = len(np.unique(blabel[np.unique(B.ravel())]))
    report = {
        "input_vertices": int(len(V)),
        "input_faces": int(len(F0)),
        "welded_vertices": int(len(V) - len(W)),
        "degenerate_faces": int(degenerate.sum()),
        "duplicate_faces": int(n_duplicate),
        "flipped_faces": int(flipped.sum()),
        "faces": int(len(G)),
        "vertices": int(used.sum()),
        "parts": n_parts,
        "open_parts": int(open_part.sum()),
        "boundary_edges": int(len(B)),
        "holes": int(holes),
        "non_manifold_edges": int((counts > 2).sum()),
        "unused_vertices": int((~used[rep]).sum()),
    }
    return Soup(vertices=W, faces=G, vertex_map=rep, part=part, used=used, report=report)


