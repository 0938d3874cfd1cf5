"""scipy's differential evolution as a modern global-search baseline.

The population is evaluated in one batched model call per generation (``vectorized=True``);
the search runs in unit-scaled coordinates, each parameter mapped linearly onto [0, 1], so
parameters of very different magnitudes (kg, N·s/m, N/m) are mutated on equal terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import OptimizeResult, differential_evolution

from vehid._validation import check_int, check_number
from vehid.problem.objective import Objective
from vehid.problem.result import IdentificationResult
from vehid.problem.strategy import Strategy

__all__ = ["DifferentialEvolution"]

#: scipy's built-in mutation strategies.
STRATEGIES: tuple[str, ...] = (
    "best1bin", "best1exp", "rand1bin", "rand1exp", "rand2bin", "rand2exp",
    "randtobest1bin", "randtobest1exp", "currenttobest1bin", "currenttobest1exp",
    "best2bin", "best2exp",
)  # fmt: skip
#: Initial population designs scipy accepts by name.
INITS: tuple[str, ...] = ("latinhypercube", "sobol", "halton", "random")


def _check_mutation(value: Any) -> None:
    """``mutation``: a number in [0, 2) or a dithering pair (low, high), 0 <= low <= high < 2."""
    expected = "a number in [0, 2) or a pair (low, high) with 0 <= low <= high < 2"
    if isinstance(value, tuple):
        if len(value) != 2:
            raise ValueError(f"mutation must be {expected}, got {value!r}")
        try:
            lo, hi = (check_number("mutation", v) for v in value)
        except ValueError as exc:
            raise ValueError(f"mutation must be {expected}, got {value!r}") from exc
        if not 0.0 <= lo <= hi < 2.0:
            raise ValueError(f"mutation must be {expected}, got {value!r}")
        return
    try:
        m = check_number("mutation", value)
    except ValueError as exc:
        raise ValueError(f"mutation must be {expected}, got {value!r}") from exc
    if not 0.0 <= m < 2.0:
        raise ValueError(f"mutation must be {expected}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class DifferentialEvolution(Strategy):
    """``scipy.optimize.differential_evolution`` on the objective's cost.

    Parameters
    ----------
    de_strategy : str
        scipy's ``strategy`` (mutation and crossover scheme, e.g. ``"best1bin"``); renamed so
        that it cannot clash with the ``strategy`` argument of :func:`vehid.identify`.
    popsize : int
        Population size multiplier (>= 1); the population has ``popsize * 4 N`` members
        (scipy raises it to at least 5).
    maxiter : int
        Maximum number of generations (>= 1).
    tol, atol : float
        scipy's relative and absolute convergence tolerances on the spread of the
        population's costs (>= 0, not both 0).
    mutation : float or (float, float)
        Differential weight in [0, 2), or a dithering range.
    recombination : float
        Crossover probability in [0, 1].
    polish : bool
        Polish the best member with L-BFGS-B (finite differences) on the same objective; the
        polishing evaluations are counted by the Objective like all others.
    init : {"latinhypercube", "sobol", "halton", "random"}
        Initial population design in the unit box.
    max_nfev : int or None
        Optional budget of forward simulations as the Objective counts them (>= 1); checked
        after every generation, so a run may overshoot by less than one population. scipy's
        own ``maxfun`` is not used: with ``vectorized=True`` it counts calls, not candidates.

    Notes
    -----
    ``success`` is scipy's convergence flag (population spread below ``tol``); a stop by
    ``maxiter`` or by ``max_nfev`` is reported with ``success=False``: a spent budget is not a
    convergence claim. ``nit`` is the number of generations. ``extras`` holds ``population``
    (final population, physical units, shape (S, 4 N)), ``population_energies`` (shape (S,))
    and scipy's message.
    """

    name: ClassVar[str] = "differential_evolution"

    de_strategy: str = "best1bin"
    popsize: int = 15
    maxiter: int = 1000
    tol: float = 0.01
    atol: float = 0.0
    mutation: float | tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    polish: bool = False
    init: Literal["latinhypercube", "sobol", "halton", "random"] = "latinhypercube"
    max_nfev: int | None = None

    def _validate(self) -> None:
        if self.de_strategy not in STRATEGIES:
            raise ValueError(f"de_strategy must be one of {STRATEGIES}, got {self.de_strategy!r}")
        check_int("popsize", self.popsize, minimum=1)
        check_int("maxiter", self.maxiter, minimum=1)
        tol = check_number("tol", self.tol, nonnegative=True)
        atol = check_number("atol", self.atol, nonnegative=True)
        if tol == 0.0 and atol == 0.0:
            raise ValueError("tol and atol must not both be 0 (got tol=0, atol=0)")
        _check_mutation(self.mutation)
        rec = check_number("recombination", self.recombination)
        if not 0.0 <= rec <= 1.0:
            raise ValueError(f"recombination must be in [0, 1], got {rec!r}")
        if not isinstance(self.polish, bool):
            raise ValueError(f"polish must be True or False, got {self.polish!r}")
        if self.init not in INITS:
            raise ValueError(f"init must be one of {INITS}, got {self.init!r}")
        if self.max_nfev is not None:
            check_int("max_nfev", self.max_nfev, minimum=1)

    def _identify(self, objective: Objective, rng: np.random.Generator) -> IdentificationResult:
        space = objective.space
        p = space.n_params
        nfev0 = objective.nfev

        def population_cost(u: NDArray[np.float64]) -> NDArray[np.float64]:
            # scipy sends the population transposed: shape (p, S)
            units = np.clip(np.asarray(u, dtype=np.float64).T, 0.0, 1.0)
            return objective.cost_batch(space.from_unit(units))

        budget_hit = False

        def callback(intermediate_result: OptimizeResult) -> bool:
            nonlocal budget_hit
            if self.max_nfev is not None and objective.nfev - nfev0 >= self.max_nfev:
                budget_hit = True
            return budget_hit

        sol = differential_evolution(
            population_cost,
            bounds=[(0.0, 1.0)] * p,
            strategy=self.de_strategy,
            maxiter=self.maxiter,
            popsize=self.popsize,
            tol=self.tol,
            atol=self.atol,
            mutation=self.mutation,
            recombination=self.recombination,
            rng=rng,
            callback=callback,
            polish=self.polish,
            init=self.init,
            updating="deferred",
            vectorized=True,
        )
        success = bool(sol.success) and not budget_hit
        message = str(sol.message)
        if budget_hit:
            message = (
                f"evaluation budget max_nfev={self.max_nfev} spent after {sol.nit} "
                "generations (best member so far; no convergence claim)"
            )
        x = space.from_unit(np.clip(sol.x, 0.0, 1.0))
        extras: dict[str, Any] = {
            "population": space.from_unit(np.clip(sol.population, 0.0, 1.0)),
            "population_energies": np.asarray(sol.population_energies, dtype=np.float64),
            "scipy_message": str(sol.message),
        }
        return IdentificationResult(
            x=x,
            fun=float(sol.fun),
            success=success,
            message=message,
            nit=int(sol.nit),
            extras=extras,
        )
