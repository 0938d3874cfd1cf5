"""Measurement noise as the reference paper defines it (eq. 27)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validation import as_finite_array, check_number

__all__ = ["add_noise", "as_generator", "noise_sigma"]


def as_generator(rng: Any) -> np.random.Generator:
    """Turn ``rng`` (None, int, SeedSequence, BitGenerator or Generator) into a Generator."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, bool):
        raise ValueError(f"rng must be a seed or numpy.random.Generator, got {rng!r}")
    try:
        return np.random.default_rng(rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"rng must be None, an int >= 0, a SeedSequence or a numpy.random.Generator, "
            f"got {rng!r}"
        ) from exc


def noise_sigma(acceleration: Any, level: float) -> float:
    """Standard deviation of eq. (27) noise: RMS of the whole noise-free record × level."""
    arr = as_finite_array("acceleration", acceleration)
    level = check_number("level", level, nonnegative=True)
    return float(np.sqrt(np.mean(arr**2)) * level) if arr.size else 0.0


def add_noise(acceleration: Any, level: float, rng: Any = None) -> NDArray[np.float64]:
    """Pollute noise-free accelerations as in the paper's eq. (27).

    ``A_np = A_nf + RMS(A_nf) · level · N_unit`` with one RMS over the whole record (all
    stations stacked) and independent standard normal components.

    Parameters
    ----------
    acceleration : array_like, any shape (e.g. (Q, K+1))
        Noise-free accelerations, m/s².
    level : float
        Noise level as a fraction (0.05 = 5 %), >= 0.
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
