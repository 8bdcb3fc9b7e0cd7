"""Validation of index arrays (elements, bones, edges), shared by the layers that accept them."""
from __future__ import annotations

import numpy as np

from .errors import InputError


def float_array(a, name: str, error: type[InputError] = InputError) -> np.ndarray:
    """``a`` as a float64 array (no copy when it is one), or raise ``error`` naming ``name`` and what it got.

    Only the conversion is checked (strings, dicts, ragged lists, integers past
    the doubles); shapes are the caller's to check.

    >>> float_array([[0, 1]], "joints").dtype
    dtype('float64')
    >>> float_array(["a", "b"], "joints")
    Traceback (most recent call last):
    ...
    bbweights.errors.InputError: joints must be an array of numbers, got list (could not convert string to float: 'a')
    """
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise error(f"{name} must be an array of numbers, got {type(a).__name__} ({exc})") from None


def index_array(a, name: str, cols: int, n: int | None = None, error: type[InputError] = InputError,
                what: str = "vertex") -> np.ndarray:
    """``a`` as a ``(k, cols)`` int64 array of indices into ``n`` items, or raise ``error``.

    None or an empty array gives ``(0, cols)``. Float arrays are accepted when
    every value is a whole number. ``what`` names the items in messages
    ("vertex", "joint"). The range is checked before the cast to int64, so an
    index too large for it (2**63, 1e30) is reported as given, not wrapped.

    >>> index_array([[0, 2]], "bones", 2, 3).dtype
    dtype('int64')
    >>> index_array([[0, 2**63]], "bones", 2, 3, what="joint")
    Traceback (most recent call last):
    ...
    bbweights.errors.InputError: bones refer to joint 9223372036854775808, but there are joints 0..2
    """
    if a is None:
        return np.zeros((0, cols), dtype=np.int64)
    given = a
    try:
        a = np.asarray(a)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise error(f"{name} must be a (k, {cols}) array of {what} indices, got {type(given).__name__} "
                    f"that is not one ({exc})") from None
    if a.dtype.kind in "fu" and not isinstance(given, np.ndarray):
        # Python integers past int64 turned into uint64 or float64: keep them exact, for the message.
        exact = np.array(given, dtype=object)
        if exact.shape == a.shape and all(isinstance(x, int) and not isinstance(x, bool) for x in exact.flat):
            a = exact
    if a.size == 0:
        return np.zeros((0, cols), dtype=np.int64)
    if a.ndim != 2 or a.shape[1] != cols:
        raise error(f"{name} must have shape (k, {cols}), got {a.shape}")
    if a.dtype == object and all(isinstance(x, int) and not isinstance(x, bool) for x in a.flat):
        values = a  # Python integers beyond int64 and uint64
    elif np.issubdtype(a.dtype, np.integer):
        values = a
    elif np.issubdtype(a.dtype, np.number) and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
        values = a  # whole floats
    else:
        raise error(f"{name} must hold integer {what} indices, got dtype {a.dtype} with non-integer values")
    # Python numbers, so that the comparisons are exact (a float64 2**63 is not below 2**63 - 1).
    lo, hi = (getattr(x, "item", lambda: x)() for x in (values.min(), values.max()))
    top = np.iinfo(np.int64).max if n is None else n - 1
    if lo < 0 or hi > top:
        bad = lo if lo < 0 else hi
        shown = int(bad) if isinstance(bad, int) or abs(bad) < 2**63 else repr(bad)
        plural = "vertices" if what == "vertex" else what + "s"
        known = (" (indices run from 0 to 2**63 - 1)" if n is None else f", but there are no {plural}" if n == 0
                 else f", but there are {plural} 0..{n - 1}")
        raise error(f"{name} refer to {what} {shown}{known}")
    return a.astype(np.int64)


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


def _run_heads(a: np.ndarray) -> np.ndarray:
    """``(len(a),)`` bool: where a run of equal values in the 1-D ``a`` starts."""
    return np.r_[True, a[1:] != a[:-1]] if len(a) else np.zeros(0, dtype=bool)


def run_starts(a) -> np.ndarray:
    """Where each run of equal values in the 1-D ``a`` starts (sorted ``a``: each distinct value's first place).

    >>> run_starts([3, 3, 5, 7, 7, 7]).tolist()
    [0, 2, 3]
    >>> run_starts([]).tolist()
    []
    """
    return np.flatnonzero(_run_heads(np.asarray(a))).astype(np.int64, copy=False)


def runs(a) -> tuple[np.ndarray, np.ndarray]:
    """``(starts, labels)`` of the runs of equal values in the 1-D ``a``.

    ``starts`` is :func:`run_starts`; ``labels (len(a),)`` numbers each
    entry's run from 0, so that a per-run array (a ``reduceat`` over
    ``starts``) is spread back over the entries as ``per_run[labels]``.

    >>> starts, labels = runs([3, 3, 5, 7, 7, 7])
    >>> starts.tolist(), labels.tolist()
    ([0, 2, 3], [0, 0, 1, 2, 2, 2])
    """
    heads = _run_heads(np.asarray(a))
    return np.flatnonzero(heads).astype(np.int64, copy=False), np.cumsum(heads, dtype=np.int64) - 1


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
