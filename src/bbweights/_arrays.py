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


def unique_rows(A, return_index: bool = False, return_inverse: bool = False, return_counts: bool = False):
    """``np.unique(A, axis=0, ...)`` for an ``(n, k)`` integer array, in the same (lexicographic) order.

    Each row is coded as one int64 number where the columns' ranges allow it
    (their product below 2**63), so numpy sorts numbers instead of rows:
    180,000 edges of a tet mesh in 12 ms instead of 240 ms. Otherwise, and
    for other dtypes, this is ``np.unique(A, axis=0, ...)``. The inverse is
    1-D.

    Returns
    -------
    rows, or a tuple ``(rows, index, inverse, counts)`` of those asked for, as ``np.unique``.

    >>> unique_rows(np.array([[2, 1], [0, 5], [2, 1]]), return_counts=True)
    (array([[0, 5],
           [2, 1]]), array([1, 2]))
    """
    A = np.asarray(A)
    flags = (return_index, return_inverse, return_counts)
    code = None
    if A.ndim == 2 and A.shape[0] and np.issubdtype(A.dtype, np.integer):
        lo = A.min(axis=0).astype(np.int64)
        span = A.max(axis=0).astype(np.int64) - lo + 1
        if float(np.sum(np.log2(span.astype(float)))) < 62.5:
            code = np.zeros(A.shape[0], dtype=np.int64)
            for s in range(A.shape[1]):  # mixed radix, most significant column first: the rows' order
                code = code * span[s] + (A[:, s] - lo[s])
    if code is None:
        out = np.unique(A, axis=0, return_index=return_index, return_inverse=return_inverse,
                        return_counts=return_counts)
        if not any(flags):
            return out
        out = list(out)
        if return_inverse:
            out[1 + return_index] = out[1 + return_index].ravel()
        return tuple(out)
    # The first index always: it gives the rows themselves.
    _, first, *rest = np.unique(code, return_index=True, return_inverse=return_inverse, return_counts=return_counts)
    if not any(flags):
        return A[first]
    if return_inverse:
        rest[0] = rest[0].ravel()
    return (A[first], *([first] if return_index else []), *rest)


def concatenated_ranges(starts, counts) -> np.ndarray:
    """``concatenate([arange(s, s + c) for s, c in zip(starts, counts)])``, without the Python loop.

    The positions of whole runs in a flat array, e.g. CSR rows' entries
    (``starts = indptr[rows]``) or each run's local counter (``starts = 0``).

    >>> concatenated_ranges([10, 0, 5], [2, 0, 3]).tolist()
    [10, 11, 5, 6, 7]
    """
    starts = np.broadcast_to(np.asarray(starts, dtype=np.int64), np.shape(counts))
    counts = np.asarray(counts, dtype=np.int64)
    return np.repeat(starts - (np.cumsum(counts) - counts), counts) + np.arange(int(counts.sum()))
