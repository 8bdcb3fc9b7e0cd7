"""The viewer's gizmos: one per point handle (it translates), one per bone (it turns about its start joint).

Bone gizmos are nested as the bones are (a child's scene node lies under its
parent's), so the page moves children with their parents, as forward
kinematics does. Each bone's gizmo is drawn in the bone's rest frame
``B_e`` (x along the bone), so that its rotation arcs start along the bone;
its pose relative to its parent gizmo's is ``B_parent^T R_e B_e`` for the
bone's relative rotation ``R_e`` in rest axes.
"""
from __future__ import annotations

import numpy as np

from ..deform.kinematics import bone_order
from ..errors import InputError

__all__ = ["RigGizmos", "bone_frames", "rotation_z"]


def rotation_z(angle: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about z by ``angle (k,)`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((len(angle), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def bone_frames(C3: np.ndarray, BE: np.ndarray, planar: bool) -> np.ndarray:
    """(nb, 3, 3) rest frame of each bone of joints ``C3 (c, 3)``: columns x along the bone, then two normals.

    Planar rigs turn about z only, so their frames do too.

    Examples
    --------
    >>> B = bone_frames(np.array([[0., 0, 0], [0, 2, 0]]), np.array([[0, 1]]), planar=True)
    >>> np.round(B[0] @ [1.0, 0, 0], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    u = C3[BE[:, 1]] - C3[BE[:, 0]]
    if planar:
        return rotation_z(np.arctan2(u[:, 1], u[:, 0]))
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    # The shortest turn from x to u (Rodrigues), and a half turn about z where u is -x.
    x = np.array([1.0, 0.0, 0.0])
    k = np.cross(x, u)
    c = u @ x
    K = np.zeros((len(u), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K -= K.transpose(0, 2, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(c > -1 + 1e-9, 1.0 / (1.0 + c), 0.0)
    R = np.eye(3) + K + (K @ K) * f[:, None, None]
    R[c <= -1 + 1e-9] = np.diag([-1.0, -1.0, 1.0])
    return R


class RigGizmos:
    """The transform controls of a rig on a viser server, and the pose they show.

    Parameters
    ----------
    server : viser.ViserServer
    rig : Rig
        The handles, in dimension ``dim``.
    dim : int
        2 (gizmos move in the xy plane and turn about z) or 3.
    size : float
        A gizmo's size in scene units.

    Attributes
    ----------
    points : list
        One gizmo per point handle, at its joint.
    bones : list
        One gizmo per bone, at its start joint (position and orientation
        relative to its parent bone's gizmo).
    """

    def __init__(self, server, rig, dim: int, size: float):
        from .._optional import require

        self._tf = require("viser.transforms", extra="view", feature="the interactive viewer (bbw view)")
        self.rig, self.dim = rig, dim
        C3 = np.zeros((len(rig.joints), 3))
        C3[:, :dim] = rig.joints
        self._C3 = C3
        BE, P = rig.bones, rig.point_handles
        nb = len(BE)
        self._B = bone_frames(C3, BE, planar=dim == 2)
        parent = rig.bone_parents()
        self._Bp = np.array([self._B[p] if p >= 0 else np.eye(3) for p in parent]).reshape(nb, 3, 3)
        server.scene.add_frame("/rig", show_axes=False)
        axes = (True, True, dim == 3)
        self.points = [
            server.scene.add_transform_controls(
                f"/rig/point{j}", scale=size, position=C3[j], active_axes=axes, disable_rotations=True,
                depth_test=False, line_width=3.0)
            for j in P]
        # Bones sharing a start joint get rings of sizes 1 to 1.6 times the base, so each can be grabbed.
        starts = BE[:, 0]
        rank = np.array([np.sum(starts[:e] == starts[e]) for e in range(nb)], dtype=float)
        siblings = np.array([np.sum(starts == s) for s in starts], dtype=float)
        ring = 1.0 + 0.6 * rank / np.maximum(siblings - 1, 1)
        self.bones: list = [None] * nb
        names = [""] * nb
        for e in bone_order(rig):  # a parent's scene node before its children's
            p = parent[e]
            names[e] = (names[p] if p >= 0 else "/rig") + f"/bone{e}"
            offset = C3[BE[e, 0]] - (C3[BE[p, 0]] if p >= 0 else 0.0)
            self.bones[e] = server.scene.add_transform_controls(
                names[e], scale=size * ring[e], active_axes=axes,
                disable_axes=True, disable_sliders=True, depth_test=False, line_width=3.0,
                position=self._Bp[e].T @ offset,
                wxyz=self._tf.SO3.from_matrix(self._Bp[e].T @ self._B[e]).wxyz)
        columns = np.concatenate([np.arange(len(P)), len(P) + rig.bone_groups]).astype(int)
        self._column_of = {g.name: int(j) for g, j in zip(self.points + self.bones, columns)}

    @property
    def all(self) -> list:
        """The point handles' gizmos, then the bones'."""
        return self.points + self.bones

    def column_of(self, name: str) -> int | None:
        """The weight column a gizmo (by scene name) moves; None for another name."""
        return self._column_of.get(name)

    def on_update(self, callback) -> None:
        """Call ``callback(event)`` whenever the page moves a gizmo."""
        for g in self.all:
            g.on_update(callback)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rotations (nb, d, d), translations (p, d))``: the pose the gizmos show.

        Rotations are relative to the parent bone, about the bone's start joint, in
        rest axes (as :func:`bbweights.deform.handle_transforms` takes them).
        """
        d, P = self.dim, self.rig.point_handles
        t = np.array([g.position for g in self.points], dtype=float).reshape(len(P), 3)
        t = (t - self._C3[P])[:, :d]
        q = np.array([g.wxyz for g in self.bones], dtype=float).reshape(-1, 4)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        G = np.array([self._tf.SO3(x).as_matrix() for x in q]).reshape(-1, 3, 3)
        # A child gizmo's frame is its parent gizmo's times G; the bone's rotation about its start joint,
        # relative to its parent and in rest axes, is then B_parent G B_e^T.
        R = self._Bp @ G @ self._B.transpose(0, 2, 1)
        if d == 2:
            R = rotation_z(np.arctan2(R[:, 1, 0], R[:, 0, 0]))[:, :2, :2]
        return R, t

    def set_pose(self, rotations=None, translations=None) -> None:
        """Move the gizmos to a pose (the caller batches it with ``server.atomic()``).

        ``rotations`` and ``translations`` and the InputError for wrong ones
        are those of the public :meth:`bbweights.viz.viewer.Viewer.set_pose`,
        which calls this.
        """
        from ..deform import as_rotation_matrices

        d, P, nb = self.dim, self.rig.point_handles, len(self.rig.bones)
        R = np.broadcast_to(np.eye(d), (nb, d, d)) if rotations is None else \
            as_rotation_matrices(rotations, d, nb)[:, :d, :d]
        t = np.zeros((len(P), d)) if translations is None else np.asarray(translations, float)
        if t.shape != (len(P), d) or not np.all(np.isfinite(t)):
            raise InputError(f"translations must be finite, of shape ({len(P)}, {d}), got {t.shape}")
        R3 = np.broadcast_to(np.eye(3), (nb, 3, 3)).copy()
        R3[:, :d, :d] = R
        t3 = np.zeros((len(P), 3))
        t3[:, :d] = t
        for i, g in enumerate(self.points):
            g.position = self._C3[P[i]] + t3[i]
        for e, g in enumerate(self.bones):
            g.wxyz = self._tf.SO3.from_matrix(self._Bp[e].T @ R3[e] @ self._B[e]).wxyz
