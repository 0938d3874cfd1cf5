"""Import optional dependencies with an error that names the install extra."""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["require"]


def require(module: str, extra: str) -> ModuleType:
    """Import ``module`` or raise ImportError telling which vehid extra installs it.

    Parameters
    ----------
    module : str
        Importable module name, e.g. ``"nlopt"``.
    extra : str
        The extra of vehid that provides it, e.g. ``"nlopt"`` for ``pip install vehid[nlopt]``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"{module!r} is required for this feature; install it with "
            f"pip install 'vehid[{extra}]' (or pip install {module.split('.')[0]})"
        ) from exc
