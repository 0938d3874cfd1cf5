r"""Plain, readable reference implementation of the coupled model (for tests and benchmarks).

It assembles the full ``(n + D)``-square mass, damping and stiffness matrices of the coupled
system (generalised coordinates q of the modified functions and the D internal vehicle DOFs z;
no modal transformation, no elimination) at every time step and solves the Newmark equations
with :func:`numpy.linalg.solve`. It is slow on purpose: every line maps to an equation.

The system, from the vehicle models' matrices over (z, w) (:mod:`vehid.model.kernel`, derivation),
with the deck under axle a, :math:`w_a = \Phi_a^Tq`, substituted:

.. math::

    M = \begin{bmatrix} m + \sum_{ab}[M_{cc}]_{ab}\Phi_a\Phi_b^T & 0 \\ 0 & M_{ii}
        \end{bmatrix},\quad
    C = \begin{bmatrix} \sum_{ab}\Phi_a(2v[M_{cc}]_{ab}\Phi'_b + [C_{cc}]_{ab}\Phi_b)^T &
        \sum_a\Phi_a c^{ci}_a \\ \sum_a c^{ic}_a\Phi_a^T & C_{ii}\end{bmatrix},

.. math::

    K = \begin{bmatrix} k + \sum_{ab}\Phi_a\big([M_{cc}]_{ab}(v^2\Phi''_b + a\Phi'_b)
        + [C_{cc}]_{ab}v\Phi'_b + [K_{cc}]_{ab}\Phi_b\big)^T & \sum_a\Phi_a k^{ci}_a \\
        \sum_a(c^{ic}_a v\Phi'_a + k^{ic}_a\Phi_a)^T & K_{ii}\end{bmatrix},\quad
    F = \begin{bmatrix} -\sum_a P_a\Phi_a \\ 0\end{bmatrix}

(:math:`c^{ci}_a` row a of :math:`C_{ci}`, :math:`c^{ic}_a` column a of :math:`C_{ic}`; sums
over the axles on the bridge), plus the bridge's own damping :math:`c` in the top-left block of C
(:func:`bridge_damping_matrix`: :math:`\alpha m + \beta k` for Rayleigh damping, literally;
:math:`\Psi^{-T}\mathrm{diag}(2\zeta_j\omega_j)\Psi^{-1} = m\Psi\,\mathrm{diag}(2\zeta_j
\omega_j)\Psi^Tm` for modal ratios, since :math:`\Psi^Tm\Psi = I`).
A road profile r under the wheels makes the contact motion :math:`w_a = \Phi_a^Tq + r_a`
(:math:`r_a` alone off the bridge), with :math:`\dot r_a = v r'(x_a)` and
:math:`\ddot r_a = v^2r''(x_a) + a r'(x_a)`. Its terms are known functions of time, so they go to
the load: :math:`F_q \mathrel{-}= \sum_{a\ \mathrm{on}}\Phi_a\sum_b([M_{cc}]_{ab}\ddot r_b +
[C_{cc}]_{ab}\dot r_b + [K_{cc}]_{ab}r_b)` and :math:`F_z \mathrel{-}= C_{ic}\dot r + K_{ic}r`
(b over all the vehicle's axles). The march starts ``Scenario.n_approach_steps`` steps early,
each vehicle quasi-static on the road (:math:`z = -K_{ii}^+K_{ic}r`,
:math:`\dot z = -K_{ii}^+K_{ic}\dot r`).
For two_dof this is the system written in :mod:`vehid.model.solver` with :math:`-\Phi_s` times
vehicle row s added to the beam rows: a row operation at one instant, which leaves the
Newmark solution unchanged (up to rounding).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario

__all__ = ["bridge_damping_matrix", "coupled_matrices", "newmark_linear", "reference_simulate"]


def bridge_damping_matrix(scenario: Scenario) -> NDArray[np.float64]:
    r"""The bridge's damping matrix c in the generalised coordinates q, shape (n, n), N·s/m.

    Rayleigh: :math:`\alpha m + \beta k`; modal ratios: :math:`m\Psi\,\mathrm{diag}(2\zeta_j
    \omega_j)\Psi^Tm` (module docstring); zeros for an undamped scenario.
    """
    basis = scenario.basis
    n = scenario.n_modes
    dmp = scenario.damping
    if dmp is None:
        return np.zeros((n, n))
    if dmp.kind == "rayleigh":
        alpha, beta = dmp.rayleigh_coefficients
        return alpha * basis.mass + beta * basis.stiffness
    w2, psi = basis.eigen
    w = np.sqrt(w2)
    zeta = np.broadcast_to(np.asarray(dmp.ratios, dtype=np.float64), (n,))
    mp = basis.mass @ psi
    return (mp * (2.0 * zeta * w)) @ mp.T


def _vehicle_blocks(scenario: Scenario, theta: NDArray[np.float64]) -> list[tuple[Any, ...]]:
    """Per vehicle: (d, first DOF, first axle, M, C, K over (z, w), static loads P)."""
    out, col, z0, a0 = [], 0, 0, 0
    for model in scenario.models:
        th = theta[None, col : col + model.n_params]
        M, C, K = (x[0] for x in model.matrices(th))
        P = model.static_loads(th, scenario.gravity)[0]
        out.append((model.n_dofs, z0, a0, M, C, K, P))
        col += model.n_params
        z0 += model.n_dofs
        a0 += model.n_axles
    return out


def coupled_matrices(
    scenario: Scenario, theta: NDArray[np.float64], t: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Mass, damping, stiffness and load of the coupled system at time t.

    Parameters
    ----------
    scenario : Scenario
    theta : ndarray, shape (P,)
        Full parameter vector.
    t : float
        Time, s.

    Returns
    -------
    M, C, K : ndarray, shape (n + D, n + D)
    F : ndarray, shape (n + D,)
    """
    basis = scenario.basis
    n = scenario.n_modes
    a = scenario.acceleration
    v = float(scenario.velocities(np.array([t]))[0])
    x = scenario.axle_positions(np.array([t]))[:, 0]
    blocks = _vehicle_blocks(scenario, theta)
    D = sum(b[0] for b in blocks)
    M = np.zeros((n + D, n + D))
    C = np.zeros((n + D, n + D))
    K = np.zeros((n + D, n + D))
    F = np.zeros(n + D)
    M[:n, :n] = basis.mass
    K[:n, :n] = basis.stiffness
    C[:n, :n] = bridge_damping_matrix(scenario)
    L = scenario.bridge.length
    for d, z0, a0, Mv, Cv, Kv, P in blocks:
        zs = slice(n + z0, n + z0 + d)
        A = Mv.shape[0] - d
        M[zs, zs] = Mv[:d, :d]
        C[zs, zs] = Cv[:d, :d]
        K[zs, zs] = Kv[:d, :d]
        on = [i for i in range(A) if 0.0 <= x[a0 + i] <= L]  # off: the rigid road, w = 0
        p0 = {i: basis.phi([x[a0 + i]], 0)[0] for i in on}
        p1 = {i: basis.phi([x[a0 + i]], 1)[0] for i in on}
        p2 = {i: basis.phi([x[a0 + i]], 2)[0] for i in on}
        for i in on:
            ci, ki = d + i, d + i
            for j in on:
                cj = d + j
                M[:n, :n] += Mv[ci, cj] * np.outer(p0[i], p0[j])
                C[:n, :n] += np.outer(p0[i], 2.0 * v * Mv[ci, cj] * p1[j] + Cv[ci, cj] * p0[j])
                K[:n, :n] += np.outer(
                    p0[i],
                    Mv[ci, cj] * (v * v * p2[j] + a * p1[j])
                    + Cv[ci, cj] * v * p1[j]
                    + Kv[ki, cj] * p0[j],
                )
            # beam rows: the contact force's dependence on z
            C[:n, zs] += np.outer(p0[i], Cv[ci, :d])
            K[:n, zs] += np.outer(p0[i], Kv[ki, :d])
            # vehicle rows: the deck motion under the axle drives the vehicle
            C[zs, :n] += np.outer(Cv[:d, ci], p0[i])
            K[zs, :n] += np.outer(Cv[:d, ci], v * p1[i]) + np.outer(Kv[:d, ki], p0[i])
            F[:n] -= P[i] * p0[i]
        if scenario.road is not None:
            r, dr, ddr = _road_at(scenario, x[a0 : a0 + A], v, t)
            fr = Mv[d:, d:] @ ddr + Cv[d:, d:] @ dr + Kv[d:, d:] @ r  # contact force's road part
            for i in on:
                F[:n] -= fr[i] * p0[i]
            F[zs] -= Cv[:d, d:] @ dr + Kv[:d, d:] @ r
    return M, C, K, F


def _road_at(
    scenario: Scenario, x: NDArray[np.float64], v: float, t: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Road elevation r, ṙ = v r' and r̈ = v² r'' + a r' under axles at ``x`` (A,) at time t."""
    assert scenario.road is not None
    r, r1, r2 = scenario.road.evaluate(x, derivatives=2)
    acc = float(scenario.accelerations(np.array([t]))[0])
    return r, v * r1, v * v * r2 + acc * r1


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
    r"""Integrate the coupled system literally; returns station accelerations and more.

    Parameters
    ----------
    scenario : Scenario
    theta : array_like, shape (P,)
        Full parameter vector.

    Returns
    -------
    dict
        ``acceleration`` (Q, K+1), ``displacement`` (Q, K+1), ``contact_force`` (A, K+1) from
        its definition :math:`f = P + M_{cc}\ddot w + C_{cc}\dot w + K_{cc}w + C_{ci}\dot z +
        K_{ci}z` (0 off the bridge), ``wheel_force`` (A, K+1) the same on the deck or the road,
        ``q`` / ``dq`` / ``ddq`` (n, K+1) and ``z`` / ``dz`` /
        ``ddz`` (D, K+1); for two_dof convoys also ``y2`` / ``dy2`` / ``ddy2`` (= z...).
    """
    theta = np.asarray(theta, dtype=np.float64).ravel()
    t = scenario.march_time
    n = scenario.n_modes
    blocks = _vehicle_blocks(scenario, theta)
    D = sum(b[0] for b in blocks)
    u0, v0 = np.zeros(n + D), np.zeros(n + D)
    if scenario.road is not None:  # quasi-static on the road at the start of the march
        x0 = scenario.axle_positions(t[:1])[:, 0]
        v_0 = float(scenario.velocities(t[:1])[0])
        for d, z0, a0, _, _, Kv, _ in blocks:
            A = Kv.shape[0] - d
            if d == 0:
                continue
            r, dr, _ = _road_at(scenario, x0[a0 : a0 + A], v_0, float(t[0]))
            gain = -np.linalg.pinv(Kv[:d, :d]) @ Kv[:d, d:]
            u0[n + z0 : n + z0 + d] = gain @ r
            v0[n + z0 : n + z0 + d] = gain @ dr
    u, v, a = newmark_linear(
        lambda tt: coupled_matrices(scenario, theta, tt), t, scenario.beta, scenario.gamma,
        u0, v0,
    )
    ko = scenario.n_approach_steps
    t, u, v, a = t[ko:], u[ko:], v[ko:], a[ko:]
    basis = scenario.basis
    ps = basis.phi(np.asarray(scenario.stations), 0)
    q, dq, ddq = u[:, :n].T, v[:, :n].T, a[:, :n].T
    force = np.zeros((scenario.n_axles, t.size))
    wheel = np.zeros((scenario.n_axles, t.size))
    x = scenario.axle_positions(t)
    vel = scenario.velocities(t)
    acc = scenario.acceleration
    for d, z0, a0, Mv, Cv, Kv, P in blocks:
        A = Mv.shape[0] - d
        zs = slice(n + z0, n + z0 + d)
        for i in range(t.size):
            on = [j for j in range(A) if 0.0 <= x[a0 + j, i] <= scenario.bridge.length]
            w = np.zeros(A)
            dw = np.zeros(A)
            ddw = np.zeros(A)
            if scenario.road is not None:
                w, dw, ddw = _road_at(scenario, x[a0 : a0 + A, i], float(vel[i]), float(t[i]))
            for j in on:
                p0 = basis.phi([x[a0 + j, i]], 0)[0]
                p1 = basis.phi([x[a0 + j, i]], 1)[0]
                p2 = basis.phi([x[a0 + j, i]], 2)[0]
                w[j] += p0 @ q[:, i]
                dw[j] += p0 @ dq[:, i] + vel[i] * p1 @ q[:, i]
                ddw[j] += p0 @ ddq[:, i] + 2 * vel[i] * p1 @ dq[:, i] + (
                    vel[i] ** 2 * p2 + acc * p1
                ) @ q[:, i]
            f = (P + Mv[d:, d:] @ ddw + Cv[d:, d:] @ dw + Kv[d:, d:] @ w
                 + Cv[d:, :d] @ v[i, zs] + Kv[d:, :d] @ u[i, zs])
            wheel[a0 : a0 + A, i] = f
            for j in on:
                force[a0 + j, i] = f[j]
    out = {
        "acceleration": ps @ ddq,
        "displacement": ps @ q,
        "contact_force": force,
        "wheel_force": wheel,
        "q": q,
        "dq": dq,
        "ddq": ddq,
        "z": u[:, n:].T,
        "dz": v[:, n:].T,
        "ddz": a[:, n:].T,
    }
    out["y2"], out["dy2"], out["ddy2"] = out["z"], out["dz"], out["ddz"]
    return out
