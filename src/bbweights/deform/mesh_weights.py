"""The rest vertices and weights that skinning takes, checked against each other."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError


def check_mesh_weights(V, W) -> tuple[np.ndarray, np.ndarray]:
    """Rest vertices and their weights as skinning takes them: ``(V (n, d) float64, W (n, m) float64 dense)``.

    Parameters
    ----------
    V : (n, d) float
        Rest vertices, d = 2 or 3.
    W : (n, m) or (n,) float, or scipy.sparse matrix
        Weights, one row per vertex (a vector is one handle's column).

    Raises
    ------
    InputError
        ``V`` not (n, 2) or (n, 3); ``W`` not one row per vertex, or without
        columns; a NaN or infinite value in either.

    Examples
    --------
    >>> V, W = check_mesh_weights([[0, 0], [1, 0]], [1.0, 0.5])
    >>> W.shape
    (2, 1)
    """
    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[1] not in (2, 3):
        raise InputError(f"V must have shape (n, 2) or (n, 3), got {V.shape}")
    if sp.issparse(W):
        W = W.toarray()
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = W[:, None]
    if W.ndim != 2 or W.shape[0] != len(V):
        raise InputError(f"W must have one row per vertex, shape ({len(V)}, m), got {W.shape}")
    if W.shape[1] == 0:
        raise InputError("W has no columns: there is no handle to follow")
    for name, a in (("V", V), ("W", W)):
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name} row {int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])} has a NaN "
                             "or infinite value")
    return V, W
