"""Forward kinematics: relative bone rotations composed down the bone hierarchy.

Bone ``e`` runs from its start joint ``BE[e, 0]``, the joint it turns about
(where it meets its parent: Blender's *head*), to its end joint ``BE[e, 1]``
(Blender's *tail*, which is why "tail" is not used here for the start joint).
A bone's parent is the bone that ends at its start joint
(:meth:`bbweights.rig.Rig.bone_parents`, as libigl's ``directed_edge_parents``);
a bone with no parent is a top bone.
Bone ``e`` with start joint ``r_e`` (rest position), relative rotation ``R_e``
and extra translation ``t_e`` moves a rest point ``x`` to::

    top bone:    F_e(x) = R_e (x - r_e) + r_e + t_e
    child bone:  F_e(x) = F_parent(R_e (x - r_e) + r_e + t_e)

so ``R_e`` turns the bone about its start joint in its parent's (already
posed) frame and ``t_e`` shifts the bone and its descendants, expressed in
the parent's rest frame: libigl's ``forward_kinematics(C, BE, P, dQ, dT)``.
Angles are radians; a 2-D angle turns counter-clockwise with y up (clockwise
on a picture, whose y points down). Transforms are affine ``(d, d+1)`` arrays
``A``: ``x' = A[:, :d] @ x + A[:, d]``.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError, RigError
from ..rig import Rig
from .rotations import as_rotation_matrices


def rig_dimension(rig: Rig, dim: int | None) -> tuple[int, np.ndarray]:
    """(d, joints (c, d)): the dimension to pose in and the joints in it.

    ``dim=None`` is the rig's own; ``dim=2`` on a 3-D rig (a ``.tgf`` always has
    3 columns) drops z, which rotations about z leave alone.
    """
    d = rig.dim if dim is None else int(dim)
    if d not in (2, 3) or d > rig.dim:
        raise InputError(f"dim must be 2 or 3 and at most the rig's dimension {rig.dim}, got {dim}")
    return d, rig.joints[:, :d]


def bone_order(rig: Rig) -> np.ndarray:
    """(nb,) int: the bones ordered so that every parent comes before its children.

    Level by level: the top bones, then their children, then theirs, each
    level in bone index order, whatever order the rig lists its bones in.
    Forward kinematics composes transforms in this order, and the viewer
    nests its gizmos in it (a parent's scene node made before its children's).

    Parameters
    ----------
    rig : Rig
        The bones; parents by :meth:`Rig.bone_parents`. A rig without bones
        gives an empty order.

    Raises
    ------
    RigError
        The bones form a cycle (each bone starts where another ends, all the way round).

    Examples
    --------
    Bones listed from the end of a chain to its top, with a branch at joint 1:

    >>> rig = Rig(joints=[[0., 0], [1, 0], [2, 0], [3, 0], [1, 1]], bones=[[2, 3], [1, 2], [0, 1], [1, 4]])
    >>> bone_order(rig).tolist()
    [2, 1, 3, 0]
    """
    parent = rig.bone_parents()
    nb = len(parent)
    depth = np.zeros(nb, dtype=np.int64)
    node = parent.copy()
    for _ in range(nb + 1):  # depth by pointer chasing: at most nb steps in a forest
        live = node >= 0
        if not live.any():
            return np.argsort(depth, kind="stable")
        depth[live] += 1
        node[live] = parent[node[live]]
    e = int(np.flatnonzero(node >= 0)[0])
    raise RigError(f"the bones form a cycle through bone {e} (joints {rig.bones[e, 0]} -> {rig.bones[e, 1]}): "
                   "forward kinematics needs a tree")


def forward_kinematics(rig: Rig, rotations, translations=None, *, dim: int | None = None) -> np.ndarray:
    """Absolute affine transform of every bone from its relative rotation (and translation).

    Parameters
    ----------
    rig : Rig
        The bones ``BE`` and rest joints ``C``; hierarchy by :meth:`Rig.bone_parents`.
    rotations : (nb, 4), (nb, d, d) or, for d = 2, (nb,) float
        Each bone's rotation about its start joint ``BE[e, 0]`` (see the
        module docstring), relative to its parent: quaternions ``x y z w``
        (normalised), rotation matrices, or 2-D angles in radians,
        counter-clockwise with y up (``np.deg2rad`` converts degrees). On a
        2-D rig a quaternion or 3x3 matrix must be a rotation about z. None
        means identity.
    translations : (nb, d) float or None
        Extra translation of each bone (and so its descendants) after its
        rotation, in the parent's rest frame (libigl's ``dT``). None means zero.
    dim : int or None
        Pose in this dimension: None is the rig's; 2 poses a 3-D rig (as read
        from ``.tgf``) in its xy plane.

    Returns
    -------
    (nb, d, d+1) float
        ``A[e]`` maps a rest point to its place when it moves rigidly with bone
        ``e``: ``x' = A[e, :, :d] @ x + A[e, :, d]``.

    Raises
    ------
    InputError
        Rotations or translations of the wrong shape, non-finite, zero
        quaternions, non-rotations.
    RigError
        A cycle of bones.

    See Also
    --------
    handle_transforms : one transform per weight column, point handles included.

    Examples
    --------
    A two-bone arm along x; turning the first bone by 90 degrees carries the second along:

    >>> rig = Rig(joints=[[0., 0], [1, 0], [2, 0]], bones=[[0, 1], [1, 2]])
    >>> A = forward_kinematics(rig, [np.pi / 2, 0.0])
    >>> tip = A[1, :, :2] @ [2.0, 0.0] + A[1, :, 2]
    >>> np.round(tip, 12).tolist()
    [0.0, 2.0]
    """
    d, C = rig_dimension(rig, dim)
    BE = rig.bones
    nb = len(BE)
    R = np.broadcast_to(np.eye(d), (nb, d, d)) if rotations is None else as_rotation_matrices(rotations, d, nb)
    if translations is None:
        t = np.zeros((nb, d))
    else:
        t = np.asarray(translations, dtype=float)
        if t.shape != (nb, d):
            raise InputError(f"translations must have shape ({nb}, {d}) (one per bone), got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise InputError("translations have a NaN or infinite entry")
    r = C[BE[:, 0]] if nb else np.zeros((0, d))
    # Local transform of each bone: x -> R (x - r) + r + t.
    local = np.empty((nb, d, d + 1))
    local[:, :, :d] = R
    local[:, :, d] = r - np.einsum("eij,ej->ei", R, r) + t
    parent = rig.bone_parents()
    A = np.empty_like(local)
    # A loop over bones (not vertices): each needs its parent's result first.
    for e in bone_order(rig):
        p = parent[e]
        if p < 0:
            A[e] = local[e]
        else:
            A[e, :, :d] = A[p, :, :d] @ local[e, :, :d]
            A[e, :, d] = A[p, :, :d] @ local[e, :, d] + A[p, :, d]
    return A
