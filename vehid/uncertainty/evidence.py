r"""Bayesian model choice: the evidence of candidate models by nested sampling (dynesty).

The evidence of a model M with parameters θ (its identified parameters) is
:math:`Z = \int L(\theta)\, \pi(\theta)\, d\theta`. The prior π is uniform over the model's
search domain (:class:`~vehid.ParameterSpace` bounds), so Z depends on those bounds; every
table states them. The likelihood is Gaussian i.i.d. noise on every measured value,
:math:`\log L = -S/(2\sigma^2) - n \log\sigma - (n/2)\log 2\pi` with S the sum of squared
residuals over the n = Q K values, and σ is either

- known (``sigma``, m/s²), or
- estimated: integrated out analytically under a log-uniform prior on
  ``[sigma_low, sigma_high]`` (default ``[1e-3, 1]`` times the RMS of the record):
  :math:`L(\theta) = \frac{\Gamma(n/2)}{2 \ln(b/a)} (\pi S)^{-n/2}
  [P(n/2, S/2a^2) - P(n/2, S/2b^2)]` with P the regularised lower incomplete gamma function
  (:func:`gaussian_log_likelihood`). The ``ln(b/a)`` is common to candidates of one record, so
  it cancels from their Bayes factors as long as σ's posterior lies inside the bounds.

Exchangeable parameter blocks (vehicles whose likelihood is invariant under permuting them)
are sampled in one order only (:func:`ordered_transform`): the unit cube is mapped one-to-one
onto the ordered region of the group's key coordinates by the order-statistics transform,
whose density there is k! times the uniform prior. The sampler's evidence is then the evidence
of the unordered prior itself, with no further k! correction; sampling the ordered region
under the *unordered* prior density would give Z / k! (a ``log k!`` too small). In a vehid
convoy the vehicles are told apart by their positions (``spacing > 0``), so the likelihood of
a convoy is not symmetric and :func:`model_evidence` orders nothing;
:func:`nested_evidence` takes groups for likelihoods that are.

The likelihood goes through the :class:`~vehid.Objective` (``cost_batch(..., "sse")``, the one
counted call of the model): dynesty's proposals of one queue run as greenlets in lock-step
(:class:`LockstepPool`), so every round of the queue is one batched call of the lane kernels.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._optional import require
from .._validation import as_finite_array, check_int, check_number, show
from ..model.noise import as_generator
from ..problem.objective import Objective

__all__ = [
    "EvidenceResult",
    "EvidenceTable",
    "LockstepPool",
    "NestedRun",
    "compare_models",
    "gaussian_log_likelihood",
    "model_evidence",
    "nested_evidence",
    "ordered_transform",
]

Array = NDArray[np.float64]
#: Checked exchangeable groups: per group, per member, its column indices.
Groups = tuple[tuple[tuple[int, ...], ...], ...]
#: Default bounds of the log-uniform prior of an estimated σ, as fractions of the record RMS.
SIGMA_PRIOR_FRACTIONS: tuple[float, float] = (1e-3, 1.0)
SAMPLE_METHODS = ("auto", "unif", "rwalk", "slice", "rslice")


# ---------------------------------------------------------------------- the likelihood
def _log_q_tail(h: float, x: Array) -> Array:
    """log Q(h, x), the regularised upper incomplete gamma, for x > h where Q may underflow:
    the first terms of its asymptotic series (only where ``gammaincc`` gives 0)."""
    from scipy.special import gammaln

    return (h - 1.0) * np.log(x) - x - gammaln(h) + np.log1p((h - 1.0) / x)


def gaussian_log_likelihood(
    sse: Any, n: int, sigma: float | None = None,
    sigma_bounds: tuple[float, float] | None = None,
) -> Array:
    """Gaussian log-likelihood of residuals with sum of squares ``sse`` over ``n`` values.

    Parameters
    ----------
    sse : array_like, shape (m,)
        Sums of squared residuals, (m/s²)², >= 0.
    n : int
        Number of residual values per candidate (Q K).
    sigma : float, optional
        Known noise standard deviation, m/s².
    sigma_bounds : (float, float), optional
        ``(a, b)``, 0 < a < b, m/s²: σ unknown with a log-uniform prior on [a, b], integrated
        out analytically. Exactly one of ``sigma`` and ``sigma_bounds`` is given.

    Returns
    -------
    ndarray, shape (m,)
        log L, finite.
    """
    from scipy.special import gammainc, gammaincc, gammaln

    s = as_finite_array("sse", sse, nonnegative=True)
    n = check_int("n", n, minimum=1)
    if (sigma is None) == (sigma_bounds is None):
        raise ValueError("give exactly one of sigma (known) and sigma_bounds (estimated)")
    if sigma is not None:
        sig = check_number("sigma", sigma, positive=True)
        return -0.5 * s / sig**2 - n * math.log(sig) - 0.5 * n * math.log(2.0 * math.pi)
    a, b = _check_bounds(sigma_bounds)
    h = 0.5 * n
    s = np.maximum(s, 1e-300 * a * a)  # S = 0 (an exact fit) is the limit S -> 0+
    ta, tb = s / (2.0 * a * a), s / (2.0 * b * b)
    upper = tb >= h  # σ's mass is near or above b: the difference of the upper tails is exact
    with np.errstate(divide="ignore"):
        diff = np.where(upper, gammaincc(h, tb) - gammaincc(h, ta),
                        gammainc(h, ta) - gammainc(h, tb))
        log_diff = np.log(diff)
    lost = ~np.isfinite(log_diff)
    if lost.any():  # both tails below double precision: σ's mass far above b
        log_diff[lost] = _log_q_tail(h, tb[lost])
    out = gammaln(h) - h * np.log(math.pi * s) - math.log(2.0 * math.log(b / a)) + log_diff
    if not np.all(np.isfinite(out)):
        raise ValueError("log-likelihood is not finite (sum of squares "
                         f"{float(s[~np.isfinite(out)][0]):g} with sigma bounds {a:g}..{b:g})")
    return out


def _check_bounds(bounds: Any) -> tuple[float, float]:
    arr = as_finite_array("sigma_bounds", bounds, ndim=1, positive=True)
    if arr.shape != (2,) or not arr[0] < arr[1]:
        raise ValueError(
            f"sigma_bounds must be (low, high) with 0 < low < high, got {show(bounds)}")
    return float(arr[0]), float(arr[1])


# ---------------------------------------------------------------------- the prior
def ordered_transform(
    u: Any, lower: Any, upper: Any, groups: Sequence[Sequence[Sequence[int]]] = ()
) -> Array:
    """Map the unit cube to the uniform prior on ``[lower, upper]``, groups in one order.

    Parameters
    ----------
    u : array_like, shape (p,)
        A point of the unit cube.
    lower, upper : array_like, shape (p,)
        Bounds of the uniform prior.
    groups : sequence of groups
        Each group is a sequence of k >= 2 blocks of column indices (one block per
        exchangeable member, blocks of equal length and equal bounds). The first column of
        each block is its key; the keys come out ascending, by the order-statistics transform
        ``x_k = u_k^(1/k)``, ``x_j = x_(j+1) u_j^(1/j)``: one-to-one from the cube onto the
        ordered region, with density k! times the uniform prior there.

    Returns
    -------
    ndarray, shape (p,)
    """
    lo = as_finite_array("lower", lower, ndim=1)
    hi = as_finite_array("upper", upper, ndim=1)
    uu = as_finite_array("u", u, ndim=1)
    if uu.shape != lo.shape or hi.shape != lo.shape or not np.all(hi > lo):
        raise ValueError(f"u, lower and upper must have one shape (p,) with upper > lower, got "
                         f"{uu.shape}, {lo.shape}, {hi.shape}")
    if np.any((uu < 0.0) | (uu > 1.0)):
        raise ValueError("u must lie in the unit cube [0, 1]^p")
    return _ordered(uu, lo, hi - lo, _check_groups(groups, lo, hi))


def _ordered(uu: Array, lo: Array, width: Array, groups: Groups) -> Array:
    """:func:`ordered_transform` of checked arguments (dynesty's prior transform)."""
    x = uu.copy()
    for group in groups:
        keys = [block[0] for block in group]
        val = 1.0
        for j in range(len(keys) - 1, -1, -1):  # from the largest key down
            val *= float(uu[keys[j]]) ** (1.0 / (j + 1))
            x[keys[j]] = val
    return lo + x * width


def _check_groups(groups: Any, lower: Array, upper: Array) -> Groups:
    out = []
    seen: set[int] = set()
    p = lower.size
    for gi, group in enumerate(groups):
        blocks = tuple(tuple(int(c) for c in block) for block in group)
        if len(blocks) < 2 or len({len(b) for b in blocks}) != 1 or not blocks[0]:
            raise ValueError(f"groups[{gi}] must hold >= 2 non-empty blocks of equal length, "
                             f"got {show(group)}")
        for block in blocks:
            for c in block:
                if not 0 <= c < p or c in seen:
                    raise ValueError(f"groups[{gi}]: column {c} is outside 0..{p - 1} or in "
                                     "two blocks")
                seen.add(c)
        first = np.array(blocks[0])
        for block in blocks[1:]:
            b = np.array(block)
            if not (np.array_equal(lower[b], lower[first]) and
                    np.array_equal(upper[b], upper[first])):
                raise ValueError(f"groups[{gi}]: exchangeable blocks need equal bounds, got "
                                 f"columns {list(blocks[0])} and {list(block)}")
        out.append(blocks)
    return tuple(out)


# ---------------------------------------------------------------------- batching
class LockstepPool:
    """A ``pool`` for dynesty whose ``map`` evaluates the likelihood in batches.

    ``map(func, items)`` runs every ``func(item)`` (one proposal of dynesty's queue, which may
    call the likelihood several times) as a greenlet. Each call of :meth:`log_likelihood`
    inside one suspends it; when every proposal is suspended or done, the points asked for are
    evaluated in one call of ``batch`` and the proposals resume. A point's value does not
    depend on the others of its batch, so the run is that of a serial map, with the same seeds.

    Parameters
    ----------
    batch : callable
        ``batch(points)`` with points of shape (m, p) returns log L, shape (m,).
    size : int
        The queue size dynesty reads (``pool.size``).

    Attributes
    ----------
    batch_sizes : list of int
        Size of every batched call so far.
    """

    def __init__(self, batch: Callable[[Array], Array], size: int) -> None:
        self._greenlet = require("greenlet", "select")
        self._batch = batch
        self.size = check_int("size", size, minimum=1)
        self.batch_sizes: list[int] = []
        self._workers: set[Any] = set()

    def _evaluate(self, points: Array) -> Array:
        vals = np.asarray(self._batch(points), dtype=np.float64)
        if vals.shape != (points.shape[0],) or np.isnan(vals).any():
            raise ValueError(f"log-likelihood batch must return {points.shape[0]} numbers "
                             "(not NaN)")
        self.batch_sizes.append(points.shape[0])
        return vals

    def log_likelihood(self, x: Any) -> float:
        """log L of one point: suspended into the current batch inside :meth:`map`."""
        g = self._greenlet.getcurrent()
        if g in self._workers:
            return float(g.parent.switch(np.array(x, dtype=np.float64)))
        return float(self._evaluate(np.asarray(x, dtype=np.float64)[None, :])[0])

    def map(self, func: Callable[[Any], Any], iterable: Any) -> list[Any]:
        """``[func(item) for item in iterable]``, the likelihood calls batched by rounds."""
        items = list(iterable)
        out: list[Any] = [None] * len(items)
        waiting: list[tuple[int, Any, Any]] = []

        def collect(i: int, g: Any, value: Any) -> None:
            if g.dead:
                self._workers.discard(g)
                out[i] = value
            else:
                waiting.append((i, g, value))

        try:
            for i, item in enumerate(items):
                g = self._greenlet.greenlet(func)
                self._workers.add(g)
                collect(i, g, g.switch(item))
            while waiting:
                vals = self._evaluate(np.array([w[2] for w in waiting]))
                round_, waiting = waiting, []
                for (i, g, _), v in zip(round_, vals, strict=True):
                    collect(i, g, g.switch(float(v)))
        finally:
            self._workers.clear()
        return out


# ---------------------------------------------------------------------- nested sampling
@dataclass(frozen=True)
class NestedRun:
    """One nested-sampling run: log Z (nats) with dynesty's error estimate, calls and time.

    ``samples`` (S, p) and ``weights`` (S,) are the posterior draws and importance weights;
    ``max_log_likelihood`` the largest log L found; ``batch_mean`` the mean size of the
    batched likelihood calls.
    """

    log_z: float
    log_z_err: float
    ncall: int
    niter: int
    wall_time: float
    max_log_likelihood: float
    batch_mean: float
    samples: Array = field(repr=False)
    weights: Array = field(repr=False)


def nested_evidence(
    log_likelihood_batch: Callable[[Array], Array],
    lower: Any,
    upper: Any,
    *,
    groups: Sequence[Sequence[Sequence[int]]] = (),
    nlive: int = 200,
    dlogz: float = 0.1,
    sample: str = "rwalk",
    queue_size: int = 32,
    maxcall: int | None = None,
    rng: Any = 0,
) -> NestedRun:
    """Evidence of a batched log-likelihood under a uniform prior on a box (dynesty).

    Parameters
    ----------
    log_likelihood_batch : callable
        Points (m, p) -> log L (m,).
    lower, upper : array_like, shape (p,)
        The prior box.
    groups : sequence
        Exchangeable blocks sampled in one order (:func:`ordered_transform`); only correct for
        a likelihood invariant under permuting the blocks of each group.
    nlive : int
        Live points (>= 2 p + 2).
    dlogz : float
        dynesty's stopping criterion: the estimated remaining log-evidence, > 0.
    sample : {"rwalk", "auto", "unif", "slice", "rslice"}
        dynesty's proposal method. Default random walks (a fixed number of likelihood calls
        per new point, so the proposals of a queue stay in step); ``auto`` is dynesty's own
        choice (uniform in the bounding ellipsoids below 10 dimensions), which is far slower
        on the strongly correlated posteriors of a convoy (docs/model_choice.md).
    queue_size : int
        Proposals per queue, evaluated in lock-step batches (:class:`LockstepPool`).
    maxcall : int, optional
        Largest number of likelihood calls; a run stopped by it raises (its Z is incomplete).
    rng : seed or numpy.random.Generator
        dynesty's ``rstate``.

    Returns
    -------
    NestedRun
    """
    dynesty = require("dynesty", "select")
    lo = as_finite_array("lower", lower, ndim=1)
    hi = as_finite_array("upper", upper, ndim=1)
    if hi.shape != lo.shape or not np.all(hi > lo):
        raise ValueError(f"upper must have lower's shape {lo.shape} and exceed it everywhere")
    p = lo.size
    grp = _check_groups(groups, lo, hi)
    nlive = check_int("nlive", nlive, minimum=2 * p + 2)
    dlogz = check_number("dlogz", dlogz, positive=True)
    queue_size = check_int("queue_size", queue_size, minimum=1)
    if sample not in SAMPLE_METHODS:
        raise ValueError(f"sample must be one of {SAMPLE_METHODS}, got {show(sample)}")
    if maxcall is not None:
        maxcall = check_int("maxcall", maxcall, minimum=nlive)
    gen = as_generator(rng)
    pool = LockstepPool(log_likelihood_batch, queue_size)

    width = hi - lo

    def transform(u: Array) -> Array:
        return _ordered(np.asarray(u, dtype=np.float64), lo, width, grp)

    t0 = time.perf_counter()
    sampler = dynesty.NestedSampler(
        pool.log_likelihood, transform, p, nlive=nlive, bound="multi", sample=sample,
        pool=pool, queue_size=queue_size, rstate=gen,
    )
    sampler.run_nested(dlogz=dlogz, print_progress=False, maxcall=maxcall)
    res = sampler.results
    wall = time.perf_counter() - t0
    ncall = int(np.sum(res.ncall))
    log_z, err = float(res.logz[-1]), float(res.logzerr[-1])
    if maxcall is not None and ncall >= maxcall:
        raise ValueError(f"nested sampling stopped at maxcall = {maxcall} likelihood calls "
                         "before its dlogz criterion: the evidence is incomplete")
    if not (math.isfinite(log_z) and math.isfinite(err)):
        raise ValueError(f"nested sampling gave a non-finite evidence ({log_z}, +- {err})")
    logw = res.logwt - res.logz[-1]
    return NestedRun(
        log_z=log_z, log_z_err=err, ncall=ncall, niter=int(res.niter), wall_time=wall,
        max_log_likelihood=float(np.max(res.logl)),
        batch_mean=float(np.mean(pool.batch_sizes)) if pool.batch_sizes else 0.0,
        samples=np.asarray(res.samples), weights=np.exp(logw),
    )


# ---------------------------------------------------------------------- vehid models
@dataclass(frozen=True)
class EvidenceResult:
    """The evidence of one candidate model of a record.

    Attributes
    ----------
    name : str
        Candidate's name.
    log_z, log_z_err : float
        log evidence (nats) and dynesty's estimate of its standard error.
    nfev : int
        Forward simulations counted by the Objective.
    wall_time : float
        Seconds.
    n_params : int
        Identified parameters (the prior's dimension).
    prior : list of (name, low, high, unit)
        The uniform prior: the search domain.
    noise : str
        How σ was treated (known value, or estimated with its prior).
    ordering : str
        What was ordered against label switching, or why nothing was.
    posterior_mean : ndarray, shape (n_params,)
        Posterior mean of the parameters, SI units.
    max_log_likelihood : float
        Largest log L found.
    """

    name: str
    log_z: float
    log_z_err: float
    nfev: int
    wall_time: float
    n_params: int
    prior: list[tuple[str, float, float, str]]
    noise: str
    ordering: str
    posterior_mean: Array = field(repr=False)
    max_log_likelihood: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "name": self.name, "log_z": self.log_z, "log_z_err": self.log_z_err,
            "nfev": self.nfev, "wall_time": self.wall_time, "n_params": self.n_params,
            "prior": [{"name": n, "low": lo, "high": hi, "unit": u}
                      for n, lo, hi, u in self.prior],
            "noise": self.noise, "ordering": self.ordering,
            "posterior_mean": [float(v) for v in self.posterior_mean],
            "max_log_likelihood": self.max_log_likelihood,
        }


@dataclass(frozen=True)
class EvidenceTable:
    """Evidences of candidates for one record, with Bayes factors against the best.

    ``log_bayes_factor(i)`` is ``log Z_best - log Z_i`` (>= 0: how much the best is preferred),
    its error the errors of the two added in quadrature.
    """

    results: tuple[EvidenceResult, ...]

    @property
    def best(self) -> EvidenceResult:
        """The candidate of largest evidence."""
        return max(self.results, key=lambda r: r.log_z)

    def log_bayes_factor(self, i: int) -> tuple[float, float]:
        """(log B, its error) of the best over candidate ``i``, nats."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not (
                0 <= i < len(self.results)):
            raise ValueError(f"i must be a candidate index 0..{len(self.results) - 1}, "
                             f"got {show(i)}")
        b, r = self.best, self.results[i]
        if r is b:
            return 0.0, 0.0
        return b.log_z - r.log_z, math.hypot(b.log_z_err, r.log_z_err)

    def to_text(self) -> str:
        """The table, then every candidate's prior and the noise treatment."""
        best = self.best
        lines = [f"{'candidate':<16} {'params':>6} {'log Z':>12} {'+-':>6} "
                 f"{'log B(best:this)':>17} {'nfev':>9} {'wall s':>8}"]
        for i, r in enumerate(self.results):
            lb, err = self.log_bayes_factor(i)
            bf = "best" if r is best else f"{lb:.2f} +- {err:.2f}"
            lines.append(f"{r.name:<16} {r.n_params:>6d} {r.log_z:>12.3f} {r.log_z_err:>6.2f} "
                         f"{bf:>17} {r.nfev:>9d} {r.wall_time:>8.1f}")
        lines.append(f"preferred: {best.name}")
        lines.append(f"noise: {best.noise}")
        for r in self.results:
            prior = ", ".join(f"{n} U({lo:g}, {hi:g}) {u}" for n, lo, hi, u in r.prior)
            lines.append(f"prior of {r.name}: {prior}; ordering: {r.ordering}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: candidates (with their log Bayes factor against the best) and the
        preferred one."""
        rows = []
        for i, r in enumerate(self.results):
            d = r.to_dict()
            d["log_bayes_factor_best"], d["log_bayes_factor_err"] = self.log_bayes_factor(i)
            rows.append(d)
        return {"candidates": rows, "preferred": self.best.name}


def _sigma_treatment(
    measured: Array, sigma: float | None, sigma_bounds: tuple[float, float] | None
) -> tuple[float | None, tuple[float, float] | None, str]:
    if sigma is not None and sigma_bounds is not None:
        raise ValueError("give sigma (known) or sigma_bounds (estimated), not both")
    if sigma is not None:
        sig = check_number("sigma", sigma, positive=True)
        return sig, None, f"sigma known, {sig:.6g} m/s2"
    rms = float(np.sqrt(np.mean(measured**2)))
    if sigma_bounds is None:
        sigma_bounds = (SIGMA_PRIOR_FRACTIONS[0] * rms, SIGMA_PRIOR_FRACTIONS[1] * rms)
    a, b = _check_bounds(sigma_bounds)
    return None, (a, b), (f"sigma estimated: log-uniform prior on [{a:.4g}, {b:.4g}] m/s2 "
                          f"({a / rms:.3g}-{b / rms:.3g} x the record RMS {rms:.4g}), "
                          "integrated out analytically")


def model_evidence(
    objective: Objective,
    *,
    name: str = "model",
    sigma: float | None = None,
    sigma_bounds: tuple[float, float] | None = None,
    nlive: int = 200,
    dlogz: float = 0.1,
    sample: str = "rwalk",
    queue_size: int = 32,
    maxcall: int | None = None,
    rng: Any = 0,
) -> EvidenceResult:
    """Evidence of the model of ``objective`` for its record, prior its search domain.

    Parameters
    ----------
    objective : Objective
        The record and the candidate model; its space's bounds are the uniform prior.
    name : str
        The candidate's name in tables.
    sigma : float, optional
        Known noise standard deviation, m/s².
    sigma_bounds : (float, float), optional
        Log-uniform prior of an estimated σ, m/s² (default ``[1e-3, 1]`` x the record RMS;
        used when ``sigma`` is None).
    nlive, dlogz, sample, queue_size, maxcall, rng
        As :func:`nested_evidence`.

    Returns
    -------
    EvidenceResult
    """
    if not isinstance(objective, Objective):
        raise ValueError(f"objective must be a vehid.Objective, got {type(objective).__name__}")
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {show(name)}")
    sig, bounds, noise = _sigma_treatment(objective.measured, sigma, sigma_bounds)
    space = objective.space
    n = objective.n_data

    def batch(x: Array) -> Array:
        return gaussian_log_likelihood(objective.cost_batch(x, form="sse"), n, sig, bounds)

    nfev0 = objective.nfev
    run = nested_evidence(batch, space.lower, space.upper, nlive=nlive, dlogz=dlogz,
                          sample=sample, queue_size=queue_size, maxcall=maxcall, rng=rng)
    ordering = ("none: the convoy's vehicles are told apart by their positions (spacing > 0), "
                "so the likelihood has no label symmetry" if space.n_vehicles > 1 else
                "none: one vehicle")
    return EvidenceResult(
        name=name, log_z=run.log_z, log_z_err=run.log_z_err, nfev=objective.nfev - nfev0,
        wall_time=run.wall_time, n_params=space.n_params,
        prior=[(nm, lo, hi, u) for nm, (lo, hi), u in
               zip(space.names, space.bounds, space.units, strict=True)],
        noise=noise, ordering=ordering,
        posterior_mean=run.weights @ run.samples / run.weights.sum(),
        max_log_likelihood=run.max_log_likelihood,
    )


def compare_models(
    candidates: Mapping[str, Objective] | Sequence[tuple[str, Objective]],
    *,
    sigma: float | None = None,
    sigma_bounds: tuple[float, float] | None = None,
    rng: Any = 0,
    **options: Any,
) -> EvidenceTable:
    """Evidences and Bayes factors of candidate models of one record.

    Parameters
    ----------
    candidates : mapping or sequence of (name, Objective)
        Each candidate's model on the same record (equal ``measured``).
    sigma, sigma_bounds
        As :func:`model_evidence`; the default σ prior comes from the record, so it is the
        same for every candidate.
    rng : seed or numpy.random.Generator
        Spawns one generator per candidate.
    **options
        ``nlive``, ``dlogz``, ``sample``, ``queue_size``, ``maxcall`` of :func:`model_evidence`.

    Returns
    -------
    EvidenceTable
    """
    items = list(candidates.items()) if isinstance(candidates, Mapping) else list(candidates)
    if not items:
        raise ValueError("candidates must hold at least one (name, Objective)")
    names = [it[0] for it in items]
    if len(set(names)) != len(names):
        raise ValueError(f"candidate names must be unique, got {names}")
    first = items[0][1]
    if not isinstance(first, Objective):
        raise ValueError(f"candidate {names[0]!r} must be a vehid.Objective, "
                         f"got {type(first).__name__}")
    for nm, obj in items[1:]:
        if not isinstance(obj, Objective):
            raise ValueError(f"candidate {nm!r} must be a vehid.Objective, "
                             f"got {type(obj).__name__}")
        if obj.measured.shape != first.measured.shape or not np.array_equal(
                obj.measured, first.measured):
            raise ValueError(f"candidate {nm!r} has another record than {names[0]!r}: Bayes "
                             "factors compare models of one record")
    unknown = set(options) - {"nlive", "dlogz", "sample", "queue_size", "maxcall"}
    if unknown:
        raise ValueError(f"unknown options {sorted(unknown)}")
    if sigma is None and sigma_bounds is None:
        _, sigma_bounds, _ = _sigma_treatment(first.measured, None, None)
    gens = as_generator(rng).spawn(len(items))
    return EvidenceTable(tuple(
        model_evidence(obj, name=nm, sigma=sigma, sigma_bounds=sigma_bounds, rng=g, **options)
        for (nm, obj), g in zip(items, gens, strict=True)
    ))
