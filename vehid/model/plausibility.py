"""Plausible ranges of the physical inputs, and the warning given outside them.

Values outside these ranges are computable but describe no real bridge or road vehicle, so
vehid warns once per value (a one-line :class:`PlausibilityWarning`) and goes on. Values that
make the computation itself meaningless are errors elsewhere: Ritz frequencies that are zero,
not finite or lost in round-off (:attr:`vehid.ModalBasis.eigen`), and responses that are not
finite or absurdly large (:class:`vehid.NonFiniteResponse`).

=====================  ===========================  ===============================================
input                  plausible range              why
=====================  ===========================  ===============================================
speed                  0.01 .. 150 m/s              crawling to 540 km/h (above any service train)
E                      1e9 .. 1e12 Pa               timber ~1e10, concrete 3e10, steel 2.1e11
density                100 .. 20000 kg/m³           timber ~500, concrete 2400, steel 7850
spans                  1 .. 2000 m                  culverts to the longest suspension spans
convoy mass            <= bridge mass               sum of M1 + M2 against ρ A L of the deck
suspension frequency   0.1 .. 50 Hz                 sqrt(k / M2) / 2π; road vehicles 1-15 Hz
damping ratio          <= 5                         c / (2 sqrt(k M2)); real suspensions < 1
=====================  ===========================  ===============================================
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

__all__ = ["RANGES", "PlausibilityWarning", "check_bridge", "check_scenario"]


class PlausibilityWarning(UserWarning):
    """A physical input outside the documented plausible range (computable, but no real case)."""


#: name -> (low, high, unit) of the table above; None for an open end.
RANGES: dict[str, tuple[float | None, float | None, str]] = {
    "speed": (0.01, 150.0, "m/s"),
    "E": (1e9, 1e12, "Pa"),
    "density": (100.0, 20000.0, "kg/m³"),
    "spans": (1.0, 2000.0, "m"),
    "convoy mass / bridge mass": (None, 1.0, ""),
    "suspension frequency": (0.1, 50.0, "Hz"),
    "damping ratio": (None, 5.0, ""),
}


def _warn(name: str, value: float, stacklevel: int = 4) -> None:
    low, high, unit = RANGES[name]
    if (low is None or value >= low) and (high is None or value <= high):
        return
    unit_txt = f" {unit}" if unit else ""
    if low is None:
        span = f"<= {high:g}{unit_txt}"
    elif high is None:
        span = f">= {low:g}{unit_txt}"
    else:
        span = f"{low:g}..{high:g}{unit_txt}"
    warnings.warn(
        f"{name} = {value:g}{unit_txt} is outside the plausible range {span} "
        "(see vehid.model.plausibility); computing anyway",
        PlausibilityWarning,
        stacklevel=stacklevel,
    )


def _values(bridge: Any, name: str) -> list[float]:
    value = getattr(bridge, name)
    if callable(value):
        from .bridge import _span_gauss_points

        arr = bridge.section(name, _span_gauss_points(bridge.supports, 8))
        return [float(np.min(arr)), float(np.max(arr))]
    return [float(value)]


def check_bridge(bridge: Any) -> None:
    """Warn for a span, Young's modulus or density outside :data:`RANGES`."""
    for span in bridge.spans:
        _warn("spans", float(span))
    for name in ("E", "density"):
        for value in _values(bridge, name):
            _warn(name, value)


def check_scenario(scenario: Any) -> None:
    """Warn for a speed or (when the scenario has vehicles) a vehicle outside :data:`RANGES`."""
    _warn("speed", scenario.speed, 5)
    if not scenario.has_vehicles:
        return
    bridge = scenario.bridge
    from .bridge import _span_gauss_points

    x = _span_gauss_points(bridge.supports, 8)
    w = np.concatenate([np.full(8, s / 8.0) for s in bridge.spans])  # rough, only a scale
    deck_mass = float(np.sum(w * bridge.section("density", x) * bridge.section("area", x)))
    convoy = sum(v.model.total_mass(v.values) for v in scenario.vehicles)
    _warn("convoy mass / bridge mass", convoy / deck_mass, 5)
    for v in scenario.vehicles:
        for quantity, value in v.model.plausibility(v.as_array()):
            _warn(quantity, value, 5)
