"""One helper to import optional dependencies lazily, with a useful error."""
from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingDependencyError


def require(module: str, extra: str | None = None, feature: str | None = None) -> ModuleType:
    """Import ``module`` or raise :class:`MissingDependencyError` naming how to install it.

    Parameters
    ----------
    module : str
        Importable module name, e.g. ``"osqp"``.
    extra : str or None
        The bbweights extra that installs it (``pip install 'bbweights[extra]'``);
        None means the package itself is named.
    feature : str or None
        What the caller wanted to do, for the message.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        what = f" for {feature}" if feature else ""
        how = f"pip install 'bbweights[{extra}]'" if extra else f"pip install {module}"
        raise MissingDependencyError(
            f"the package '{module}' is needed{what} but cannot be imported ({exc}); install it with: {how}"
        ) from exc
