"""The result every identification strategy returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .vehicle import Vehicle

__all__ = ["IdentificationResult"]


@dataclass
class IdentificationResult:
    """Outcome of one identification, in scipy's ``OptimizeResult`` vocabulary.

    Attributes
    ----------
    x : ndarray, shape (4 N,)
        Estimate in theta order (M1, M2, c, k per vehicle), SI units.
    vehicles : list of Vehicle
        The estimate as vehicles.
    fun : float
        Objective cost at ``x`` (the objective's ``cost_form``).
    success : bool
        Whether the strategy met its own convergence criterion.
    message : str
        Why it stopped.
    nfev : int
        Forward simulations spent, as counted by the Objective.
    nit : int
        Iterations (generations, stages, filter passes: see the strategy).
    wall_time : float
        Seconds of wall time of ``identify``.
    strategy : str
        Registry name of the strategy.
    names : list of str
        Parameter names in theta order.
    history : list of dict
        Strategy-specific per-iteration records (e.g. one per GA stage).
    trace : ndarray, shape (m, 2)
        Best cost so far against nfev, from the Objective.
    extras : dict
        Method-specific outputs (covariance, chain, filter trace, ...).
    """

    x: NDArray[np.float64]
    fun: float
    success: bool
    message: str
    nit: int = 0
    nfev: int = 0
    wall_time: float = 0.0
    strategy: str = ""
    names: list[str] = field(default_factory=list)
    vehicles: list[Vehicle] = field(default_factory=list)
    history: list[dict[str, Any]] = field(default_factory=list)
    trace: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    extras: dict[str, Any] = field(default_factory=dict)

    def errors(self, truth: Any) -> NDArray[np.float64]:
        """Eq. (34) percentage errors against a true theta, shape (4 N,)."""
        t = np.asarray(truth, dtype=np.float64).ravel()
        if t.shape != self.x.shape:
            raise ValueError(f"truth must have shape {self.x.shape}, got {t.shape}")
        return np.abs(self.x - t) / np.abs(t) * 100.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (no arrays beyond ``x``)."""
        return {
            "strategy": self.strategy,
            "names": list(self.names),
            "x": [float(v) for v in self.x],
            "fun": float(self.fun),
            "success": bool(self.success),
            "message": self.message,
            "nfev": int(self.nfev),
            "nit": int(self.nit),
            "wall_time": float(self.wall_time),
        }
