"""The exception tree of bbweights.

Every error the library raises on purpose derives from :class:`BBWError` and
also from the builtin that fits it, so callers can catch either::

    BBWError
    ├── InputError(ValueError)        bad arguments or data
    │   ├── MeshError                 NaN/inf coordinates, degenerate or inverted
    │   │                             elements, open surfaces, bad indices
    │   └── RigError                  empty rig, zero-length bones, handles off
    │                                 the shape or sharing a vertex
    ├── SolverError(RuntimeError)
    │   ├── ConvergenceError          carries the solver's result object
    │   └── InfeasibleError           constraints that cannot all hold
    ├── FormatError(OSError)          unreadable or malformed files (file, line)
    ├── MissingDependencyError(ImportError)   names the extra to install
    └── ResourceError(MemoryError)    a job that cannot fit in this machine's memory:
                                      bytes needed, bytes available, the option
                                      that lowers the need

Messages name the argument, what was expected and what was found. The command
line turns any ``BBWError`` into one line on stderr and exit status 2.
"""
from __future__ import annotations

from typing import Any


class BBWError(Exception):
    """Root of every error raised on purpose by bbweights."""


class InputError(BBWError, ValueError):
    """An argument or its data is not what the function accepts."""


class MeshError(InputError):
    """The mesh is unusable: bad coordinates, elements, indices or topology."""


class RigError(InputError):
    """The handles are unusable: empty, degenerate, off the shape or colliding."""


class SolverError(BBWError, RuntimeError):
    """A solver could not produce a valid answer."""

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class ConvergenceError(SolverError):
    """The solver stopped before its optimality test held; ``result`` says where."""


class InfeasibleError(SolverError):
    """The constraints cannot all be satisfied."""


class FormatError(BBWError, OSError):
    """A file could not be read or written in the expected format.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or None
        The file.
    line : int or None
        1-based line number of the offending line, where one is known.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(where + message)
        self.path = path
        self.line = line


class MissingDependencyError(BBWError, ImportError):
    """An optional package is needed for this feature and is not installed."""


class ResourceError(BBWError, MemoryError):
    """A job would take more memory than this machine has available; refused before it starts.

    Parameters
    ----------
    message : str
        What needs how much, how much there is, and the option that lowers the need.
    needed, available : int or None
        The bytes the job would take and the bytes available.
    """

    def __init__(self, message: str, needed: int | None = None, available: int | None = None):
        super().__init__(message)
        self.needed = needed
        self.available = available
