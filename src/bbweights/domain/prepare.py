"""Turn a loaded mesh and a rig into the domain the weights are computed on."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, MeshError, RigError
from ..geometry import bounding_box_diagonal, enclosed_volume
from ..rig import BoundaryConditions, Rig
from .options import MeshingOptions, meshing_options
from .tetrahedralize import tetrahedralize_surface
from .triangulate import remesh_2d
from .validate import check_vertices, orient_triangles_2d, validate_mesh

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
        re-triangulated around the handles), ``"tetrahedralized"`` (a closed
        3-D surface filled by TetGen), ``"carved"`` (a volume carved out of a
        triangle soup by winding numbers, :func:`~.carve.carve_volume`) or
        ``"surface"`` (a triangle soup's own triangles, :func:`~.surface.surface_mesh`).
    rig : Rig or None
        The rig with joints in ``dim`` columns (z dropped in 2-D).
    embedded : (k,) int or None
        For ``"tetrahedralized"`` and ``"carved"``: the vertices that are the
        embedded handle points (see :class:`TetMesh`); None otherwise.
    transfer : (n_input, N) scipy.sparse.csr_matrix or None
        For domains that do not keep the input's vertices (``"carved"``,
        ``"surface"``): barycentric rows giving the input's vertices from the
        domain's, ``W_input = transfer @ W``. None: the input's vertices are
        the first ``n_input`` of the domain.
    lost : (m,) bool or None
        The rig's handles with nothing in the domain (their weight columns
        are zero); None: none.
    conditions : BoundaryConditions or None
        For ``"surface"``: the handles' constraints on the domain, in the
        columns of the handles not lost; None: computed from the vertices on
        the handles (:func:`~bbweights.rig.boundary_conditions`).
    report : dict or None
        What building the domain found and repaired (parts, holes, merged
        vertices, self-intersections, sizes, seconds), for the JSON report.
    """

    vertices: np.ndarray
    elements: np.ndarray
    n_input: int
    dim: int
    source: str
    rig: Rig | None = None
    embedded: np.ndarray | None = None
    transfer: sp.csr_matrix | None = None
    lost: np.ndarray | None = None
    conditions: BoundaryConditions | None = None
    report: dict | None = None

    def with_rig(self, rig: Rig) -> "Domain":
        """This domain with ``rig`` as its handles (the vertices embed them already)."""
        return dataclasses.replace(self, rig=rig)

    def on_input(self, W: np.ndarray) -> np.ndarray:
        """``(n_input, m)``: values ``W (N, m)`` on the domain carried to the input mesh's vertices."""
        if self.transfer is None:
            return W[: self.n_input]
        return np.asarray(self.transfer @ W)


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
    return dataclasses.replace(rig, joints=rig.joints[:, :2])


def prepare_domain(mesh, rig: Rig | None, *, meshing: MeshingOptions | dict | None = None,
                   remesh: bool | None = None, max_area: float | None = None, switches: str | None = None,
                   samples_per_bone: int | None = None, max_volume: float | None = None, domain: str | None = None,
                   resolution=None, stage: Callable[[str], None] | None = None) -> Domain:
    """Validate a mesh and make it a domain for weights, meshing it if needed.

    Rules: a 2-D triangle mesh (2 columns, or constant z) is validated,
    oriented counter-clockwise and used as is, or re-triangulated around the
    handles with ``remesh=True`` (:func:`remesh_2d`); a 3-D tetrahedral mesh
    is validated and used as is. A 3-D triangle surface without tetrahedra
    becomes, by ``domain``:

    * ``"tetgen"``: filled by TetGen (:func:`tetrahedralize_surface`), which
      keeps every surface vertex; it must be closed, consistently oriented
      and free of self-intersections;
    * ``"volume"``: the volume the soup encloses, carved by generalized
      winding numbers (:func:`~.carve.carve_volume`), for any soup;
    * ``"surface"``: the triangles themselves (:func:`~.surface.surface_mesh`),
      for sheets with no volume;
    * ``"auto"`` (the default): ``"tetgen"`` when the surface is clean (closed,
      manifold, consistently oriented, no degenerate triangle, no unused
      vertex, no self-intersection), no finer than the volume asked for (its
      vertex count at most the default budget, or half the ``resolution``
      budget), and TetGen succeeds; else ``"volume"``.

    Parameters
    ----------
    mesh : object
        Anything with attributes ``vertices (n, 2|3)``, ``triangles (f, 3)``
        and ``tetrahedra (t, 4)`` (the last two may be None or empty), such
        as the io layer's mesh data.
    rig : Rig or None
        The handles. In 2-D its joints may have a third column equal to the
        mesh's z; it is dropped.
    meshing : MeshingOptions, dict or None
        How the mesh is meshed (a dict: some of the fields of
        :class:`MeshingOptions`); None: the keywords below, or the defaults.
    remesh, max_area, switches, samples_per_bone, max_volume, domain, resolution
        The fields of :class:`MeshingOptions` as keywords instead (None: not
        given, the default), not together with ``meshing``. ``remesh``
        re-triangulates a 2-D mesh so every handle is embedded (triangles of
        at most ``max_area``); ``domain`` is what a 3-D triangle surface
        becomes (see above; other meshes take ``"auto"`` only);
        ``resolution`` sizes its volume (:func:`~.carve.check_resolution`;
        for TetGen it bounds the tetrahedra's volume, every surface vertex
        kept all the same; None: the carved volume's default budget, TetGen's
        own sizes).
    stage : callable(str) or None
        Called with a line describing each step of building the domain.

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
        ``remesh=True`` for a 3-D mesh; ``domain`` or ``resolution`` for a
        mesh they do not apply to; an unknown ``domain``; ``meshing`` and
        meshing keywords both (see :func:`~.options.meshing_options`).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> mesh = SimpleNamespace(vertices=np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]),
    ...                        triangles=np.array([[0, 2, 1]]), tetrahedra=None)
    >>> d = prepare_domain(mesh, Rig(joints=[[0.2, 0.2, 0.0]]))
    >>> d.dim, d.source, d.elements.tolist(), d.rig.joints.shape
    (2, 'given', [[0, 1, 2]], (1, 2))
    >>> prepare_domain(mesh, Rig(joints=[[0.2, 0.2, 0.0]]), meshing=MeshingOptions(remesh=True)).source
    'remeshed'
    """
    opts = meshing_options(meshing, remesh=remesh, max_area=max_area, switches=switches,
                           samples_per_bone=samples_per_bone, max_volume=max_volume, domain=domain,
                           resolution=resolution)
    remesh, max_area, domain, resolution = opts.remesh, opts.max_area, opts.domain, opts.resolution
    V = check_vertices(getattr(mesh, "vertices", None), "mesh.vertices")
    F = _elements(mesh, "triangles")
    T = _elements(mesh, "tetrahedra")
    diag = bounding_box_diagonal(V)
    planar = V.shape[1] == 2 or float(np.ptp(V[:, 2])) <= PLANAR_TOLERANCE * diag
    if planar or T is not None:
        what = "a 2-D mesh" if planar else "a tetrahedral mesh"
        if domain != "auto":
            raise InputError(f"domain={domain!r} applies to 3-D triangle surfaces; {what} is used as it is")
        if resolution is not None:
            raise InputError(f"resolution applies to 3-D triangle surfaces; {what} is used as it is"
                             + (" (use max_area with remesh=True)" if planar else ""))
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
            rig2.check_cage_edges(2)  # before Triangle meshes around edges that cross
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
    return _surface_domain(V, np.asarray(F), rig, switches=opts.switches, samples_per_bone=opts.samples_per_bone,
                           max_volume=opts.max_volume, domain=domain, resolution=resolution, stage=stage)


def _unclean(V: np.ndarray, F: np.ndarray) -> str | None:
    """Why TetGen cannot fill the surface ``(V, F)`` as it is, or None when it is clean."""
    from .triangle_tree import TriangleTree
    from .validate import check_closed_surface

    try:
        validate_mesh(V, F)
        check_closed_surface(V, F)
    except MeshError as exc:
        return str(exc).partition(": ")[2] or str(exc)
    pairs = TriangleTree(V, F).self_intersections()
    if len(pairs):
        return f"{len(pairs):,} pairs of its triangles intersect"
    return None


def _surface_domain(V, F, rig, *, switches, samples_per_bone, max_volume, domain, resolution, stage) -> Domain:
    """A 3-D triangle surface made a domain, as ``domain`` says (see :func:`prepare_domain`)."""
    from .carve import carve_volume, check_resolution
    from .surface import surface_mesh

    say = stage or (lambda s: None)
    check_resolution(resolution)
    if rig is not None and rig.dim != 3:
        raise RigError(f"rig: a 3-D mesh needs 3-D joints, got {rig.dim} columns")
    if domain == "surface":
        if rig is None:
            raise InputError("domain='surface' needs a rig: the handles constrain the vertices nearest them")
        if resolution is not None:
            raise InputError("resolution applies to volumes; domain='surface' uses the triangles as they are")
        say("weighting the triangles themselves (surface domain)")
        sm = surface_mesh(V, F, rig, samples_per_bone)
        conditions = BoundaryConditions(b=sm.b, bc=sm.bc,
                                        handle_vertices=[sm.b[sm.bc[:, j] > 0] for j in range(sm.bc.shape[1])])
        return Domain(sm.vertices, sm.triangles, len(V), 3, "surface", rig, transfer=sm.transfer, lost=sm.lost,
                      conditions=conditions, report={"domain": "surface", **sm.report})
    why = None
    if domain == "auto":
        # The size first: a surface too fine for TetGen is carved whatever else holds, and the carve's own
        # soup stage counts its intersections (on a 25,000-vertex character the check costs 0.3 s).
        why = _too_fine(F, resolution) or _unclean(V, F)
    if domain == "tetgen" or (domain == "auto" and why is None):
        volume = max_volume
        if resolution is not None and volume is None:
            volume = _tetgen_volume(V, F, resolution)
        say("tetrahedralizing the surface with the handles embedded")
        try:
            tm = tetrahedralize_surface(V, F, rig, switches=switches, samples_per_bone=samples_per_bone,
                                        max_volume=volume, check_intersections=domain == "tetgen")
            why = _unheld_part(tm, rig)
        except MeshError as exc:
            if domain == "tetgen":
                raise
            why = f"TetGen failed ({exc})"
        if why is not None and domain == "tetgen":
            raise RigError(f"{why}, so its weights are undefined; give every part a handle, or use the carved "
                           "volume (domain 'volume'), which gives such parts the weights of where they sit")
        if why is None:
            report = {"domain": "tetgen", "volume_vertices": int(len(tm.vertices)),
                      "volume_tetrahedra": int(len(tm.tetrahedra)), "interpolated": int(len(V)), "projected": 0,
                      "lost_handles": [] if rig is None else
                      [n for n, gone in zip(rig.handle_names(), tm.lost) if gone]}
            return Domain(tm.vertices, tm.tetrahedra, tm.n_surface, 3, "tetrahedralized", rig, tm.embedded,
                          lost=tm.lost if len(tm.lost) else None, report=report)
    if why is not None:
        say(f"TetGen cannot fill this surface as it is: {why}; carving a volume by winding numbers instead")
    cv = carve_volume(V, F, rig, resolution=resolution, samples_per_bone=samples_per_bone, stage=stage)
    report = {"domain": "volume", **({"tetgen_refused": why} if why else {}), **cv.report}
    return Domain(cv.vertices, cv.tetrahedra, len(V), 3, "carved", rig, cv.embedded, transfer=cv.transfer,
                  lost=cv.lost if len(cv.lost) else None, report=report)


def _unheld_part(tm, rig: Rig | None) -> str | None:
    """Why TetGen's volume ``tm`` cannot be weighted: a separate part of it holds no handle; None if all do."""
    from ..geometry import connected_parts, mesh_edges, reached_vertices

    if rig is None:
        return None
    # Every surface vertex reached from the handles is the usual answer, found without scipy.sparse.csgraph
    # (reached_vertices says why); the parts are labelled only to name one that holds no handle.
    E = mesh_edges(tm.tetrahedra)
    n = len(tm.vertices)
    A = sp.csr_matrix((np.ones(2 * len(E)), (E.ravel(), E[:, ::-1].ravel())), shape=(n, n))
    if len(tm.embedded) and reached_vertices(A, tm.embedded)[: tm.n_surface].all():
        return None
    count, label = connected_parts(tm.tetrahedra, n)
    if count == 1:
        return None
    lonely = np.setdiff1d(np.unique(label[: tm.n_surface]), label[tm.embedded])
    if len(lonely) == 0:
        return None
    vertex = int(np.flatnonzero(label[: tm.n_surface] == lonely[0])[0])
    which = "one of them holds" if len(lonely) == 1 else f"{len(lonely)} of them hold"
    return f"the volume has {count} separate parts and {which} no handle (the one with surface vertex {vertex})"


def _too_fine(F: np.ndarray, resolution) -> str | None:
    """Why a clean surface is better carved to ``resolution`` than filled by TetGen (which keeps every vertex).

    Without a resolution, when the surface has more vertices than the default volume
    (:data:`~.carve.DEFAULT_BUDGET`); with a budget of vertices, when it has more than half of it
    (TetGen adds the interior to them). An edge length leaves the choice to TetGen.
    """
    from .carve import DEFAULT_BUDGET, EDGE_RANGE

    n = len(np.unique(F))
    if resolution is None:
        limit = DEFAULT_BUDGET
    elif float(resolution) > EDGE_RANGE[1]:
        limit = float(resolution) / 2
    else:
        return None
    if n > limit:
        return (f"its {n:,} vertices would all be volume vertices, more than {int(limit):,} (use --domain tetgen "
                "to keep them, or --resolution to size the volume)")
    return None


def _tetgen_volume(V: np.ndarray, F: np.ndarray, resolution) -> float:
    """TetGen's largest tetrahedron volume for ``resolution`` (an edge length or a vertex budget) on a closed surface."""
    from .carve import EDGE_RANGE

    diag = bounding_box_diagonal(V)
    enclosed = enclosed_volume(V, F)
    r = float(resolution)
    if r <= EDGE_RANGE[1]:
        h = r * diag
        return h ** 3 / (6.0 * np.sqrt(2.0))  # a regular tetrahedron's
    return enclosed / (5.5 * r)  # about 5.5 tetrahedra per vertex
