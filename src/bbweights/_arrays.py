"""Validation of index arrays (elements, bones, edges), shared by the layers that accept them."""
from __future__ import annotations

import numpy as np

from .errors import InputError


def index_array(a, name: str, cols: int, n: int | None = None, error: type[InputError] = InputError,
                what: str = "vertex") -> np.ndarray:
    """``a`` as a ``(k, cols)`` int64 array of indices into ``n`` items, or raise ``error``.

    None or an empty array gives ``(0, cols)``. Float arrays are accepted when
    every value is a whole number. ``what`` names the items in messages
    ("vertex", "joint").
    """
    if a is None:
        return np.zeros((0, cols), dtype=np.int64)
    a = np.asarray(a)
    if a.size == 0:
        return np.zeros((0, cols), dtype=np.int64)
    if a.ndim != 2 or a.shape[1] != cols:
        raise error(f"{name} must have shape (k, {cols}), got {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise error(f"{name} must hold integer {what} indices, got dtype {a.dtype} with non-integer values")
    a = a.astype(np.int64)
    lo, hi = int(a.min()), int(a.max())
    if lo < 0 or (n is not None and hi >= n):
        known = f", but there are {what}s 0..{n - 1}" if n is not None else ""
        raise error(f"{name} refer to {what} {lo if lo < 0 else hi}{known}")
    return a
