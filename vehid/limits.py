"""One set of size limits for every way a scenario is made (API, config file, study spec).

The limits are sanity bounds, not targets: beyond them a forward simulation cannot fit in the
memory of any machine vehid is meant for, or the modal basis stops being meaningful.
:func:`run_memory_bytes` estimates the peak memory of one forward simulation so that a study
can refuse, before it starts, a plan whose runs cannot fit.
"""

from __future__ import annotations

import os
from typing import Any

__all__ = [
    "MAX_N_MODES",
    "MAX_N_STEPS",
    "MAX_N_VEHICLES",
    "available_memory_bytes",
    "run_memory_bytes",
]

#: Largest number of time intervals of one simulation.
MAX_N_STEPS = 10_000_000
#: Largest number of modified beam vibration functions.
MAX_N_MODES = 400
#: Largest convoy.
MAX_N_VEHICLES = 200

#: Float64 arrays of shape (n_steps + 1, N, n) held by a scenario's geometry at its peak
#: (eight named arrays, the packed copy of seven, three basis evaluations while it is built).
_GEOMETRY_ARRAYS = 18
_FLOAT = 8


def run_memory_bytes(
    n_steps: int, n_modes: int, n_vehicles: int, n_stations: int, batch: int = 1
) -> int:
    """Estimated peak memory of one batched forward simulation, bytes.

    Parameters
    ----------
    n_steps, n_modes, n_vehicles, n_stations : int
        The scenario's time intervals, modes, vehicles and stations.
    batch : int
        Candidates simulated in one call (the output holds ``batch * n_stations *
        (n_steps + 1)`` values).

    Returns
    -------
    int
        Bytes: the per-step geometry arrays, the step-wise modal data, the output and the
        histories a single :func:`vehid.simulate` records.
    """
    k1 = int(n_steps) + 1
    n, nv, q, b = int(n_modes), int(n_vehicles), int(n_stations), int(batch)
    geometry = _GEOMETRY_ARRAYS * k1 * nv * n
    modal = 2 * k1 * n + 3 * k1 * n + 4 * k1 * nv  # dg, records of (η, η̇, η̈), vehicle records
    output = b * q * k1
    basis = 8 * n * n
    return _FLOAT * (geometry + modal + output + basis)


def available_memory_bytes() -> int | None:
    """Physical memory of this machine (bytes), or None where the OS does not say."""
    try:
        pages = os.sysconf("SC_PHYS_PAGES")
        size = os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
    if not isinstance(pages, int) or not isinstance(size, int) or pages <= 0 or size <= 0:
        return None
    return pages * size


def _describe(n_bytes: Any) -> str:
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if value < 1024.0 or unit == "TiB":
            return f"{value:.3g} {unit}"
        value /= 1024.0
    return f"{value:.3g} TiB"  # pragma: no cover
