"""Files as the readers and writers use them: paths checked, text read whatever its bytes, writes made atomic.

A reader takes its path through :func:`as_path` and its text through
:func:`read_text`; a writer writes to a temporary file beside the target
that :func:`atomic_write` moves onto it, so a failed write leaves the target
as it was. Failures become :class:`~bbweights.errors.FormatError` naming the
file (:class:`~bbweights.errors.InputError` for a path that is not one).
"""
from __future__ import annotations

import os
import uuid
from typing import Callable

from ..errors import FormatError, InputError
from .tokens import shown

PathLike = str | os.PathLike


def as_path(path, name: str = "path") -> str:
    """``path`` (str, bytes or os.PathLike) as a str, or InputError naming ``name`` and the type found."""
    try:
        text = os.fsdecode(path)
    except TypeError:
        raise InputError(f"{name} must be a file path (str or os.PathLike), got {type(path).__name__}: "
                         f"{shown(repr(path))}") from None
    if "\0" in text:
        raise InputError(f"{name} must be a file path, got {shown(repr(text))}, which holds a NUL character")
    return text


def read_text(path: str) -> str:
    """The file's text (UTF-8, falling back to Latin-1 so any bytes decode). Raises FormatError."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path) from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        # Latin-1 maps every byte, so a stray byte shows up as a parse error with its line.
        return data.decode("latin-1")


def split_extension(name: str) -> tuple[str, str]:
    """``(root, extension)`` of a file name, the extension lower-cased with its dot ("" where there is none)."""
    root, ext = os.path.splitext(name)
    return root, ext.lower()


class WriteFailed(Exception):
    """Raised by a writer for a reason other than an OSError; becomes FormatError naming the target."""


def atomic_write(path: PathLike, write: Callable[[str], None]) -> None:
    """Run ``write(tmp)`` on a fresh file in the target's folder, then move it onto ``path``.

    A failure (in ``write`` or in the move) removes the temporary file, so the
    target is either the complete new file or untouched. OSErrors and
    ``WriteFailed`` become FormatError naming ``path`` (not the temporary file).
    """
    target = as_path(path)
    folder = os.path.dirname(os.path.abspath(target))
    root, ext = split_extension(os.path.basename(target))
    # Keep the extension: writers that look at it (meshio, numpy) see the real format.
    # (The name is cut so that the temporary name stays within file-name length limits.)
    tmp = os.path.join(folder, f".{root[:100]}.{uuid.uuid4().hex[:12]}.tmp{ext[:20]}")
    try:
        # os.open with 0o666 lets the umask decide the mode, as a plain open() would.
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as exc:
        raise FormatError(f"cannot write the file: {exc.strerror or exc}", target) from exc
    done = False
    try:
        write(tmp)
        os.replace(tmp, target)
        done = True
    except WriteFailed as exc:
        raise FormatError(str(exc), target) from exc.__cause__
    except FormatError:
        raise
    except OSError as exc:
        raise FormatError(f"cannot write the file: {exc.strerror or exc}", target) from exc
    finally:
        if not done:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8 with ``\\n`` line ends (OSError propagates)."""
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
