"""A pose of a rig: one affine transform per weight column, built from rotations or read from a file.

Weight columns are the point handles in joint order, then the bones in edge
order (see :mod:`bbweights.rig`); a pose has the same order, ``(m, d, d+1)``.
Bone rotations are relative to the parent bone and turn each bone about its
start joint ``BE[e, 0]`` (Blender's head; see :mod:`.kinematics` for the
words); angles are radians, counter-clockwise with y up.
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from ..errors import FormatError, InputError
from ..rig import Rig
from .kinematics import forward_kinematics, rig_dimension
from .transforms import as_transforms, identity_transforms


def handle_transforms(rig: Rig, rotations=None, translations=None, *, point_transforms=None,
                      dim: int | None = None) -> np.ndarray:
    """One affine transform per weight column: bones by forward kinematics, point handles moved.

    Parameters
    ----------
    rig : Rig
        The handles.
    rotations : (nb, 4), (nb, d, d), (nb,) float or None
        Relative bone rotations about each bone's start joint, as
        :func:`forward_kinematics` takes them: quaternions ``x y z w``,
        rotation matrices, or (2-D) angles in radians, counter-clockwise with
        y up. None means every bone keeps its rest orientation.
    translations : (p, d) or (m, d) float or None
        ``(p, d)``: translations of the point handles. ``(m, d)``: one row per
        weight column, the point handles' translations then each bone's extra
        translation (libigl's ``dT``, see :func:`forward_kinematics`). None means none.
    point_transforms : (p, d, d+1) or (p, d+1, d+1) float or None
        Full affine transforms of the point handles (e.g. a rotating cage
        vertex's frame); exclusive with point rows in ``translations``.
    dim : int or None
        Pose in this dimension (None: the rig's; 2 poses a 3-D ``.tgf`` rig in its xy plane).

    Returns
    -------
    (m, d, d+1) float
        Identity for every handle nothing was given for.

    Raises
    ------
    InputError
        Shapes that fit none of the above, non-finite values, bad rotations,
        or both ``point_transforms`` and point translations.

    Examples
    --------
    >>> rig = Rig(joints=[[0., 0], [1, 0], [5, 5]], bones=[[0, 1]])  # point handle 2, then bone 0
    >>> A = handle_transforms(rig, rotations=[np.pi], translations=[[1.0, 2.0]])  # pi radians: a half turn
    >>> np.round(A, 12).tolist()
    [[[1.0, 0.0, 1.0], [0.0, 1.0, 2.0]], [[-1.0, -0.0, 0.0], [0.0, -1.0, 0.0]]]
    """
    d, _ = rig_dimension(rig, dim)
    P, nb = rig.point_handles, len(rig.bones)
    p, m = len(P), rig.n_handles
    A = identity_transforms(m, d)
    point_t = bone_t = None
    if translations is not None:
        t = np.asarray(translations, dtype=float)
        if t.shape == (m, d):
            point_t, bone_t = t[:p], t[p:]
        elif t.shape == (p, d):
            point_t = t
        else:
            raise InputError(f"translations must have shape ({p}, {d}) (one per point handle) or ({m}, {d}) "
                             f"(one per weight column), got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise InputError("translations have a NaN or infinite entry")
    if point_transforms is not None:
        if point_t is not None and p and np.any(point_t != 0):
            raise InputError("give point handles either translations or point_transforms, not both")
        A[:p] = as_transforms(point_transforms, p, d, "point_transforms")
    elif point_t is not None:
        A[:p, :, d] = point_t
    if nb:
        A[p:] = forward_kinematics(rig, rotations, bone_t, dim=d)
    elif rotations is not None and np.size(rotations):
        raise InputError("rotations were given but the rig has no bones")
    return A


def read_pose(path, rig: Rig, *, dim: int | None = None) -> np.ndarray:
    """Handle transforms of a rig read from a matrix file (``.dmat``, ``.npy``, ``.csv``).

    The layout is recognised from the matrix's shape (``nb`` bones, ``p``
    point handles, ``m = p + nb`` columns, dimension ``d``):

    * ``(nb, 4)``, or one column of ``4 nb`` values (libigl's ``column_to_quats``,
      as ``hand-pose.dmat``): relative bone rotations about each bone's start
      joint as quaternions ``x y z w``, composed by :func:`forward_kinematics`;
      point handles stay put.
    * ``(nb, 1)`` on a 2-D pose: bone rotation angles in radians (an angle beyond
      ``4 pi`` warns: degrees written by mistake).
    * ``(p, d)``: translations of the point handles; bones stay put.
    * ``(m (d+1), d)``: one affine transform per weight column, stacked as
      libigl's LBS ``T``: block ``j`` (rows ``j (d+1)`` to ``j (d+1) + d``) is
      ``A[j].T``, so ``lbs_matrix(V, W) @ T`` deforms.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    rig : Rig
        The rig the pose is for.
    dim : int or None
        Pose in this dimension (None: the rig's; 2 poses a 3-D ``.tgf`` rig in its xy plane).

    Returns
    -------
    (m, d, d+1) float

    Raises
    ------
    FormatError
        Unreadable file, NaN or infinite values, a shape that fits none of the
        layouts (the message lists those that would), zero quaternions or
        non-rotations; the message starts with the file's name.

    Warns
    -----
    UserWarning
        Angles beyond two full turns (``|angle| > 4 pi``), which are almost
        certainly degrees: the message names the file, the first such bone and
        the remedy.

    Examples
    --------
    >>> import tempfile
    >>> from bbweights.io import write_matrix
    >>> f = os.path.join(tempfile.mkdtemp(), "pose.dmat")
    >>> write_matrix(f, [[0, 0, 1, 0]])  # 180 degrees about z
    >>> rig = Rig(joints=[[0., 0, 0], [1, 0, 0]], bones=[[0, 1]])
    >>> np.round(read_pose(f, rig)[0] @ [1, 0, 0, 1], 12).tolist()
    [-1.0, 0.0, 0.0]
    """
    from ..io import read_matrix

    path = os.fspath(path)
    M = read_matrix(path)
    d, _ = rig_dimension(rig, dim)
    P, nb = rig.point_handles, len(rig.bones)
    p, m = len(P), rig.n_handles
    bad = ~np.isfinite(M)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise FormatError(f"the pose has a NaN or infinite value (row {r + 1}, column {c + 1})", path)
    layouts = []
    if nb:
        layouts.append(f"({nb}, 4) or ({4 * nb}, 1) quaternions x y z w for the {nb} bones")
        if d == 2:
            layouts.append(f"({nb}, 1) angles in radians for the {nb} bones")
    if p:
        layouts.append(f"({p}, {d}) translations of the {p} point handles")
    layouts.append(f"({m * (d + 1)}, {d}) stacked transposed affine transforms of the {m} handles")
    try:
        if nb and M.shape in ((nb, 4), (4 * nb, 1)):
            return handle_transforms(rig, rotations=M.reshape(nb, 4), dim=d)
        if nb and d == 2 and M.shape == (nb, 1):
            _warn_degrees(M[:, 0], path)
            return handle_transforms(rig, rotations=M[:, 0], dim=d)
        if p and M.shape == (p, d):
            return handle_transforms(rig, translations=M, dim=d)
        if M.shape == (m * (d + 1), d):
            return np.ascontiguousarray(M.reshape(m, d + 1, d).transpose(0, 2, 1))
    except InputError as exc:
        raise FormatError(f"not a valid pose: {exc}", path) from exc
    raise FormatError(f"a pose of this rig must be {'; or '.join(layouts)}, but the file holds a "
                      f"{M.shape[0]} x {M.shape[1]} matrix", path)


# Angles of a pose are radians; one beyond two full turns is almost certainly in degrees.
DEGREE_LIKE_ANGLE = 4 * np.pi


def _warn_degrees(angles: np.ndarray, path: str) -> None:
    """Warn when a bone angle of the pose file ``path`` is beyond ``DEGREE_LIKE_ANGLE`` in magnitude."""
    far = np.flatnonzero(np.abs(angles) > DEGREE_LIKE_ANGLE)
    if len(far):
        j = int(far[0])
        a = float(angles[j])
        warnings.warn(f"{path}: bone {j} turns by {a:g} radians, {a / (2 * np.pi):.3g} full turns ({len(far)} of "
                      f"{len(angles)} angles exceed 4 pi): pose angles are radians; if these are degrees, multiply "
                      f"them by pi/180 ({a:g} degrees is {np.deg2rad(a):.6g} radians)", UserWarning,
                      stacklevel=3)
