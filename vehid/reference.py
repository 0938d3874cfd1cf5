"""Plain, readable reference implementation of the coupled model (for tests and benchmarks).

It assembles the full ``(n + N)``-square mass, damping and stiffness matrices of the coupled
system written in :mod:`vehid.solver` (generalised coordinates of the modified functions, no
modal transformation, no elimination) at every time step and solves the Newmark equations with
:func:`numpy.linalg.solve`. It is slow on purpose: every line maps to an equation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario

__all__ = ["coupled_matrices", "newmark_linear", "reference_simulate"]


def coupled_matrices(
    scenario: Scenario, theta: NDArray[np.float64], t: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Mass, damping, stiffness and load of the coupled system at time t.

    Returns
    -------
    M, C, K : ndarray, shape (n + N, n + N)
    F : ndarray, shape (n + N,)
    """
    basis = scenario.basis
    n, N = scenario.n_modes, scenario.n_vehicles
    g, a = scenario.gravity, scenario.acceleration
    v = float(scenario.velocities(np.array([t]))[0])
    x = scenario.positions(np.array([t]))[:, 0]
    M = np.zeros((n + N, n + N))
    C = np.zeros((n + N, n + N))
    K = np.zeros((n + N, n + N))
    F = np.zeros(n + N)
    M[:n, :n] = basis.mass
    K[:n, :n] = basis.stiffness
    for s in range(N):
        m1, m2, c, k = theta[4 * s : 4 * s + 4]
        row = n + s
        M[row, row] = m2
        C[row, row] = c
        K[row, row] = k
        if not 0.0 <= x[s] <= scenario.bridge.length:
            continue  # off the bridge: unsprung mass on the rigid road
        p0 = basis.phi([x[s]], 0)[0]
        p1 = basis.phi([x[s]], 1)[0]
        p2 = basis.phi([x[s]], 2)[0]
        # beam rows: eq. (22)-(24) plus the sprung-mass inertia of eq. (19)
        M[:n, :n] += m1 * np.outer(p0, p0)
        M[:n, row] += m2 * p0
        C[:n, :n] += 2.0 * v * m1 * np.outer(p0, p1)
        K[:n, :n] += m1 * np.outer(p0, v * v * p2 + a * p1)
        F[:n] -= (m1 + m2) * g * p0
        # vehicle row: eq. (6) with y_s1 and its rate from eqs. (1)-(2)
        C[row, :n] -= c * p0
        K[row, :n] -= k * p0 + c * v * p1
    return M, C, K, F


def newmark_linear(
    matrices: Any,
    t: NDArray[np.float64],
    beta: float = 0.25,
    gamma: float = 0.5,
    u0: Any = None,
    v0: Any = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Newmark-β integration of ``M(t) ü + C(t) u̇ + K(t) u = F(t)`` on a uniform grid.

    Parameters
    ----------
    matrices : callable
        ``matrices(t) -> (M, C, K, F)``.
    t : ndarray, shape (K+1,)
        Uniform time grid, s.
    beta, gamma : float
        Newmark parameters.
    u0, v0 : array_like, optional
        Initial displacement and velocity (default zero).

    Returns
    -------
    u, v, a : ndarray, shape (K+1, m)
    """
    M, C, K, F = matrices(t[0])
    m = F.size
    u = np.zeros((t.size, m))
    v = np.zeros((t.size, m))
    a = np.zeros((t.size, m))
    if u0 is not None:
        u[0] = u0
    if v0 is not None:
        v[0] = v0
    a[0] = np.linalg.solve(M, F - C @ v[0] - K @ u[0])
    for i in range(1, t.size):
        h = t[i] - t[i - 1]
        M, C, K, F = matrices(t[i])
        ut = u[i - 1] + h * v[i - 1] + (0.5 - beta) * h * h * a[i - 1]
        vt = v[i - 1] + (1.0 - gamma) * h * a[i - 1]
        a[i] = np.linalg.solve(M + gamma * h * C + beta * h * h * K, F - C @ vt - K @ ut)
        u[i] = ut + beta * h * h * a[i]
        v[i] = vt + gamma * h * a[i]
    return u, v, a


def reference_simulate(scenario: Scenario, theta: Any) -> dict[str, NDArray[np.float64]]:
    """Integrate the coupled system literally; returns station accelerations and more.

    Returns
    -------
    dict
        ``acceleration`` (Q, K+1), ``displacement`` (Q, K+1), ``contact_force`` (N, K+1),
        ``q`` / ``dq`` / ``ddq`` (n, K+1) and ``y2`` / ``dy2`` / ``ddy2`` (N, K+1).
    """
    theta = np.asarray(theta, dtype=np.float64).ravel()
    t = scenario.time
    n, N = scenario.n_modes, scenario.n_vehicles
    u, v, a = newmark_linear(
        lambda tt: coupled_matrices(scenario, theta, tt), t, scenario.beta, scenario.gamma
    )
    basis = scenario.basis
    ps = basis.phi(np.asarray(scenario.stations), 0)
    q, dq, ddq = u[:, :n].T, v[:, :n].T, a[:, :n].T
    force = np.zeros((N, t.size))
    x = scenario.positions(t)
    vel = scenario.velocities(t)
    for s in range(N):
        m1, m2 = theta[4 * s], theta[4 * s + 1]
        for i in range(t.size):
            if not 0.0 <= x[s, i] <= scenario.bridge.length:
                continue
            p0 = basis.phi([x[s, i]], 0)[0]
            p1 = basis.phi([x[s, i]], 1)[0]
            p2 = basis.phi([x[s, i]], 2)[0]
            ddy1 = p0 @ ddq[:, i] + 2 * vel[i] * p1 @ dq[:, i] + (
                vel[i] ** 2 * p2 + scenario.acceleration * p1
            ) @ q[:, i]
            force[s, i] = (m1 + m2) * scenario.gravity + m1 * ddy1 + m2 * a[i, n + s]
    return {
        "acceleration": ps @ ddq,
        "displacement": ps @ q,
        "contact_force": force,
        "q": q,
        "dq": dq,
        "ddq": ddq,
        "y2": u[:, n:].T,
        "dy2": v[:, n:].T,
        "ddy2": a[:, n:].T,
    }
