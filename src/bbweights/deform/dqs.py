"""Dual quaternion skinning: blend rigid transforms as unit dual quaternions (no candy-wrapper collapse).

Each handle's rigid transform ``x -> R x + t`` is the unit dual quaternion
``q0 + eps qe`` with ``q0`` the rotation and ``qe = t q0 / 2`` (``t`` a pure
quaternion). A vertex blends ``b = sum_j w_j s_j (q0_j + eps qe_j)``, where the
sign ``s_j = +-1`` puts every ``q0_j`` in the hemisphere of the vertex's
largest-weight handle (``q`` and ``-q`` are one rotation), divides by
``|b0|`` and applies the result: rotation ``c0``, translation ``2 ce c0*``.
2-D transforms are embedded in 3-D as rotations about z.
Quaternions are ``x y z w`` as everywhere in :mod:`bbweights.deform`.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .mesh_weights import check_mesh_weights
from .rotations import check_rotations, matrices_to_quaternions
from .transforms import as_transforms
from .truncation import top_k_weights


def _embed_3d(A: np.ndarray) -> np.ndarray:
    """(m, 2, 3) 2-D transforms as (m, 3, 4) rotations about z with a translation in the plane."""
    m = len(A)
    B = np.zeros((m, 3, 4))
    B[:, :2, :2] = A[:, :, :2]
    B[:, :2, 3] = A[:, :, 2]
    B[:, 2, 2] = 1
    return B


def dual_quaternions(transforms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit dual quaternions ``(q0, qe)``, each ``(m, 4)`` ``x y z w``, of rigid ``(m, 3, 4)`` transforms.

    Raises
    ------
    InputError
        A transform whose ``3 x 3`` part is not a rotation (scaling, shear, reflection).

    Examples
    --------
    >>> q0, qe = dual_quaternions(np.array([[[1., 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 0]]]))
    >>> q0.tolist(), (qe + 0.0).tolist()
    ([[0.0, 0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0, 0.0]])
    """
    R, t = transforms[:, :, :3], transforms[:, :, 3]
    check_rotations(R, "transforms (dual quaternion skinning needs rigid transforms)")
    q0 = matrices_to_quaternions(R)
    v0, w0 = q0[:, :3], q0[:, 3]
    # qe = (t, 0) q0 / 2: vector part (w0 t + t x v0) / 2, scalar -(t . v0) / 2.
    qe = np.empty_like(q0)
    qe[:, :3] = 0.5 * (w0[:, None] * t + np.cross(t, v0))
    qe[:, 3] = -0.5 * np.einsum("ij,ij->i", t, v0)
    return q0, qe


class DualQuaternionSkinning:
    """Dual quaternion skinning of one mesh with fixed weights, for many poses.

    Parameters
    ----------
    V : (n, d) float
        Rest vertices (d = 2 or 3).
    W : (n, m) float
        Weights, one column per handle.
    top_k : int or None
        Keep the ``top_k`` largest weights per vertex (see :func:`top_k_weights`); None keeps all.

    Raises
    ------
    InputError
        Shapes that do not match, NaN or infinite values, ``top_k < 1``.

    Examples
    --------
    A vertex halfway between two handles, one turned 90 degrees about z:
    DQS keeps its distance to the rotation centre (LBS would pull it inwards).

    >>> V, W = np.array([[1., 0, 0]]), np.array([[0.5, 0.5]])
    >>> A = np.zeros((2, 3, 4)); A[0, :, :3] = np.eye(3)
    >>> A[1, :, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    >>> p = DualQuaternionSkinning(V, W).deform(A)
    >>> round(float(np.linalg.norm(p)), 12), np.round(p, 6).tolist()
    (1.0, [[0.707107, 0.707107, 0.0]])
    """

    def __init__(self, V, W, top_k: int | None = None):
        V, W = check_mesh_weights(V, W)
        self.vertices, self.full_weights = V, W
        m = W.shape[1]
        self.top_k = None if top_k is None or top_k >= m else int(top_k)
        if top_k is not None:
            top_k_weights(W[:0], top_k)  # validates top_k
        self.weights = sp.csr_matrix(W) if self.top_k is None else top_k_weights(W, self.top_k)
        self.weights.sort_indices()
        # The hemisphere of each vertex is that of its largest-weight handle.
        self._pivot = np.argmax(W, axis=1)
        self._rows = np.repeat(np.arange(len(V)), np.diff(self.weights.indptr))

    def deform(self, transforms) -> np.ndarray:
        """Deformed vertices for one pose.

        Parameters
        ----------
        transforms : (m, d, d+1) or (m, d+1, d+1) float
            Rigid transforms, one per weight column.

        Returns
        -------
        (n, d) float

        Raises
        ------
        InputError
            Wrong shape, or a transform that is not rigid.
        """
        V = self.vertices
        n, d = V.shape
        m = self.full_weights.shape[1]
        A = as_transforms(transforms, m, d)
        if d == 2:
            A = _embed_3d(A)
            V = np.hstack([V, np.zeros((n, 1))])
        q0, qe = dual_quaternions(A)
        sign = np.where(q0 @ q0.T < 0, -1.0, 1.0)
        Ws = self.weights
        signed = sp.csr_matrix((Ws.data * sign[self._pivot[self._rows], Ws.indices], Ws.indices, Ws.indptr),
                               shape=Ws.shape)
        b = signed @ np.hstack([q0, qe])
        b0, be = b[:, :4], b[:, 4:]
        norm = np.linalg.norm(b0, axis=1)
        if np.any(norm <= 1e-300):
            bad = int(np.flatnonzero(norm <= 1e-300)[0])
            raise InputError(f"vertex {bad}'s blended rotation is zero (its weights sum to zero or its "
                             "handles' rotations cancel): dual quaternion skinning is undefined there")
        c0, ce = b0 / norm[:, None], be / norm[:, None]
        v0, w0 = c0[:, :3], c0[:, 3:]
        ve, we = ce[:, :3], ce[:, 3:]
        # Rotate by the unit quaternion c0, then translate by 2 ce c0*.
        rotated = V + 2 * np.cross(v0, np.cross(v0, V) + w0 * V)
        t = 2 * (w0 * ve - we * v0 + np.cross(v0, ve))
        return (rotated + t)[:, :d]


def dual_quaternion_skinning(V, W, transforms) -> np.ndarray:
    """Dual quaternion skinning of ``V`` for one pose of rigid handle transforms.

    Parameters
    ----------
    V : (n, d) float
        Rest vertices (d = 2 or 3; 2-D is embedded in 3-D as rotations about z).
    W : (n, m) float
        Weights.
    transforms : (m, d, d+1) or (m, d+1, d+1) float
        Rigid transforms (rotation and translation), one per weight column.

    Returns
    -------
    (n, d) float

    Raises
    ------
    InputError
        Shapes that do not match, a transform that is not rigid, a vertex whose
        blended rotation vanishes.

    See Also
    --------
    DualQuaternionSkinning : the precomputed version; linear_blend_skinning.

    Examples
    --------
    Equal transforms move every vertex like LBS does:

    >>> A = [[[0., -1, 3], [1, 0, 0]]] * 2
    >>> dual_quaternion_skinning([[1., 0]], [[0.3, 0.7]], A).round(12).tolist()
    [[3.0, 1.0]]
    """
    return DualQuaternionSkinning(V, W).deform(transforms)
