"""Layer 1, the model: bridge, vehicle models, crossings, roads and records.

The forward solution of a crossing and how a record is made of it.

Its modules are imported on first use (``vehid.model.<module>``); the public names are
exported by :mod:`vehid` itself.
"""

from __future__ import annotations

from .._lazy import submodules

__getattr__ = submodules(__name__)
