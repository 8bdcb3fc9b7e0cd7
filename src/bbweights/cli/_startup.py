"""Importing scipy.sparse without the numpy submodules that nothing here uses.

scipy (1.14 on) bundles array-api-compat, whose ``numpy`` namespace is a copy
of numpy's, made at import with ``from numpy import *`` and a ``getattr`` of
every name in ``dir(numpy)``. numpy 2 loads ``f2py``, ``testing``, ``ma``,
``random``, ``polynomial`` and a few more only when first asked for, so that
copy loads all of them: measured here, 100 of the 170 ms that ``import
scipy.sparse`` takes, in every ``bbw`` run.

:func:`import_scipy_sparse` hides those not-yet-loaded names from numpy's
``__all__`` and ``dir`` while scipy imports, then gives the copy the same
names back, resolved on first use, so that it ends up holding exactly what
scipy's own import gives it. It is for the console script, which imports
scipy first; a process that already holds scipy is left alone.
"""
from __future__ import annotations

import sys

_COMPAT = "scipy._lib.array_api_compat.numpy"


def _unloaded_names(np) -> set[str]:
    """Names in numpy's ``__all__`` that its module ``__getattr__`` would load on first access."""
    return {n for n in np.__all__ if n not in vars(np)}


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


def import_scipy_sparse() -> None:
    """Import ``scipy.sparse`` without numpy's lazily loaded submodules (see the module docstring)."""
    if "scipy" in sys.modules:
        return
    import numpy as np

    hidden = _unloaded_names(np)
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
