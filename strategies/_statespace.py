r"""The discretised coupled vehicle–bridge model as a state-space system for the Kalman filters.

The filters need the model one time step at a time, with the vehicle parameters as part of the
state. This module rewrites the Newmark march of :mod:`vehid.solver` (see its docstring for the
derivation and the symbols) as

.. math::

    s_k = f_k(s_{k-1}), \qquad z_k = H s_k ,

for the augmented state

.. math::

    s = (\eta,\ \dot\eta,\ \ddot\eta,\ y_2,\ \dot y_2,\ \ddot y_2,\ \log\theta)

of length ``3 n + 3 N + 4 N`` (``n`` Ritz modal coordinates of the bare beam, ``N`` sprung
masses, ``theta = (M1, M2, c, k)`` per vehicle). Step ``k`` advances the Newmark state from
:math:`t_{k-1}` to :math:`t_k` with step :math:`h_k` and the matrices of :math:`t_k`; the
vehicle parameters are read from the state and carried over unchanged (the filters add their
random walk). Step 0 has :math:`h_0 = 0`: from the rest state (all zeros, vehicles before the
bridge) it solves the equations of motion at :math:`t_0` for the initial accelerations, exactly
as the kernel does. The measurement is linear in the state: station accelerations
:math:`z_k = \Phi_{st}\,\ddot\eta_k` (eq. 26).

For fixed parameters the transition is affine in the dynamic part of the state (Newmark is a
linear scheme; gravity gives the constant term); it is nonlinear only through
:math:`\theta = \exp(\log\theta)`.

Implementation: plain NumPy, vectorised over a batch of states (sigma points, finite-difference
perturbations). Where the kernel uses the Woodbury identity, this module assembles the
``n x n`` matrix :math:`\mathrm{diag}(1+\beta h^2\Omega^2) + \sum_s\phi_s p_s^T` and solves it
with :func:`numpy.linalg.solve`: the same discrete equations, so the station accelerations agree
with :func:`vehid.simulate_batch` to rounding. Vehicles off the bridge enter through the
geometry vectors masked to zero, which reproduces the kernel's off-bridge branch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vehid._validation import as_finite_array, check_int
from vehid.scenario import Scenario
from vehid.solver import RESPONSE_BOUND_FACTOR, Geometry

__all__ = ["CoupledStateSpace"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CoupledStateSpace:
    """Augmented-state form of a scenario's discretised coupled model.

    Parameters
    ----------
    geometry : vehid.solver.Geometry
        Theta-independent arrays of the scenario (``scenario.geometry``).
    n_vehicles : int
        Number of vehicles N (must match the geometry).

    Attributes
    ----------
    n_modes, n_vehicles, n_stations : int
        n, N and the number of stations Q.
    n_dynamic : int
        Length of the Newmark part of the state, ``3 n + 3 N``.
    n_params : int
        ``4 N`` log vehicle parameters.
    n_state : int
        ``n_dynamic + n_params``.
    n_times : int
        Number of time points ``K + 1`` (steps ``k = 0 .. K``).
    H : ndarray, shape (Q, n_state)
        Measurement matrix: station accelerations from :math:`\\ddot\\eta`.
    """

    geometry: Geometry
    n_vehicles: int
    H: Array = field(init=False, repr=False)
    _m: dict[str, Array] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.geometry, Geometry):
            raise ValueError(
                f"geometry must be a vehid.solver.Geometry, got {type(self.geometry).__name__}"
            )
        N = check_int("n_vehicles", self.n_vehicles, minimum=1)
        if self.geometry.on.shape[1] != N:
            raise ValueError(
                f"n_vehicles must match the geometry ({self.geometry.on.shape[1]}), got {N}"
            )
        g = self.geometry
        mask = g.on[:, :, None].astype(np.float64)
        masked = {
            name: np.ascontiguousarray(getattr(g, name) * mask)
            for name in ("phi", "vphi1", "e1", "e2", "wvec", "gvec")
        }
        object.__setattr__(self, "_m", masked)
        H = np.zeros((g.station_phi.shape[0], self.n_state))
        H[:, self._slice("ddeta")] = g.station_phi
        H.setflags(write=False)
        object.__setattr__(self, "H", H)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scenario(cls, scenario: Scenario) -> CoupledStateSpace:
        """Build from ``scenario.geometry``."""
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a vehid.Scenario, got {type(scenario).__name__}")
        return cls(scenario.geometry, scenario.n_vehicles)

    # ------------------------------------------------------------------ sizes and layout
    @property
    def n_modes(self) -> int:
        return int(self.geometry.omega2.size)

    @property
    def n_stations(self) -> int:
        return int(self.geometry.station_phi.shape[0])

    @property
    def n_dynamic(self) -> int:
        return 3 * self.n_modes + 3 * self.n_vehicles

    @property
    def n_params(self) -> int:
        return 4 * self.n_vehicles

    @property
    def n_state(self) -> int:
        return self.n_dynamic + self.n_params

    @property
    def n_times(self) -> int:
        return int(self.geometry.t.size)

    def _slice(self, block: str) -> slice:
        n, N = self.n_modes, self.n_vehicles
        starts = {
            "eta": (0, n),
            "deta": (n, 2 * n),
            "ddeta": (2 * n, 3 * n),
            "y2": (3 * n, 3 * n + N),
            "dy2": (3 * n + N, 3 * n + 2 * N),
            "ddy2": (3 * n + 2 * N, 3 * n + 3 * N),
            "log_theta": (self.n_dynamic, self.n_state),
        }
        if block not in starts:
            raise ValueError(f"block must be one of {sorted(starts)}, got {block!r}")
        a, b = starts[block]
        return slice(a, b)

    def block(self, states: Any, name: str) -> Array:
        """One block of the state, e.g. ``"eta"`` or ``"log_theta"``, shape (..., size)."""
        arr = np.asarray(states, dtype=np.float64)
        return arr[..., self._slice(name)]

    @property
    def dynamic(self) -> slice:
        """Slice of the Newmark part of the state."""
        return slice(0, self.n_dynamic)

    @property
    def params(self) -> slice:
        """Slice of the log parameters in the state."""
        return self._slice("log_theta")

    def initial_state(self, theta: Any) -> Array:
        """Rest state (vehicles before the bridge) with parameters ``theta``.

        Parameters
        ----------
        theta : array_like, shape (4 N,)
            Physical parameters (M1 kg, M2 kg, c N·s/m, k N/m per vehicle), all > 0.

        Returns
        -------
        ndarray, shape (n_state,)
        """
        th = as_finite_array("theta", theta, shape=(self.n_params,), positive=True)
        out = np.zeros(self.n_state)
        out[self.params] = np.log(th)
        return out

    # ------------------------------------------------------------------ model
    def _check_k(self, k: Any) -> int:
        kk = check_int("k", k, minimum=0)
        if kk >= self.n_times:
            raise ValueError(f"k must be < n_times = {self.n_times}, got {kk}")
        return kk

    def _check_states(self, states: Any) -> tuple[Array, bool]:
        arr = np.asarray(states, dtype=np.float64)
        single = arr.ndim == 1
        arr2 = arr[None, :] if single else arr
        if arr2.ndim != 2 or arr2.shape[1] != self.n_state:
            raise ValueError(
                f"states must have shape ({self.n_state},) or (m, {self.n_state}), "
                f"got {arr.shape}"
            )
        return arr2, single

    def step(self, states: Any, k: int) -> Array:
        """Advance a batch of augmented states from :math:`t_{k-1}` to :math:`t_k`.

        Parameters
        ----------
        states : array_like, shape (m, n_state) or (n_state,)
            Newmark states at :math:`t_{k-1}` (the rest state for ``k = 0``) with the log
            parameters.
        k : int
            Index of the target time point, ``0 <= k < n_times``.

        Returns
        -------
        ndarray, same shape
            States at :math:`t_k`; the log parameters are copied unchanged. Non-finite values
            are propagated, not raised (the filters check every state with
            :meth:`state_problem`).
        """
        arr, single = self._check_states(states)
        k = self._check_k(k)
        out = self._step(arr, k)
        return out[0] if single else out

    def _step(self, s: Array, k: int) -> Array:
        g, m = self.geometry, self._m
        n, N = self.n_modes, self.n_vehicles
        B = s.shape[0]
        with np.errstate(over="ignore", invalid="ignore"):
            theta = np.exp(s[:, self.params]).reshape(B, N, 4)
        m1, m2, cc, kk = (theta[:, :, i] for i in range(4))
        u, v, a = s[:, :n], s[:, n : 2 * n], s[:, 2 * n : 3 * n]
        y, yd, ydd = (s[:, 3 * n + i * N : 3 * n + (i + 1) * N] for i in range(3))
        hk = float(g.h[k])
        hb, hg = g.beta * hk * hk, g.gamma * hk
        c1, c2 = (0.5 - g.beta) * hk * hk, (1.0 - g.gamma) * hk
        # Newmark predictors
        ut = u + hk * v + c1 * a
        vt = v + c2 * a
        yts = y + hk * yd + c1 * ydd
        ydts = yd + c2 * ydd
        P, VP, E1, E2 = m["phi"][k], m["vphi1"][k], m["e1"][k], m["e2"][k]
        W, G = m["wvec"][k], m["gvec"][k]
        on = g.on[k].astype(np.float64)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            ds = m2 + cc * hg + kk * hb  # (B, N)
            y1p = ut @ P.T
            y1dp = vt @ P.T + ut @ VP.T
            hh = vt @ E1.T + ut @ E2.T
            bs = cc * (y1dp - ydts) + kk * (y1p - yts)
            r = m2 / ds
            alpha = ((m1 + m2) * g.gravity + m1 * hh + r * bs) * on
            dvec = cc[:, :, None] * W[None] + (kk * hb)[:, :, None] * P[None]  # (B, N, n)
            pvec = m1[:, :, None] * G[None] + r[:, :, None] * dvec
            rhs = -g.omega2 * ut - alpha @ P
            A = np.einsum("si,bsj->bij", P, pvec)
            A[:, np.arange(n), np.arange(n)] += g.dg[k]
            acc = _solve_batch(A, rhs)
            a2 = (bs + np.einsum("bsj,bj->bs", dvec, acc)) / ds
        out = np.empty_like(s)
        out[:, :n] = ut + hb * acc
        out[:, n : 2 * n] = vt + hg * acc
        out[:, 2 * n : 3 * n] = acc
        out[:, 3 * n : 3 * n + N] = yts + hb * a2
        out[:, 3 * n + N : 3 * n + 2 * N] = ydts + hg * a2
        out[:, 3 * n + 2 * N : 3 * n + 3 * N] = a2
        out[:, self.params] = s[:, self.params]
        return out

    def state_problem(self, state: Any) -> str:
        """Why a filter state is not a response of the model ('' when it is plausible).

        The Kalman filters step the model themselves, so the sanity bound of
        :func:`vehid.simulate_batch` (:class:`vehid.NonFiniteResponse`) is applied here to the
        filter's state after every step: its Newmark part and parameters must be finite, and
        its station accelerations within :data:`vehid.solver.RESPONSE_BOUND_FACTOR` times the
        load scale of the state's own vehicles (``Geometry.accel_scale`` times their weight).

        Parameters
        ----------
        state : array_like, shape (n_state,)
            An augmented state (dynamic part and log parameters).

        Returns
        -------
        str
            One line naming the problem, or ``""``.
        """
        s = np.asarray(state, dtype=np.float64)
        if s.shape != (self.n_state,):
            return f"state has shape {s.shape}, expected ({self.n_state},)"
        if not np.all(np.isfinite(s[self.dynamic])):
            return "non-finite state estimate"
        with np.errstate(over="ignore", invalid="ignore"):
            theta = np.exp(s[self.params]).reshape(self.n_vehicles, 4)
            weight = float(theta[:, :2].sum()) * self.geometry.gravity
        if not np.all(np.isfinite(theta)) or not np.isfinite(weight):
            return "vehicle parameters of the state overflow"
        limit = RESPONSE_BOUND_FACTOR * self.geometry.accel_scale * weight
        peak = float(np.max(np.abs(self.H @ s), initial=0.0))
        if not peak <= limit:
            return (
                f"station acceleration of the state is {peak:.3g} m/s², above the sanity bound "
                f"{limit:.3g} m/s² ({RESPONSE_BOUND_FACTOR:g} × its load scale)"
            )
        return ""

    def measure(self, states: Any, k: int | None = None) -> Array:
        """Station accelerations of a batch of states at :math:`t_k`, m/s².

        Parameters
        ----------
        states : array_like, shape (m, n_state) or (n_state,)
        k : int, optional
            Time index (unused: the measurement matrix does not depend on time; accepted for
            the filters' ``h(state, k)`` signature).

        Returns
        -------
        ndarray, shape (m, Q) or (Q,)
        """
        arr, single = self._check_states(states)
        if k is not None:
            self._check_k(k)
        out = arr @ self.H.T
        return out[0] if single else out

    def simulate(self, theta: Any) -> Array:
        """March the model with fixed parameters; station accelerations.

        Parameters
        ----------
        theta : array_like, shape (m, 4 N) or (4 N,)
            Physical parameters, > 0.

        Returns
        -------
        ndarray, shape (m, Q, K + 1) or (Q, K + 1)
        """
        th = as_finite_array("theta", theta, positive=True)
        single = th.ndim == 1
        th2 = th[None, :] if single else th
        if th2.ndim != 2 or th2.shape[1] != self.n_params:
            raise ValueError(
                f"theta must have shape ({self.n_params},) or (m, {self.n_params}), "
                f"got {th.shape}"
            )
        s = np.zeros((th2.shape[0], self.n_state))
        s[:, self.params] = np.log(th2)
        out = np.empty((th2.shape[0], self.n_stations, self.n_times))
        for k in range(self.n_times):
            s = self._step(s, k)
            out[:, :, k] = s[:, 2 * self.n_modes : 3 * self.n_modes] @ self.geometry.station_phi.T
        return out[0] if single else out


def _solve_batch(A: Array, b: Array) -> Array:
    """Solve ``A[i] x[i] = b[i]`` for a batch; non-finite rows give NaN instead of raising."""
    good = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(b), axis=1)
    out = np.full(b.shape, np.nan)
    if np.any(good):
        try:
            out[good] = np.linalg.solve(A[good], b[good][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            for i in np.flatnonzero(good):
                try:
                    out[i] = np.linalg.solve(A[i], b[i])
                except np.linalg.LinAlgError:
                    out[i] = np.nan
    return out
