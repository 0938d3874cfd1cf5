"""Layer 3, uncertainty: Fisher information, the Cramér–Rao bound, placement.

Sensor placement and the distance of an estimate to the optimum.

Its modules are imported on first use (``vehid.uncertainty.<module>``); the public names are
exported by :mod:`vehid` itself.
"""

from __future__ import annotations

from .._lazy import submodules

__getattr__ = submodules(__name__)
