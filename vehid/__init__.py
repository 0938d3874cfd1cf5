"""vehid: identify vehicles crossing multi-span continuous bridges from bridge accelerations."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .bridge import Bridge, BridgeDamping, ModalBasis, modal_frequencies
    from .cases import PaperCase, paper_bridge, paper_case
    from .diagnostics import OptimumDistance, optimum_distance
    from .fisher import CRLBResult, crlb, crlb_report, fisher_information, sensitivities
    from .measurement import Butterworth, MeasurementChain, Sampling
    from .noise import add_noise, noise_sigma
    from .objective import Objective
    from .parameters import ConvoyLayout, ParameterSpace
    from .placement import LayoutScore, PlacementResult, compare_layouts, optimal_stations
    from .plausibility import PlausibilityWarning
    from .record_model import ModelSettings, RecordModel
    from .result import IdentificationResult
    from .road import RoadProfile, iso8608_profile, iso8608_psd
    from .road_settings import RoadSettings
    from .scenario import Scenario
    from .solver import ContactLoss, NonFiniteResponse, Response, simulate, simulate_batch
    from .strategy import Strategy, available_strategies, get_strategy, identify, register_strategy
    from .vehicle import (
        HalfCar,
        MovingForce,
        MovingMass,
        QuarterCar,
        TwoDof,
        Vehicle,
        VehicleModel,
        register_vehicle_model,
    )

#: Public name -> submodule that defines it; imported on first use (PEP 562), so that
#: ``import vehid`` (and the command line's start-up) does not load numba or scipy.
_EXPORTS: dict[str, str] = {
    "Bridge": "bridge",
    "ModalBasis": "bridge",
    "modal_frequencies": "bridge",
    "PaperCase": "cases",
    "paper_bridge": "cases",
    "paper_case": "cases",
    "BridgeDamping": "bridge",
    "OptimumDistance": "diagnostics",
    "optimum_distance": "diagnostics",
    "CRLBResult": "fisher",
    "crlb": "fisher",
    "crlb_report": "fisher",
    "fisher_information": "fisher",
    "sensitivities": "fisher",
    "Butterworth": "measurement",
    "MeasurementChain": "measurement",
    "Sampling": "measurement",
    "add_noise": "noise",
    "noise_sigma": "noise",
    "Objective": "objective",
    "ParameterSpace": "parameters",
    "LayoutScore": "placement",
    "PlacementResult": "placement",
    "compare_layouts": "placement",
    "optimal_stations": "placement",
    "PlausibilityWarning": "plausibility",
    "ModelSettings": "record_model",
    "RecordModel": "record_model",
    "IdentificationResult": "result",
    "Scenario": "scenario",
    "NonFiniteResponse": "solver",
    "ContactLoss": "solver",
    "Response": "solver",
    "simulate": "solver",
    "simulate_batch": "solver",
    "Strategy": "strategy",
    "available_strategies": "strategy",
    "get_strategy": "strategy",
    "identify": "strategy",
    "register_strategy": "strategy",
    "Vehicle": "vehicle",
    "RoadProfile": "road",
    "RoadSettings": "road_settings",
    "iso8608_profile": "road",
    "iso8608_psd": "road",
    "VehicleModel": "vehicle",
    "TwoDof": "vehicle",
    "QuarterCar": "vehicle",
    "HalfCar": "vehicle",
    "MovingMass": "vehicle",
    "MovingForce": "vehicle",
    "register_vehicle_model": "vehicle",
    "ConvoyLayout": "parameters",
}

__version__ = "0.1.0"

__all__ = [
    "Bridge",
    "BridgeDamping",
    "Butterworth",
    "CRLBResult",
    "ContactLoss",
    "ConvoyLayout",
    "HalfCar",
    "IdentificationResult",
    "LayoutScore",
    "MeasurementChain",
    "ModalBasis",
    "ModelSettings",
    "MovingForce",
    "MovingMass",
    "NonFiniteResponse",
    "Objective",
    "OptimumDistance",
    "PaperCase",
    "ParameterSpace",
    "PlacementResult",
    "PlausibilityWarning",
    "QuarterCar",
    "RecordModel",
    "Response",
    "RoadProfile",
    "RoadSettings",
    "Sampling",
    "Scenario",
    "Strategy",
    "TwoDof",
    "Vehicle",
    "VehicleModel",
    "__version__",
    "add_noise",
    "available_strategies",
    "compare_layouts",
    "crlb",
    "crlb_report",
    "fisher_information",
    "get_strategy",
    "identify",
    "iso8608_profile",
    "iso8608_psd",
    "modal_frequencies",
    "noise_sigma",
    "optimal_stations",
    "optimum_distance",
    "paper_bridge",
    "paper_case",
    "register_strategy",
    "register_vehicle_model",
    "sensitivities",
    "simulate",
    "simulate_batch",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        if name.startswith("_"):
            raise AttributeError(f"module 'vehid' has no attribute {name!r}")
        try:  # a submodule, e.g. vehid.measurement
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module 'vehid' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
