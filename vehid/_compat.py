"""The deprecation path of the modules that moved into vehid's layer packages.

vehid 0.2 grouped its flat modules into ``vehid.model``, ``vehid.problem``,
``vehid.uncertainty`` and ``vehid.interfaces`` (docs/architecture.md). Code that imports an old
path (``import vehid.solver``, ``from vehid.fisher import crlb``) keeps working: a finder on
:data:`sys.meta_path` answers the old name with the module at its new path (the same module
object) and emits one :class:`DeprecationWarning` naming the new path. The public names of
``vehid.*`` (``vehid.simulate``, ``vehid.Scenario``, ...) did not change.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

__all__ = ["install", "moved_module"]

_moved: dict[str, str] = {}
_specs: dict[str, Any] = {}


def moved_module(name: str) -> ModuleType:
    """The module that ``vehid.<name>`` moved to, with a DeprecationWarning."""
    new = f"vehid.{_moved[name]}"
    warnings.warn(
        f"vehid.{name} moved to {new}; import it from there (the old path will be removed)",
        DeprecationWarning,
        stacklevel=3,
    )
    module = importlib.import_module(new)
    sys.modules[f"vehid.{name}"] = module
    return module


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``vehid.<old>`` and loads it as the module at its new path."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        head, _, tail = fullname.partition(".")
        if head != "vehid" or tail not in _moved:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = moved_module(spec.name.partition(".")[2])
        _specs[module.__name__] = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # already executed at its new path; the import system set the alias's spec on it:
        # give the module its own spec back
        module.__spec__ = _specs[module.__name__]


def install(moved: Mapping[str, Any]) -> None:
    """Register the old names (once per process)."""
    _moved.update({str(k): str(v) for k, v in moved.items()})
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.append(_Alias())
