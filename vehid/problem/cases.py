"""The case studies of Au, Jiang & Cheung (2004), §4 (Tables 1, 6 and 8)."""

from __future__ import annotations

from dataclasses import dataclass

from .._validation import show
from ..model.bridge import Bridge
from ..model.scenario import Scenario
from ..model.vehicle import TWO_DOF, Vehicle

__all__ = ["PAPER_VEHICLES", "PaperCase", "paper_bridge", "paper_case"]

#: Table 8 (vehicle 1 is also the vehicle of Cases 1-4): M1 kg, M2 kg, c N·s/m, k N/m.
PAPER_VEHICLES: tuple[Vehicle, ...] = (
    Vehicle(4800.0, 27000.0, 86000.0, 9.12e6),
    Vehicle(3900.0, 24000.0, 72000.0, 8.68e6),
    Vehicle(5400.0, 32000.0, 100000.0, 10.0e6),
)

#: Table 6: station layouts by number of stations, m.
STATION_LAYOUTS: dict[int, tuple[float, ...]] = {
    1: (60.0,),
    2: (18.0, 60.0),
    3: (18.0, 60.0, 102.0),
    4: (18.0, 52.0, 68.0, 102.0),
    6: (12.0, 24.0, 52.0, 68.0, 96.0, 108.0),
}

#: §4.2: initial search domain of one vehicle (M1, M2, c, k) and the string lengths.
#: (The two_dof model's ParameterSpec bounds and bits.)
INITIAL_BOUNDS: tuple[tuple[float, float], ...] = tuple(p.bounds for p in TWO_DOF.parameters)
STRING_LENGTHS: tuple[int, ...] = tuple(p.bits for p in TWO_DOF.parameters)


def paper_bridge() -> Bridge:
    """The three-span box girder of §4.1: spans 36-48-36 m, ρ 2400 kg/m³, E 30 GPa,
    A 3.46 m², I 3.854 m⁴."""
    return Bridge(spans=[36.0, 48.0, 36.0], E=30e9, density=2400.0, area=3.46, inertia=3.854)


@dataclass(frozen=True, eq=False)
class PaperCase:
    """One of the paper's case studies (Table 1).

    Attributes
    ----------
    number : int
        Case number 1..5.
    scenario : Scenario
        The crossing with the true vehicles and the first station layout of the case.
    vehicles : tuple of Vehicle
        True vehicles.
    noise_levels : tuple of float
        Noise levels studied (fractions).
    population_sizes : tuple of int
        GA population sizes studied.
    station_layouts : tuple of tuple of float
        Station layouts studied, m.
    description : str
        What the case investigates.
    """

    number: int
    scenario: Scenario
    vehicles: tuple[Vehicle, ...]
    noise_levels: tuple[float, ...]
    population_sizes: tuple[int, ...]
    station_layouts: tuple[tuple[float, ...], ...]
    description: str

    @property
    def stations(self) -> tuple[float, ...]:
        """The first station layout of the case, m."""
        return self.station_layouts[0]

    @property
    def initial_bounds(self) -> list[tuple[float, float]]:
        """§4.2 initial search domains, repeated for every vehicle, in theta order."""
        return [b for _ in self.vehicles for b in INITIAL_BOUNDS]

    @property
    def string_lengths(self) -> list[int]:
        """§4.2 string lengths (7, 8, 8, 8) repeated for every vehicle."""
        return [n for _ in self.vehicles for n in STRING_LENGTHS]


_CASES = {
    1: (1, (0.0,), (30,), (STATION_LAYOUTS[1],), "Basic strategy (noise-free)"),
    2: (1, (0.05,), (5, 10, 20, 30, 40, 60, 80, 100), (STATION_LAYOUTS[1],), "Population size"),
    3: (1, (0.05, 0.10, 0.15, 0.20, 0.25), (30,), (STATION_LAYOUTS[1],), "Measurement noise"),
    4: (
        1,
        (0.05, 0.10, 0.20),
        (30,),
        tuple(STATION_LAYOUTS[k] for k in (1, 2, 3, 4, 6)),
        "Number of stations",
    ),
    5: (3, (0.10,), (60,), (STATION_LAYOUTS[2], STATION_LAYOUTS[6]), "Number of vehicles"),
}


def paper_case(k: int) -> PaperCase:
    """Return case ``k`` (1..5) of the paper: v = 17 m/s, 200 steps, 3 modes, spacing 10 m.

    Raises
    ------
    ValueError
        If ``k`` is not one of 1..5.
    """
    if isinstance(k, bool) or not isinstance(k, int) or k not in _CASES:
        raise ValueError(f"case must be one of 1, 2, 3, 4, 5, got {show(k)}")
    n_veh, noise, pops, layouts, text = _CASES[k]
    vehicles = PAPER_VEHICLES[:n_veh]
    scenario = Scenario(
        bridge=paper_bridge(),
        vehicles=vehicles,
        speed=17.0,
        spacing=10.0 if n_veh > 1 else 0.0,
        stations=layouts[0],
        n_modes=3,
        n_steps=200,
    )
    return PaperCase(k, scenario, vehicles, noise, pops, layouts, text)
