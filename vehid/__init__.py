"""vehid: identify vehicles crossing multi-span continuous bridges from bridge accelerations."""

from __future__ import annotations

from .bridge import Bridge, ModalBasis, modal_frequencies
from .cases import PaperCase, paper_bridge, paper_case
from .diagnostics import OptimumDistance, optimum_distance
from .fisher import CRLBResult, crlb, crlb_report, fisher_information, sensitivities
from .noise import add_noise, noise_sigma
from .objective import Objective
from .parameters import ParameterSpace
from .placement import LayoutScore, PlacementResult, compare_layouts, optimal_stations
from .plausibility import PlausibilityWarning
from .result import IdentificationResult
from .scenario import Scenario
from .solver import NonFiniteResponse, Response, simulate, simulate_batch
from .strategy import (
    Strategy,
    available_strategies,
    get_strategy,
    identify,
    register_strategy,
)
from .vehicle import Vehicle

__version__ = "0.1.0"

__all__ = [
    "Bridge",
    "CRLBResult",
    "IdentificationResult",
    "LayoutScore",
    "ModalBasis",
    "NonFiniteResponse",
    "Objective",
    "OptimumDistance",
    "PaperCase",
    "ParameterSpace",
    "PlacementResult",
    "PlausibilityWarning",
    "Response",
    "Scenario",
    "Strategy",
    "Vehicle",
    "__version__",
    "add_noise",
    "available_strategies",
    "compare_layouts",
    "crlb",
    "crlb_report",
    "fisher_information",
    "get_strategy",
    "identify",
    "modal_frequencies",
    "noise_sigma",
    "optimal_stations",
    "optimum_distance",
    "paper_bridge",
    "paper_case",
    "register_strategy",
    "sensitivities",
    "simulate",
    "simulate_batch",
]
