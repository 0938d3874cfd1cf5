r"""Identification on a rough road: the road known, ignored, profiled out or integrated out.

:class:`RoadObjective` is an :class:`~vehid.problem.objective.Objective` whose residual says
how the road is treated (:data:`TREATMENTS`):

``known``
    The profile is given (measured): the model crosses it. Plain residual.
``ignored``
    The smooth-road model on rough data: what a user who ignores the road gets.
``profiled``
    The road's basis coefficients c (:class:`~vehid.model.road_basis.RoadBasis`, prior
    N(0, S) from the road's class) are solved for each θ by the ridge regression of the record
    on G(θ) (variable projection). With whitened coefficients u = S^{-1/2} c and
    U = G S^{1/2}, :math:`\hat u = (U^TU + σ^2 I)^{-1}U^T r` for the smooth-model residual
    r = f(θ) - y, and the residual is the stacked vector

    .. math:: e(θ) = [\,r - U\hat u\,;\ σ\hat u\,],\qquad
              \|e\|^2/σ^2 = r^T Σ^{-1} r,\quad Σ = σ^2 I + G S G^T ,

    the record's misfit under the road's covariance (the MAP of θ and c jointly).
``marginal``
    The road integrated out: the Gaussian likelihood of the record with covariance Σ(θ).
    The residual adds one entry :math:`σ\sqrt{\log\det(I + U^TU/σ^2)}`, so that
    :math:`\|e\|^2/σ^2 = r^TΣ^{-1}r + \log\det Σ - n\log σ^2 = -2\log p(y\mid θ) + const`
    (the log-determinant is >= 0: the entry is real).

Every view of the Objective (``residual``, ``cost`` with ``cost_form="sse"``,
``log_likelihood`` at the treatment's σ) therefore works for every strategy: least squares
minimises ``‖e‖²``, samplers see the marginal likelihood. Each candidate of ``profiled`` and
``marginal`` costs 1 + J forward simulations (the smooth response and G's J columns, one
batch of the kernel); ``nfev`` counts candidates, :attr:`RoadObjective.nsim` simulations.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_number, show
from ..model.road_basis import RoadBasis
from ..model.road_settings import RoadSettings
from ..model.scenario import Scenario
from .objective import CostForm, Objective
from .parameters import ParameterSpace

__all__ = ["TREATMENTS", "RoadObjective"]

#: How an identification treats the road.
TREATMENTS: tuple[str, ...] = ("known", "ignored", "profiled", "marginal")

Array = NDArray[np.float64]


class RoadObjective(Objective):
    """An Objective on a record made on a rough road, with a road treatment.

    Parameters
    ----------
    scenario : Scenario
        The crossing (bridge, convoy models, motion, stations, grid). For ``known`` it must
        carry the road (``Scenario.road``) or ``road`` must be RoadSettings to apply; for the
        other treatments its own road, if any, is not used.
    measured : array_like, shape (Q, n_steps + 1)
        The record, m/s².
    space : ParameterSpace, optional
        Search bounds (default as :class:`Objective`).
    treatment : {"known", "ignored", "profiled", "marginal"}
        How the road is treated (module docstring).
    road : RoadSettings or RoadBasis, optional
        ``profiled`` / ``marginal``: the road's class as RoadSettings (its basis is
        :meth:`RoadBasis.from_settings`) or a basis; ``known``: RoadSettings to apply when the
        scenario has no road.
    sigma : float, optional
        Noise standard deviation of the record, m/s² (> 0; required by ``profiled`` and
        ``marginal``).
    cost_form : {"sse", "eq30"}
        ``profiled`` and ``marginal`` need ``"sse"`` (their residual is not per station).

    Attributes
    ----------
    treatment : str
    basis : RoadBasis or None
        The road basis of ``profiled`` / ``marginal``.
    sigma : float or None
    nsim : int
        Forward simulations so far, G's columns included.
    """

    def __init__(
        self,
        scenario: Scenario,
        measured: Any,
        space: ParameterSpace | None = None,
        *,
        treatment: str,
        road: RoadSettings | RoadBasis | None = None,
        sigma: float | None = None,
        cost_form: CostForm = "sse",
    ) -> None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a vehid.Scenario, got {show(scenario)}")
        if treatment not in TREATMENTS:
            raise ValueError(f"treatment must be one of {', '.join(TREATMENTS)}, got "
                             f"{show(treatment)}")
        self.treatment = treatment
        self.basis: RoadBasis | None = None
        self.sigma: float | None = None
        if treatment == "known":
            if isinstance(road, RoadSettings):
                scenario = road.apply(scenario)
            elif road is not None:
                raise ValueError(f"road must be RoadSettings for 'known', got {show(road)}")
            if scenario.road is None:
                raise ValueError("treatment 'known' needs the road: a scenario with road= or "
                                 "road=RoadSettings(...)")
        elif treatment == "ignored":
            scenario = scenario.replace(road=None, approach=0.0)
        else:
            if isinstance(road, RoadSettings):
                road = RoadBasis.from_settings(road, scenario.replace(road=None, approach=0.0))
            if not isinstance(road, RoadBasis):
                raise ValueError(
                    f"treatment {treatment!r} needs road=RoadSettings(...) or a RoadBasis (the "
                    f"road's class), got {show(road)}"
                )
            if sigma is None:
                raise ValueError(f"treatment {treatment!r} needs sigma, the record's noise "
                                 "standard deviation (m/s²)")
            self.sigma = check_number("sigma", sigma, positive=True)
            if cost_form != "sse":
                raise ValueError(
                    f"cost_form must be 'sse' for treatment {treatment!r} (its residual is not "
                    f"per station), got {show(cost_form)}"
                )
            self.basis = road
            scenario = road.scenario(scenario.replace(road=None, approach=0.0))
        self._road_arg = road
        super().__init__(scenario, measured, space, cost_form)

    def reset_counters(self) -> None:
        super().reset_counters()
        self.nsim = 0

    def with_space(self, space: ParameterSpace) -> RoadObjective:
        """A new objective on the same data and treatment with other bounds."""
        return RoadObjective(self.scenario, self.measured, space, treatment=self.treatment,
                             road=self._road_arg if self.treatment != "known" else None,
                             sigma=self.sigma, cost_form=self.cost_form)

    def predict_batch(self, thetas: Any) -> NDArray[np.float64]:
        out = super().predict_batch(thetas)
        self.nsim += out.shape[0]
        return out

    def columns_batch(self, thetas: Any) -> Array:
        """G(θ) of each candidate, shape (m, Q K, J), m/s² per m of road coefficient."""
        if self.basis is None:
            raise ValueError(f"treatment {self.treatment!r} has no road basis")
        arr = self._batch(thetas)
        phys = self.space.expand(self.space._physical(arr))
        t0 = time.perf_counter()
        g = self.basis.columns(self.scenario, phys)
        self.model_time += time.perf_counter() - t0
        self.nsim += arr.shape[0] * self.basis.n_coefficients
        return g.reshape(g.shape[0], -1, g.shape[-1])

    def _residual(self, arr: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.basis is None:
            return super()._residual(arr)
        pred = self.predict_batch(arr)
        res = (pred - self.measured[None]).reshape(pred.shape[0], -1)
        out = self._whiten(res, self.columns_batch(arr))
        self._record(self._cost_from_residual(out, "sse"))
        return out

    def _cost(self, arr: NDArray[np.float64], form: CostForm) -> NDArray[np.float64]:
        if self.basis is None:
            return super()._cost(arr, form)
        return self._cost_from_residual(self._residual(arr), form)

    def _whiten(self, res: Array, g: Array) -> Array:
        """Stacked residuals [r - U û; σ û; (σ √logdet)] per candidate (module docstring)."""
        assert self.sigma is not None and self.basis is not None
        s2 = self.sigma**2
        root = np.sqrt(self.basis.variances)
        m, n = res.shape
        J = root.size
        extra = 1 if self.treatment == "marginal" else 0
        out = np.empty((m, n + J + extra))
        for b in range(m):
            u_mat = g[b] * root  # U = G S^(1/2), (n, J)
            a = u_mat.T @ u_mat
            a[np.diag_indices_from(a)] += s2
            chol = np.linalg.cholesky(a)
            u = np.linalg.solve(chol.T, np.linalg.solve(chol, u_mat.T @ res[b]))
            out[b, :n] = res[b] - u_mat @ u
            out[b, n : n + J] = self.sigma * u
            if extra:
                logdet = 2.0 * np.sum(np.log(np.diag(chol))) - J * np.log(s2)
                out[b, -1] = self.sigma * np.sqrt(max(logdet, 0.0))
        return out

    def _cost_from_residual(self, res: NDArray[np.float64], form: str) -> NDArray[np.float64]:
        if self.basis is not None:
            return np.einsum("ij,ij->i", res, res)
        return super()._cost_from_residual(res, form)

    def road_estimate(self, theta: Any) -> Array:
        """The road's posterior mean coefficients at ``theta``, shape (J,), m.

        The measurement is y = f(θ) + G c + noise, so c = S^(1/2) u with u the ridge solution
        of f - y + U u = 0; the residual holds σ (-u) (its sign does not matter to a cost).
        """
        if self.basis is None:
            raise ValueError(f"treatment {self.treatment!r} has no road basis")
        e = self._residual(self._one(theta))[0]
        n = self.measured.size
        assert self.sigma is not None
        u = -e[n : n + self.basis.n_coefficients] / self.sigma
        return np.sqrt(self.basis.variances) * u

    def __repr__(self) -> str:
        return f"RoadObjective(treatment={self.treatment!r}, {super().__repr__()})"
