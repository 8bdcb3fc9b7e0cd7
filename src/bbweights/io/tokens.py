"""Numbers in text files: tokens parsed into arrays (an error names the line), rows formatted back.

Readers split a file's lines into tokens and hand them to
:func:`parse_tokens`, which parses them all at once and, only where that
fails, finds the first bad one for a :class:`~bbweights.errors.FormatError`
at its 1-based line. Writers format whole tables with :func:`format_rows`;
:func:`shown` cuts a piece of text to a length fit for a message.
"""
from __future__ import annotations

from itertools import chain
from typing import Callable, Sequence

import numpy as np

from ..errors import FormatError


def shown(text: str, limit: int = 60) -> str:
    """``text`` stripped, cut to ``limit`` characters (ending in "...") for an error message.

    Examples
    --------
    >>> shown("  1 2 x  "), shown("v " * 40, limit=10)
    ('1 2 x', 'v v v v...')
    """
    text = text.strip()
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_tokens(rows: Sequence[Sequence[str]], lines: Sequence[int], dtype, path: str,
                 explain: Callable[[int], str] | None = None) -> np.ndarray:
    """All tokens of ``rows`` as one flat ``dtype`` array, or FormatError at the line of the first bad one.

    Parameters
    ----------
    rows : sequence of sequences of str
        The tokens of each parsed line.
    lines : (len(rows),) int
        The 1-based file line of each row.
    dtype : numpy dtype
        What every token must parse as (``np.float64``, ``np.int64``).
    path : str
        The file, for the error.
    explain : callable(int) -> str, or None
        The error's message for a bad token in row ``i``; None says
        "expected a number, found '<the token>'".

    Returns
    -------
    (sum of the rows' lengths,) dtype

    Raises
    ------
    FormatError
        A token that does not parse (or, for integers, does not fit), at its line.

    Examples
    --------
    >>> parse_tokens([["1", "2"], ["3.5"]], [1, 2], np.float64, "m.txt").tolist()
    [1.0, 2.0, 3.5]
    >>> parse_tokens([["1", "2"], ["x"]], [1, 2], np.float64, "m.txt")
    Traceback (most recent call last):
    ...
    bbweights.errors.FormatError: m.txt:2: expected a number, found 'x'
    """
    try:
        return np.array(list(chain.from_iterable(rows)), dtype=dtype)
    except (ValueError, OverflowError):
        pass
    for i, row in enumerate(rows):  # the error path only: find the first bad token
        for token in row:
            try:
                np.array(token, dtype=dtype)
            except (ValueError, OverflowError):
                message = explain(i) if explain is not None else f"expected a number, found '{shown(token)}'"
                raise FormatError(message, path, int(lines[i])) from None
    raise FormatError("unparsable numbers", path)  # unreachable: some token failed above


def format_rows(template: str, values: np.ndarray, n_rows: int) -> str:
    """``template`` (one row, ``%s`` per value) repeated ``n_rows`` times and filled in C.

    ``tolist`` gives Python floats, whose ``%s`` is their ``repr``: the shortest
    string that reads back to the same double. Integers print as integers.
    """
    if n_rows == 0:
        return ""
    return (template * n_rows) % tuple(values.ravel().tolist())
