"""Lazy submodule access for vehid's packages (PEP 562): ``vehid.model.solver`` imports on use."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["submodules"]


def submodules(package: str) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package`` that imports ``package.<name>`` on first use.

    A name that is private or not a submodule raises AttributeError as usual.
    """

    def getattr_(name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        try:
            return importlib.import_module(f".{name}", package)
        except ModuleNotFoundError as exc:
            if exc.name != f"{package}.{name}":
                raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None

    return getattr_
