"""Two-degree-of-freedom vehicles and the motion of a convoy."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validation import check_number

__all__ = ["PARAMETER_NAMES", "Vehicle", "vehicles_from_vector", "vehicles_to_vector"]

#: Order of the four parameters of one vehicle in every parameter vector.
PARAMETER_NAMES: tuple[str, str, str, str] = ("M1", "M2", "c", "k")


@dataclass(frozen=True)
class Vehicle:
    """A 2-DOF vehicle: unsprung mass on the deck, sprung mass on a spring and a damper.

    Parameters
    ----------
    unsprung_mass : float
        M1, kg, > 0.
    sprung_mass : float
        M2, kg, > 0.
    damping : float
        Suspension damping c, N·s/m, >= 0.
    stiffness : float
        Suspension stiffness k, N/m, >= 0.
    """

    unsprung_mass: float
    sprung_mass: float
    damping: float
    stiffness: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "unsprung_mass", check_number("unsprung_mass", self.unsprung_mass, positive=True)
        )
        object.__setattr__(
            self, "sprung_mass", check_number("sprung_mass", self.sprung_mass, positive=True)
        )
        object.__setattr__(self, "damping", check_number("damping", self.damping, nonnegative=True))
        object.__setattr__(
            self, "stiffness", check_number("stiffness", self.stiffness, nonnegative=True)
        )

    def as_array(self) -> NDArray[np.float64]:
        """Parameters as an array (M1, M2, c, k), shape (4,)."""
        return np.array([self.unsprung_mass, self.sprung_mass, self.damping, self.stiffness])

    @classmethod
    def from_array(cls, values: Any) -> Vehicle:
        """Build a vehicle from (M1, M2, c, k)."""
        arr = np.asarray(values, dtype=np.float64).ravel()
        if arr.size != 4:
            raise ValueError(f"a vehicle needs 4 values (M1, M2, c, k), got {arr.size}")
        return cls(float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def vehicles_to_vector(vehicles: Sequence[Vehicle]) -> NDArray[np.float64]:
    """Stack vehicles into theta, shape (4 N,), columns per vehicle M1, M2, c, k."""
    return np.concatenate([v.as_array() for v in vehicles])


def vehicles_from_vector(theta: Any) -> list[Vehicle]:
    """Inverse of :func:`vehicles_to_vector`."""
    arr = np.asarray(theta, dtype=np.float64).ravel()
    if arr.size == 0 or arr.size % 4:
        raise ValueError(f"theta must hold 4 values per vehicle, got {arr.size} values")
    return [Vehicle.from_array(arr[i : i + 4]) for i in range(0, arr.size, 4)]
