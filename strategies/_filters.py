r"""Extended and unscented Kalman filters in filterpy's style (without depending on filterpy).

:class:`EKF` keeps filterpy's attribute names (``x, P, F, Q, R, H, K, y, S, SI``, ``x_prior``,
``P_prior``, ``x_post``, ``P_post``) and its calls ``predict()`` / ``update(z, HJacobian, Hx)``.
``predict`` takes an optional nonlinear transition ``fx(x)`` and either its Jacobian
``FJacobian(x)`` or an explicit ``F`` (default: the attribute ``self.F``, i.e. the linear
filter). The covariance update is Joseph's form

.. math:: P = (I - KH) P (I - KH)^T + K R K^T,

which keeps ``P`` symmetric positive semi-definite for any gain; both filters also symmetrise
``P`` after each step, so rounding cannot make it unsymmetric.

:class:`UKF` uses Van der Merwe's scaled sigma points (:class:`MerweScaledSigmaPoints`:
``alpha, beta, kappa``). Unlike filterpy's per-point functions, its ``fx`` and ``hx`` act on a
*batch* of sigma points (shape ``(2 n + 1, dim_x)``), which is how the vehicle model is
vectorised. ``update`` redraws the sigma points from the predicted mean and covariance (so the
process noise reaches the measurement space; filterpy fixed the same point in its PR #192),
which makes the UKF identical to the Kalman filter on linear Gaussian problems.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from vehid._validation import as_finite_array, check_int, check_number

__all__ = [
    "EKF",
    "UKF",
    "MerweScaledSigmaPoints",
    "cholesky_sqrt",
    "finite_difference_jacobian",
    "psd_sqrt",
    "unscented_transform",
]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------------- helpers
def _symmetrise(P: Array) -> Array:
    return 0.5 * (P + P.T)


def _matrix(name: str, value: Any, shape: tuple[int, int]) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = arr * np.eye(shape[0]) if shape[0] == shape[1] else arr
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _vector(name: str, value: Any, size: int) -> Array:
    arr = np.asarray(value, dtype=np.float64).reshape(-1) if np.ndim(value) <= 1 else None
    if arr is None or arr.size != size:
        raise ValueError(f"{name} must have shape ({size},), got {np.shape(value)}")
    return arr


def _gain(PHT: Array, S: Array) -> tuple[Array, Array]:
    """Kalman gain ``PHT S^-1`` and ``S^-1`` (S symmetric positive definite expected)."""
    SI = np.asarray(np.linalg.inv(S), dtype=np.float64)
    return PHT @ SI, SI


def cholesky_sqrt(P: Array) -> Array:
    """Upper Cholesky factor U with ``U.T @ U = P`` (filterpy's default square root).

    Raises
    ------
    numpy.linalg.LinAlgError
        If P is not positive definite.
    """
    try:
        return scipy.linalg.cholesky(P, lower=False)
    except scipy.linalg.LinAlgError as exc:
        raise np.linalg.LinAlgError(f"P is not positive definite: {exc}") from exc


def psd_sqrt(P: Array) -> Array:
    """Symmetric-eigen square root U with ``U.T @ U = P`` for a positive *semi*-definite P.

    The eigen-decomposition is taken of the scaled matrix ``D^-1 P D^-1`` with
    ``D = sqrt(diag P)`` (ones where the diagonal is zero), so that state components of very
    different magnitudes (and exact zeros) cost neither accuracy nor time (subnormal numbers);
    negative eigenvalues (rounding) are set to zero.
    """
    Ps = _symmetrise(np.asarray(P, dtype=np.float64))
    d = np.sqrt(np.clip(np.diag(Ps), 0.0, None))
    d[d == 0.0] = 1.0
    w, V = np.linalg.eigh(Ps / np.outer(d, d))
    return (np.sqrt(np.clip(w, 0.0, None))[:, None] * V.T) * d[None, :]


def finite_difference_jacobian(
    f: Callable[[Array], Array], x: Any, steps: Any
) -> tuple[Array, Array]:
    """Forward-difference Jacobian of a batched function, with one batched call.

    Parameters
    ----------
    f : callable
        ``f(X) -> Y`` for a batch ``X`` of shape (m, n) giving (m, p).
    x : array_like, shape (n,)
        Point of linearisation.
    steps : array_like, shape (n,) or scalar
        Perturbation of each component (non-zero).

    Returns
    -------
    fx : ndarray, shape (p,)
        ``f(x)``.
    J : ndarray, shape (p, n)
        ``J[:, i] = (f(x + steps_i e_i) - f(x)) / steps_i``.
    """
    x0 = as_finite_array("x", x, ndim=1)
    h = np.broadcast_to(np.asarray(steps, dtype=np.float64), x0.shape)
    if not np.all(np.isfinite(h)) or np.any(h == 0.0):
        raise ValueError(f"steps must be finite and non-zero, got {h!r}")
    X = np.tile(x0, (x0.size + 1, 1))
    X[1 + np.arange(x0.size), np.arange(x0.size)] += h
    Y = np.asarray(f(X), dtype=np.float64)
    if Y.ndim != 2 or Y.shape[0] != X.shape[0]:
        raise ValueError(f"f must return shape ({X.shape[0]}, p) for a batch, got {Y.shape}")
    return Y[0], ((Y[1:] - Y[0]) / h[:, None]).T


# ---------------------------------------------------------------------------------- EKF
class EKF:
    """Extended Kalman filter (filterpy's ``ExtendedKalmanFilter`` interface).

    Parameters
    ----------
    dim_x : int
        State dimension n.
    dim_z : int
        Measurement dimension p.

    Attributes
    ----------
    x : ndarray, shape (n,)
        State estimate.
    P : ndarray, shape (n, n)
        State covariance.
    F : ndarray, shape (n, n)
        Transition matrix / Jacobian used by the last ``predict``.
    Q : ndarray, shape (n, n)
        Process noise covariance.
    R : ndarray, shape (p, p)
        Measurement noise covariance.
    H : ndarray, shape (p, n)
        Measurement Jacobian of the last ``update``.
    K : ndarray, shape (n, p)
        Kalman gain of the last ``update``.
    y : ndarray, shape (p,)
        Innovation ``z - h(x_prior)`` of the last ``update``.
    S, SI : ndarray, shape (p, p)
        Innovation covariance and its inverse.
    x_prior, P_prior, x_post, P_post : ndarray
        Copies after the last ``predict`` and ``update``.
    """

    def __init__(self, dim_x: int, dim_z: int) -> None:
        self.dim_x = check_int("dim_x", dim_x, minimum=1)
        self.dim_z = check_int("dim_z", dim_z, minimum=1)
        n, p = self.dim_x, self.dim_z
        self.x: Array = np.zeros(n)
        self.P: Array = np.eye(n)
        self.F: Array = np.eye(n)
        self.Q: Array = np.eye(n)
        self.R: Array = np.eye(p)
        self.H: Array = np.zeros((p, n))
        self.K: Array = np.zeros((n, p))
        self.y: Array = np.zeros(p)
        self.S: Array = np.zeros((p, p))
        self.SI: Array = np.zeros((p, p))
        self._I = np.eye(n)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()

    def predict(
        self,
        fx: Callable[..., Any] | None = None,
        FJacobian: Callable[..., Any] | None = None,
        F: Any = None,
        fx_args: tuple[Any, ...] = (),
    ) -> None:
        """Propagate the estimate: ``x = fx(x)`` (or ``F x``), ``P = F P F^T + Q``.

        Parameters
        ----------
        fx : callable, optional
            Nonlinear transition ``fx(x, *fx_args) -> x_new`` (shape (n,)). Default ``F @ x``.
        FJacobian : callable, optional
            ``FJacobian(x, *fx_args) -> F`` at the current (prior-to-predict) estimate.
        F : array_like, shape (n, n), optional
            Explicit Jacobian (takes precedence over ``FJacobian``). Without either, the
            attribute ``self.F`` is used.
        fx_args : tuple
            Extra arguments of ``fx`` and ``FJacobian``.
        """
        n = self.dim_x
        if F is not None:
            Fm = _matrix("F", F, (n, n))
        elif FJacobian is not None:
            Fm = _matrix("FJacobian(x)", FJacobian(self.x, *fx_args), (n, n))
        else:
            Fm = _matrix("F", self.F, (n, n))
        self.F = Fm
        Q = _matrix("Q", self.Q, (n, n))
        x_new = _vector("fx(x)", fx(self.x, *fx_args), n) if fx is not None else Fm @ self.x
        self.x = x_new
        self.P = _symmetrise(Fm @ self.P @ Fm.T + Q)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def update(
        self,
        z: Any,
        HJacobian: Callable[..., Any],
        Hx: Callable[..., Any],
        R: Any = None,
        args: tuple[Any, ...] = (),
        hx_args: tuple[Any, ...] = (),
        residual: Callable[[Array, Array], Array] = np.subtract,
    ) -> None:
        """Measurement update with Joseph's covariance form.

        Parameters
        ----------
        z : array_like, shape (p,) or None
            Measurement; ``None`` skips the update (copies the prior to the posterior).
        HJacobian : callable
            ``HJacobian(x, *args) -> H`` of shape (p, n).
        Hx : callable
            ``Hx(x, *hx_args) -> h(x)`` of shape (p,).
        R : array_like or scalar, optional
            Measurement covariance for this update (default ``self.R``).
        args, hx_args : tuple
            Extra arguments of ``HJacobian`` and ``Hx``.
        residual : callable
            ``residual(z, h(x))`` (default subtraction).
        """
        n, p = self.dim_x, self.dim_z
        if z is None:
            self.x_post, self.P_post = self.x.copy(), self.P.copy()
            return
        zz = _vector("z", z, p)
        Rm = _matrix("R", self.R if R is None else R, (p, p))
        H = _matrix("HJacobian(x)", HJacobian(self.x, *args), (p, n))
        PHT = self.P @ H.T
        self.S = _symmetrise(H @ PHT + Rm)
        self.K, self.SI = _gain(PHT, self.S)
        self.H = H
        self.y = _vector("residual", residual(zz, _vector("Hx(x)", Hx(self.x, *hx_args), p)), p)
        self.x = self.x + self.K @ self.y
        I_KH = self._I - self.K @ H
        self.P = _symmetrise(I_KH @ self.P @ I_KH.T + self.K @ Rm @ self.K.T)
        self.x_post, self.P_post = self.x.copy(), self.P.copy()

    @property
    def nis(self) -> float:
        """Normalised innovation squared ``y^T S^-1 y`` of the last update."""
        return float(self.y @ self.SI @ self.y)


# ---------------------------------------------------------------------------------- UKF
class MerweScaledSigmaPoints:
    """Van der Merwe's scaled sigma points (2 n + 1 of them) and their weights.

    Parameters
    ----------
    n : int
        State dimension.
    alpha : float
        Spread, > 0 (small alpha: points close to the mean).
    beta : float
        Prior knowledge of the distribution (2 is optimal for a Gaussian), >= 0.
    kappa : float
        Secondary scaling (often 0 or 3 - n); ``n + lambda`` must be > 0.
    sqrt_method : callable, optional
        ``sqrt_method(P) -> U`` with ``U.T @ U = P``; default :func:`cholesky_sqrt`.

    Attributes
    ----------
    Wm, Wc : ndarray, shape (2 n + 1,)
        Mean and covariance weights.

    Notes
    -----
    ``lambda = alpha² (n + kappa) - n``; ``Wm_0 = lambda / (n + lambda)``,
    ``Wc_0 = Wm_0 + 1 - alpha² + beta``, ``Wm_i = Wc_i = 1 / (2 (n + lambda))``; the points are
    ``x``, ``x + U_i`` and ``x - U_i`` with ``U = sqrt((n + lambda) P)`` (rows).
    """

    def __init__(
        self,
        n: int,
        alpha: float,
        beta: float,
        kappa: float,
        sqrt_method: Callable[[Array], Array] | None = None,
    ) -> None:
        self.n = check_int("n", n, minimum=1)
        self.alpha = check_number("alpha", alpha, positive=True)
        self.beta = check_number("beta", beta, nonnegative=True)
        self.kappa = check_number("kappa", kappa)
        lam = self.alpha**2 * (self.n + self.kappa) - self.n
        if self.n + lam <= 0.0:
            raise ValueError(
                f"alpha and kappa must give n + lambda = alpha² (n + kappa) > 0, got "
                f"alpha={self.alpha!r}, kappa={self.kappa!r} for n={self.n}"
            )
        self.lam = lam
        self.sqrt = cholesky_sqrt if sqrt_method is None else sqrt_method
        c = 0.5 / (self.n + lam)
        self.Wm = np.full(2 * self.n + 1, c)
        self.Wc = np.full(2 * self.n + 1, c)
        self.Wm[0] = lam / (self.n + lam)
        self.Wc[0] = lam / (self.n + lam) + 1.0 - self.alpha**2 + self.beta

    @property
    def num_sigmas(self) -> int:
        return 2 * self.n + 1

    def sigma_points(self, x: Any, P: Any) -> Array:
        """Sigma points of mean ``x`` (shape (n,)) and covariance ``P``; shape (2 n + 1, n)."""
        xv = _vector("x", x, self.n)
        Pm = _matrix("P", P, (self.n, self.n))
        U = self.sqrt((self.n + self.lam) * Pm)
        return np.vstack([xv, xv + U, xv - U])


def unscented_transform(
    sigmas: Array, Wm: Array, Wc: Array, noise_cov: Array | None = None
) -> tuple[Array, Array]:
    """Weighted mean (shape (d,)) and covariance (shape (d, d)) of transformed sigma points."""
    mean = Wm @ sigmas
    dev = sigmas - mean
    cov = (dev * Wc[:, None]).T @ dev
    if noise_cov is not None:
        cov = cov + noise_cov
    return mean, _symmetrise(cov)


class UKF:
    """Unscented Kalman filter with Van der Merwe's scaled sigma points.

    Parameters
    ----------
    dim_x, dim_z : int
        State and measurement dimensions.
    alpha, beta, kappa : float
        Sigma-point parameters (see :class:`MerweScaledSigmaPoints`).
    fx : callable, optional
        Default batched transition ``fx(sigmas, *args) -> sigmas_f`` (shape (m, dim_x)).
    hx : callable, optional
        Default batched measurement ``hx(sigmas, *args) -> (m, dim_z)``.
    sqrt_method : callable, optional
        Matrix square root for the sigma points (default Cholesky; :func:`psd_sqrt` accepts
        singular covariances).

    Attributes
    ----------
    x, P, Q, R, K, y, S, SI : ndarray
        As in :class:`EKF`.
    sigmas_f : ndarray, shape (2 n + 1, n)
        Sigma points after the last ``predict``.
    sigmas_h : ndarray, shape (2 n + 1, p)
        Sigma points of the last ``update`` in measurement space.
    points : MerweScaledSigmaPoints
    x_prior, P_prior, x_post, P_post : ndarray
    """

    def __init__(
        self,
        dim_x: int,
        dim_z: int,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        fx: Callable[..., Any] | None = None,
        hx: Callable[..., Any] | None = None,
        sqrt_method: Callable[[Array], Array] | None = None,
    ) -> None:
        self.dim_x = check_int("dim_x", dim_x, minimum=1)
        self.dim_z = check_int("dim_z", dim_z, minimum=1)
        self.points = MerweScaledSigmaPoints(self.dim_x, alpha, beta, kappa, sqrt_method)
        n, p = self.dim_x, self.dim_z
        self.fx, self.hx = fx, hx
        self.x: Array = np.zeros(n)
        self.P: Array = np.eye(n)
        self.Q: Array = np.eye(n)
        self.R: Array = np.eye(p)
        self.K: Array = np.zeros((n, p))
        self.y: Array = np.zeros(p)
        self.S: Array = np.zeros((p, p))
        self.SI: Array = np.zeros((p, p))
        self.sigmas_f: Array = np.zeros((self.points.num_sigmas, n))
        self.sigmas_h: Array = np.zeros((self.points.num_sigmas, p))
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()

    def _batch(self, name: str, out: Any, width: int) -> Array:
        arr = np.asarray(out, dtype=np.float64)
        shape = (self.points.num_sigmas, width)
        if arr.shape != shape:
            raise ValueError(f"{name} must return shape {shape} for the sigma points, got "
                             f"{arr.shape}")
        return arr

    def predict(self, fx: Callable[..., Any] | None = None, fx_args: tuple[Any, ...] = ()) -> None:
        """Unscented prediction through the batched transition ``fx`` (default ``self.fx``)."""
        f = fx if fx is not None else self.fx
        if f is None:
            raise ValueError("fx must be given to predict() or to the constructor, got None")
        n = self.dim_x
        sigmas = self.points.sigma_points(self.x, self.P)
        self.sigmas_f = self._batch("fx", f(sigmas, *fx_args), n)
        Q = _matrix("Q", self.Q, (n, n))
        self.x, self.P = unscented_transform(self.sigmas_f, self.points.Wm, self.points.Wc, Q)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def update(
        self,
        z: Any,
        hx: Callable[..., Any] | None = None,
        R: Any = None,
        hx_args: tuple[Any, ...] = (),
    ) -> None:
        """Unscented update with measurement ``z`` (shape (p,); ``None`` skips it).

        The sigma points are redrawn from the predicted ``x, P`` (process noise included).
        """
        h = hx if hx is not None else self.hx
        if h is None:
            raise ValueError("hx must be given to update() or to the constructor, got None")
        if z is None:
            self.x_post, self.P_post = self.x.copy(), self.P.copy()
            return
        p = self.dim_z
        zz = _vector("z", z, p)
        Rm = _matrix("R", self.R if R is None else R, (p, p))
        sig = self.points.sigma_points(self.x, self.P)
        self.sigmas_h = self._batch("hx", h(sig, *hx_args), p)
        Wm, Wc = self.points.Wm, self.points.Wc
        zp, self.S = unscented_transform(self.sigmas_h, Wm, Wc, Rm)
        Pxz = ((sig - self.x) * Wc[:, None]).T @ (self.sigmas_h - zp)
        self.K, self.SI = _gain(Pxz, self.S)
        self.y = zz - zp
        self.x = self.x + self.K @ self.y
        self.P = _symmetrise(self.P - self.K @ self.S @ self.K.T)
        self.x_post, self.P_post = self.x.copy(), self.P.copy()

    @property
    def nis(self) -> float:
        """Normalised innovation squared ``y^T S^-1 y`` of the last update."""
        return float(self.y @ self.SI @ self.y)
