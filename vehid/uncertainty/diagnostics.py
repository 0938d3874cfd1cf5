r"""How far an estimate is from the optimum of the misfit, in units of the Cramér–Rao bound.

A method can stop short of the optimum and still report success (a filter whose gain has died,
a search out of budget). One Gauss–Newton step from the estimate tells how far it is: with the
residual ``r`` of the estimate (model minus measurement, stacked over the stations) and its
sensitivities ``S = ∂r/∂ ln θ`` (exact, :meth:`vehid.Objective.residual_and_jacobian`, charged
``1 + p`` evaluations in ``nfev``; or central differences through the Objective's batched
model, ``2 p + 1`` simulations), the step

.. math:: δ = -(S^T S)^{-1} S^T r

lowers the sum of squares, to first order, by :math:`Δ = \|S δ\|^2`. With i.i.d. noise of
standard deviation σ the Fisher information is :math:`F = S^T S / σ^2`
(:mod:`vehid.uncertainty.fisher`), so

.. math:: d = \sqrt{δ^T F δ} = \sqrt{Δ} / σ

is the distance from the estimate to the (linearised) maximum-likelihood estimate measured in
the metric of the bound: ``d = 1`` is one bound standard deviation along the direction of the
step. An estimate at the least-squares optimum has ``d ≈ 0``; the true parameters, seen from
noisy data, have ``d² ~ χ²_p`` (mean ``p``). ``d`` refers to the sum-of-squares (Gaussian
maximum-likelihood) optimum; the paper's eq. (30) cost has a slightly different optimum when
there are several stations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_number
from ..problem.objective import Objective
from .fisher import DEFAULT_STEP

__all__ = ["OptimumDistance", "optimum_distance"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OptimumDistance:
    """Result of :func:`optimum_distance`.

    Attributes
    ----------
    distance : float
        ``d`` of the module docstring (bound standard deviations, dimensionless).
    sse : float
        Sum of squared residuals at the estimate, (m/s²)².
    sse_drop : float
        First-order decrease ``Δ`` of the sum of squares by one Gauss–Newton step, (m/s²)².
    step_theta : ndarray, shape (p,)
        The estimate after that step, ``θ exp(δ)`` (physical units; not clipped to bounds;
        inf where the step overflows, for an estimate far from any optimum).
    nfev : int
        Forward simulations charged (``1 + p`` exact, ``2 p + 1`` by differences).
    """

    distance: float
    sse: float
    sse_drop: float
    step_theta: Array
    nfev: int


def optimum_distance(
    objective: Objective, theta: Any, sigma: float, step: float | None = None
) -> OptimumDistance:
    """Distance of ``theta`` from the least-squares optimum in bound standard deviations.

    Parameters
    ----------
    objective : Objective
        The identification problem (scenario, measurements); its model calls are counted.
    theta : array_like, shape (p,)
        The estimate, physical units (M1, M2, c, k per vehicle), every entry > 0.
    sigma : float
        Noise standard deviation of the measurements, m/s² (> 0).
    step : float or None
        None (default): exact sensitivities when the objective has them
        (:attr:`vehid.Objective.has_jacobian`), else central differences of step
        :data:`vehid.uncertainty.fisher.DEFAULT_STEP`; a number: central differences of that
        step in log-parameters, ``0 < step <= 0.1``.

    Returns
    -------
    OptimumDistance
    """
    if not isinstance(objective, Objective):
        raise ValueError(f"objective must be a vehid.Objective, got {type(objective).__name__}")
    th = objective.space.check(theta)
    if th.ndim != 1:
        raise ValueError(f"theta must have shape ({objective.n_params},), got {th.shape}")
    if np.any(th <= 0.0):
        raise ValueError(f"theta must be > 0 everywhere (log-parameters), got {th.tolist()}")
    sig = check_number("sigma", sigma, positive=True)
    if step is None and objective.has_jacobian:
        res0, jac = objective.residual_and_jacobian(th)
        if not (np.all(np.isfinite(res0)) and np.all(np.isfinite(jac))):
            raise ValueError(f"the model is not finite at theta = {th.tolist()}; no distance")
        return _distance(res0, jac * th[None, :], th, sig, 1 + th.size)
    h = check_number("step", DEFAULT_STEP if step is None else step, positive=True)
    if h > 0.1:
        raise ValueError(f"step must be <= 0.1 (a log-parameter difference), got {h!r}")
    p = th.size
    points = np.tile(th, (2 * p + 1, 1))
    idx = np.arange(p)
    points[1 + idx, idx] *= np.exp(h)
    points[1 + p + idx, idx] *= np.exp(-h)
    res = objective.residual_batch(points)
    if not np.all(np.isfinite(res)):
        raise ValueError(
            f"the model is not finite at or next to theta = {th.tolist()}; no distance"
        )
    S = ((res[1 : p + 1] - res[p + 1 :]) / (2.0 * h)).T  # (n_data, p)
    return _distance(res[0], S, th, sig, 2 * p + 1)


def _distance(r0: Array, S: Array, th: Array, sig: float, nfev: int) -> OptimumDistance:
    """The Gauss–Newton step of residual ``r0`` (n_data,) with log-sensitivities S."""
    delta, *_ = np.linalg.lstsq(S, -r0, rcond=None)
    drop = float(np.sum((S @ delta) ** 2))
    with np.errstate(over="ignore"):  # a far-off estimate: the step is not meaningful anyway
        stepped = th * np.exp(delta)
    return OptimumDistance(
        distance=float(np.sqrt(drop) / sig),
        sse=float(r0 @ r0),
        sse_drop=drop,
        step_theta=stepped,
        nfev=nfev,
    )
