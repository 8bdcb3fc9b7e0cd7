"""Checks that a mesh can carry a finite-element energy, and boundary queries.

Shapes follow the package glossary: ``V (n, d)`` vertex positions, ``F (f, 3)``
triangles, ``T (t, 4)`` tetrahedra; "elements" are triangles in 2-D (and for
3-D surfaces) and tetrahedra in 3-D.
"""
from __future__ import annotations

import numpy as np

from .._arrays import unique_rows
from ..errors import MeshError
from ..geometry import bounding_box_diagonal, simplex_signed_volumes

# Elements whose |area| (|volume|) is at most this fraction of diag**2 (diag**3) are degenerate.
DEGENERATE_TOLERANCE = 1e-12


def check_vertices(V, name: str = "V") -> np.ndarray:
    try:
        V = np.asarray(V, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{name} must be a numeric (n, 2) or (n, 3) array ({exc})") from exc
    if V.ndim != 2 or V.shape[1] not in (2, 3):
        raise MeshError(f"{name} must have shape (n, 2) or (n, 3), got {V.shape}")
    if V.shape[0] == 0:
        raise MeshError(f"{name} is empty: the mesh has no vertices")
    finite = np.isfinite(V).all(axis=1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise MeshError(f"{name}: vertex {bad} has a NaN or infinite coordinate {V[bad].tolist()}")
    return V


def _check_elements(elements, n: int, name: str = "elements", cols: tuple[int, ...] = (3, 4)
                    ) -> np.ndarray:
    E = np.asarray(elements)
    if E.ndim != 2 or E.shape[1] not in cols:
        want = " or ".join(f"(t, {c})" for c in cols)
        raise MeshError(f"{name} must have shape {want}, got {E.shape}")
    if E.shape[0] == 0:
        raise MeshError(f"{name} is empty: the mesh has no elements")
    if not np.issubdtype(E.dtype, np.integer):
        if not np.issubdtype(E.dtype, np.number) or not np.all(np.isfinite(E)) \
                or np.any(E != np.round(E)):
            raise MeshError(f"{name} must hold integer vertex indices, got dtype {E.dtype}")
    E = E.astype(np.int64)
    out = (E < 0) | (E >= n)
    if out.any():
        row = int(np.flatnonzero(out.any(axis=1))[0])
        raise MeshError(f"{name}: element {row} refers to vertex {int(E[row][out[row]][0])}, "
                        f"but the vertices are 0..{n - 1}")
    S = np.sort(E, axis=1)
    rep = (S[:, 1:] == S[:, :-1]).any(axis=1)
    if rep.any():
        row = int(np.flatnonzero(rep)[0])
        raise MeshError(f"{name}: element {row} {E[row].tolist()} repeats a vertex index")
    _, first, inverse, counts = unique_rows(S, return_index=True, return_inverse=True, return_counts=True)
    if len(counts) < len(E):
        copies = np.flatnonzero(first[inverse] != np.arange(len(E)))
        row, orig = int(copies[0]), int(first[inverse[copies[0]]])
        raise MeshError(f"{name}: the mesh is not manifold: {len(copies)} element(s) repeat the vertices of "
                        f"another (duplicated); first: element {row} {E[row].tolist()} repeats element "
                        f"{orig} {E[orig].tolist()}")
    return E


def validate_mesh(V: np.ndarray, elements: np.ndarray) -> None:
    """Raise :class:`MeshError` unless ``(V, elements)`` is a usable finite-element mesh.

    Parameters
    ----------
    V : (n, 2) or (n, 3) float
        Vertex positions.
    elements : (t, 3) or (t, 4) int
        Triangles (2-D meshes, or 3-D surfaces) or tetrahedra (3-D meshes).

    Raises
    ------
    MeshError
        ``V`` of the wrong shape, empty, or with NaN/inf coordinates; elements of
        the wrong shape, empty, non-integer, out of range, repeating a vertex
        or repeating another element's vertices (in any order: a duplicated
        element, non-manifold); degenerate elements (``|area| <= 1e-12
        diag**2``, ``|volume| <= 1e-12 diag**3``, ``diag`` the bounding-box
        diagonal); inverted tetrahedra (negative signed volume); 2-D
        triangles of mixed orientation (folded; a consistently clockwise mesh
        is accepted, see :func:`orient_triangles_2d`); 2-D triangles that are not a manifold
        (an edge used by more than two triangles, or by two on the same side
        of it: overlapping); vertices used by no element (they would make the
        energy singular). The message names the first offender.

    See Also
    --------
    orient_triangles_2d, check_closed_surface

    Examples
    --------
    >>> V = np.array([[0., 0.], [1., 0.], [0., 1.]])
    >>> validate_mesh(V, np.array([[0, 1, 2]]))
    >>> validate_mesh(V, np.array([[0, 1, 1]]))
    Traceback (most recent call last):
    ...
    bbweights.errors.MeshError: elements: element 0 [0, 1, 1] repeats a vertex index
    """
    V = check_vertices(V)
    E = _check_elements(elements, len(V))
    d = V.shape[1]
    if d == 2 and E.shape[1] == 4:
        raise MeshError("elements: 2-D vertices need triangles (t, 3), got tetrahedra (t, 4)")
    diag = bounding_box_diagonal(V)
    k = E.shape[1] - 1  # simplex dimension
    if d == 3 and k == 2:
        # A surface in space: areas are unsigned, orientation is checked by check_closed_surface.
        X = V[E]
        vol = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)
    else:
        vol = simplex_signed_volumes(V, E)
    what = "triangle" if k == 2 else "tetrahedron"
    small = np.abs(vol) <= DEGENERATE_TOLERANCE * diag ** k
    if small.any():
        i = int(np.flatnonzero(small)[0])
        raise MeshError(f"elements: {int(small.sum())} degenerate {what}(s) (zero "
                        f"{'area' if k == 2 else 'volume'} relative to the bounding-box diagonal "
                        f"{diag:.6g}); first: element {i} {E[i].tolist()} with "
                        f"{'area' if k == 2 else 'volume'} {vol[i]:.3g}")
    if d == 3 and k == 3:
        neg = vol < 0
        if neg.any():
            raise MeshError(f"elements: {int(neg.sum())} of {len(E)} tetrahedra are inverted "
                            f"(negative signed volume); first: element {int(np.flatnonzero(neg)[0])}")
    elif d == 2:
        neg = vol < 0
        n_neg = int(neg.sum())
        if 0 < n_neg < len(E):
            minority = neg if n_neg <= len(E) - n_neg else ~neg
            kind = "clockwise" if n_neg <= len(E) - n_neg else "counter-clockwise"
            raise MeshError(f"elements: the triangles are inverted or folded: {int(minority.sum())} "
                            f"of {len(E)} are {kind} while the others are not; first: element "
                            f"{int(np.flatnonzero(minority)[0])}")
        # Triangles of one orientation that share an edge in the same direction lie on the same side of it.
        H = _half_edges(E)
        key, counts = unique_rows(np.sort(H, axis=1), return_counts=True)
        dkey, dcounts = unique_rows(H, return_counts=True)
        for bad, keys, what in ((counts > 2, key, "are used by more than two triangles (non-manifold)"),
                                (dcounts > 1, dkey, "are used twice in the same direction (overlapping "
                                                    "triangles)")):
            if bad.any():
                e = keys[np.flatnonzero(bad)[0]]
                raise MeshError(f"elements: the mesh is not manifold: {int(bad.sum())} edge(s) {what}; "
                                f"first: edge ({int(e[0])}, {int(e[1])})")
    used = np.zeros(len(V), bool)
    used[E.ravel()] = True
    if not used.all():
        unused = np.flatnonzero(~used)
        raise MeshError(f"V: {len(unused)} vertex(es) are used by no element (they would make the "
                        f"energy singular); first: vertex {int(unused[0])}")


def orient_triangles_2d(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Return ``F`` with counter-clockwise triangles: flipped if all are clockwise.

    Parameters
    ----------
    V : (n, 2) float
        Vertex positions (a third column is ignored).
    F : (f, 3) int
        Triangles, all of one orientation.

    Returns
    -------
    F : (f, 3) int
        A new array; rows are reversed when every triangle was clockwise.

    Raises
    ------
    MeshError
        Triangles of mixed orientation (a folded mesh), or bad shapes/indices.

    Examples
    --------
    >>> V = np.array([[0., 0.], [1., 0.], [0., 1.]])
    >>> orient_triangles_2d(V, np.array([[0, 2, 1]])).tolist()
    [[0, 1, 2]]
    """
    V = check_vertices(V)[:, :2]
    F = _check_elements(F, len(V), "F", cols=(3,))
    a = simplex_signed_volumes(V, F)
    neg, pos = a < 0, a > 0
    if neg.any() and pos.any():
        raise MeshError(f"F: the triangles are inverted or folded: {int(neg.sum())} of {len(F)} are "
                        f"clockwise and {int(pos.sum())} counter-clockwise; first clockwise: element "
                        f"{int(np.flatnonzero(neg)[0])}")
    if neg.any():
        return F[:, [0, 2, 1]].copy()
    return F.copy()


def _half_edges(F: np.ndarray) -> np.ndarray:
    """(3f, 2) directed edges of the faces, face by face."""
    return F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)


def boundary_edges(F: np.ndarray) -> np.ndarray:
    """Edges used by exactly one triangle, oriented as in that triangle.

    Parameters
    ----------
    F : (f, 3) int
        Triangles.

    Returns
    -------
    E : (k, 2) int
        Boundary edges in face order. For counter-clockwise 2-D triangles the
        shape lies to the left of each edge.

    Examples
    --------
    >>> boundary_edges(np.array([[0, 1, 2], [0, 2, 3]])).tolist()
    [[0, 1], [1, 2], [2, 3], [3, 0]]
    """
    F = np.asarray(F, dtype=np.int64)
    if F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(f"F must have shape (f, 3), got {F.shape}")
    H = _half_edges(F)
    _, inv, counts = unique_rows(np.sort(H, axis=1), return_inverse=True, return_counts=True)
    return H[counts[inv] == 1]


def boundary_loops(F: np.ndarray) -> list[np.ndarray]:
    """The boundary edges chained into closed loops of vertex indices.

    Parameters
    ----------
    F : (f, 3) int
        Triangles with a manifold boundary.

    Returns
    -------
    loops : list of (m,) int
        Each loop's vertices in boundary-edge order (``loop[i] -> loop[i+1]``
        is a boundary edge, and so is ``loop[-1] -> loop[0]``), longest first.

    Raises
    ------
    MeshError
        A boundary vertex where boundary edges do not chain (an open chain).

    Examples
    --------
    >>> [l.tolist() for l in boundary_loops(np.array([[0, 1, 2], [0, 2, 3]]))]
    [[0, 1, 2, 3]]
    """
    E = boundary_edges(F)
    if len(E) == 0:
        return []
    n = int(E.max()) + 1
    # Outgoing boundary edges of vertex v: order[start[v]:start[v + 1]].
    order = np.argsort(E[:, 0], kind="stable")
    start = np.searchsorted(E[order, 0], np.arange(n + 1))
    used = np.zeros(len(E), bool)
    loops = []
    # Walking is sequential, but only over boundary edges.
    for e0 in range(len(E)):
        if used[e0]:
            continue
        loop, e = [], e0
        while True:
            used[e] = True
            loop.append(int(E[e, 0]))
            v = int(E[e, 1])
            if v == loop[0]:
                break
            candidates = order[start[v]:start[v + 1]]
            candidates = candidates[~used[candidates]]
            if len(candidates) == 0:
                raise MeshError(f"F: the boundary does not close into loops at vertex {v}")
            e = int(candidates[0])
        loops.append(np.array(loop, dtype=np.int64))
    loops.sort(key=len, reverse=True)
    return loops


def check_closed_surface(V: np.ndarray, F: np.ndarray) -> None:
    """Raise :class:`MeshError` unless the triangles form a closed, consistently oriented surface.

    Closed means every edge is shared by exactly two triangles; consistently
    oriented means those two triangles traverse it in opposite directions.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (f, 3) int
        Triangles.

    Raises
    ------
    MeshError
        Bad shapes or indices, duplicated triangles (non-manifold), an edge
        used by one or by more than two triangles (open or non-manifold), or
        an edge traversed twice in the same direction (inconsistent
        orientation); the message gives the count of such edges (triangles)
        and the first one.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    >>> check_closed_surface(V, F)
    >>> check_closed_surface(V, F[:3])
    Traceback (most recent call last):
    ...
    bbweights.errors.MeshError: F: the surface is not closed: 3 edge(s) are used by one triangle only; first: edge (0, 2)
    """
    V = check_vertices(V)
    F = _check_elements(F, len(V), "F", cols=(3,))
    H = _half_edges(F)
    key, inv, counts = unique_rows(np.sort(H, axis=1), return_inverse=True, return_counts=True)
    for bad, what in ((counts == 1, "are used by one triangle only"),
                      (counts > 2, "are used by more than two triangles (non-manifold)")):
        if bad.any():
            e = key[np.flatnonzero(bad)[0]]
            raise MeshError(f"F: the surface is not closed: {int(bad.sum())} edge(s) {what}; "
                            f"first: edge ({int(e[0])}, {int(e[1])})")
    # Each undirected edge is used twice: the two uses must run opposite ways.
    dkey, dcounts = unique_rows(H, return_counts=True)
    bad = dcounts > 1
    if bad.any():
        e = dkey[np.flatnonzero(bad)[0]]
        raise MeshError(f"F: the surface is not consistently oriented: {int(bad.sum())} edge(s) are "
                        f"traversed twice in the same direction; first: edge ({int(e[0])}, {int(e[1])})")
