"""Dense matrices (weights, poses) in ``.dmat``, ``.npy`` or ``.csv``, chosen by extension.

* ``.dmat``: libigl's format (:mod:`bbweights.io.dmat`); written ASCII, read ASCII or binary.
* ``.npy``: numpy's format, read without pickles, its header checked against the data that follows.
* ``.csv``: one row per line, comma-separated, no header; values printed with
  ``repr`` so a round trip is exact. An empty file is a ``(0, 0)`` matrix (a
  matrix with rows but no columns writes as an empty file too).

Matrices are float64 and 2-D: a 1-D array is one column.
"""
from __future__ import annotations

import io
import os
import tokenize
from typing import Callable

import numpy as np

from ..errors import FormatError, InputError
from .dmat import read_dmat, write_dmat
from .files import as_path, atomic_write, read_text, split_extension, write_text
from .tokens import format_rows, parse_tokens

__all__ = ["read_matrix", "write_matrix"]


def _as_matrix(A, what: str) -> np.ndarray:
    try:
        M = np.asarray(A, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be a numeric matrix: {exc}") from exc
    if M.ndim == 1:
        M = M[:, None]
    if M.ndim != 2:
        raise InputError(f"{what} must be 1-D or 2-D, got shape {M.shape}")
    return M


# ---------------------------------------------------------------------------- npy
def _read_npy(path: str) -> np.ndarray:
    """The array of an ``.npy`` file, its header checked against the file's size before any allocation."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path) from exc
    stream, npy = io.BytesIO(data), np.lib.format
    try:
        version = npy.read_magic(stream)
        if version not in ((1, 0), (2, 0), (3, 0)):
            raise ValueError(f"unknown .npy format version {version}")
        # 3.0 differs from 2.0 only by a UTF-8 header, which numeric dtypes do not need.
        read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        shape, fortran, dtype = read_header(stream)
    # numpy parses the header's Python literal with tokenize and ast: a broken one raises any of these.
    except (ValueError, TypeError, EOFError, SyntaxError, tokenize.TokenError) as exc:
        raise FormatError(f"not a readable .npy array: {exc}", path) from exc
    if len(shape) not in (1, 2) or dtype.kind not in "biuf" or dtype.hasobject:
        raise FormatError(f"expected a 1-D or 2-D numeric array, found shape {shape}, dtype {dtype}", path)
    count, start = int(np.prod(shape, dtype=object)), stream.tell()
    if min(shape) < 0 or count * dtype.itemsize != len(data) - start:
        raise FormatError(f"the header declares shape {shape} of {dtype} ({count * dtype.itemsize} bytes), but "
                          f"{len(data) - start} bytes of data follow it", path)
    A = np.frombuffer(data, dtype=dtype, count=count, offset=start).reshape(shape, order="F" if fortran else "C")
    A = A.copy()  # writeable, C-ordered, and no longer tied to the bytes read
    return _as_matrix(A, path)


def _write_npy(path: str, M: np.ndarray) -> None:
    with open(path, "wb") as fh:  # a file object, so numpy does not append another ".npy"
        np.save(fh, M, allow_pickle=False)


# ---------------------------------------------------------------------------- csv
def _read_csv(path: str) -> np.ndarray:
    lines = read_text(path).split("\n")
    at = [i for i, line in enumerate(lines) if line.strip()]
    if not at:
        return np.zeros((0, 0))
    rows = [lines[i].split(",") for i in at]
    widths = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    wrong = np.flatnonzero(widths != widths[0])
    if len(wrong):
        k = int(wrong[0])
        raise FormatError(f"expected {int(widths[0])} comma-separated values as on the first row, "
                          f"found {int(widths[k])}", path, at[k] + 1)
    # float() ignores the surrounding blanks; an empty field fails it.
    values = parse_tokens(rows, np.asarray(at) + 1, np.float64, path)
    return values.reshape(len(rows), int(widths[0]))


def _write_csv(path: str, M: np.ndarray) -> None:
    rows, cols = M.shape
    text = format_rows(",".join(["%s"] * cols) + "\n", M, rows) if cols else ""
    write_text(path, text)


# ---------------------------------------------------------------------------- dispatch
def _write_dmat_ascii(path: str, M: np.ndarray) -> None:
    write_dmat(path, M)  # itself atomic; the outer temporary file is simply replaced


_READERS: dict[str, Callable[[str], np.ndarray]] = {".dmat": read_dmat, ".npy": _read_npy, ".csv": _read_csv}
_WRITERS: dict[str, Callable[[str, np.ndarray], None]] = {".dmat": _write_dmat_ascii, ".npy": _write_npy,
                                                          ".csv": _write_csv}


def _extension(path: str, table: dict) -> str:
    ext = split_extension(path)[1]
    if ext not in table:
        raise FormatError(f"unknown matrix format '{ext or '(no extension)'}': supported extensions are "
                          f"{', '.join(sorted(table))}", path)
    return ext


def read_matrix(path: str | os.PathLike) -> np.ndarray:
    """Read a dense matrix from ``.dmat``, ``.npy`` or ``.csv``, by extension.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    (rows, cols) float64
        The matrix; a 1-D ``.npy`` array comes back as one column.

    Raises
    ------
    FormatError
        Unknown extension, missing file, malformed contents (``file:line:``
        for text formats), or an ``.npy`` array that is not 1-D/2-D numeric
        or whose header does not match its data.
    InputError
        ``path`` is not a path.

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "w.csv")
    >>> _ = open(p, "w").write("0.5,0.5\\n1,0\\n")
    >>> read_matrix(p).tolist()
    [[0.5, 0.5], [1.0, 0.0]]
    """
    path = as_path(path)
    return _READERS[_extension(path, _READERS)](path)


def write_matrix(path: str | os.PathLike, A) -> None:
    """Write a dense matrix as ``.dmat`` (ASCII), ``.npy`` or ``.csv``, by extension, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    A : (rows, cols) or (rows,) float
        The matrix, stored as float64; a 1-D array is one column.

    Raises
    ------
    InputError
        ``A`` is not a 1-D or 2-D numeric array.
    FormatError
        Unknown extension, or the file cannot be written (nothing is left at
        ``path`` then).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "w.csv")
    >>> write_matrix(p, [[0.1, 2.0]])
    >>> open(p).read()
    '0.1,2.0\\n'
    """
    target = as_path(path)
    writer = _WRITERS[_extension(target, _WRITERS)]
    M = _as_matrix(A, "A")
    atomic_write(target, lambda tmp: writer(tmp, M))
