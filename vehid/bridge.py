"""Multi-span continuous Bernoulli–Euler beam and its modified beam vibration functions.

The beam has ``P + 1`` pinned point supports at ``x_0 = 0 < x_1 < ... < x_P = L``. Following
Zheng, Cheung, Au & Cheng (1998), the assumed modes are

.. math:: \\Phi_i(x) = \\sin(i\\pi x / L) + S_i(x), \\qquad i = 1, \\dots, n,

where :math:`S_i` is the natural cubic spline with knots at all supports that takes the value
:math:`-\\sin(i\\pi x_p/L)` at each intermediate support and zero at both ends. Each
:math:`\\Phi_i` is then zero at every support and twice continuously differentiable, with a jump
of the third derivative (the shear force) at the supports, like the true modes of a continuous
beam. The generalised mass and stiffness (paper eqs. 16–17) are integrated by Gauss–Legendre
quadrature on each span.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline
from scipy.linalg import eigh

from ._validation import as_finite_array, check_int, check_number, show

__all__ = ["Bridge", "ModalBasis", "modal_frequencies"]

Property = float | Callable[[NDArray[np.float64]], Any]

_PROPERTY_NAMES = ("E", "density", "area", "inertia")
#: Largest accepted max |Ψᵀ m Ψ - I| of the Ritz vectors (the physics tests ask for 1e-4).
#: Measured on the paper's bridge: 4.1e-8 at 50 modes, 4.6e-6 at 100, 7.4e-4 at 200; on a
#: 20-50 m two-span bridge 3.4e-6 at 40 modes, 1.3e-4 at 70.
ORTHONORMALITY_TOL = 1e-4
#: Smallest accepted Ritz ω², rad²/s²: below tiny / eps float64 has lost digits to underflow.
_OMEGA2_MIN = float(np.finfo(np.float64).tiny / np.finfo(np.float64).eps)


def _check_property(name: str, value: Any, probe: NDArray[np.float64]) -> Property:
    if callable(value):
        out = value(probe)
        arr = np.broadcast_to(np.asarray(out, dtype=np.float64), probe.shape)
        if not np.all(np.isfinite(arr)):
            bad = arr[~np.isfinite(arr)][0]
            raise ValueError(f"{name}(x) must return finite values, got {float(bad)!r}")
        if np.min(arr) <= 0.0:
            i = int(np.argmin(arr))
            raise ValueError(
                f"{name}(x) must be > 0 along the bridge, "
                f"got {float(arr[i])!r} at x={probe[i]:.6g} m"
            )
        return value
    return check_number(name, value, positive=True)


@dataclass(frozen=True, eq=False)
class Bridge:
    """A multi-span continuous Bernoulli–Euler beam, pinned at both ends and every span joint.

    Parameters
    ----------
    spans : sequence of float
        Span lengths from left to right, m. Each > 0.
    E : float or callable
        Young's modulus, Pa; a number or a callable ``E(x)`` of the abscissa x (m, array)
        returning an array of the same shape.
    density : float or callable
        Mass density ρ, kg/m³.
    area : float or callable
        Cross-sectional area A, m².
    inertia : float or callable
        Second moment of area I, m⁴.

    Raises
    ------
    ValueError
        If a span or a section property is not positive and finite (a callable is probed on a
        dense grid along the beam). Spans, E and density outside the plausible ranges of
        :mod:`vehid.plausibility` give a ``PlausibilityWarning``.
    """

    spans: tuple[float, ...]
    E: Property
    density: Property
    area: Property
    inertia: Property
    supports: NDArray[np.float64] = field(init=False, repr=False)

    def __init__(
        self,
        spans: Sequence[float],
        E: Property,
        density: Property,
        area: Property,
        inertia: Property,
    ) -> None:
        if isinstance(spans, (int, float)):
            spans = [spans]
        try:
            raw = list(spans)
        except TypeError as exc:
            raise ValueError(
                f"spans must be a sequence of span lengths in m, got {show(spans)}"
            ) from exc
        if not raw:
            raise ValueError("spans must contain at least one span length, got []")
        checked = tuple(check_number(f"spans[{i}]", s, positive=True) for i, s in enumerate(raw))
        object.__setattr__(self, "spans", checked)
        supports = np.concatenate([[0.0], np.cumsum(checked)])
        lost = np.flatnonzero(np.diff(supports) <= 0.0)
        if lost.size:  # a span below the round-off of the supports before it
            i = int(lost[0])
            raise ValueError(
                f"spans[{i}] = {checked[i]:g} m is lost to round-off next to a bridge of "
                f"{supports[i]:g} m (the supports would coincide); expected a span length "
                "that changes the support positions"
            )
        object.__setattr__(self, "supports", supports)
        probe = _span_gauss_points(supports, 24)
        for name, value in zip(_PROPERTY_NAMES, (E, density, area, inertia), strict=True):
            object.__setattr__(self, name, _check_property(name, value, probe))
        from .plausibility import check_bridge

        check_bridge(self)

    @property
    def length(self) -> float:
        """Total length L, m."""
        return float(self.supports[-1])

    @property
    def n_spans(self) -> int:
        """Number of spans P."""
        return len(self.spans)

    def section(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Evaluate section property ``name`` (E, density, area, inertia) at x (m)."""
        if name not in _PROPERTY_NAMES:
            raise ValueError(f"name must be one of {_PROPERTY_NAMES}, got {name!r}")
        value = getattr(self, name)
        x = np.asarray(x, dtype=np.float64)
        if callable(value):
            out = np.broadcast_to(np.asarray(value(x), dtype=np.float64), x.shape).copy()
            if not np.all(np.isfinite(out)) or (out.size and np.min(out) <= 0.0):
                bad = out[~np.isfinite(out) | (out <= 0.0)][0]
                raise ValueError(
                    f"{name}(x) must be > 0 and finite along the bridge, got {float(bad)!r}"
                )
            return out
        return np.full(x.shape, float(value))

    def is_uniform(self) -> bool:
        """True when all four section properties are constants."""
        return not any(callable(getattr(self, n)) for n in _PROPERTY_NAMES)

    def modal_basis(self, n_modes: int, quad_points: int | None = None) -> ModalBasis:
        """Return the modified beam vibration functions with ``n_modes`` terms."""
        return ModalBasis(self, n_modes, quad_points)

    def __repr__(self) -> str:
        def show(v: Property) -> str:
            return f"<function {getattr(v, '__name__', 'callable')}>" if callable(v) else f"{v:g}"

        props = ", ".join(f"{n}={show(getattr(self, n))}" for n in _PROPERTY_NAMES)
        return f"Bridge(spans={list(self.spans)}, {props})"


def _span_gauss_points(supports: NDArray[np.float64], npts: int) -> NDArray[np.float64]:
    xg, _ = np.polynomial.legendre.leggauss(npts)
    a, b = supports[:-1, None], supports[1:, None]
    return (0.5 * (b - a) * xg[None, :] + 0.5 * (a + b)).ravel()


class ModalBasis:
    """The ``n`` modified beam vibration functions of a bridge, with generalised matrices.

    Parameters
    ----------
    bridge : Bridge
        The beam.
    n_modes : int
        Number of terms n (>= 1).
    quad_points : int, optional
        Gauss–Legendre points per span; default ``max(40, 4 n + 24)``, which integrates the
        uniform-section matrices to machine precision for any practical n.

    Attributes
    ----------
    mass : ndarray, shape (n, n)
        Generalised mass m_ij (eq. 16), kg.
    stiffness : ndarray, shape (n, n)
        Generalised stiffness k_ij (eq. 17), N/m.
    """

    def __init__(self, bridge: Bridge, n_modes: int, quad_points: int | None = None) -> None:
        self.bridge = bridge
        self.n_modes = check_int("n_modes", n_modes, minimum=1)
        if quad_points is None:
            quad_points = max(40, 4 * self.n_modes + 24)
        self.quad_points = check_int("quad_points", quad_points, minimum=4)
        L = bridge.length
        self._k = np.arange(1, self.n_modes + 1) * np.pi / L  # wavenumbers iπ/L, 1/m
        knots = bridge.supports
        values = np.zeros((knots.size, self.n_modes))
        values[1:-1, :] = -np.sin(np.outer(knots[1:-1], self._k))
        self._spline: CubicSpline | None = None
        if knots.size > 2:
            self._spline = CubicSpline(knots, values, bc_type="natural", axis=0)

    def phi(self, x: Any, derivative: int = 0) -> NDArray[np.float64]:
        """Evaluate Φ_i or a derivative at abscissae x.

        Parameters
        ----------
        x : array_like, shape (m,)
            Positions along the beam, m; values outside [0, L] give 0 (off the bridge).
        derivative : {0, 1, 2}
            Order of the x-derivative.

        Returns
        -------
        ndarray, shape (m, n)
            Φ_i^(derivative)(x_j) in units of 1/m**derivative.
        """
        if derivative not in (0, 1, 2):
            raise ValueError(f"derivative must be 0, 1 or 2, got {show(derivative)}")
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        L = self.bridge.length
        inside = (x >= 0.0) & (x <= L)
        xc = np.clip(x, 0.0, L)
        arg = np.outer(xc, self._k)
        if derivative == 0:
            out = np.sin(arg)
        elif derivative == 1:
            out = np.cos(arg) * self._k
        else:
            out = -np.sin(arg) * self._k**2
        if self._spline is not None:
            out = out + self._spline(xc, nu=derivative)
        out[~inside] = 0.0
        return out

    @cached_property
    def _quadrature(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        xg, wg = np.polynomial.legendre.leggauss(self.quad_points)
        s = self.bridge.supports
        a, b = s[:-1, None], s[1:, None]
        x = (0.5 * (b - a) * xg[None, :] + 0.5 * (a + b)).ravel()
        w = (0.5 * (b - a) * wg[None, :]).ravel()
        return x, w

    @cached_property
    def mass(self) -> NDArray[np.float64]:
        x, w = self._quadrature
        rho_a = self.bridge.section("density", x) * self.bridge.section("area", x)
        p = self.phi(x)
        m: NDArray[np.float64] = (p * (w * rho_a)[:, None]).T @ p
        return 0.5 * (m + m.T)

    @cached_property
    def stiffness(self) -> NDArray[np.float64]:
        x, w = self._quadrature
        ei = self.bridge.section("E", x) * self.bridge.section("inertia", x)
        p2 = self.phi(x, 2)
        k: NDArray[np.float64] = (p2 * (w * ei)[:, None]).T @ p2
        return 0.5 * (k + k.T)

    @cached_property
    def eigen(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Ritz eigenpairs: (ω² ascending, shape (n,); Ψ mass-normalised, shape (n, n)).

        ``Ψᵀ m Ψ = I`` and ``Ψᵀ k Ψ = diag(ω²)``; the Ritz mode shapes are ``Φ(x) @ Ψ``.

        Raises
        ------
        ValueError
            When the eigenproblem is meaningless: generalised matrices or ω² not finite,
            ω² not positive or below ``tiny / eps`` ≈ 1e-292 rad²/s² (it has lost its digits to
            underflow, e.g. E = 1e-300 Pa), the eigensolver fails, or the Ritz vectors are
            not mass-orthonormal to :data:`ORTHONORMALITY_TOL` (the modified vibration
            functions have become numerically dependent: too many modes for this bridge).
        """
        n = self.n_modes
        advice = f"check E, inertia, density and area of the bridge and n_modes = {n}"
        m, k = self.mass, self.stiffness
        if not (np.isfinite(m).all() and np.isfinite(k).all()):
            raise ValueError(
                f"the generalised mass or stiffness matrix of {n} modes is not finite "
                f"(overflow); {advice}"
            )
        try:
            w2, psi = eigh(k, m)
        except np.linalg.LinAlgError as exc:
            raise ValueError(
                f"n_modes = {n} is too many for this bridge: the modified vibration functions "
                f"are numerically dependent (eigensolver: {' '.join(str(exc).split())})"
            ) from exc
        if not np.isfinite(w2).all() or w2[0] < _OMEGA2_MIN:
            raise ValueError(
                f"Ritz frequencies are zero, not finite or lost to underflow (lowest ω² = "
                f"{float(w2[0]):g} rad²/s², must be >= {_OMEGA2_MIN:.3g}; frequency "
                f"{np.sqrt(max(float(w2[0]), 0.0)) / (2 * np.pi):g} Hz); {advice}"
            )
        err = float(np.abs(psi.T @ m @ psi - np.eye(n)).max())
        if not err <= ORTHONORMALITY_TOL:
            raise ValueError(
                f"n_modes = {n} is too many for this bridge: the Ritz vectors are mass-"
                f"orthonormal only to {err:.2g} (tolerance {ORTHONORMALITY_TOL:g}); use fewer "
                "modes"
            )
        return w2, psi

    def frequencies(self) -> NDArray[np.float64]:
        """Ritz natural frequencies in Hz, ascending, shape (n,)."""
        w2, _ = self.eigen
        return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi)


def modal_frequencies(bridge: Bridge, n_modes: int) -> NDArray[np.float64]:
    """Ritz natural frequencies of ``bridge`` with ``n_modes`` modified vibration functions.

    Parameters
    ----------
    bridge : Bridge
        The beam.
    n_modes : int
        Number of terms n (>= 1).

    Returns
    -------
    ndarray, shape (n_modes,)
        Natural frequencies in Hz, ascending. They converge from above to the exact
        continuous-beam frequencies as ``n_modes`` grows.
    """
    if not isinstance(bridge, Bridge):
        raise ValueError(f"bridge must be a vehid.Bridge, got {type(bridge).__name__}")
    return bridge.modal_basis(n_modes).frequencies()


def _check_stations(stations: Any, bridge: Bridge) -> NDArray[np.float64]:
    arr = as_finite_array("stations", stations)
    arr = np.atleast_1d(arr)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(
            f"stations must be a non-empty list of positions in m, got {show(stations)}"
        )
    L = bridge.length
    for i, x in enumerate(arr):
        if not 0.0 < x < L:
            raise ValueError(f"stations[{i}] must lie inside the bridge (0, {L:g}) m, got {x:g}")
        d = np.min(np.abs(bridge.supports - x))
        if d < 1e-9 * L:
            raise ValueError(
                f"stations[{i}] = {x:g} m lies on a support, where the deflection is zero; "
                "choose a position inside a span"
            )
    if np.unique(arr).size != arr.size:
        dup = arr[np.flatnonzero(np.diff(np.sort(arr)) == 0)[0]]
        raise ValueError(f"stations must be distinct, got {dup:g} m twice")
    return arr
