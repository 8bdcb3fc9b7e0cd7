"""libigl's ``.dmat`` dense matrix files, ASCII and binary.

ASCII::

    cols rows                    header line: columns first
    v(0,0)                       then rows * cols values, column-major
    v(1,0)                       (one per line when written; any whitespace reads)
    ...

Binary: a first line ``0 0`` (an empty ASCII matrix, so old readers see
nothing), then the header line ``cols rows``, then ``rows * cols``
little-endian float64 values, column-major.

``hand-pose.dmat`` in the shared data has header ``1 80``: it reads as an
``(80, 1)`` column, 20 quaternions ``x y z w`` one after another, so
``read_dmat(p).reshape(20, 4)`` gives one quaternion per row.
"""
from __future__ import annotations

import os
from itertools import chain

import numpy as np

from ..errors import FormatError, InputError
from .files import as_path, atomic_write, write_text
from .tokens import parse_tokens, shown

__all__ = ["read_dmat", "write_dmat"]


def _header(line: bytes, path: str, number: int) -> tuple[int, int]:
    """(rows, cols) from a header line ``cols rows``."""
    text = line.decode("latin-1")
    tokens = text.split()
    try:
        if len(tokens) != 2:
            raise ValueError
        cols, rows = int(tokens[0]), int(tokens[1])
    except ValueError:
        raise FormatError(f"expected a header 'cols rows' (two integers), found '{shown(text)}'",
                          path, number) from None
    if cols < 0 or rows < 0:
        raise FormatError(f"negative size in the header 'cols rows': '{shown(text)}'", path, number)
    return rows, cols


def _next_line(data: bytes, start: int) -> tuple[bytes, int]:
    """The line starting at ``start`` (without its newline) and the offset after it."""
    end = data.find(b"\n", start)
    if end < 0:
        return data[start:], len(data)
    return data[start:end], end + 1


def read_dmat(path: str | os.PathLike) -> np.ndarray:
    """Read a dense matrix from a libigl ``.dmat`` file (ASCII or binary).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.dmat`` file.

    Returns
    -------
    (rows, cols) float64
        The matrix, C-contiguous.

    Raises
    ------
    FormatError
        Missing file, a bad header, an unparsable value, or a value count
        other than ``rows * cols`` (the message gives ``file:line:``).
    InputError
        ``path`` is not a path.

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "a.dmat")
    >>> _ = open(p, "w").write("2 3\\n1\\n2\\n3\\n4\\n5\\n6\\n")
    >>> read_dmat(p).tolist()
    [[1.0, 4.0], [2.0, 5.0], [3.0, 6.0]]
    """
    path = as_path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path) from exc
    if not data.strip():
        raise FormatError("the file is empty: expected a header 'cols rows'", path)
    line, offset = _next_line(data, 0)
    rows, cols = _header(line, path, 1)

    if rows == 0 and cols == 0 and data[offset:].strip():
        # Binary: "0 0", then the real header, then raw little-endian doubles.
        line, offset = _next_line(data, offset)
        rows, cols = _header(line, path, 2)
        raw = data[offset:]
        if len(raw) != 8 * rows * cols:
            raise FormatError(f"binary data holds {len(raw)} bytes after the header, expected "
                              f"8 * {rows} rows * {cols} cols = {8 * rows * cols}", path, 2)
        return np.frombuffer(raw, dtype="<f8").reshape((rows, cols), order="F").astype(np.float64, order="C")

    lines = data[offset:].decode("latin-1").split("\n")
    tokens = [line.split() for line in lines]
    per_line = np.fromiter(map(len, tokens), dtype=np.int64, count=len(tokens))
    flat = list(chain.from_iterable(tokens))
    expected = rows * cols
    if len(flat) != expected:
        if len(flat) < expected:
            filled = np.flatnonzero(per_line)
            last = int(filled[-1]) + 2 if len(filled) else 1  # the last line holding data
            raise FormatError(f"expected rows * cols = {rows} * {cols} = {expected} values after the header, "
                              f"found only {len(flat)} when the file ends", path, last)
        # 1-based file line of the first extra value (the header is line 1).
        extra = int(np.searchsorted(np.cumsum(per_line), expected, side="right"))
        raise FormatError(f"expected rows * cols = {rows} * {cols} = {expected} values after the header, "
                          f"found {len(flat)}; the first extra one is here", path, extra + 2)
    values = parse_tokens(tokens, range(2, len(tokens) + 2), np.float64, path)
    return np.ascontiguousarray(values.reshape(cols, rows).T)


def write_dmat(path: str | os.PathLike, A, binary: bool = False) -> None:
    """Write a dense matrix as a libigl ``.dmat`` file, replacing ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    A : (rows, cols) or (rows,) float
        The matrix; a 1-D array is written as one column.
    binary : bool
        False (default): ASCII, values printed with ``repr`` so they read back
        exactly. True: libigl's binary variant (float64).

    Raises
    ------
    InputError
        ``A`` is not 1-D or 2-D, or not numeric.
    FormatError
        The file cannot be written (nothing is left at ``path`` then).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "w.dmat")
    >>> write_dmat(p, [0.5, 0.25])
    >>> open(p).read()
    '1 2\\n0.5\\n0.25\\n'
    """
    try:
        M = np.asarray(A, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"A must be a numeric matrix: {exc}") from exc
    if M.ndim == 1:
        M = M[:, None]
    if M.ndim != 2:
        raise InputError(f"A must be 1-D or 2-D, got shape {M.shape}")
    rows, cols = M.shape
    if binary:
        payload = b"0 0\n" + f"{cols} {rows}\n".encode() + M.astype("<f8").tobytes(order="F")

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                fh.write(payload)
    else:
        body = "\n".join(map(repr, M.ravel(order="F").tolist()))
        text = f"{cols} {rows}\n" + body + ("\n" if body else "")

        def write(tmp: str) -> None:
            write_text(tmp, text)
    atomic_write(path, write)
