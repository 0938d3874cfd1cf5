"""Strategy base class and the registry of identification methods.

A strategy is a frozen, keyword-only dataclass of hyper-parameters. :meth:`Strategy.identify`
is written once here: it checks the objective, turns ``rng`` into a Generator, resets nothing
but measures the objective's evaluation count and the wall time around :meth:`_identify`,
checks the estimate, and fills the bookkeeping fields of the result. Subclasses implement only
``_identify(objective, rng)`` and, if needed, ``_validate()``.

Built-in strategies are resolved lazily from a name -> "module:Class" table; third-party ones
come from the entry-point group ``vehid.strategies``.
"""

from __future__ import annotations

import dataclasses
import importlib
import time
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, ClassVar

import numpy as np

from ._validation import show
from .noise import as_generator
from .objective import Objective
from .result import IdentificationResult

__all__ = [
    "Strategy",
    "available_strategies",
    "get_strategy",
    "identify",
    "register_strategy",
    "strategy_class",
    "unregister_strategy",
]

ENTRY_POINT_GROUP = "vehid.strategies"

#: name -> "module:Class" of the strategies shipped with vehid.
_BUILTIN: dict[str, str] = {
    "multistage_ga": "vehid.strategies.multistage_ga:MultiStageGA",
    "least_squares": "vehid.strategies.least_squares:LeastSquares",
    "differential_evolution": "vehid.strategies.differential_evolution:DifferentialEvolution",
    "nlopt_direct_l": "vehid.strategies.nlopt_search:NloptDirectL",
    "nlopt_crs2_lm": "vehid.strategies.nlopt_search:NloptCRS2LM",
    "nlopt_isres": "vehid.strategies.nlopt_search:NloptISRES",
    "nlopt_esch": "vehid.strategies.nlopt_search:NloptESCH",
    "nlopt_mlsl": "vehid.strategies.nlopt_search:NloptMLSL",
    "mcmc_emcee": "vehid.strategies.mcmc_emcee:EmceeMCMC",
    "pygad_ga": "vehid.strategies.pygad_ga:PygadGA",
    "ekf": "vehid.strategies.ekf:ExtendedKalmanFilter",
    "ukf": "vehid.strategies.ukf:UnscentedKalmanFilter",
}
_REGISTERED: dict[str, type[Strategy] | str] = {}


@dataclass(frozen=True, kw_only=True)
class Strategy:
    """Base of every identification method (configuration only; no state)."""

    name: ClassVar[str] = ""

    def __post_init__(self) -> None:
        self._validate()

    def _validate(self) -> None:
        """Check the hyper-parameters; raise ValueError naming a bad one."""

    def identify(self, objective: Objective, *, rng: Any = None) -> IdentificationResult:
        """Identify the vehicles behind ``objective``'s measurements.

        Parameters
        ----------
        objective : Objective
            The problem; its counters are read, not reset.
        rng : None, int, SeedSequence or numpy.random.Generator
            Source of randomness (deterministic strategies ignore it).

        Returns
        -------
        IdentificationResult
        """
        if not isinstance(objective, Objective):
            raise ValueError(f"objective must be a vehid.Objective, got {type(objective).__name__}")
        gen = as_generator(rng)
        nfev0 = objective.nfev
        ntrace0 = len(objective.trace)
        t0 = time.perf_counter()
        res = self._identify(objective, gen)
        res.wall_time = time.perf_counter() - t0
        res.nfev = objective.nfev - nfev0
        res.x = np.asarray(res.x, dtype=np.float64).ravel()
        space = objective.space
        if not space.contains(res.x, rtol=1e-9):
            res.x = space.clip(res.x)
            res.message += " (estimate clipped to the bounds)"
        res.strategy = self.name
        res.names = space.names
        res.vehicles = space.to_vehicles(res.x)
        tr = objective.trace[ntrace0:]
        if tr.size:
            tr = tr.copy()
            tr[:, 0] -= nfev0
        res.trace = tr
        return res

    def _identify(self, objective: Objective, rng: np.random.Generator) -> IdentificationResult:
        raise NotImplementedError

    @classmethod
    def options(cls) -> dict[str, Any]:
        """Hyper-parameter names and their defaults."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
            else:
                out[f.name] = None
        return out


def register_strategy(name: str, target: type[Strategy] | str) -> None:
    """Register a strategy class (or "module:Class") under ``name``; a collision raises.

    Raises
    ------
    ValueError
        For an empty or non-string name, a name already taken, or a target that is neither a
        subclass of :class:`Strategy` nor a ``"module:Class"`` string.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {show(name)}")
    if isinstance(target, str):
        module, sep, cls = target.partition(":")
        if not (sep and module.strip() and cls.strip()):
            raise ValueError(
                f"target must be a Strategy subclass or a 'module:Class' string, got {show(target)}"
            )
    elif not (isinstance(target, type) and issubclass(target, Strategy)):
        raise ValueError(
            "target must be a subclass of vehid.Strategy or a 'module:Class' string, got "
            f"{show(target)} ({type(target).__name__})"
        )
    if name in _BUILTIN or name in _REGISTERED:
        raise ValueError(f"a strategy named {show(name)} is already registered")
    _REGISTERED[name] = target


def unregister_strategy(name: str) -> None:
    """Remove a strategy added with :func:`register_strategy` (built-ins cannot be removed)."""
    if name not in _REGISTERED:
        raise ValueError(f"no strategy named {show(name)} was registered with register_strategy")
    del _REGISTERED[name]


def _entry_points() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_strategies() -> list[str]:
    """Names of every strategy: built-in, registered and from entry points, sorted."""
    names = set(_BUILTIN) | set(_REGISTERED) | set(_entry_points())
    return sorted(names)


def _load(target: str) -> type[Strategy]:
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)


def strategy_class(name: str) -> type[Strategy]:
    """The class registered under ``name``; ValueError listing the names if unknown."""
    if name in _BUILTIN:
        return _load(_BUILTIN[name])
    if name in _REGISTERED:
        target = _REGISTERED[name]
        return _load(target) if isinstance(target, str) else target
    eps = _entry_points()
    if name in eps:
        return eps[name].load()
    raise ValueError(
        f"unknown strategy {show(name)}; available: {', '.join(available_strategies())}"
    )


def get_strategy(name: str, **options: Any) -> Strategy:
    """Instantiate strategy ``name`` with hyper-parameters ``options``.

    Raises
    ------
    ValueError
        For an unknown name (listing the available ones) or an unknown option (listing the
        allowed ones), or a bad option value.
    """
    cls = strategy_class(name)
    allowed = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for strategy {name!r}; allowed: {sorted(allowed)}"
        )
    return cls(**options)


def identify(
    objective: Objective, strategy: str | Strategy = "multistage_ga", rng: Any = 0, **options: Any
) -> IdentificationResult:
    """Convenience: ``get_strategy(strategy, **options).identify(objective, rng=rng)``."""
    if isinstance(strategy, Strategy):
        if options:
            raise ValueError("options cannot be combined with a Strategy instance")
        strat = strategy
    else:
        strat = get_strategy(strategy, **options)
    return strat.identify(objective, rng=rng)
