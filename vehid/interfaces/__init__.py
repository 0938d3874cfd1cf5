"""Layer 4, interfaces: TOML configs, CSV records and the ``vehid`` command.

Its modules are imported on first use (``vehid.interfaces.<module>``); the public names are
exported by :mod:`vehid` itself.
"""

from __future__ import annotations

from .._lazy import submodules

__getattr__ = submodules(__name__)
