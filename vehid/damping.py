r"""Viscous damping of the bridge: modal ratios or Rayleigh damping (one definition).

In the Ritz (modal) coordinates η of :mod:`vehid.solver` (:math:`q = \Psi\eta`,
:math:`\Psi^T m\Psi = I`, :math:`\Psi^T k\Psi = \Omega^2`) a damped bare beam obeys

.. math:: \ddot\eta_j + 2\zeta_j\omega_j\dot\eta_j + \omega_j^2\eta_j = (\text{loads})_j ,

i.e. the damping matrix is :math:`\mathrm{diag}(2\zeta_j\omega_j)` in η and
:math:`C = \Psi^{-T}\mathrm{diag}(2\zeta_j\omega_j)\Psi^{-1} = m\Psi\,\mathrm{diag}(2\zeta_j
\omega_j)\,\Psi^Tm` in the generalised coordinates q. Two ways to give the ratios
:math:`\zeta_j`:

* **modal**: one ratio for every mode, or one per mode (as many as the scenario's modes);
* **Rayleigh**: :math:`C = \alpha m + \beta k`, diagonal in η with :math:`2\zeta_j\omega_j =
  \alpha + \beta\omega_j^2`, i.e. :math:`\zeta(\omega) = \alpha/(2\omega) + \beta\omega/2`; α and
  β are chosen so that :math:`\zeta(\omega_1) = \zeta_1`, :math:`\zeta(\omega_2) = \zeta_2` at
  two frequencies :math:`\omega_i = 2\pi f_i`:

  .. math::

      \alpha = \frac{2\omega_1\omega_2(\zeta_1\omega_2 - \zeta_2\omega_1)}
                    {\omega_2^2 - \omega_1^2},\qquad
      \beta = \frac{2(\zeta_2\omega_2 - \zeta_1\omega_1)}{\omega_2^2 - \omega_1^2}.

No damping (``Scenario.damping = None``) is the paper's undamped beam.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validation import check_number, show

__all__ = ["BridgeDamping"]

_KINDS = ("modal", "rayleigh")


def _check_ratio(name: str, value: Any) -> float:
    out = check_number(name, value, nonnegative=True)
    if not out < 1.0:
        raise ValueError(f"{name} must be in [0, 1) (a damping ratio), got {out!r}")
    return out


@dataclass(frozen=True)
class BridgeDamping:
    """Viscous damping of the bridge (module docstring).

    Build it with :meth:`modal` or :meth:`rayleigh`.

    Parameters
    ----------
    kind : {"modal", "rayleigh"}
        How the ratios are given.
    ratios : tuple of float
        Damping ratios ζ, each in [0, 1): for ``"modal"`` one value (every mode) or one per mode;
        for ``"rayleigh"`` (ζ1, ζ2) at the two frequencies.
    frequencies : tuple of float
        ``"rayleigh"`` only: (f1, f2), Hz, > 0 and distinct; empty for ``"modal"``.

    Raises
    ------
    ValueError
        For a bad field, or Rayleigh inputs that give a negative α or β (a negative damping
        ratio at some frequency).
    """

    kind: str
    ratios: tuple[float, ...]
    frequencies: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"damping kind must be one of {list(_KINDS)}, got {show(self.kind)}")
        try:
            raw = tuple(np.atleast_1d(np.asarray(self.ratios, dtype=object)).tolist())
        except TypeError as exc:  # pragma: no cover - asarray of object accepts anything
            raise ValueError(f"damping ratios must be numbers, got {show(self.ratios)}") from exc
        if not raw:
            raise ValueError("damping ratios must contain at least one value, got []")
        ratios = tuple(_check_ratio(f"damping ratios[{i}]", z) for i, z in enumerate(raw))
        freqs = tuple(np.atleast_1d(np.asarray(self.frequencies, dtype=object)).tolist())
        if self.kind == "modal":
            if freqs:
                raise ValueError(
                    "damping frequencies are for kind 'rayleigh' only, got "
                    f"{show(self.frequencies)}"
                )
        else:
            if len(ratios) != 2 or len(freqs) != 2:
                raise ValueError(
                    f"rayleigh damping needs two ratios and two frequencies, got ratios "
                    f"{show(self.ratios)} and frequencies {show(self.frequencies)}"
                )
            freqs = tuple(
                check_number(f"damping frequencies[{i}]", f, positive=True)
                for i, f in enumerate(freqs)
            )
            if freqs[0] == freqs[1]:
                raise ValueError(
                    f"rayleigh damping frequencies must be distinct, got {freqs[0]:g} Hz twice"
                )
        object.__setattr__(self, "ratios", ratios)
        object.__setattr__(self, "frequencies", freqs)
        if self.kind == "rayleigh":
            a, b = self.rayleigh_coefficients
            if a < 0.0 or b < 0.0:
                raise ValueError(
                    f"rayleigh damping (f = {freqs[0]:g}, {freqs[1]:g} Hz, zeta = "
                    f"{ratios[0]:g}, {ratios[1]:g}) gives alpha = {a:g} 1/s, beta = {b:g} s; "
                    "both must be >= 0 (else some frequency has a negative damping ratio)"
                )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def modal(cls, ratios: float | Sequence[float]) -> BridgeDamping:
        """Modal damping: one ratio ζ for every mode, or one per mode (in [0, 1))."""
        vals = np.atleast_1d(np.asarray(ratios, dtype=object)).tolist()
        return cls("modal", tuple(vals))

    @classmethod
    def rayleigh(cls, f1: float, f2: float, zeta1: float, zeta2: float) -> BridgeDamping:
        """Rayleigh damping C = αm + βk with ζ(2πf1) = zeta1 and ζ(2πf2) = zeta2 (f in Hz)."""
        return cls("rayleigh", (zeta1, zeta2), (f1, f2))

    # ------------------------------------------------------------------ values
    @property
    def rayleigh_coefficients(self) -> tuple[float, float]:
        """(α 1/s, β s) of C = αm + βk (``"rayleigh"`` only)."""
        if self.kind != "rayleigh":
            raise ValueError(f"rayleigh_coefficients needs kind 'rayleigh', got {self.kind!r}")
        w1, w2 = (2.0 * np.pi * f for f in self.frequencies)
        z1, z2 = self.ratios
        den = w2 * w2 - w1 * w1
        return (2.0 * w1 * w2 * (z1 * w2 - z2 * w1) / den, 2.0 * (z2 * w2 - z1 * w1) / den)

    def check_modes(self, n_modes: int) -> None:
        """Raise a ValueError when per-mode ratios do not match ``n_modes``."""
        if self.kind == "modal" and len(self.ratios) not in (1, n_modes):
            raise ValueError(
                f"damping ratios must be one value or one per mode ({n_modes}), got "
                f"{len(self.ratios)} values"
            )

    def modal_ratios(self, omega: Any) -> NDArray[np.float64]:
        """Damping ratio ζ_j of each mode.

        Parameters
        ----------
        omega : array_like, shape (n,)
            Circular frequencies ω_j of the modes, rad/s, > 0, ascending (the scenario's
            Ritz frequencies).

        Returns
        -------
        ndarray, shape (n,)
        """
        w = np.asarray(omega, dtype=np.float64)
        if self.kind == "rayleigh":
            a, b = self.rayleigh_coefficients
            return a / (2.0 * w) + 0.5 * b * w
        self.check_modes(w.size)
        return np.broadcast_to(np.asarray(self.ratios), w.shape).astype(np.float64)

    def modal_damping(self, omega2: Any) -> NDArray[np.float64]:
        """2 ζ_j ω_j of each mode (the diagonal of the damping matrix in η), 1/s.

        Parameters
        ----------
        omega2 : array_like, shape (n,)
            ω_j², rad²/s².

        Returns
        -------
        ndarray, shape (n,)
        """
        w = np.sqrt(np.asarray(omega2, dtype=np.float64))
        if self.kind == "rayleigh":
            a, b = self.rayleigh_coefficients
            return a + b * np.asarray(omega2, dtype=np.float64)
        return 2.0 * self.modal_ratios(w) * w

    def describe(self) -> str:
        """One line, e.g. ``modal zeta = 0.02`` or ``rayleigh zeta = 0.02, 0.03 at f = ...``."""
        z = ", ".join(f"{r:g}" for r in self.ratios)
        if self.kind == "modal":
            return f"modal zeta = {z}"
        f = ", ".join(f"{x:g}" for x in self.frequencies)
        return f"rayleigh zeta = {z} at f = {f} Hz"
