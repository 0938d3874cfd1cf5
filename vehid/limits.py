"""One set of size limits for every way a scenario is made (API, config file, study spec).

The limits are sanity bounds, not targets: beyond them a forward simulation cannot fit in the
memory of any machine vehid is meant for, or the modal basis stops being meaningful.
:func:`run_memory_bytes` estimates the peak memory of one forward simulation so that a study
can refuse, before it starts, a plan whose runs cannot fit.
"""

from __future__ import annotations

import os
from typing import Any

from ._validation import FieldError

__all__ = [
    "MAX_N_MODES",
    "MAX_N_STEPS",
    "MAX_N_VEHICLES",
    "available_memory_bytes",
    "check_size",
    "run_memory_bytes",
]

#: Largest number of time intervals of one simulation.
MAX_N_STEPS = 10_000_000
#: Largest number of modified beam vibration functions. Measured on the paper's 36-48-36 m
#: bridge: the generalised mass matrix has condition number 1.5e14 at n = 50 and 4e16 at
#: n = 100 (the spline-corrected sines become numerically dependent); the Ritz vectors lose
#: mass-orthonormality (max |Ψᵀ m Ψ - I|) 4.6e-6 at n = 100, 7.4e-4 at 200, 6e-2 at 400, and
#: the eigensolver fails from n = 442 ("leading minor ... not positive definite"). Beyond
#: n = 200 the shortest mode's half-wavelength is below 1 % of the bridge length, shorter
#: than any deck is deep, where Bernoulli-Euler theory means nothing. Bridges whose basis
#: degrades earlier are refused by :attr:`vehid.ModalBasis.eigen` itself.
MAX_N_MODES = 200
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
        histories a single :func:`vehid.simulate` records and returns. Measured against the
        tracemalloc peak of :func:`vehid.simulate` on Case 5 (3 vehicles, 2 stations):
        estimate / peak 1.17 at 20 000 steps and 3 modes, 1.19 at 20 000 steps and 20 modes,
        at 50 000 steps and 30 modes and at 5 000 steps and 60 modes (a safe overestimate).
    """
    k1 = int(n_steps) + 1
    n, nv, q, b = int(n_modes), int(n_vehicles), int(n_stations), int(batch)
    geometry = _GEOMETRY_ARRAYS * k1 * nv * n
    modal = 2 * k1 * n + 3 * k1 * n + 4 * k1 * nv  # dg, records of (η, η̇, η̈), vehicle records
    # the Response of vehid.simulate: q, q̇, q̈; ten vehicle histories; two per station; and
    # the time grid, step and speed arrays
    response = k1 * (3 * n + 10 * nv + 2 * q + 4)
    output = b * q * k1
    basis = 8 * n * n
    return _FLOAT * (geometry + modal + response + output + basis)


def check_size(n_steps: int, n_modes: int, n_vehicles: int, n_stations: int) -> None:
    """Refuse a scenario beyond the limits above or whose run cannot fit in this machine.

    Parameters
    ----------
    n_steps, n_modes, n_vehicles, n_stations : int
        The scenario's time intervals, modes, vehicles and stations (already >= 1).

    Raises
    ------
    ValueError
        Naming the field, its value and the limit; or giving the estimated memory of one run
        (:func:`run_memory_bytes`) and this machine's memory.
    """
    for name, value, limit in (
        ("n_steps", n_steps, MAX_N_STEPS),
        ("n_modes", n_modes, MAX_N_MODES),
        ("vehicles", n_vehicles, MAX_N_VEHICLES),
    ):
        if value > limit:
            what = "number of vehicles" if name == "vehicles" else name
            raise FieldError(
                name, f"{name} must be <= {limit} ({what} limit of vehid), got {value}"
            )
    need = run_memory_bytes(n_steps, n_modes, n_vehicles, n_stations)
    have = available_memory_bytes()
    if have is not None and need > have:
        raise ValueError(
            f"n_steps={n_steps}, n_modes={n_modes}, {n_vehicles} vehicle(s) and {n_stations} "
            f"station(s) need about {_describe(need)} per simulation, more than this machine's "
            f"{_describe(have)} of memory; use fewer steps or modes"
        )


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
