"""Measurement noise as the reference paper defines it (eq. 27)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import as_finite_array, check_number, show

__all__ = ["MAX_NOISE_LEVEL", "add_noise", "as_generator", "check_noise_level", "noise_sigma"]

#: Largest accepted noise level (fraction): 10 = 1000 % of the record's RMS. Beyond it the
#: record is noise, and levels such as 1e300 overflow sigma and every quantity built on it.
MAX_NOISE_LEVEL = 10.0


def check_noise_level(level: Any, name: str = "noise level") -> float:
    """Return ``level`` as a float in ``[0, MAX_NOISE_LEVEL]`` or raise a ValueError."""
    out = check_number(name, level, nonnegative=True)
    if out > MAX_NOISE_LEVEL:
        raise ValueError(
            f"{name} must be a fraction <= {MAX_NOISE_LEVEL:g} ({100 * MAX_NOISE_LEVEL:g} % of "
            f"the record RMS, eq. 27), got {out:g}"
        )
    return out


def as_generator(rng: Any) -> np.random.Generator:
    """Turn ``rng`` (None, int, SeedSequence, BitGenerator or Generator) into a Generator."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, bool):
        raise ValueError(f"rng must be a seed or numpy.random.Generator, got {show(rng)}")
    try:
        return np.random.default_rng(rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"rng must be None, an int >= 0, a SeedSequence or a numpy.random.Generator, "
            f"got {show(rng)}"
        ) from exc


def noise_sigma(acceleration: Any, level: float) -> float:
    """Standard deviation of eq. (27) noise: RMS of the whole noise-free record × level.

    ``level`` is a fraction in ``[0, MAX_NOISE_LEVEL]``; ValueError outside, or when the RMS
    itself overflows.
    """
    arr = as_finite_array("acceleration", acceleration)
    level = check_noise_level(level)
    if not arr.size:
        return 0.0
    peak = float(np.abs(arr).max())
    rms = peak * float(np.sqrt(np.mean((arr / peak) ** 2))) if peak > 0.0 else 0.0
    sigma = rms * level
    if not np.isfinite(sigma):
        raise ValueError(
            f"noise sigma = RMS {rms:g} m/s² × level {level:g} is not finite; the record is "
            "too large for float64"
        )
    return sigma


def add_noise(acceleration: Any, level: float, rng: Any = None) -> NDArray[np.float64]:
    """Pollute noise-free accelerations as in the paper's eq. (27).

    ``A_np = A_nf + RMS(A_nf) · level · N_unit`` with one RMS over the whole record (all
    stations stacked) and independent standard normal components.

    Parameters
    ----------
    acceleration : array_like, any shape (e.g. (Q, K+1))
        Noise-free accelerations, m/s².
    level : float
        Noise level as a fraction (0.05 = 5 %), ``0 <= level <= MAX_NOISE_LEVEL`` (10).
    rng : None, int, SeedSequence or numpy.random.Generator
        Source of randomness.

    Returns
    -------
    ndarray, same shape
        A new array; the input is not modified.
    """
    arr = as_finite_array("acceleration", acceleration)
    sigma = noise_sigma(arr, level)
    gen = as_generator(rng)
    return arr + sigma * gen.standard_normal(arr.shape)
