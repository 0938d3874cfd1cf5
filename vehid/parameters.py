"""Named, bounded parameter vectors of a convoy (M1_s, M2_s, c_s, k_s per vehicle s)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validation import as_finite_array, check_int
from .vehicle import PARAMETER_NAMES, Vehicle, vehicles_from_vector, vehicles_to_vector

__all__ = ["ParameterSpace"]

#: Units of the four per-vehicle parameters.
UNITS: dict[str, str] = {"M1": "kg", "M2": "kg", "c": "N·s/m", "k": "N/m"}


@dataclass(frozen=True, eq=False)
class ParameterSpace:
    """Bounds and names of the 4 N parameters of N vehicles.

    Parameters
    ----------
    lower, upper : array_like, shape (4 N,)
        Bounds in theta order (M1, M2, c, k per vehicle), SI units; ``0 <= lower < upper``.

    Notes
    -----
    Lower bounds of 0 are allowed (the paper's initial domains start at 0); the forward model
    needs positive masses, so :meth:`physical` raises masses in ``[0, mass_floor)`` to
    :attr:`mass_floor` before a simulation. That is the only lift: a negative mass, damping or
    stiffness lies outside every valid domain and is an error, never clipped.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def __post_init__(self) -> None:
        lo = as_finite_array("lower", self.lower, ndim=1, nonnegative=True)
        hi = as_finite_array("upper", self.upper, ndim=1)
        if lo.size == 0 or lo.size % 4:
            raise ValueError(f"lower must hold 4 bounds per vehicle, got {lo.size} values")
        if hi.shape != lo.shape:
            raise ValueError(f"upper must have shape {lo.shape} like lower, got {hi.shape}")
        bad = np.flatnonzero(hi <= lo)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"bounds of {self.names_for(lo.size)[i]} must satisfy lower < upper, "
                f"got ({lo[i]:g}, {hi[i]:g})"
            )
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_bounds(cls, bounds: Sequence[Sequence[float]]) -> ParameterSpace:
        """From a list of (low, high) pairs in theta order."""
        arr = as_finite_array("bounds", bounds)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"bounds must be a list of (low, high) pairs, got shape {arr.shape}")
        return cls(arr[:, 0].copy(), arr[:, 1].copy())

    @classmethod
    def around(
        cls, vehicles: Sequence[Vehicle], lower_factor: float = 0.5, upper_factor: float = 1.5
    ) -> ParameterSpace:
        """Bounds ``(lower_factor x, upper_factor x)`` around given vehicles."""
        x = vehicles_to_vector(vehicles)
        if not 0.0 <= lower_factor < 1.0 < upper_factor:
            raise ValueError(
                "factors must satisfy 0 <= lower_factor < 1 < upper_factor, "
                f"got ({lower_factor}, {upper_factor})"
            )
        return cls(x * lower_factor, x * upper_factor)

    # ------------------------------------------------------------------ names and sizes
    @staticmethod
    def names_for(n_params: int) -> list[str]:
        return [f"{p}_{s + 1}" for s in range(n_params // 4) for p in PARAMETER_NAMES]

    @property
    def names(self) -> list[str]:
        """Parameter names ``M1_1, M2_1, c_1, k_1, M1_2, ...``."""
        return self.names_for(self.lower.size)

    @property
    def units(self) -> list[str]:
        return [UNITS[p] for _ in range(self.n_vehicles) for p in PARAMETER_NAMES]

    @property
    def n_params(self) -> int:
        return int(self.lower.size)

    @property
    def n_vehicles(self) -> int:
        return self.n_params // 4

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(float(a), float(b)) for a, b in zip(self.lower, self.upper, strict=True)]

    @property
    def width(self) -> NDArray[np.float64]:
        return self.upper - self.lower

    @cached_property
    def mass_floor(self) -> float:
        """Smallest mass handed to the forward model, kg (1e-9 of the largest mass bound)."""
        masses = self.upper.reshape(-1, 4)[:, :2]
        return float(1e-9 * np.max(masses))

    # ------------------------------------------------------------------ conversions
    def check(self, theta: Any, name: str = "theta") -> NDArray[np.float64]:
        """Validate one vector (shape (n_params,)) or a batch (shape (m, n_params))."""
        arr = as_finite_array(name, theta)
        if arr.shape[-1:] != (self.n_params,) or arr.ndim not in (1, 2):
            raise ValueError(
                f"{name} must have shape ({self.n_params},) or (m, {self.n_params}), "
                f"got {arr.shape}"
            )
        return arr

    def contains(self, theta: Any, rtol: float = 1e-12) -> bool:
        """True when theta lies inside the bounds (with a relative slack ``rtol``)."""
        arr = self.check(theta)
        slack = rtol * np.maximum(np.abs(self.lower), np.abs(self.upper))
        return bool(np.all(arr >= self.lower - slack) and np.all(arr <= self.upper + slack))

    def clip(self, theta: Any) -> NDArray[np.float64]:
        return np.clip(self.check(theta), self.lower, self.upper)

    def physical(self, theta: Any) -> NDArray[np.float64]:
        """Theta ready for the forward model: masses in ``[0, mass_floor)`` raised to
        :attr:`mass_floor`.

        Raises ValueError for a negative mass, damping or stiffness (outside any valid bounds).
        """
        return self._physical(self.check(theta))

    def _physical(self, checked: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`physical` of an array already validated by :meth:`check`."""
        arr = np.array(checked, dtype=np.float64, copy=True, order="C")
        if arr.size and arr.min() < 0.0:
            flat = arr.reshape(-1, arr.shape[-1])
            i = int(np.flatnonzero((flat < 0.0).any(axis=0))[0])
            bad = float(flat[:, i].min())
            raise ValueError(
                f"theta {self.names[i]} must be >= 0 (masses, damping and stiffness cannot be "
                f"negative; bounds {self.lower[i]:g}..{self.upper[i]:g}), got {bad:g}"
            )
        view = arr.reshape(*arr.shape[:-1], -1, 4)
        np.maximum(view[..., :2], self.mass_floor, out=view[..., :2])
        return arr

    def to_unit(self, theta: Any) -> NDArray[np.float64]:
        """Map to [0, 1]^n_params."""
        return (self.check(theta) - self.lower) / self.width

    def from_unit(self, u: Any) -> NDArray[np.float64]:
        """Map from [0, 1]^n_params."""
        arr = as_finite_array("u", u)
        return self.lower + arr * self.width

    def to_vehicles(self, theta: Any) -> list[Vehicle]:
        return vehicles_from_vector(self.physical(self.check(theta).ravel()))

    def refine(self, center: Any, c_low: float, c_high: float) -> ParameterSpace:
        """Eq. (33): the domain ``center * (c_low, c_high)``, kept inside these bounds' lower
        limit of 0."""
        x = self.check(center)
        if not 0.0 < c_low < 1.0 < c_high:
            raise ValueError(f"need 0 < c_low < 1 < c_high, got ({c_low}, {c_high})")
        lo = np.maximum(x * c_low, 0.0)
        hi = x * c_high
        tiny = 1e-12 * np.maximum(self.upper, 1.0)
        hi = np.maximum(hi, lo + tiny)
        return ParameterSpace(lo, hi)

    def table(self, theta: Any) -> list[tuple[str, float, str]]:
        """(name, value, unit) rows."""
        arr = self.check(theta).ravel()
        return list(zip(self.names, (float(v) for v in arr), self.units, strict=True))

    @classmethod
    def paper_initial(cls, n_vehicles: int) -> ParameterSpace:
        """The §4.2 initial search domains repeated for ``n_vehicles`` vehicles."""
        from .cases import INITIAL_BOUNDS

        n = check_int("n_vehicles", n_vehicles, minimum=1)
        return cls.from_bounds([b for _ in range(n) for b in INITIAL_BOUNDS])
