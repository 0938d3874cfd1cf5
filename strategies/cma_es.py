"""CMA-ES (pycma) with BIPOP or IPOP restarts, one batched model call per population.

The search runs in unit-scaled coordinates (each parameter mapped linearly onto [0, 1],
``ParameterSpace.to_unit`` / ``from_unit``), so ``sigma0`` is a fraction of every search
domain's width and parameters of very different magnitudes (kg, N·s/m, N/m) are sampled on
equal terms. pycma's ``BoundTransform`` keeps every candidate inside the box.

The restart loop is vehid's, not ``cma.fmin2``'s, for three reasons: each population is
evaluated as ONE ``Objective.cost_batch`` call (the batched kernel is ~2x cheaper per
evaluation than single calls); the evaluation budget ``max_nfev`` is shared by all restarts
and never exceeded; and every random number comes from the ``rng`` handed to
:meth:`~vehid.Strategy.identify` (pycma draws its samples through its ``randn`` option, which is
set to that generator, and its ``seed`` option is NaN so it never touches NumPy's global
state; ``fmin2`` draws its BIPOP choices from the global state). The BIPOP schedule is the one
of ``cma.fmin2(..., bipop=True)`` (Hansen 2009, "Benchmarking a BI-population CMA-ES on the
BBOB-2009 function testbed"):

- run 0 has the default population ``popsize0`` (``4 + floor(3 ln p)``) and ``sigma0``;
- a *large* run has population ``popsize0 * incpopsize**k`` (k the number of large runs so
  far, counting this one) and ``sigma0``;
- a *small* run has population ``floor(popsize0 * m**(U**2))`` with ``m`` the last large
  run's multiplier, step size ``sigma0 * 0.01**U'`` (U, U' uniform on [0, 1) from ``rng``)
  and at most half the evaluations of all large runs so far;
- after run 0, a small run is made whenever the small runs (run 0 included) have used fewer
  evaluations than the large runs, otherwise a large one.

IPOP (``restarts="ipop"``) makes only large runs; ``"none"`` makes one run. Every run starts
from a point drawn uniformly in the unit box from ``rng``.

cma is optional: it is imported when a search runs, and a missing package raises an
ImportError naming the ``cma`` extra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from vehid._optional import require
from vehid._validation import check_int, check_number
from vehid.problem.objective import Objective
from vehid.problem.result import IdentificationResult
from vehid.problem.strategy import Strategy

__all__ = ["CONVERGED", "RESTART_SCHEMES", "CmaES", "default_popsize"]

#: Accepted values of ``restarts``.
RESTART_SCHEMES: tuple[str, ...] = ("bipop", "ipop", "none")

#: pycma termination reasons that are a convergence claim (the others, e.g. ``maxiter``,
#: ``tolstagnation``, ``tolflatfitness``, ``noeffectaxis``, ``tolconditioncov``, ask for a
#: restart but claim nothing).
CONVERGED: frozenset[str] = frozenset({"tolx", "tolfun", "tolfunhist", "tolfunrel", "ftarget"})

#: Largest population accepted (pycma holds the population and its (p, popsize) samples).
MAX_POPSIZE = 1_000_000


def default_popsize(n_params: int) -> int:
    """pycma's default population ``4 + floor(3 ln n)`` in ``n_params`` dimensions.

    Parameters
    ----------
    n_params : int
        Number of parameters searched (>= 1).

    Returns
    -------
    int
        The population size (8 for the 4 parameters of one vehicle).
    """
    n = check_int("n_params", n_params, minimum=1)
    return 4 + int(3 * math.log(n))


@dataclass(frozen=True, kw_only=True)
class CmaES(Strategy):
    """pycma's ``CMAEvolutionStrategy`` with restarts, on the objective's cost.

    Parameters
    ----------
    max_nfev : int
        Budget of forward simulations shared by all runs (>= 1). A population that would not
        fit in what is left is not sampled, so ``nfev <= max_nfev`` always; when not even the
        first population fits, a ValueError says so before anything is evaluated.
    sigma0 : float
        Initial step size as a fraction of the unit box, in (0, 1] (0.3: three tenths of
        every domain's width).
    popsize : int or None
        Population of the first run, >= 2 (None: pycma's ``4 + floor(3 ln p)``, 8 for one
        vehicle); restarts scale it.
    restarts : {"bipop", "ipop", "none"}
        Restart scheme (see the module docstring).
    max_restarts : int
        Most restarts after the first run (>= 0); ignored with ``restarts="none"``.
    incpopsize : float
        Population factor from one large run to the next, > 1.
    tolx : float
        pycma's ``tolx``: stop a run when every step in x is below it, in unit-box
        coordinates (>= 0).
    tolfun : float
        pycma's ``tolfun``: stop a run when the spread of the recent costs is below it, in the
        units of the objective's cost (>= 0).

    Notes
    -----
    ``success`` is True when the run that found the returned point stopped on a convergence
    criterion of pycma (:data:`CONVERGED`); a run cut short by the budget or stopped on
    stagnation is no convergence claim. ``nit`` is the number of generations over all runs.
    ``history`` has one dict per run: ``run``, ``regime`` (``"first"``, ``"large"``,
    ``"small"``), ``popsize``, ``sigma0`` (unit box), ``x0`` (unit box, shape (p,)),
    ``nfev``, ``nit``, ``fun`` (best cost of the run), ``x`` (its best point, physical units,
    shape (p,)) and ``stop`` (pycma's termination reasons, or ``{"budget": ...}``).
    ``extras`` holds ``restarts`` (the scheme), ``n_runs`` and ``cma_version``.
    """

    name: ClassVar[str] = "cma_es"

    max_nfev: int = 3000
    sigma0: float = 0.3
    popsize: int | None = None
    restarts: Literal["bipop", "ipop", "none"] = "bipop"
    max_restarts: int = 9
    incpopsize: float = 2.0
    tolx: float = 1e-11
    tolfun: float = 1e-11

    def _validate(self) -> None:
        check_int("max_nfev", self.max_nfev, minimum=1)
        sigma0 = check_number("sigma0", self.sigma0, positive=True)
        if sigma0 > 1.0:
            raise ValueError(
                f"sigma0 must be in (0, 1] (a fraction of the unit search box), got {sigma0!r}"
            )
        if self.popsize is not None:
            pop = check_int("popsize", self.popsize, minimum=2)
            if pop > MAX_POPSIZE:
                raise ValueError(f"popsize must be <= {MAX_POPSIZE}, got {pop}")
        if self.restarts not in RESTART_SCHEMES:
            raise ValueError(f"restarts must be one of {RESTART_SCHEMES}, got {self.restarts!r}")
        check_int("max_restarts", self.max_restarts, minimum=0)
        inc = check_number("incpopsize", self.incpopsize)
        if not 1.0 < inc <= 100.0:
            raise ValueError(f"incpopsize must be in (1, 100], got {inc!r}")
        check_number("tolx", self.tolx, nonnegative=True)
        check_number("tolfun", self.tolfun, nonnegative=True)

    # ------------------------------------------------------------------ the work
    def _schedule(
        self, run: int, popsize0: int, state: dict[str, Any], rng: np.random.Generator
    ) -> tuple[str, int, float, float]:
        """(regime, population, sigma0, maxiter) of run ``run`` (BIPOP / IPOP bookkeeping)."""
        if run == 0:
            return "first", popsize0, self.sigma0, math.inf
        if self.restarts == "bipop" and state["small_evals"] < max(1, state["large_evals"]):
            multiplier = self.incpopsize ** state["n_large"]
            u_pop, u_sigma = rng.random(2)
            pop = max(2, int(popsize0 * multiplier ** (u_pop**2)))
            maxiter = max(1.0, 0.5 * state["large_evals"] / pop)
            return "small", pop, self.sigma0 * 0.01**u_sigma, maxiter
        state["n_large"] += 1
        pop = round(popsize0 * self.incpopsize ** state["n_large"])
        return "large", min(pop, MAX_POPSIZE), self.sigma0, math.inf

    def _identify(self, objective: Objective, rng: np.random.Generator) -> IdentificationResult:
        cma = require("cma", "cma")
        space = objective.space
        p = space.n_params
        popsize0 = default_popsize(p) if self.popsize is None else self.popsize
        if popsize0 > self.max_nfev:
            raise ValueError(
                f"max_nfev must be >= the first population ({popsize0} for {p} parameters), "
                f"got {self.max_nfev}"
            )

        def randn(*shape: int) -> NDArray[np.float64]:
            return rng.standard_normal(shape)

        used = 0
        n_runs = 1 if self.restarts == "none" else 1 + self.max_restarts
        state: dict[str, Any] = {"small_evals": 0, "large_evals": 0, "n_large": 0}
        history: list[dict[str, Any]] = []
        best_f, best_u, best_run, nit = math.inf, np.full(p, 0.5), -1, 0
        budget_hit = False
        for run in range(n_runs):
            regime, pop, sigma, maxiter = self._schedule(run, popsize0, state, rng)
            if pop > self.max_nfev - used:
                budget_hit = True
                break
            x0 = rng.random(p)
            opts: dict[str, Any] = {
                "bounds": [0.0, 1.0], "popsize": pop, "seed": np.nan, "randn": randn,
                "tolx": self.tolx, "tolfun": self.tolfun, "maxfevals": self.max_nfev - used,
                "verbose": -9, "verb_log": 0, "verb_disp": 0,
            }  # fmt: skip
            if math.isfinite(maxiter):
                opts["maxiter"] = maxiter
            es = cma.CMAEvolutionStrategy(x0, sigma, opts)
            run_f, run_u, run_nfev, run_nit = math.inf, x0.copy(), 0, 0
            stop: dict[str, Any] = {}
            while True:
                stop = dict(es.stop())
                if stop:
                    break
                if es.popsize > self.max_nfev - used:
                    stop = {"budget": f"max_nfev={self.max_nfev} left {self.max_nfev - used}"}
                    budget_hit = True
                    break
                candidates = es.ask()
                units = np.clip(np.asarray(candidates, dtype=np.float64), 0.0, 1.0)
                costs = objective.cost_batch(space.from_unit(units))
                es.tell(candidates, [float(c) for c in costs])
                used += len(candidates)
                run_nfev += len(candidates)
                run_nit += 1
                i = int(np.argmin(costs))
                if costs[i] < run_f:
                    run_f, run_u = float(costs[i]), units[i].copy()
            nit += run_nit
            state["large_evals" if regime == "large" else "small_evals"] += run_nfev
            if run_f < best_f:
                best_f, best_u, best_run = run_f, run_u, run
            history.append({
                "run": run, "regime": regime, "popsize": int(es.popsize), "sigma0": float(sigma),
                "x0": x0, "nfev": run_nfev, "nit": run_nit, "fun": run_f,
                "x": space.from_unit(run_u), "stop": stop,
            })  # fmt: skip
            if budget_hit:
                break
        success = best_run >= 0 and bool(CONVERGED & set(history[best_run]["stop"]))
        scheme = {"bipop": "BIPOP", "ipop": "IPOP", "none": "no"}[self.restarts]
        message = f"CMA-ES, {len(history)} run(s) ({scheme} restarts), {used} evaluations; "
        if success:
            reasons = ", ".join(sorted(CONVERGED & set(history[best_run]["stop"])))
            message += f"best point from run {best_run}, which converged ({reasons})"
        elif budget_hit:
            message += (
                f"evaluation budget max_nfev={self.max_nfev} spent (best point found; no "
                "convergence claim)"
            )
        else:
            message += "restarts exhausted without a converged best run (no convergence claim)"
        return IdentificationResult(
            x=space.from_unit(best_u),
            fun=best_f,
            success=success,
            message=message,
            nit=nit,
            history=history,
            extras={"restarts": self.restarts, "n_runs": len(history),
                    "cma_version": str(getattr(cma, "__version__", "unknown"))},
        )  # fmt: skip
