"""Handles (points, bones, cages) and the boundary conditions they impose.

Glossary (shared with the rest of the package)::

    C   (c, d) float   joint positions
    BE  (nb, 2) int    bone edges, rows of joint indices (start, end): a bone turns about its start
                       joint (Blender's head) and ends at its end joint (Blender's tail)
    CE  (ne, 2) int    cage edges, joining two point handles
    PE  (np, 2) int    pseudo edges: hierarchy only, no boundary condition
    CF  (nf, 3) int    cage faces (3-D cages), triangles of point handles
    P   (p,) int       point handles: joints on no bone, in joint order

Weight columns follow libigl's order: the point handles in joint order, then
the bones in edge order, so ``m = p + nb`` columns.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._arrays import float_array, index_array
from .errors import RigError




@dataclass(frozen=True)
class Rig:
    """A set of handles: point handles, bones and cages, mixed freely.

    Parameters
    ----------
    joints : (c, d) float
        Joint positions ``C`` (d = 2 or 3).
    bones : (nb, 2) int or None
        Bone edges ``BE`` (0-based joint indices). None means no bones.
    cage_edges : (ne, 2) int or None
        Cage edges ``CE``, each joining two point handles. They may cross
        here (a posed cage folds); weights refuse a crossing cage
        (:meth:`check_cage_edges`).
    pseudo_edges : (np, 2) int or None
        Pseudo edges ``PE``: part of the hierarchy, no boundary condition.
    cage_faces : (nf, 3) int or None
        Triangles of point handles bounding a 3-D cage (weights are
        barycentric on them).
    bone_groups : (nb,) int or None
        The handle each bone belongs to, numbered ``0..g-1`` (every number
        used): bones with the same number form one handle, weight column
        ``p + bone_groups[e]`` (a skeleton's joint that owns the segments to
        all its children). None: each bone is its own handle, in edge order.
    joint_names : sequence of str or None
        A name per joint (a skeleton's), used in handle names and messages:
        a point handle is named by its joint, a bone handle by the joint its
        bones start from. None: handles are named by index.

    Raises
    ------
    RigError
        Empty rig, non-finite joints, indices out of range, zero-length bones,
        cage edges or faces that join joints which are not point handles,
        bone groups that do not number every group.

    Examples
    --------
    >>> rig = Rig(joints=[[0, 0], [1, 0], [2, 0]], bones=[[0, 1]])
    >>> rig.point_handles.tolist(), rig.n_handles
    ([2], 2)
    """

    joints: np.ndarray
    bones: np.ndarray = field(default=None)
    cage_edges: np.ndarray = field(default=None)
    pseudo_edges: np.ndarray = field(default=None)
    cage_faces: np.ndarray = field(default=None)
    bone_groups: np.ndarray = field(default=None)
    joint_names: tuple = field(default=None)

    def __post_init__(self):
        C = float_array(self.joints, "joints", RigError)
        if C.ndim != 2 or C.shape[0] == 0:
            raise RigError(f"the rig is empty: joints must have shape (c, d) with c >= 1, got {C.shape}")
        if C.shape[1] not in (2, 3):
            raise RigError(f"joints must be 2-D or 3-D points, got {C.shape[1]} columns")
        if not np.all(np.isfinite(C)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(C), axis=1))[0])
            raise RigError(f"joint {bad} has a NaN or infinite coordinate")
        object.__setattr__(self, "joints", C)
        for name, cols in (("bones", 2), ("cage_edges", 2), ("pseudo_edges", 2), ("cage_faces", 3)):
            a = index_array(getattr(self, name), name, cols, len(C), error=RigError, what="joint")
            object.__setattr__(self, name, a)
        BE = self.bones
        groups = np.arange(len(BE)) if self.bone_groups is None else np.asarray(self.bone_groups)
        if groups.shape != (len(BE),) or (len(BE) and (not np.issubdtype(groups.dtype, np.integer)
                                                         or set(np.unique(groups).tolist()) != set(range(int(groups.max()) + 1)))):
            raise RigError(f"bone_groups must hold one group number per bone ({len(BE)}), numbering groups "
                           f"0..g-1 with every number used, got {np.asarray(self.bone_groups).tolist()}")
        object.__setattr__(self, "bone_groups", groups.astype(np.int64))
        if self.joint_names is not None:
            names = tuple(str(n) for n in self.joint_names)
            if len(names) != len(C):
                raise RigError(f"joint_names must name each of the {len(C)} joints, got {len(names)} names")
            object.__setattr__(self, "joint_names", names)
        if len(BE):
            lengths = np.linalg.norm(C[BE[:, 1]] - C[BE[:, 0]], axis=1)
            scale = max(float(np.ptp(C, axis=0).max()), float(lengths.max()))
            zero = np.flatnonzero(lengths <= 1e-12 * max(scale, 1e-300))
            if len(zero):
                e = int(zero[0])
                raise RigError(f"bone {e} (joints {BE[e, 0]} -> {BE[e, 1]}) has zero length")
        on_bone = np.zeros(len(C), bool)
        on_bone[BE.ravel()] = True
        for name in ("cage_edges", "cage_faces"):
            a = getattr(self, name)
            if a.size and on_bone[a.ravel()].any():
                j = int(a.ravel()[on_bone[a.ravel()]][0])
                raise RigError(f"{name} must join point handles, but joint {j} lies on a bone")
        if self.n_handles == 0:
            raise RigError("the rig is empty: it has no point handles and no bones")

    # ------------------------------------------------------------------ queries
    @property
    def dim(self) -> int:
        """Dimension of the joint coordinates (2 or 3)."""
        return int(self.joints.shape[1])

    @property
    def point_handles(self) -> np.ndarray:
        """(p,) int: joints on no bone, in joint order (libigl's ``P``)."""
        on_bone = np.zeros(len(self.joints), bool)
        on_bone[self.bones.ravel()] = True
        return np.flatnonzero(~on_bone)

    @property
    def n_groups(self) -> int:
        """Number of bone handles (bone groups; the number of bones when none are grouped)."""
        return int(self.bone_groups.max()) + 1 if len(self.bones) else 0

    @property
    def grouped(self) -> bool:
        """Whether some handle is made of several bones."""
        return self.n_groups < len(self.bones)

    @property
    def bone_columns(self) -> np.ndarray:
        """(nb,) int: the weight column of each bone, ``p + bone_groups``."""
        return len(self.point_handles) + self.bone_groups

    @property
    def n_handles(self) -> int:
        """Number of weight columns: point handles plus bone handles."""
        return int(len(self.point_handles) + self.n_groups)

    def edge_name(self, e: int) -> str:
        """A readable name of bone ``e``: ``"bone 3 (joints 2 -> 5)"``, or ``"bone Hips -> Spine"`` with joint names."""
        a, b = int(self.bones[e, 0]), int(self.bones[e, 1])
        if self.joint_names is not None:
            return f"bone {self.joint_names[a]} -> {self.joint_names[b]}"
        return f"bone {int(e)} (joints {a} -> {b})"

    def check_cage_edges(self, dim: int | None = None) -> None:
        """Raise :class:`RigError` unless the cage edges, seen in ``dim`` dimensions, meet only at shared joints.

        In 2-D a cage is one or more simple polygons: two cage edges may share
        a joint, and meet only there. Edges that cross, touch (a joint on
        another edge), run along each other or join the same two joints make
        every method's weights wrong: mean value coordinates leave [0, 1] by
        orders of magnitude, and the linear values two edges impose where
        they meet disagree. The test is exact
        (:func:`bbweights.geometry.segment_intersections`). Whether the edges
        close into loops is for the methods to ask (mean value coordinates
        do; an open chain of cage edges is a fine constraint for bbw).

        Parameters
        ----------
        dim : {2, 3} or None
            The dimension the rig is used in (a 3-column rig on a 2-D mesh
            is seen in its first two columns); None: the rig's own. In 3-D
            nothing is checked: segments in space meet only by accident, and
            a 3-D cage is its faces (see
            :func:`bbweights.methods.mvc.mean_value_weights`).

        Raises
        ------
        RigError
            Two cage edges that meet elsewhere than at a shared joint; the
            message names the first pair (0-based edge and joint indices, as
            the other rig messages) and counts the pairs.

        Examples
        --------
        >>> square = [[0, 0], [1, 0], [1, 1], [0, 1]]
        >>> Rig(joints=square, cage_edges=[[0, 1], [1, 2], [2, 3], [3, 0]]).check_cage_edges()
        >>> Rig(joints=square, cage_edges=[[0, 1], [1, 3], [3, 2], [2, 0]]).check_cage_edges()  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        bbweights.errors.RigError: cage edges cross: cage edge 1 (joints 1 -> 3) and cage edge 3 (joints 2 -> 0) meet ...
        """
        from .geometry import segment_intersections

        CE = self.cage_edges
        if (self.dim if dim is None else dim) != 2 or len(CE) < 2:
            return
        pairs = segment_intersections(self.joints[:, :2], CE)
        if len(pairs):
            names = self.joint_names or tuple(str(j) for j in range(len(self.joints)))
            i, j = (f"cage edge {int(e)} (joints {names[CE[e, 0]]} -> {names[CE[e, 1]]})" for e in pairs[0])
            raise RigError(f"cage edges cross: {i} and {j} meet away from a shared joint ({len(pairs)} such "
                           f"pair{'s' if len(pairs) > 1 else ''}); the cage must be one or more simple polygons")

    def handle_names(self) -> list[str]:
        """The name of each weight column, in column order: the one name of a handle everywhere.

        Figures, progress lines, ``bbw weights --json`` reports, ``bbw compare``
        (its ``--handle N`` draws the column named ``handle N``), glTF joints and
        Blender vertex groups all name a handle by this list. Every number in a
        name counts from 0, as the arrays do: the weight column (``W[:, j]``,
        the ``.dmat`` file's column ``j``, ``skin.joints[j]`` in glTF) and the
        joints (rows of ``joints``, as in ``bones`` and every :class:`RigError`
        message). A ``.tgf`` file numbers its joint lines from 1: joint ``j``
        here is the ``.tgf``'s joint ``j + 1``.

        * ``"handle 0 (point, joint 11)"``: column 0 is the point handle at joint 11;
        * ``"handle 3 (bone, joints 1->3)"``: column 3 is the bone from joint 1
          (the joint it turns about) to joint 3;
        * ``"handle 3 (bones, joints 1->3, 1->4)"``: several bones grouped into one handle
          (``bone_groups``).

        With ``joint_names`` (a skeleton read from an asset) the names are the
        asset's instead: a point handle is named by its joint, a bone handle by
        the joint(s) its bones start from (``"Hips"``, ``"Spine/Spine1"``).

        Returns
        -------
        list of str
            ``n_handles`` names.

        Examples
        --------
        >>> Rig(joints=[[0, 0], [1, 0], [2, 0], [5, 5]], bones=[[0, 1], [1, 2]]).handle_names()
        ['handle 0 (point, joint 3)', 'handle 1 (bone, joints 0->1)', 'handle 2 (bone, joints 1->2)']
        """
        if self.joint_names is not None:
            names = [self.joint_names[int(j)] for j in self.point_handles]
            for g in range(self.n_groups):
                tails = np.unique(self.bones[self.bone_groups == g, 0])
                names.append("/".join(self.joint_names[int(t)] for t in tails))
            return names
        names = [f"handle {col} (point, joint {int(j)})" for col, j in enumerate(self.point_handles)]
        p = len(names)
        for g in range(self.n_groups):
            es = np.flatnonzero(self.bone_groups == g)
            pairs = ", ".join(f"{int(self.bones[e, 0])}->{int(self.bones[e, 1])}" for e in es)
            names.append(f"handle {p + g} ({'bone' if len(es) == 1 else 'bones'}, joints {pairs})")
        return names

    def subset(self, columns) -> "Rig":
        """The rig of the handles in ``columns`` only, in that (increasing) order.

        Joints that no kept handle uses are removed (a joint left on no bone
        would otherwise become a point handle), and the indices renumbered.

        Parameters
        ----------
        columns : (k,) int or (m,) bool
            Weight columns to keep.

        Raises
        ------
        RigError
            No column kept, or indices out of range.

        Examples
        --------
        >>> rig = Rig(joints=[[0, 0], [1, 0], [2, 0], [5, 5]], bones=[[0, 1], [1, 2]])
        >>> sub = rig.subset([0, 2])
        >>> sub.joints.tolist(), sub.bones.tolist(), sub.handle_names()
        ([[1.0, 0.0], [2.0, 0.0], [5.0, 5.0]], [[0, 1]], ['handle 0 (point, joint 2)', 'handle 1 (bone, joints 0->1)'])
        """
        m = self.n_handles
        cols = np.asarray(columns)
        if cols.dtype == bool:
            if cols.shape != (m,):
                raise RigError(f"columns: a mask must have one entry per handle ({m}), got {cols.shape}")
            cols = np.flatnonzero(cols)
        cols = np.unique(cols.astype(np.int64))
        if len(cols) == 0 or cols.min() < 0 or cols.max() >= m:
            raise RigError(f"columns must name at least one of the handles 0..{m - 1}, got {np.asarray(columns).tolist()}")
        P = self.point_handles
        keep_col = np.zeros(m, dtype=bool)
        keep_col[cols] = True
        kept_points = P[keep_col[:len(P)]]
        kept_bones = np.flatnonzero(keep_col[self.bone_columns])
        used = np.zeros(len(self.joints), dtype=bool)
        used[kept_points] = True
        used[self.bones[kept_bones].ravel()] = True
        ce = self.cage_edges[used[self.cage_edges].all(axis=1)] if len(self.cage_edges) else self.cage_edges
        cf = self.cage_faces[used[self.cage_faces].all(axis=1)] if len(self.cage_faces) else self.cage_faces
        pe = self.pseudo_edges[used[self.pseudo_edges].all(axis=1)] if len(self.pseudo_edges) else self.pseudo_edges
        new = np.cumsum(used) - 1
        _, groups = np.unique(self.bone_groups[kept_bones], return_inverse=True)
        names = None if self.joint_names is None else [n for n, u in zip(self.joint_names, used) if u]
        return Rig(joints=self.joints[used], bones=new[self.bones[kept_bones]], cage_edges=new[ce],
                   pseudo_edges=new[pe], cage_faces=new[cf], bone_groups=groups.ravel(), joint_names=names)

    def bone_parents(self) -> np.ndarray:
        """(nb,) int: each bone's parent bone (the bone that ends at its start joint), -1 for roots."""
        BE = self.bones
        parent = np.full(len(BE), -1, dtype=np.int64)
        ending_at = {int(end): e for e, end in enumerate(BE[:, 1])}
        for e, start in enumerate(BE[:, 0]):
            parent[e] = ending_at.get(int(start), -1)
        return parent

    def bone_samples(self, per_bone: int) -> tuple[np.ndarray, np.ndarray]:
        """Points spread evenly along every bone, endpoints included.

        Parameters
        ----------
        per_bone : int
            Number of samples strictly inside each bone (>= 0).

        Returns
        -------
        points : (k, d) float
            The joints of all bones (each once) followed by the interior samples.
        bone : (k,) int
            The bone each interior sample belongs to, -1 for joints.
        """
        C, BE = self.joints, self.bones
        ends = np.unique(BE.ravel())
        t = np.arange(1, per_bone + 1) / (per_bone + 1)
        inner = (C[BE[:, 0]][:, None, :] * (1 - t)[None, :, None]
                 + C[BE[:, 1]][:, None, :] * t[None, :, None]).reshape(-1, C.shape[1])
        owner = np.repeat(np.arange(len(BE)), per_bone)
        return (np.vstack([C[ends], inner]),
                np.concatenate([np.full(len(ends), -1), owner]))

    # ------------------------------------------------------------------ files
    @classmethod
    def from_file(cls, path: str | Path) -> "Rig":
        """Read a rig from a libigl/gptoolbox ``.tgf`` file (see :func:`bbweights.io.read_tgf`)."""
        from .io.tgf import read_tgf

        return cls.from_tgf(read_tgf(path))

    @classmethod
    def from_tgf(cls, t) -> "Rig":
        """The rig of a ``.tgf`` file already read (:class:`bbweights.io.tgf.TGF`, from :func:`bbweights.io.read_tgf`)."""
        return cls(joints=t.joints, bones=t.bones, cage_edges=t.cage_edges, pseudo_edges=t.pseudo_edges)

    def to_file(self, path: str | Path) -> None:
        """Write the rig as ``.tgf``.

        Raises
        ------
        RigError
            Grouped bones, which ``.tgf`` cannot hold.
        """
        from .io.tgf import write_tgf

        if self.grouped:
            raise RigError("a .tgf file has one handle per bone: this rig groups bones into handles")

        write_tgf(path, self.joints, bones=self.bones, cage_edges=self.cage_edges,
                  pseudo_edges=self.pseudo_edges)


# ---------------------------------------------------------------------- boundary conditions
@dataclass(frozen=True)
class BoundaryConditions:
    """Known weight values at the vertices that lie on handles.

    Attributes
    ----------
    b : (k,) int
        Constrained vertex indices, sorted ascending.
    bc : (k, m) float
        Their weights, one column per handle in libigl's order; rows sum to one.
    handle_vertices : list of (h_i,) int arrays
        For each handle column, the vertices that lie on that handle itself
        (the point's vertex; the vertices along a bone). Used for checks.
    """

    b: np.ndarray
    bc: np.ndarray
    handle_vertices: list


def joints_in(V: np.ndarray, rig: Rig) -> np.ndarray:
    """The rig's joints in the domain's dimension (a 2-D domain drops a constant z)."""
    d = V.shape[1]
    C = rig.joints
    if C.shape[1] == d:
        return C
    if d == 2 and C.shape[1] == 3:
        return C[:, :2]
    raise RigError(f"the rig is {C.shape[1]}-D but the mesh is {d}-D")


def boundary_conditions(V: np.ndarray, rig: Rig, tol: float = 1e-6, warn_partial: bool = True) -> BoundaryConditions:
    """Boundary conditions of the rig's handles on a mesh whose vertices embed them.

    Point handles constrain their vertex (1 for the handle, 0 for the others);
    every vertex along a bone gets 1 for the bone; vertices along a cage edge
    or on a cage face get linear (barycentric) values of its point handles.
    A vertex on several bones (a shared joint) is split evenly, as libigl does.

    Parameters
    ----------
    V : (n, d) float
        Domain vertices (d = 2 or 3).
    rig : Rig
        The handles; a 3-column rig on a 2-D mesh uses its first two columns.
    tol : float
        Distance, relative to the mesh's bounding-box diagonal, within which a
        vertex counts as lying on a handle.
    warn_partial : bool
        Warn (``UserWarning``) about a bone with vertices on only part of its
        length; meshing with the handles embedded warns itself, so callers
        that just meshed pass False.

    Returns
    -------
    BoundaryConditions

    Raises
    ------
    RigError
        A point handle farther than ``tol`` from every vertex (the message gives
        the distance), a bone with no vertex on it, two handles on one vertex,
        2-D cage edges that cross (:meth:`Rig.check_cage_edges`).

    Examples
    --------
    >>> V = np.array([[0., 0], [1, 0], [2, 0], [1, 1]])
    >>> bcs = boundary_conditions(V, Rig(joints=[[0, 0], [2, 0]]))
    >>> bcs.b.tolist(), bcs.bc.tolist()
    ([0, 2], [[1.0, 0.0], [0.0, 1.0]])
    """
    from .geometry import bounding_box_diagonal, point_segment_distance, point_triangle_barycentric

    V = np.asarray(V, dtype=float)
    C = joints_in(V, rig)
    rig.check_cage_edges(C.shape[1])
    scale = max(bounding_box_diagonal(np.vstack([V, C])), np.finfo(float).tiny)
    eps = tol * scale
    P, BE = rig.point_handles, rig.bones
    p, m = len(P), rig.n_handles
    bone_col = rig.bone_columns
    column_of_joint = np.full(len(C), -1)
    column_of_joint[P] = np.arange(p)

    rows, cols, vals = [], [], []
    handle_vertices: list = []
    owner = np.full(len(V), -1)  # which point handle / bone claimed a vertex first (collision check)

    def claim(verts: np.ndarray, handle: int, what: str) -> None:
        clash = verts[(owner[verts] >= 0) & (owner[verts] != handle)]
        if len(clash):
            other = int(owner[clash[0]])
            raise RigError(f"two handles share mesh vertex {int(clash[0])}: {names[other]} and {what}")
        owner[verts] = handle

    names = rig.handle_names()
    # Point handles: the nearest vertex, which must be within tolerance.
    for col, j in enumerate(P):
        d = np.linalg.norm(V - C[j], axis=1)
        v = int(np.argmin(d))
        if d[v] > eps:
            raise RigError(
                f"{names[col]} at {np.array2string(C[j], precision=6)} is not on a mesh "
                f"vertex: the nearest vertex {v} is {d[v]:.6g} away ({100 * d[v] / scale:.3g}% of the shape's size); "
                "mesh the shape with the handles embedded")
        claim(np.array([v]), col, names[col])
        rows.append([v]); cols.append([col]); vals.append([1.0])
        handle_vertices.append(np.array([v]))
    # Bones: every vertex on the segment; shared joints are claimed by several bones.
    bone_vertices: list = []
    on_bones = np.zeros(len(V), dtype=np.int64)
    lengths = np.linalg.norm(C[BE[:, 1]] - C[BE[:, 0]], axis=1) if len(BE) else np.zeros(0)
    for e, (a, c) in enumerate(BE):
        d, t = point_segment_distance(V, C[a], C[c])
        verts = np.flatnonzero(d <= eps)
        col = int(bone_col[e])
        if len(verts) == 0:
            raise RigError(f"{names[col]} has no mesh vertex on it: it lies outside the "
                           "shape or is not embedded")
        # A bone that leaves the shape (or is not embedded) is constrained only where it has vertices.
        covered = (t[verts].min() * lengths[e] <= eps, (1 - t[verts].max()) * lengths[e] <= eps)
        if warn_partial and not all(covered):
            import warnings

            warnings.warn(f"{names[col]} has mesh vertices only from {t[verts].min():.3g} to "
                          f"{t[verts].max():.3g} of its length: the rest lies outside the shape or is not "
                          "embedded, so only that part is constrained", UserWarning, stacklevel=2)
        # Vertices at the bone's ends may be shared with the bones meeting there.
        near_end = np.minimum(np.linalg.norm(V[verts] - C[a], axis=1), np.linalg.norm(V[verts] - C[c], axis=1))
        interior = verts[near_end > eps]
        claim(interior, col, names[col])
        on_bones[verts] += 1
        rows.append(verts); cols.append(np.full(len(verts), col)); vals.append(np.ones(len(verts)))
        bone_vertices.append(verts)
    for g in range(rig.n_groups):
        handle_vertices.append(np.unique(np.concatenate([bone_vertices[e] for e in np.flatnonzero(rig.bone_groups == g)])))
    point_vertex = np.concatenate(handle_vertices[:p]) if p else np.zeros(0, int)
    if np.any(on_bones[point_vertex] > 0):
        v = int(point_vertex[on_bones[point_vertex] > 0][0])
        raise RigError(f"two handles share mesh vertex {v}: a point handle lies on a bone")
    # Cage edges: linear interpolation of the two point handles' columns.
    for (a, c) in rig.cage_edges:
        d, t = point_segment_distance(V, C[a], C[c])
        verts = np.flatnonzero(d <= eps)
        rows += [verts, verts]
        cols += [np.full(len(verts), column_of_joint[a]), np.full(len(verts), column_of_joint[c])]
        vals += [1 - t[verts], t[verts]]
    # Cage faces (3-D): barycentric interpolation of the three corners.
    for face in rig.cage_faces:
        if V.shape[1] != 3:
            raise RigError("cage faces need a 3-D mesh")
        d, bary = point_triangle_barycentric(V, *C[face])
        verts = np.flatnonzero(d <= eps)
        for k in range(3):
            rows.append(verts); cols.append(np.full(len(verts), column_of_joint[face[k]])); vals.append(bary[verts, k])

    r = np.concatenate(rows).astype(np.int64)
    c_ = np.concatenate(cols).astype(np.int64)
    v_ = np.concatenate(vals)
    b = np.unique(r)
    local = np.searchsorted(b, r)
    bc = np.zeros((len(b), m))
    # A value written twice (a cage corner reached from two edges) is the same value: keep it once.
    np.maximum.at(bc, (local, c_), v_)
    bc /= bc.sum(axis=1, keepdims=True)
    return BoundaryConditions(b=b, bc=bc, handle_vertices=handle_vertices)
