"""An independent Hermite-cubic finite-element Bernoulli–Euler beam, used only by the tests.

Nothing here imports vehid: the physics tests compare vehid's Ritz model (modified beam vibration
functions) against this textbook discretisation. Each element carries the deflection ``w`` and
the slope ``w'`` at its two nodes (cubic Hermite shape functions, C¹ across elements); the
stiffness ``∫ EI N''ᵀ N'' dx`` and the consistent mass ``∫ ρA Nᵀ N dx`` are integrated by
Gauss–Legendre quadrature, so section properties may vary along the beam. Supports are pinned:
``w = 0`` at every support node, slopes free.

Sign convention: deflection upward positive, like vehid; a downward point force gives a
negative deflection.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigh

__all__ = ["FEBeam", "Section", "hermite_shape"]

Section = float | Callable[[NDArray[np.float64]], Any]


def _evaluate(prop: Section, x: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    """Evaluate a constant or callable section property on ``x`` (any shape)."""
    out = prop(x) if callable(prop) else prop
    arr = np.broadcast_to(np.asarray(out, dtype=np.float64), x.shape)
    if not np.all(np.isfinite(arr)) or np.min(arr) <= 0.0:
        raise ValueError(f"{name} must be positive and finite along the beam, got {arr!r}")
    return arr


def hermite_shape(
    xi: NDArray[np.float64], h: NDArray[np.float64] | float, derivative: int = 0
) -> NDArray[np.float64]:
    """Cubic Hermite shape functions of an element of length h (or their x-derivatives).

    Parameters
    ----------
    xi : ndarray, shape (g,)
        Local coordinates in [0, 1].
    h : float or ndarray, shape (e,)
        Element length(s), m.
    derivative : {0, 1, 2}
        Order of the derivative with respect to the physical coordinate x.

    Returns
    -------
    ndarray, shape (e, g, 4)
        ``N_a(xi)`` for the dofs (w_left, w'_left, w_right, w'_right), in units of
        ``1/m**derivative`` for the deflection dofs and ``m/m**derivative`` for the slope dofs.
        With scalar ``h`` the leading axis has length 1.
    """
    if derivative not in (0, 1, 2):
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")
    xi = np.asarray(xi, dtype=np.float64)[None, :]
    h = np.atleast_1d(np.asarray(h, dtype=np.float64))[:, None]
    if derivative == 0:
        cols = (
            1 - 3 * xi**2 + 2 * xi**3,
            h * (xi - 2 * xi**2 + xi**3),
            3 * xi**2 - 2 * xi**3,
            h * (-(xi**2) + xi**3),
        )
    elif derivative == 1:
        cols = (
            (-6 * xi + 6 * xi**2) / h,
            1 - 4 * xi + 3 * xi**2,
            (6 * xi - 6 * xi**2) / h,
            -2 * xi + 3 * xi**2,
        )
    else:
        cols = (
            (-6 + 12 * xi) / h**2,
            (-4 + 6 * xi) / h,
            (6 - 12 * xi) / h**2,
            (-2 + 6 * xi) / h,
        )
    return np.stack([np.broadcast_to(c, np.broadcast(xi, h).shape) for c in cols], axis=-1)


class FEBeam:
    """Continuous beam on pinned point supports, discretised with Hermite-cubic elements.

    Parameters
    ----------
    supports : sequence of float, shape (P+1,)
        Support abscissae, m, strictly increasing; the first and last are the beam ends.
    EI : float or callable
        Bending stiffness E·I, N·m², constant or a function of x (m, ndarray) -> ndarray.
    rho_a : float or callable
        Mass per unit length ρ·A, kg/m, constant or a function of x.
    elements_per_span : int
        Number of equal elements in each span (>= 1).
    n_gauss : int
        Gauss–Legendre points per element (>= 3; 3 integrates the uniform matrices exactly).

    Attributes
    ----------
    nodes : ndarray, shape (n_nodes,)
        Node abscissae, m; every support is a node.
    stiffness, mass : ndarray, shape (2 n_nodes, 2 n_nodes)
        Assembled matrices before the support constraints, dofs ordered (w_0, w'_0, w_1, ...).
    free : ndarray of int
        Indices of the unconstrained dofs (all but ``w`` at the supports).
    """

    def __init__(
        self,
        supports: Sequence[float] | NDArray[np.float64],
        EI: Section,
        rho_a: Section,
        elements_per_span: int,
        n_gauss: int = 6,
    ) -> None:
        sup = np.asarray(supports, dtype=np.float64)
        if sup.ndim != 1 or sup.size < 2 or np.any(np.diff(sup) <= 0.0):
            raise ValueError(f"supports must be >= 2 increasing abscissae in m, got {supports!r}")
        if int(elements_per_span) < 1:
            raise ValueError(f"elements_per_span must be >= 1, got {elements_per_span!r}")
        if int(n_gauss) < 3:
            raise ValueError(f"n_gauss must be >= 3, got {n_gauss!r}")
        ne = int(elements_per_span)
        self.supports = sup
        self.nodes = np.concatenate(
            [np.linspace(a, b, ne + 1)[:-1] for a, b in itertools.pairwise(sup)] + [sup[-1:]]
        )
        self._EI = EI
        self._rho_a = rho_a
        self._n_gauss = int(n_gauss)
        self.stiffness, self.mass = self._assemble()
        support_nodes = np.searchsorted(self.nodes, sup)
        fixed = 2 * support_nodes
        self.free = np.setdiff1d(np.arange(2 * self.nodes.size), fixed)

    # ------------------------------------------------------------------ assembly
    def _assemble(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x0, x1 = self.nodes[:-1], self.nodes[1:]
        h = x1 - x0  # (e,)
        xg, wg = np.polynomial.legendre.leggauss(self._n_gauss)
        xi = 0.5 * (xg + 1.0)  # (g,) in [0, 1]
        wq = 0.5 * wg
        xq = x0[:, None] + h[:, None] * xi[None, :]  # (e, g)
        ei = _evaluate(self._EI, xq, "EI")
        ra = _evaluate(self._rho_a, xq, "rho_a")
        n0 = hermite_shape(xi, h, 0)  # (e, g, 4)
        n2 = hermite_shape(xi, h, 2)
        scale = h[:, None] * wq[None, :]  # dx = h dxi
        ke = np.einsum("eg,ega,egb->eab", scale * ei, n2, n2)
        me = np.einsum("eg,ega,egb->eab", scale * ra, n0, n0)
        ndof = 2 * self.nodes.size
        K = np.zeros((ndof, ndof))
        M = np.zeros((ndof, ndof))
        for e in range(h.size):
            d = slice(2 * e, 2 * e + 4)
            K[d, d] += ke[e]
            M[d, d] += me[e]
        return K, M

    # ------------------------------------------------------------------ analyses
    def frequencies(self, n: int) -> NDArray[np.float64]:
        """Lowest ``n`` natural frequencies, Hz, ascending, shape (n,)."""
        f = self.free
        if not 1 <= int(n) <= f.size:
            raise ValueError(f"n must be in 1..{f.size}, got {n!r}")
        w2 = eigh(
            self.stiffness[np.ix_(f, f)],
            self.mass[np.ix_(f, f)],
            eigvals_only=True,
            subset_by_index=[0, int(n) - 1],
        )
        return np.sqrt(w2) / (2.0 * np.pi)

    def _element_of(self, x: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Element index and local coordinate of each abscissa in x, shape (m,) each."""
        if np.any(x < self.nodes[0]) or np.any(x > self.nodes[-1]):
            raise ValueError(
                f"x must lie on the beam [{self.nodes[0]:g}, {self.nodes[-1]:g}] m, got {x!r}"
            )
        e = np.clip(np.searchsorted(self.nodes, x, side="right") - 1, 0, self.nodes.size - 2)
        h = self.nodes[e + 1] - self.nodes[e]
        return e, (x - self.nodes[e]) / h

    def interpolate(self, u: NDArray[np.float64], x: Any) -> NDArray[np.float64]:
        """Deflection of the FE displacement vector ``u`` (shape (2 n_nodes,)) at x, m."""
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        e, xi = self._element_of(x)
        h = self.nodes[e + 1] - self.nodes[e]
        out = np.empty(x.size)
        for i in range(x.size):
            shp = hermite_shape(xi[i : i + 1], h[i], 0)[0, 0]
            out[i] = shp @ u[2 * e[i] : 2 * e[i] + 4]
        return out

    def point_load_vector(self, x_load: float, force: float) -> NDArray[np.float64]:
        """Consistent nodal load of an upward point force ``force`` (N) at ``x_load`` (m)."""
        e, xi = self._element_of(np.array([float(x_load)]))
        h = self.nodes[e[0] + 1] - self.nodes[e[0]]
        F = np.zeros(2 * self.nodes.size)
        F[2 * e[0] : 2 * e[0] + 4] = force * hermite_shape(xi, h, 0)[0, 0]
        return F

    def static_deflection(self, x_load: float, weight: float, x_eval: Any) -> NDArray[np.float64]:
        """Static deflection (upward positive, m) at ``x_eval`` under a downward point load.

        Parameters
        ----------
        x_load : float
            Load position, m.
        weight : float
            Downward force, N.
        x_eval : array_like, shape (m,)
            Evaluation abscissae, m.

        Returns
        -------
        ndarray, shape (m,)
        """
        f = self.free
        F = self.point_load_vector(x_load, -float(weight))
        u = np.zeros(2 * self.nodes.size)
        u[f] = np.linalg.solve(self.stiffness[np.ix_(f, f)], F[f])
        return self.interpolate(u, x_eval)
