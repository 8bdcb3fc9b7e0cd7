"""The libraries behind the CHOLMOD backend: cvxopt's modules, and the shared libraries this process loaded.

cvxopt's wheel bundles CHOLMOD (SuiteSparse) and OpenBLAS. Its first import,
:func:`cvxopt_cholmod`, tells that OpenBLAS which kernels this CPU runs
(:func:`bbweights.runtime.import_cvxopt`, :func:`.cpu.openblas_core`);
:func:`loaded_library` finds the files it loaded, for :mod:`.cholmod` to
call CHOLMOD directly and for :func:`blas_core` to ask OpenBLAS what it runs.
"""
from __future__ import annotations

from .. import runtime
from ..errors import SolverError
from .cpu import openblas_core


def cvxopt_cholmod():
    """cvxopt's ``(cholmod, matrix, spmatrix)``; the first call imports cvxopt with this CPU's BLAS kernels.

    Raises
    ------
    SolverError
        cvxopt cannot be imported (it is a dependency: a broken install).
    """
    try:
        runtime.import_cvxopt(openblas_core())
        from cvxopt import cholmod, matrix, spmatrix
    except ImportError as exc:
        raise SolverError(f"the 'cholmod' backend needs cvxopt ({exc}): pip install cvxopt") from exc
    return cholmod, matrix, spmatrix


def loaded_library(*parts: str) -> str | None:
    """The path of a shared library loaded in this process whose path holds every one of ``parts``, or None.

    Read from ``/proc/self/maps`` (None where there is none, as off Linux).
    """
    try:
        with open("/proc/self/maps") as fh:
            return next((ln.split()[-1] for ln in fh if all(p in ln for p in parts)), None)
    except OSError:
        return None


def blas_core() -> str | None:
    """The kernel family (OpenBLAS's core name) that the CHOLMOD backend's BLAS runs, or None if unknown."""
    import ctypes

    cvxopt_cholmod()
    path = loaded_library("cvxopt", "libopenblas")
    if path is None:
        return None
    try:
        name = ctypes.CDLL(path).openblas_get_corename
    except (OSError, AttributeError):
        return None
    name.restype = ctypes.c_char_p
    return name().decode()
