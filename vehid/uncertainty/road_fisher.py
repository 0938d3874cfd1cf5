r"""The Cramér–Rao bound of vehicle parameters with an unknown Gaussian road as a nuisance.

With the road's basis coefficients c ~ N(0, S) (:class:`~vehid.model.road_basis.RoadBasis`)
the record is Gaussian, y ~ N(f(θ), Σ(θ)) with Σ = σ²I + G S Gᵀ
(:mod:`vehid.problem.road_objective`, treatment ``marginal``). Its Fisher information in the
log-parameters ψ = ln θ is the Gaussian one with a θ-dependent covariance,

.. math::

    F_{ij} = μ_i^T Σ^{-1} μ_j + \tfrac12\,\mathrm{tr}\big(Σ^{-1}Σ_iΣ^{-1}Σ_j\big),\qquad
    μ_i = \frac{∂f}{∂ψ_i},\quad Σ_i = G_iSG^T + GSG_i^T,\quad G_i = \frac{∂G}{∂ψ_i},

the derivatives by central differences of step h in ψ (2p + 1 smooth simulations and
2p + 1 batches of J basis responses). The second term is the information the road's
θ-dependent covariance carries; without it (``mean_only=True``) F is the information of the
mean through the road's noise, :math:`μ^TΣ^{-1}μ`.

The model may be a :class:`~vehid.RecordModel`: f and G are then its record's (the fine
simulation and basis responses through its linear measurement chain).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_number
from ..model.record_model import RecordModel
from ..model.road_basis import RoadBasis
from ..model.scenario import Scenario
from ..model.solver import simulate_batch
from ..problem.parameters import ConvoyLayout
from .fisher import CRLBResult, crlb_from_fisher

__all__ = ["road_crlb", "road_fisher_information"]

Array = NDArray[np.float64]


def _point(
    scenario: Scenario, theta: Any, layout: ConvoyLayout | None
) -> tuple[Array, NDArray[np.bool_]]:
    """The full parameter vector of the bound (known values from ``layout``) and the free
    mask."""
    th = np.asarray(scenario.theta() if theta is None else theta, dtype=np.float64).ravel()
    if th.size != scenario.n_params or not np.all(np.isfinite(th)):
        raise ValueError(f"theta must hold {scenario.n_params} finite values, got {th.size}")
    free = np.ones(th.size, dtype=bool) if layout is None else np.asarray(layout.free)
    if layout is not None:  # the known values are the layout's
        th = np.where(free, th, layout.fixed)
    if np.any(th[free] <= 0.0):
        raise ValueError("theta's free parameters must be > 0 (the bound is in log-parameters)")
    return th, free


def _prepared(model: Scenario | RecordModel, basis: RoadBasis) -> Scenario | RecordModel:
    """``model`` on the basis' flat road (a record model's simulation too)."""
    if isinstance(model, RecordModel):
        sim = model.simulation
        return model.with_settings(scenario=basis.scenario(sim.replace(road=None,
                                                                        approach=0.0)))
    if isinstance(model, Scenario):
        return basis.scenario(model)
    raise ValueError(f"scenario must be a vehid.Scenario or a vehid.RecordModel, got "
                     f"{type(model).__name__}")


def _derivatives(
    model: Scenario | RecordModel, basis: RoadBasis, theta: Array, free: NDArray[np.bool_],
    step: float,
) -> tuple[Array, Array, Array, Array]:
    """(f, G, μ_i, G_i) at θ: f (n,), G (n, J), μ (p, n), G_i (p, n, J)."""
    sc = _prepared(model, basis)
    idx = np.flatnonzero(free)
    points = [theta]
    for i in idx:
        for sgn in (1.0, -1.0):
            t = theta.copy()
            t[i] *= np.exp(sgn * step)
            points.append(t)
    th = np.array(points)
    f = (simulate_batch(sc, th) if isinstance(sc, Scenario) else sc.predict_batch(th))
    f = f.reshape(th.shape[0], -1)
    g = basis.record_columns(sc, th)
    g = g.reshape(g.shape[0], -1, g.shape[-1])
    mu = (f[1::2] - f[2::2]) / (2.0 * step)
    gi = (g[1::2] - g[2::2]) / (2.0 * step)
    return f[0], g[0], mu, gi


def road_fisher_information(
    scenario: Scenario | RecordModel,
    basis: RoadBasis,
    sigma: float,
    theta: Any = None,
    *,
    layout: ConvoyLayout | None = None,
    step: float = 1e-4,
    mean_only: bool = False,
) -> Array:
    """Fisher information of the free log-parameters with the road integrated out.

    Parameters
    ----------
    scenario : Scenario or RecordModel
        The crossing, or a record model of it (its own road is not used).
    basis : RoadBasis
        The unknown road's basis and prior variances.
    sigma : float
        Noise standard deviation, m/s² (> 0).
    theta : array_like, shape (P,), optional
        Full parameter vector (default the scenario's vehicles).
    layout : ConvoyLayout, optional
        Which parameters are free, and the values of the known ones (default all free).
    step : float
        Central-difference step in log-parameters (0 < step <= 0.1).
    mean_only : bool
        Leave out the covariance's dependence on θ (module docstring).

    Returns
    -------
    ndarray, shape (p, p)
        F in the free log-parameters, theta order.
    """
    if not isinstance(scenario, (Scenario, RecordModel)):
        raise ValueError(f"scenario must be a vehid.Scenario or a vehid.RecordModel, got "
                         f"{type(scenario).__name__}")
    if not isinstance(basis, RoadBasis):
        raise ValueError(f"basis must be a RoadBasis, got {type(basis).__name__}")
    s2 = check_number("sigma", sigma, positive=True) ** 2
    h = check_number("step", step, positive=True)
    if h > 0.1:
        raise ValueError(f"step must be <= 0.1, got {h:g}")
    th, free = _point(_simulation(scenario), theta, layout)
    _, g, mu, gi = _derivatives(scenario, basis, th, free, h)
    svar = basis.variances
    cov = s2 * np.eye(g.shape[0]) + (g * svar) @ g.T
    chol = np.linalg.cholesky(cov)
    # Σ^{-1} μ_i and Σ^{-1} Σ_i, through the Cholesky factor
    w_mu = np.linalg.solve(chol.T, np.linalg.solve(chol, mu.T))  # (n, p)
    fisher = mu @ w_mu
    if not mean_only:
        p = mu.shape[0]
        ws = []
        for i in range(p):
            a = (gi[i] * svar) @ g.T
            ws.append(np.linalg.solve(chol.T, np.linalg.solve(chol, a + a.T)))
        trace = np.array([[np.einsum("ab,ba->", ws[i], ws[j]) for j in range(p)]
                          for i in range(p)])
        fisher = fisher + 0.5 * trace
    return 0.5 * (fisher + fisher.T)


def road_crlb(
    scenario: Scenario | RecordModel,
    basis: RoadBasis,
    sigma: float,
    theta: Any = None,
    *,
    layout: ConvoyLayout | None = None,
    names: Any = None,
    **kwargs: Any,
) -> CRLBResult:
    """The Cramér–Rao bound of the free parameters with the road as a nuisance.

    Parameters as :func:`road_fisher_information`; ``names`` of the free parameters (default
    the convoy's). Returns a :class:`~vehid.CRLBResult` (``sigma`` the record's noise).
    """
    fisher = road_fisher_information(scenario, basis, sigma, theta, layout=layout, **kwargs)
    sim = _simulation(scenario)
    th, free = _point(sim, theta, layout)
    if names is None:
        all_names = ConvoyLayout.all_names_of(sim.models)
        names = [n for n, f in zip(all_names, free, strict=True) if f]
    q, k = (scenario.shape if isinstance(scenario, RecordModel)
            else (sim.n_stations, sim.n_steps + 1))
    return crlb_from_fisher(fisher, th[free], float(sigma), names=names,
                            stations=sim.stations, n_data=q * k)


def _simulation(model: Scenario | RecordModel) -> Scenario:
    """The scenario a model simulates (a record model's simulation)."""
    return model.simulation if isinstance(model, RecordModel) else model
