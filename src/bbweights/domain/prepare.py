"""Turn a loaded mesh and a rig into the domain the weights are computed on."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, MeshError, RigError
from ..geometry import bounding_box_diagonal
from ..rig import Rig
from .tetrahedralize import tetrahedralize_surface
from .triangulate import remesh_2d
from .validate import _check_vertices, orient_triangles_2d, validate_mesh

# z spread, relative to the diagonal, below which a mesh (or rig) is planar.
PLANAR_TOLERANCE = 1e-12
# How far (relative to the diagonal) the joints may sit off a 2-D mesh's plane.
RIG_PLANE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Domain:
    """The mesh the weights live on, with the rig in the same dimension.

    Attributes
    ----------
    vertices : (N, d) float
        Vertex positions, d = 2 (z dropped) or 3.
    elements : (t, d + 1) int
        Counter-clockwise triangles (2-D) or positively oriented tetrahedra (3-D).
    n_input : int
        The first ``n_input`` vertices are the input mesh's vertices, in
        order; weights restrict to the input mesh as ``W[:n_input]``.
    dim : int
        2 or 3.
    source : str
        ``"given"`` (the input elements, validated), ``"remeshed"`` (2-D,
        re-triangulated around the handles) or ``"tetrahedralized"`` (a 3-D
        surface filled by TetGen).
    rig : Rig or None
        The rig with joints in ``dim`` columns (z dropped in 2-D).
    embedded : (k,) int or None
        For ``"tetrahedralized"``: the vertices that are the embedded handle
        points (see :class:`TetMesh`); None otherwise.
    """

    vertices: np.ndarray
    elements: np.ndarray
    n_input: int
    dim: int
    source: str
    rig: Rig | None = None
    embedded: np.ndarray | None = None


def _elements(mesh, name: str) -> np.ndarray | None:
    a = getattr(mesh, name, None)
    if a is None:
        return None
    a = np.asarray(a)
    return a if a.size else None


def _rig_2d(rig: Rig | None, z: float, diag: float) -> Rig | None:
    if rig is None or rig.dim == 2:
        return rig
    off = np.abs(rig.joints[:, 2] - z)
    if off.max() > RIG_PLANE_TOLERANCE * diag:
        j = int(np.argmax(off))
        raise RigError(f"rig: the mesh is planar at z = {z:.6g}, but joint {j} has z = "
                       f"{rig.joints[j, 2]:.6g}")
    return Rig(joints=rig.joints[:, :2], bones=rig.bones, cage_edges=rig.cage_edges,
               pseudo_edges=rig.pseudo_edges, cage_faces=rig.cage_faces)


def prepare_domain(mesh, rig: Rig | None, *, remesh: bool = False, max_area: float | None = None,
                   switches: str = "pq2Y", samples_per_bone: int = 10,
                   max_volume: float | None = None) -> Domain:
    """Validate a mesh and make it a domain for weights, meshing it if needed.

    Rules: a 2-D triangle mesh (2 columns, or constant z) is validated,
    oriented counter-clockwise and used as is, or re-triangulated around the
    handles with ``remesh=True`` (:func:`remesh_2d`); a 3-D tetrahedral mesh
    is validated and used as is; a 3-D triangle surface without tetrahedra is
    filled with :func:`tetrahedralize_surface`.

    Parameters
    ----------
    mesh : object
        Anything with attributes ``vertices (n, 2|3)``, ``triangles (f, 3)``
        and ``tetrahedra (t, 4)`` (the last two may be None or empty), such
        as the io layer's mesh data.
    rig : Rig or None
        The handles. In 2-D its joints may have a third column equal to the
        mesh's z; it is dropped.
    remesh : bool
        Re-triangulate a 2-D mesh so every handle is embedded.
    max_area : float or None
        Largest triangle area when remeshing (None: no bound).
    switches : str
        TetGen switches for a surface.
    samples_per_bone : int
        Samples embedded inside each bone and cage edge of a surface.
    max_volume : float or None
        Largest tetrahedron volume for a surface (None: no bound).

    Returns
    -------
    Domain

    Raises
    ------
    MeshError
        Invalid meshes (see :func:`validate_mesh`), a mesh without elements,
        an open surface.
    RigError
        Joints off a 2-D mesh's plane, a 2-D rig on a 3-D mesh, handles
        outside a surface.
    InputError
        ``remesh=True`` for a 3-D mesh.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> mesh = SimpleNamespace(vertices=np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]),
    ...                        triangles=np.array([[0, 2, 1]]), tetrahedra=None)
    >>> d = prepare_domain(mesh, Rig(joints=[[0.2, 0.2, 0.0]]))
    >>> d.dim, d.source, d.elements.tolist(), d.rig.joints.shape
    (2, 'given', [[0, 1, 2]], (1, 2))
    """
    V = _check_vertices(getattr(mesh, "vertices", None), "mesh.vertices")
    F = _elements(mesh, "triangles")
    T = _elements(mesh, "tetrahedra")
    diag = bounding_box_diagonal(V)
    planar = V.shape[1] == 2 or float(np.ptp(V[:, 2])) <= PLANAR_TOLERANCE * diag
    if planar:
        if F is None:
            raise MeshError("mesh: a 2-D mesh needs triangles, but mesh.triangles is empty"
                            + (" (it has tetrahedra, which are flat in a plane)" if T is not None
                               else ""))
        z = float(V[0, 2]) if V.shape[1] == 3 else 0.0
        V2 = np.ascontiguousarray(V[:, :2])
        rig2 = _rig_2d(rig, z, diag)
        validate_mesh(V2, F)
        F = orient_triangles_2d(V2, F)
        if remesh:
            if rig2 is None:
                raise InputError("remesh=True needs a rig: there are no handles to embed")
            Vr, Fr = remesh_2d(V2, F, rig2, max_area=max_area)
            return Domain(Vr, Fr, len(V2), 2, "remeshed", rig2)
        return Domain(V2, F, len(V2), 2, "given", rig2)
    if rig is not None and rig.dim != 3:
        raise RigError(f"rig: a 3-D mesh needs 3-D joints, got {rig.dim} columns")
    if T is not None:
        if remesh:
            raise InputError("remesh=True is supported for 2-D triangle meshes only; this mesh "
                             "has tetrahedra")
        validate_mesh(V, T)
        return Domain(V, np.asarray(T, dtype=np.int64), len(V), 3, "given", rig)
    if F is None:
        raise MeshError("mesh: it has neither triangles nor tetrahedra")
    tm = tetrahedralize_surface(V, F, rig, switches=switches, samples_per_bone=samples_per_bone,
                                max_volume=max_volume)
    return Domain(tm.vertices, tm.tetrahedra, tm.n_surface, 3, "tetrahedralized", rig,
                  tm.embedded)
