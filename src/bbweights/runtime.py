"""Process-wide settings: every change bbweights makes outside its own objects, in one place.

Importing bbweights changes nothing. These are all the changes, each made
only where named:

* ``OPENBLAS_CORETYPE`` (the kernels of cvxopt's OpenBLAS), set for cvxopt's
  import alone, where the user has not set it (:func:`import_cvxopt`; the
  CHOLMOD backend's first factorization imports it).
* ``cvxopt.cholmod.options`` (one dict for the whole process), set for one
  factorization through cvxopt's wrappers, one thread at a time, and
  restored (:func:`cvxopt_cholmod_options`).
* For the ``bbw`` console script only (:func:`bbweights.cli.run` calls them):
  scipy.sparse imported without the numpy submodules it does not need, on
  the numpy and scipy releases that this was checked on
  (:func:`import_scipy_sparse`), and the garbage collector's objects frozen
  before the interpreter exits (:func:`freeze_before_exit`).

What each one is measured to gain is in ``docs/runtime.md``. This module
depends on nothing else in bbweights.
"""
from __future__ import annotations

import gc
import os
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

__all__ = ["CVXOPT_CHOLMOD_OPTIONS", "LEAN_SCIPY_IMPORT_TESTED", "cvxopt_cholmod_options", "freeze_before_exit",
           "import_cvxopt", "import_scipy_sparse", "lean_scipy_import_applies"]


# ---------------------------------------------------------------------------- OPENBLAS_CORETYPE
def import_cvxopt(core: str | None) -> None:
    """Import cvxopt, its bundled OpenBLAS told to run the kernel family ``core`` (e.g. "SkylakeX").

    cvxopt's wheel bundles OpenBLAS 0.3.15, whose CPU detection predates
    recent processors (Intel's Sapphire Rapids, AMD's Zen 4) and falls back to
    SSE3-era kernels on them. OpenBLAS reads ``OPENBLAS_CORETYPE`` once, when
    it loads, so the variable is set for the import and removed right after.
    Nothing is set where ``core`` is None, where the user set the variable
    (their choice stands), or where cvxopt is imported already. numpy's own
    BLAS, loaded before, is not affected.

    Raises
    ------
    ImportError
        cvxopt cannot be imported.
    """
    if "cvxopt" in sys.modules:
        return
    if core is None or "OPENBLAS_CORETYPE" in os.environ:
        import cvxopt  # noqa: F401
        return
    os.environ["OPENBLAS_CORETYPE"] = core
    try:
        import cvxopt  # noqa: F401  (loads its OpenBLAS, which reads the variable)
    finally:
        os.environ.pop("OPENBLAS_CORETYPE", None)


# ---------------------------------------------------------------------------- cvxopt's CHOLMOD options
#: The options of ``cvxopt.cholmod.options`` that bbweights sets, and why (both measured to matter):
#: ``supernodal`` (0 simplicial LDL', 2 supernodal LL') is the kind of factorization chosen by density;
#: ``nmethods`` 1 takes a given fill-reducing order as it is, where CHOLMOD's default also tries AMD
#: (three to four times the analysis for a few per cent less fill).
CVXOPT_CHOLMOD_OPTIONS = ("supernodal", "nmethods")

_CVXOPT_OPTIONS_LOCK = threading.Lock()


@contextmanager
def cvxopt_cholmod_options(cholmod, **options) -> Iterator[None]:
    """Set ``cholmod.options`` (cvxopt's CHOLMOD module) for the ``with`` block, then restore them as found.

    cvxopt reads its options, one dict for the process, at every call, so
    the block holds a lock: two threads factoring through cvxopt at once take
    turns instead of reading each other's options.

    Parameters
    ----------
    cholmod : module
        ``cvxopt.cholmod``.
    **options
        Names from :data:`CVXOPT_CHOLMOD_OPTIONS` and their values.

    Raises
    ------
    ValueError
        An option outside :data:`CVXOPT_CHOLMOD_OPTIONS`.
    """
    unknown = set(options) - set(CVXOPT_CHOLMOD_OPTIONS)
    if unknown:
        raise ValueError(f"cvxopt CHOLMOD options must be among {CVXOPT_CHOLMOD_OPTIONS}, got {sorted(unknown)}")
    with _CVXOPT_OPTIONS_LOCK:
        saved = dict(cholmod.options)
        cholmod.options.update(options)
        try:
            yield
        finally:
            cholmod.options.clear()
            cholmod.options.update(saved)


# ---------------------------------------------------------------------------- the console script's scipy import
#: The (numpy, scipy) releases, as "major.minor", on which :func:`import_scipy_sparse` was checked to leave
#: scipy's copy of the numpy namespace exactly as scipy's own import makes it (tests/cli/test_startup.py).
LEAN_SCIPY_IMPORT_TESTED = frozenset({("2.4", "1.17")})

_COMPAT = "scipy._lib.array_api_compat.numpy"


def _minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def lean_scipy_import_applies(numpy_version: str, scipy_version: str) -> bool:
    """Whether :func:`import_scipy_sparse` takes its lean path with these releases (full version strings)."""
    return (_minor(numpy_version), _minor(scipy_version)) in LEAN_SCIPY_IMPORT_TESTED


def import_scipy_sparse() -> bool:
    """Import ``scipy.sparse`` without loading numpy's unused submodules; returns whether that path was taken.

    scipy bundles array-api-compat, whose ``numpy`` namespace is a copy of
    numpy's, made at import with a ``getattr`` of every name in numpy's
    ``__all__`` and ``dir``. numpy 2 loads ``f2py``, ``testing``, ``ma``,
    ``random``, ``polynomial`` and a few more only when first asked for, so
    that copy loads all of them. Here those not yet loaded are hidden from
    numpy's ``__all__`` and ``dir`` while scipy.sparse imports (both are
    restored at once), and scipy's copy gets the same names back, each
    resolved on first use: it ends up holding what scipy's own import gives
    it.

    Only on the releases of :data:`LEAN_SCIPY_IMPORT_TESTED`; elsewhere, and
    where scipy.sparse or its copy of numpy is imported already, this is a
    plain import (False).
    """
    if "scipy.sparse" in sys.modules or _COMPAT in sys.modules:
        return False
    import numpy as np
    import scipy  # the package alone: its version, without array-api-compat

    if not lean_scipy_import_applies(np.__version__, scipy.__version__):
        import scipy.sparse  # noqa: F401
        return False
    hidden = {n for n in np.__all__ if n not in vars(np)}  # what numpy's module __getattr__ would load
    names, own_dir = np.__all__, vars(np).get("__dir__")
    np.__all__ = [n for n in names if n not in hidden]
    if own_dir is not None:
        np.__dir__ = lambda: [n for n in own_dir() if n not in hidden]
    try:
        import scipy.sparse  # noqa: F401
    finally:
        np.__all__ = names
        if own_dir is not None:
            np.__dir__ = own_dir
    compat = sys.modules.get(_COMPAT)
    if compat is not None:
        _resolve_on_first_use(compat, hidden, np)
    return True


def _resolve_on_first_use(module, names: set[str], source) -> None:
    """Make ``module.<name>`` for ``names`` read ``source.<name>`` when first used, and list them.

    ``names`` come from ``source.__all__``, so each of them resolves (asking
    here, with ``hasattr``, would load them).
    """
    missing = {n for n in names if n not in vars(module)}
    if not missing:
        return
    previous = vars(module).get("__getattr__")

    def __getattr__(name: str):
        if name in missing:
            value = getattr(source, name)
            setattr(module, name, value)
            return value
        if previous is not None:
            return previous(name)
        raise AttributeError(f"module {module.__name__!r} has no attribute {name!r}")

    module.__getattr__ = __getattr__
    if isinstance(getattr(module, "__all__", None), list):
        module.__all__ = sorted(set(module.__all__) | missing)


# ---------------------------------------------------------------------------- the console script's exit
def freeze_before_exit() -> None:
    """Move every object the garbage collector tracks out of its reach (``gc.freeze``), just before exiting.

    The interpreter's last collection at exit walks every object that numpy,
    scipy and the solvers made, only to free memory that the process's end
    frees anyway. Frozen, they are left alone; the interpreter still closes
    files, flushes its streams and runs the exit handlers. For a process about
    to end only: nothing frozen is collected afterwards.
    """
    gc.freeze()
