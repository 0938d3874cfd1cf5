"""NLopt's global searches, one table of algorithms behind one strategy base.

Every algorithm runs in unit-scaled coordinates (each parameter mapped linearly onto [0, 1]),
calls the objective one point at a time, and is budgeted by forward simulations
(``max_nfev``) with an optional stop value of the cost. NLopt's stochastic algorithms draw
from one global generator: it is seeded with ``nlopt.srand`` from an integer drawn from the
``rng`` handed to :meth:`~vehid.Strategy.identify`, so the same seed gives the same answer.
DIRECT-L and MLSL on a Sobol sample are deterministic (see ``ALGORITHMS``).

Stopping and ``success``: reaching ``stopval`` or NLopt's own x/f tolerances is reported as
``success=True``; spending the evaluation budget (``MAXEVAL_REACHED``) is reported as
``success=False`` with the best point found: a spent budget is not a convergence claim.
A round-off breakdown or another NLopt failure gives ``success=False``, the best point
evaluated so far and NLopt's reason in the message.

nlopt is optional: it is imported when a search runs, and a missing package raises an
ImportError naming the ``nlopt`` extra.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vehid._optional import require
from vehid._validation import check_int, check_number
from vehid.problem.objective import Objective
from vehid.problem.result import IdentificationResult
from vehid.problem.strategy import Strategy

__all__ = [
    "ALGORITHMS",
    "MAX_POPULATION",
    "NloptCRS2LM",
    "NloptDirectL",
    "NloptESCH",
    "NloptISRES",
    "NloptMLSL",
    "NloptSearch",
    "min_population",
]


class AlgorithmInfo(NamedTuple):
    """One row of the algorithm table."""

    constant: str  #: name of the nlopt algorithm constant
    stochastic: bool  #: the outcome depends on nlopt's global generator
    population: bool  #: accepts ``set_population``
    local: bool  #: needs a local optimizer (MLSL)
    description: str


#: Registry name -> NLopt algorithm.
ALGORITHMS: dict[str, AlgorithmInfo] = {
    "nlopt_direct_l": AlgorithmInfo(
        "GN_DIRECT_L", False, False, False,
        "DIRECT-L: locally biased dividing rectangles; deterministic (rng ignored)",
    ),
    "nlopt_crs2_lm": AlgorithmInfo(
        "GN_CRS2_LM", True, True, False,
        "controlled random search with local mutation (CRS2-LM)",
    ),
    "nlopt_isres": AlgorithmInfo(
        "GN_ISRES", True, True, False,
        "improved stochastic ranking evolution strategy (ISRES)",
    ),
    "nlopt_esch": AlgorithmInfo(
        "GN_ESCH", True, True, False,
        "ESCH evolutionary algorithm",
    ),
    "nlopt_mlsl": AlgorithmInfo(
        "G_MLSL_LDS", False, False, True,
        "multi-level single linkage on a Sobol low-discrepancy sample, local searches by "
        "BOBYQA; the sample and BOBYQA are deterministic, only the start point comes from rng",
    ),
}  # fmt: skip

#: nlopt result codes -> (success, text).
_RESULTS: dict[str, tuple[bool, str]] = {
    "SUCCESS": (True, "NLopt reported success"),
    "STOPVAL_REACHED": (True, "cost reached stopval"),
    "FTOL_REACHED": (True, "relative/absolute change of the cost below ftol"),
    "XTOL_REACHED": (True, "relative/absolute change of x below xtol"),
    "MAXEVAL_REACHED": (False, "evaluation budget max_nfev spent (best point found; no "
                               "convergence claim)"),
    "MAXTIME_REACHED": (False, "time limit reached"),
}  # fmt: skip

_LOCAL_OPTIMIZER = "LN_BOBYQA"

#: Largest population accepted (NLopt allocates (n + 1)(population + 1) doubles or more).
MAX_POPULATION = 1_000_000

#: Fewest identified parameters of any problem: the floor of the static population check (the
#: number of parameters is known only at run time, where the population is checked again on
#: the objective's own size).
_MIN_PARAMS = 1


def min_population(name: str, n_params: int) -> int:
    """The smallest population NLopt accepts for algorithm ``name`` in ``n_params`` dimensions.

    CRS2-LM builds a simplex of ``n + 1`` points from its population and returns
    ``NLOPT_INVALID_ARGS`` for a smaller one (NLopt ``src/algs/crs/crs.c``: "population must be
    big enough for a simplex"); ISRES and ESCH run with any population >= 1 (checked against
    NLopt 2.7-2.11 for n = 1..12).

    Parameters
    ----------
    name : str
        A key of :data:`ALGORITHMS` whose algorithm takes a population.
    n_params : int
        Number of parameters searched (4 per vehicle).

    Returns
    -------
    int
        The minimum population.
    """
    return n_params + 1 if ALGORITHMS[name].constant == "GN_CRS2_LM" else 1


@dataclass(frozen=True, kw_only=True)
class NloptSearch(Strategy):
    """Base of the NLopt strategies; subclasses set only ``name`` (a key of ``ALGORITHMS``).

    Parameters
    ----------
    max_nfev : int
        Budget of forward simulations (NLopt's ``maxeval``; NLopt evaluates one point per
        call, so its count and the Objective's agree), >= 1.
    stopval : float or None
        Stop as soon as the cost (objective's ``cost_form``) is <= ``stopval``.
    xtol_rel, ftol_rel : float
        NLopt's relative tolerances on x (in unit-scaled coordinates) and on the cost; 0
        disables (default: stop on budget or stopval only).
    population : int or None
        Population size for CRS2-LM, ISRES and ESCH (None: NLopt's default, 10 (n + 1) for
        CRS2-LM, 20 (n + 1) for ISRES and ESCH, n parameters). ISRES and ESCH take any
        population >= 1; CRS2-LM needs >= n + 1 (a simplex), so >= 2 is checked when the
        strategy is made (the smallest problem, one parameter) and >= n + 1, with n the
        objective's identified parameters, before a search runs (see
        :func:`min_population`). Not accepted by DIRECT-L or MLSL.
    local_xtol_rel : float
        MLSL only: relative x tolerance of each BOBYQA local search, in (0, 1).
    local_max_nfev : int or None
        MLSL only: evaluation cap of each local search (>= 1; None: no cap beyond the total
        budget).

    Notes
    -----
    ``nit`` is NLopt's own evaluation count (``get_numevals``). ``extras`` holds
    ``algorithm`` (NLopt's name), ``nlopt_result`` (the result code name or the exception)
    and ``seed`` (the integer drawn from ``rng`` and given to ``nlopt.srand`` before every run).
    The start point handed to ``optimize`` is drawn uniformly in the box from ``rng``:
    DIRECT-L ignores it, MLSL evaluates it as one sample point, the others put it in their
    initial population. DIRECT-L and MLSL (Sobol sample, BOBYQA) are deterministic apart from
    that start point. NLopt may exceed ``maxeval`` by a few evaluations (CRS2-LM); ``nfev`` is
    always the Objective's count.
    """

    name: ClassVar[str] = ""

    max_nfev: int = 2000
    stopval: float | None = None
    xtol_rel: float = 0.0
    ftol_rel: float = 0.0
    population: int | None = None
    local_xtol_rel: float = 1e-8
    local_max_nfev: int | None = None

    @property
    def info(self) -> AlgorithmInfo:
        """The table row of this algorithm."""
        return ALGORITHMS[self.name]

    def _validate(self) -> None:
        if self.name not in ALGORITHMS:
            raise ValueError(
                f"NloptSearch subclass name must be one of {sorted(ALGORITHMS)}, got {self.name!r}"
            )
        check_int("max_nfev", self.max_nfev, minimum=1)
        if self.stopval is not None:
            check_number("stopval", self.stopval)
        for field in ("xtol_rel", "ftol_rel"):
            value = check_number(field, getattr(self, field), nonnegative=True)
            if value >= 1.0:
                raise ValueError(f"{field} must be in [0, 1) (0 disables), got {value!r}")
        self._validate_algorithm_options()

    def _validate_algorithm_options(self) -> None:
        info = self.info
        if self.population is not None:
            if not info.population:
                raise ValueError(
                    f"population does not apply to {self.name} (got {self.population!r}); "
                    "leave it None"
                )
            pop = check_int("population", self.population, minimum=1)
            least = min_population(self.name, _MIN_PARAMS)
            if pop < least:
                raise ValueError(
                    f"population must be >= {least} for {self.name} (CRS2-LM needs n_params + 1 "
                    f"points for a simplex, and a problem has at least {_MIN_PARAMS} parameter), "
                    f"got {pop}"
                )
            if pop > MAX_POPULATION:
                raise ValueError(
                    f"population must be <= {MAX_POPULATION} (NLopt holds the whole population "
                    f"in memory), got {pop}"
                )
        tol = check_number("local_xtol_rel", self.local_xtol_rel, positive=True)
        if tol >= 1.0:
            raise ValueError(f"local_xtol_rel must be in (0, 1), got {tol!r}")
        if self.local_max_nfev is not None:
            if not info.local:
                raise ValueError(
                    f"local_max_nfev applies to nlopt_mlsl only, not {self.name} "
                    f"(got {self.local_max_nfev!r}); leave it None"
                )
            check_int("local_max_nfev", self.local_max_nfev, minimum=1)

    # ------------------------------------------------------------------ the work
    def _build(self, nlopt: Any, p: int) -> Any:
        """The configured ``nlopt.opt`` on the unit box."""
        opt = nlopt.opt(getattr(nlopt, self.info.constant), p)
        opt.set_lower_bounds(np.zeros(p))
        opt.set_upper_bounds(np.ones(p))
        opt.set_maxeval(self.max_nfev)
        if self.stopval is not None:
            opt.set_stopval(float(self.stopval))
        if self.xtol_rel > 0.0:
            opt.set_xtol_rel(self.xtol_rel)
        if self.ftol_rel > 0.0:
            opt.set_ftol_rel(self.ftol_rel)
        if self.population is not None:
            opt.set_population(self.population)
        if self.info.local:
            local = nlopt.opt(getattr(nlopt, _LOCAL_OPTIMIZER), p)
            local.set_lower_bounds(np.zeros(p))
            local.set_upper_bounds(np.ones(p))
            local.set_xtol_rel(self.local_xtol_rel)
            if self.local_max_nfev is not None:
                local.set_maxeval(self.local_max_nfev)
            if self.stopval is not None:
                local.set_stopval(float(self.stopval))
            opt.set_local_optimizer(local)
        return opt

    def _identify(self, objective: Objective, rng: np.random.Generator) -> IdentificationResult:
        nlopt = require("nlopt", "nlopt")
        space = objective.space
        p = space.n_params
        # seed even the deterministic algorithms: nlopt's generator is global state
        seed = int(rng.integers(0, 2**31 - 1))
        nlopt.srand(seed)
        u0 = rng.random(p)
        best: dict[str, Any] = {"f": np.inf, "u": u0.copy()}

        def fun(u: NDArray[np.float64], grad: NDArray[np.float64]) -> float:
            uu = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
            f = objective.cost(space.from_unit(uu))
            if f < best["f"]:
                best["f"], best["u"] = f, uu.copy()
            return f

        if self.population is not None and self.population < min_population(self.name, p):
            raise ValueError(
                f"population must be >= {min_population(self.name, p)} (n_params + 1, a "
                f"simplex) for {self.name} on {p} identified parameters ({space.n_vehicles} "
                f"vehicle(s)), got {self.population!r}"
            )
        opt = self._build(nlopt, p)
        opt.set_min_objective(fun)
        invalid = getattr(nlopt, "invalid_argument", ())
        try:
            opt.optimize(u0)
            code = _result_name(nlopt, opt.last_optimize_result())
            success, text = _RESULTS.get(code, (False, f"NLopt result {code}"))
        except invalid as exc:  # our checks should make this unreachable; one line if not
            raise ValueError(
                f"NLopt rejected the settings of {self.name} ({self.info.constant}, "
                f"{p} parameters): {exc or 'invalid argument'}"
            ) from exc
        except nlopt.RoundoffLimited as exc:
            code, success = "ROUNDOFF_LIMITED", False
            text = f"NLopt stopped on round-off limits ({exc}); best point evaluated so far"
        except (RuntimeError, ValueError, MemoryError) as exc:
            if not np.isfinite(best["f"]):
                raise
            code, success = type(exc).__name__, False
            text = f"NLopt failed ({type(exc).__name__}: {exc}); best point evaluated so far"
        if code == "MAXEVAL_REACHED":
            text = text.replace("max_nfev", f"max_nfev={self.max_nfev}")
        return IdentificationResult(
            x=space.from_unit(best["u"]),
            fun=float(best["f"]),
            success=success,
            message=f"{self.info.constant}: {text}",
            nit=int(opt.get_numevals()),
            extras={"algorithm": opt.get_algorithm_name(), "nlopt_result": code, "seed": seed},
        )


def _result_name(nlopt: Any, code: int) -> str:
    """Name of an nlopt result code (e.g. ``"MAXEVAL_REACHED"``)."""
    for key in (*_RESULTS, "FAILURE", "INVALID_ARGS", "OUT_OF_MEMORY", "ROUNDOFF_LIMITED",
                "FORCED_STOP"):  # fmt: skip
        if getattr(nlopt, key, None) == code:
            return key
    return str(code)


@dataclass(frozen=True, kw_only=True)
class NloptDirectL(NloptSearch):
    """NLopt DIRECT-L (``GN_DIRECT_L``): deterministic; ``rng`` is not used."""

    name: ClassVar[str] = "nlopt_direct_l"


@dataclass(frozen=True, kw_only=True)
class NloptCRS2LM(NloptSearch):
    """NLopt controlled random search with local mutation (``GN_CRS2_LM``)."""

    name: ClassVar[str] = "nlopt_crs2_lm"


@dataclass(frozen=True, kw_only=True)
class NloptISRES(NloptSearch):
    """NLopt improved stochastic ranking evolution strategy (``GN_ISRES``)."""

    name: ClassVar[str] = "nlopt_isres"


@dataclass(frozen=True, kw_only=True)
class NloptESCH(NloptSearch):
    """NLopt ESCH evolutionary algorithm (``GN_ESCH``)."""

    name: ClassVar[str] = "nlopt_esch"


@dataclass(frozen=True, kw_only=True)
class NloptMLSL(NloptSearch):
    """NLopt multi-level single linkage (``G_MLSL_LDS``) with BOBYQA local searches.

    The Sobol sample and BOBYQA are deterministic; the seed enters only through the start
    point, evaluated as one more sample point.
    """

    name: ClassVar[str] = "nlopt_mlsl"
