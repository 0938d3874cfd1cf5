"""Genetic operators of D. L. Carroll's FORTRAN GA driver, as used by Au, Jiang & Cheung (2004).

Every operator is a pure function of its inputs (and of an explicit ``numpy.random.Generator``
where it is random), so each can be tested on its own with known numbers.

Representation
--------------
An individual is a row of bits (``uint8``, MSB first per variable, variables concatenated in
theta order, the paper's Fig. 2). Variable ``k`` with ``n_k`` bits decodes to the integer
``i_k`` in ``[0, 2**n_k - 1]`` and to the value ``lo_k + (hi_k - lo_k) i_k / (2**n_k - 1)``
(Carroll's ``decode`` with ``nposibl = 2**n_k``: both ends of the domain are grid points).

Choices (and the routines of Carroll's driver, version 1.6.4, that they follow)
-----------------------------------------------------------------------------
- Selection (``selectn``/``select``/``shuffle``): the population is shuffled and consecutive
  pairs play binary tournaments; the strictly fitter wins, a tie goes to the second (Carroll's
  ``if (fitness(ifirst) > fitness(isecond))``). A new shuffle starts when fewer than two
  individuals of the current one are left, so with an odd population the last one of each
  shuffle sits out.
- Uniform crossover (``crosovr`` with ``iunifrm = 1``): there is no per-pair decision; every bit
  is exchanged between the two mates independently with probability ``p_crossover`` (0.5 in
  the paper), and each pair yields two complementary children (``nchild = 2``).
- Jump mutation (``mutate``): every bit flips independently with probability ``p_jump``.
- Creep mutation (``mutate``, ``icreep = 1``): every variable independently, with probability
  ``p_creep``, moves one grid step up or down (equally likely); a step beyond an end of the
  domain is reflected (``2**n - 1 + 1 -> 2**n - 2``, ``-1 -> 1``) as in Carroll's code, so the
  value stays inside the domain.
- Elitism (``newgen``): if the best individual of the previous generation is not among the
  children, it replaces a child in a uniformly random slot.
- Niching (``niche``): Goldberg's phenotypic sharing with a triangular sharing function
  ``sh(d) = 1 - (d / sigma_share)**alpha`` for ``d < sigma_share`` (else 0), on the distance
  ``d_ij = ||u_i - u_j||_2 / n_var`` between positions ``u`` normalised by the domain widths
  (Carroll divides by the number of niched variables, not its square root; ``sigma_share = 0.1``
  and ``alpha = 1`` are his values). Fitness is divided by the niche count
  ``m_i = sum_j sh(d_ij)`` (>= 1, it includes ``i`` itself). Carroll divides by ``m_i / N_pop``;
  the common factor ``N_pop`` changes no tournament.
- Linear fitness scaling (Goldberg 1989, ``prescale``/``scale``; the paper's eqs. 28-29) on the
  positive raw fitness ``f = F + C_min`` of eq. (32), with ``C_min = |worst F|`` of the current
  generation.

One generation, compiled
------------------------
``_generation_impl`` (numba, cached on disk) is fitness, scaling, sharing, tournaments,
uniform crossover, jump and creep mutation of one generation on the coded integers, from the
random numbers drawn for them by the caller; it reproduces the operators above applied one
after the other bit for bit (NumPy's pairwise summation included, ``_pairwise_sum``), which
the tests check.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from vehid._validation import as_finite_array, check_int, check_number

__all__ = [
    "MAX_STRING_LENGTH",
    "apply_elitism",
    "check_string_lengths",
    "creep_mutation",
    "decode",
    "decode_integers",
    "encode_integers",
    "jump_mutation",
    "linear_scaling",
    "niche_counts",
    "random_population",
    "raw_fitness",
    "scaling_coefficients",
    "share_fitness",
    "tournament_selection",
    "uniform_crossover",
]

#: Longest string per variable (the integers must stay exact in float64 and int64).
MAX_STRING_LENGTH = 52

Bits = NDArray[np.uint8]
Ints = NDArray[np.int64]
Floats = NDArray[np.float64]


# ---------------------------------------------------------------------- validation helpers
def check_string_lengths(string_lengths: Any, name: str = "string_lengths") -> tuple[int, ...]:
    """Validate bits per variable: a non-empty sequence of ints in [1, MAX_STRING_LENGTH]."""
    if isinstance(string_lengths, (str, bytes)) or not isinstance(string_lengths, Sequence):
        raise ValueError(f"{name} must be a sequence of integers, got {string_lengths!r}")
    if len(string_lengths) == 0:
        raise ValueError(f"{name} must not be empty")
    out = []
    for i, n in enumerate(string_lengths):
        v = check_int(f"{name}[{i}]", n, minimum=1)
        if v > MAX_STRING_LENGTH:
            raise ValueError(f"{name}[{i}] must be <= {MAX_STRING_LENGTH}, got {v}")
        out.append(v)
    return tuple(out)


def _check_probability(name: str, p: Any) -> float:
    v = check_number(name, p)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {v!r}")
    return v


def _check_bits(name: str, bits: Any, n_bits: int | None = None) -> Bits:
    arr = np.asarray(bits)
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (m, n_bits), got shape {arr.shape}")
    if n_bits is not None and arr.shape[1] != n_bits:
        raise ValueError(f"{name} must have {n_bits} bits per row, got {arr.shape[1]}")
    if arr.size and not np.all((arr == 0) | (arr == 1)):
        raise ValueError(f"{name} must contain only 0 and 1")
    return arr.astype(np.uint8, copy=False)


def _check_ints(name: str, ints: Any, lengths: tuple[int, ...]) -> Ints:
    arr = np.asarray(ints)
    if arr.ndim != 2 or arr.shape[1] != len(lengths):
        raise ValueError(f"{name} must have shape (m, {len(lengths)}), got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name} must hold integers, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    top = (np.int64(1) << np.asarray(lengths, dtype=np.int64)) - 1
    if arr.size and (np.any(arr < 0) or np.any(arr > top)):
        raise ValueError(f"{name} must lie in [0, 2**n - 1] for each variable's n bits")
    return arr


def _check_fitness(name: str, fitness: Any) -> Floats:
    arr = as_finite_array(name, fitness, ndim=1)
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    return arr


# ---------------------------------------------------------------------- coding
@lru_cache(maxsize=64)
def _coding_tables(lengths: tuple[int, ...]) -> tuple[Ints, Ints, Ints, Ints]:
    """Per-coding constants: bit weights (L, n_var), variable and shift of each bit, top values."""
    n_bits = sum(lengths)
    var = np.repeat(np.arange(len(lengths)), lengths)
    shift = np.concatenate([np.arange(n - 1, -1, -1) for n in lengths]).astype(np.int64)
    weights = np.zeros((n_bits, len(lengths)), dtype=np.int64)
    weights[np.arange(n_bits), var] = np.int64(1) << shift
    top = (np.int64(1) << np.asarray(lengths, dtype=np.int64)) - 1
    for arr in (weights, var, shift, top):
        arr.setflags(write=False)
    return weights, var, shift, top


def _decode_integers(bits: Bits, lengths: tuple[int, ...]) -> Ints:
    """Unchecked :func:`decode_integers`."""
    return bits.astype(np.int64) @ _coding_tables(lengths)[0]


def _encode_integers(ints: Ints, lengths: tuple[int, ...]) -> Bits:
    """Unchecked :func:`encode_integers`."""
    _, var, shift, _ = _coding_tables(lengths)
    return ((ints[:, var] >> shift) & 1).astype(np.uint8)


def decode_integers(bits: Any, string_lengths: Sequence[int]) -> Ints:
    """Integers coded by each variable's bits (MSB first).

    Parameters
    ----------
    bits : array_like of 0/1, shape (m, sum(string_lengths))
    string_lengths : sequence of int, length n_var

    Returns
    -------
    ndarray of int64, shape (m, n_var)
        Values in ``[0, 2**n_k - 1]``.
    """
    lengths = check_string_lengths(string_lengths)
    return _decode_integers(_check_bits("bits", bits, sum(lengths)), lengths)


def encode_integers(ints: Any, string_lengths: Sequence[int]) -> Bits:
    """Bits (MSB first) of each variable's integer; the inverse of :func:`decode_integers`.

    Parameters
    ----------
    ints : array_like of int, shape (m, n_var), each in ``[0, 2**n_k - 1]``
    string_lengths : sequence of int, length n_var

    Returns
    -------
    ndarray of uint8, shape (m, sum(string_lengths))
    """
    lengths = check_string_lengths(string_lengths)
    return _encode_integers(_check_ints("ints", ints, lengths), lengths)


def _decode(ints: Ints, lower: Floats, upper: Floats, top: Ints) -> Floats:
    """Unchecked :func:`decode` (``top = 2**n - 1`` per variable)."""
    out = lower + (upper - lower) * (ints / top)
    # Exact end point whatever the rounding of (hi - lo) * 1.0.
    return np.where(ints == top, upper, out)


def decode(ints: Any, lower: Any, upper: Any, string_lengths: Sequence[int]) -> Floats:
    """Parameter values ``lo + (hi - lo) * i / (2**n - 1)`` of coded integers.

    Parameters
    ----------
    ints : array_like of int, shape (m, n_var)
    lower, upper : array_like, shape (n_var,)
        Domain of each variable (SI units), ``lower < upper``.
    string_lengths : sequence of int, length n_var

    Returns
    -------
    ndarray, shape (m, n_var)
        ``i = 0`` gives ``lower`` and ``i = 2**n - 1`` gives ``upper`` exactly.
    """
    lengths = check_string_lengths(string_lengths)
    arr = _check_ints("ints", ints, lengths)
    lo = as_finite_array("lower", lower, shape=(len(lengths),))
    hi = as_finite_array("upper", upper, shape=(len(lengths),))
    if np.any(hi <= lo):
        raise ValueError(f"upper must exceed lower for every variable, got {lo} and {hi}")
    return _decode(arr, lo, hi, _coding_tables(lengths)[3])


def random_population(n_pop: int, n_bits: int, rng: np.random.Generator) -> Bits:
    """Random initial population: every bit 0 or 1 with probability 1/2, shape (n_pop, n_bits)."""
    n = check_int("n_pop", n_pop, minimum=1)
    b = check_int("n_bits", n_bits, minimum=1)
    return (rng.random((n, b)) < 0.5).astype(np.uint8)


# ---------------------------------------------------------------------- fitness
def raw_fitness(objective_values: Any) -> Floats:
    """Eq. (32): ``f = F + C_min`` with ``C_min = |worst F|`` of the current generation.

    Parameters
    ----------
    objective_values : array_like, shape (m,)
        The paper's objective F to be maximised (eq. 30: ``F = -cost <= 0``).

    Returns
    -------
    ndarray, shape (m,)
        ``F + |min F|``; for ``F <= 0`` (eq. 30) this is >= 0 and the worst individual gets 0.
    """
    F = _check_fitness("objective_values", objective_values)
    return F + abs(float(np.min(F)))


def _scaling_coefficients(f: Floats, c: float) -> tuple[float, float]:
    """Unchecked :func:`scaling_coefficients`."""
    # f.sum() / f.size is np.mean's arithmetic without its dispatch
    fmax, favg, fmin = float(f.max()), float(f.sum() / f.size), float(f.min())
    if fmax - fmin <= 1e-14 * max(abs(fmax), abs(fmin)):
        return 1.0, 0.0
    if fmin > (c * favg - fmax) / (c - 1.0):
        delta = fmax - favg
        a, b = ((c - 1.0) * favg / delta, favg * (fmax - c * favg) / delta) if delta > 0.0 \
            else (0.0, 0.0)
    else:
        delta = favg - fmin
        a, b = (favg / delta, -fmin * favg / delta) if delta > 0.0 else (0.0, 0.0)
    if not (a > 0.0 and math.isfinite(a) and math.isfinite(b)):
        # a spread the float mean cannot resolve (subnormal fitnesses, e.g. [0, 5e-324]):
        # nothing to scale
        return 1.0, 0.0
    return a, b


def _check_c_mult(c_mult: Any) -> float:
    c = check_number("c_mult", c_mult)
    if c <= 1.0:
        raise ValueError(f"c_mult must be > 1, got {c!r}")
    return c


def scaling_coefficients(fitness: Any, c_mult: float = 2.0) -> tuple[float, float]:
    """Coefficients ``(a, b)`` of Goldberg's linear scaling ``f' = a f + b`` (eqs. 28-29).

    Normal case: ``a, b`` keep the mean (``f'_avg = f_avg``) and give the best
    ``f'_max = c_mult f_avg``. If that would make the scaled minimum negative (Goldberg's
    ``prescale`` test fails: ``f_min <= (c_mult f_avg - f_max) / (c_mult - 1)``), scale as
    much as possible instead: keep the mean and map ``f_min`` to 0. If all fitnesses are equal
    (no spread), return the identity ``(1, 0)``.

    Parameters
    ----------
    fitness : array_like, shape (m,)
        Raw fitness f (meant to be >= 0, eq. 32).
    c_mult : float
        Expected copies of the best individual, > 1 (the paper: 2.0).

    Returns
    -------
    a, b : float
    """
    return _scaling_coefficients(_check_fitness("fitness", fitness), _check_c_mult(c_mult))


def linear_scaling(fitness: Any, c_mult: float = 2.0) -> Floats:
    """Scaled fitness ``a f + b`` with :func:`scaling_coefficients`, shape (m,)."""
    f = _check_fitness("fitness", fitness)
    a, b = _scaling_coefficients(f, _check_c_mult(c_mult))
    return a * f + b


def _niche_counts(u: Floats, s: float, alpha: float) -> Floats:
    """Unchecked :func:`niche_counts`.

    The squared distances are summed over the variables in index order (a reduction over
    the outer axis of (n_var, m, m) adds whole (m, m) slices in turn): a fixed order, the same
    on every machine (an ``einsum`` over the inner axis sums in its SIMD order, which differs
    from this one in the last bits for n_var >= 3).
    """
    ut = np.ascontiguousarray(u.T)
    diff = ut[:, :, None] - ut[:, None, :]
    diff *= diff
    d = np.sqrt(diff.sum(axis=0))
    d /= u.shape[1]
    d /= s
    if alpha != 1.0:
        d **= alpha
    # 1 - (d / s)**alpha for d < s, else 0: d >= s gives (d / s)**alpha >= 1, so the maximum
    # with 0 is the same function
    np.subtract(1.0, d, out=d)
    np.maximum(d, 0.0, out=d)
    return d.sum(axis=1)


def niche_counts(positions: Any, sigma_share: float = 0.1, alpha: float = 1.0) -> Floats:
    """Niche count ``m_i = sum_j sh(d_ij)`` of every individual (Carroll's ``niche``).

    Parameters
    ----------
    positions : array_like, shape (m, n_var)
        Decoded parameters normalised by the domain, ``(x - lo) / (hi - lo)`` (in [0, 1]).
    sigma_share : float
        Sharing radius in Carroll's normalised distance, > 0 (his value 0.1).
    alpha : float
        Exponent of the triangular sharing function, > 0 (his value 1).

    Returns
    -------
    ndarray, shape (m,)
        ``m_i >= 1`` (self-sharing included), with ``d_ij = ||u_i - u_j||_2 / n_var`` and
        ``sh(d) = max(0, 1 - (d / sigma_share)**alpha)``.
    """
    u = as_finite_array("positions", positions, ndim=2)
    if u.shape[0] == 0 or u.shape[1] == 0:
        raise ValueError(f"positions must have shape (m, n_var) with m, n_var >= 1, got {u.shape}")
    s = check_number("sigma_share", sigma_share, positive=True)
    al = check_number("alpha", alpha, positive=True)
    return _niche_counts(u, s, al)


def share_fitness(
    fitness: Any, positions: Any, sigma_share: float = 0.1, alpha: float = 1.0
) -> Floats:
    """Shared fitness ``f_i / m_i`` with the niche counts of :func:`niche_counts`, shape (m,)."""
    f = _check_fitness("fitness", fitness)
    m = niche_counts(positions, sigma_share, alpha)
    if m.size != f.size:
        raise ValueError(f"positions must have {f.size} rows like fitness, got {m.size}")
    return f / m


# ---------------------------------------------------------------------- selection and variation
def _tournament_selection(f: Floats, n: int, rng: np.random.Generator) -> Ints:
    """Unchecked :func:`tournament_selection`.

    The shuffles are drawn by one ``rng.permuted`` of a (shuffles, m) array along its rows:
    the same Fisher-Yates draws, row after row, as one ``rng.permutation(m)`` per shuffle
    (checked by the tests), in one call; the tournaments of all shuffles are played in one
    comparison.
    """
    m = f.size
    per = m // 2
    k = -(-n // per)
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    perms = rng.permuted(np.broadcast_to(np.arange(m, dtype=np.int64), (k, m)), axis=1)
    pairs = perms[:, : 2 * per].reshape(k * per, 2)
    first, second = pairs[:, 0], pairs[:, 1]
    return np.where(f[first] > f[second], first, second)[:n]


def tournament_selection(fitness: Any, n_select: int, rng: np.random.Generator) -> Ints:
    """Shuffled binary tournaments (Carroll's ``select`` with ``shuffle``).

    Shuffle the population, let consecutive pairs ``(0, 1), (2, 3), ...`` compete, keep the
    strictly fitter (a tie goes to the second), and shuffle again when fewer than two
    individuals are left, until ``n_select`` winners are drawn.

    Parameters
    ----------
    fitness : array_like, shape (m,), m >= 2
        Fitness to be maximised.
    n_select : int
        Number of winners, >= 0.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int64, shape (n_select,)
        Indices of the winners, in the order drawn.
    """
    f = _check_fitness("fitness", fitness)
    if f.size < 2:
        raise ValueError(f"fitness must hold at least 2 individuals, got {f.size}")
    return _tournament_selection(f, check_int("n_select", n_select, minimum=0), rng)


def _uniform_crossover(a: Bits, b: Bits, p: float, rng: np.random.Generator) -> tuple[Bits, Bits]:
    """Unchecked :func:`uniform_crossover`."""
    swap = rng.random(a.shape) < p
    return np.where(swap, b, a).astype(np.uint8), np.where(swap, a, b).astype(np.uint8)


def uniform_crossover(
    mates_a: Any, mates_b: Any, p_swap: float, rng: np.random.Generator
) -> tuple[Bits, Bits]:
    """Uniform crossover (Carroll's ``iunifrm = 1``): each bit swapped with probability ``p_swap``.

    Parameters
    ----------
    mates_a, mates_b : array_like of 0/1, shape (n_pairs, n_bits)
        First and second mate of each pair.
    p_swap : float
        Per-bit exchange probability in [0, 1] (the paper's P_c = 0.5).
    rng : numpy.random.Generator

    Returns
    -------
    child_a, child_b : ndarray of uint8, shape (n_pairs, n_bits)
        Complementary children: where a bit is swapped ``child_a`` takes it from ``mates_b``
        and ``child_b`` from ``mates_a``; elsewhere each keeps its own mate's bit.
    """
    a = _check_bits("mates_a", mates_a)
    b = _check_bits("mates_b", mates_b, a.shape[1])
    if b.shape != a.shape:
        raise ValueError(f"mates_b must have shape {a.shape} like mates_a, got {b.shape}")
    return _uniform_crossover(a, b, _check_probability("p_swap", p_swap), rng)


def _jump_mutation(bits: Bits, p: float, rng: np.random.Generator) -> Bits:
    """Unchecked :func:`jump_mutation`."""
    return bits ^ (rng.random(bits.shape) < p).astype(np.uint8)


def jump_mutation(bits: Any, p_jump: float, rng: np.random.Generator) -> Bits:
    """Jump mutation: every bit flipped independently with probability ``p_jump``.

    Parameters
    ----------
    bits : array_like of 0/1, shape (m, n_bits)
    p_jump : float
        Per-bit probability in [0, 1] (the paper: 1 / N_pop).
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of uint8, shape (m, n_bits)
        A new array.
    """
    return _jump_mutation(_check_bits("bits", bits), _check_probability("p_jump", p_jump), rng)


def _creep_mutation(ints: Ints, top: Ints, p: float, rng: np.random.Generator) -> Ints:
    """Unchecked :func:`creep_mutation` (``top = 2**n - 1`` per variable)."""
    creep = rng.random(ints.shape) < p
    step = np.where(rng.random(ints.shape) < 0.5, -1, 1)
    out = ints + np.where(creep, step, 0)
    out = np.where(out > top, top - 1, out)
    return np.where(out < 0, np.minimum(1, top), out).astype(np.int64)


def creep_mutation(
    ints: Any, string_lengths: Sequence[int], p_creep: float, rng: np.random.Generator
) -> Ints:
    """Creep mutation: each variable moves one grid step with probability ``p_creep``.

    The direction is up or down with probability 1/2. A step past an end is reflected as in
    Carroll's ``mutate`` (``2**n -> 2**n - 2`` and ``-1 -> 1``), so every value stays in
    ``[0, 2**n - 1]``, i.e. inside the domain.

    Parameters
    ----------
    ints : array_like of int, shape (m, n_var)
        Coded integers.
    string_lengths : sequence of int, length n_var
    p_creep : float
        Per-variable probability in [0, 1] (the paper: 0.04).
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int64, shape (m, n_var)
        A new array.
    """
    lengths = check_string_lengths(string_lengths)
    arr = _check_ints("ints", ints, lengths)
    p = _check_probability("p_creep", p_creep)
    return _creep_mutation(arr, _coding_tables(lengths)[3], p, rng)


def _apply_elitism(children: Bits, best: Bits, rng: np.random.Generator) -> tuple[Bits, int]:
    """Unchecked :func:`apply_elitism`."""
    out = children.copy()
    if np.any(np.all(out == best, axis=1)):
        return out, -1
    slot = int(rng.integers(out.shape[0]))
    out[slot] = best
    return out, slot


def apply_elitism(children: Any, best: Any, rng: np.random.Generator) -> tuple[Bits, int]:
    """Carroll's ``newgen`` elitism: put the previous best back if no child equals it.

    Parameters
    ----------
    children : array_like of 0/1, shape (m, n_bits)
        The new generation before evaluation.
    best : array_like of 0/1, shape (n_bits,)
        Best individual of the previous generation.
    rng : numpy.random.Generator

    Returns
    -------
    population : ndarray of uint8, shape (m, n_bits)
        A new array; ``best`` is one of its rows.
    slot : int
        Row that received ``best`` (uniformly random), or -1 if a child already equalled it.
    """
    arr = _check_bits("children", children)
    if arr.shape[0] == 0:
        raise ValueError("children must hold at least one individual")
    b = _check_bits("best", np.asarray(best).reshape(1, -1), arr.shape[1])[0]
    return _apply_elitism(arr, b, rng)


# ---------------------------------------------------------------------- one generation, fused
@numba.njit(cache=True)
def _block_sum(a: Floats, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """``a[lo:lo + n].sum()`` for n <= 128 in NumPy's order (``pairwise_sum`` of its add
    loop: a plain sum below 8 values, else 8 accumulators and the rest)."""
    if n < 8:
        r = 0.0
        for i in range(n):
            r += a[lo + i]
        return r
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def _pairwise_sum(a: Floats, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """``a[lo:lo + n].sum()`` in NumPy's own order, so that the compiled generation
    reproduces NumPy's sums bit for bit: blocks of at most 128 values (:func:`_block_sum`),
    above that the sum of the two halves (the first a multiple of 8 long). NumPy recurses;
    this walks the same tree with an explicit stack (numba's cache cannot hold a recursive
    function)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    start = np.empty(128, dtype=np.int64)
    size = np.empty(128, dtype=np.int64)
    done = np.zeros(128, dtype=np.bool_)
    vals = np.empty(128)
    top, nv = 0, 0
    start[0], size[0] = lo, n
    while top >= 0:
        m = size[top]
        if m <= 128:
            vals[nv] = _block_sum(a, start[top], m)
            nv += 1
            top -= 1
        elif done[top]:  # both halves summed: left + right
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
        else:
            done[top] = True
            m2 = m // 2
            m2 -= m2 % 8
            first = start[top]
            start[top + 1], size[top + 1], done[top + 1] = first + m2, m - m2, False  # right
            start[top + 2], size[top + 2], done[top + 2] = first, m2, False  # left, first
            top += 2
    return vals[0]


@numba.njit(cache=True)
def _fitness_impl(
    cost: Floats, ints: Ints, top: Ints, scaling: bool, c: float, niching: bool, s: float
) -> Floats:  # pragma: no cover - compiled
    """Eq. (32) raw fitness, linear scaling, sharing (alpha = 1), in the arithmetic of
    :func:`raw_fitness`, :func:`_scaling_coefficients` and :func:`_niche_counts`."""
    n, n_var = ints.shape
    f = np.empty(n)
    fmin_raw = -cost[0]
    for i in range(n):
        fmin_raw = min(fmin_raw, -cost[i])
    shift = abs(fmin_raw)
    for i in range(n):
        f[i] = -cost[i] + shift
    if scaling:
        fmax, fmin = f[0], f[0]
        for i in range(n):
            fmax = max(fmax, f[i])
            fmin = min(fmin, f[i])
        favg = _pairwise_sum(f, 0, n) / n
        a, b = 1.0, 0.0
        if not fmax - fmin <= 1e-14 * max(abs(fmax), abs(fmin)):
            if fmin > (c * favg - fmax) / (c - 1.0):
                delta = fmax - favg
                if delta > 0.0:
                    a, b = (c - 1.0) * favg / delta, favg * (fmax - c * favg) / delta
                else:
                    a, b = 0.0, 0.0
            else:
                delta = favg - fmin
                if delta > 0.0:
                    a, b = favg / delta, -fmin * favg / delta
                else:
                    a, b = 0.0, 0.0
            if not (a > 0.0 and math.isfinite(a) and math.isfinite(b)):
                a, b = 1.0, 0.0
        for i in range(n):
            f[i] = a * f[i] + b
    if niching:
        # Row i of the sharing matrix in loops over all j (padded to a multiple of 8 so that
        # they run in SIMD lanes without a scalar tail): per pair the same operations in the
        # same order as one pair at a time (squares summed over k = 0, 1, ..., sqrt, / n_var,
        # / s), so the same bits; (u_i - u_j)^2 = (u_j - u_i)^2 exactly, and d_ii = 0 gives 1.
        pad = -(-n // 8) * 8
        pos = np.zeros((n_var, pad))
        for k in range(n_var):
            for i in range(n):
                pos[k, i] = ints[i, k] / top[k]
        sh = np.empty((n, pad))
        for i in range(n):
            row = sh[i]
            for j in range(pad):
                row[j] = 0.0
            for k in range(n_var):
                pk = pos[k]
                pik = pk[i]
                for j in range(pad):
                    dk = pik - pk[j]
                    row[j] += dk * dk
            for j in range(pad):
                row[j] = max(1.0 - np.sqrt(row[j]) / n_var / s, 0.0)
        for i in range(n):
            f[i] = f[i] / _pairwise_sum(sh[i], 0, n)
    return f


@numba.njit(cache=True)
def _generation_impl(
    cost: Floats,
    ints: Ints,
    top: Ints,
    scaling: bool,
    c_mult: float,
    niching: bool,
    sigma_share: float,
    perms: Ints,
    u: Floats,
    bit_var: Ints,
    bit_weight: Ints,
    p_crossover: float,
    p_jump: float,
    p_creep: float,
    best: int,
    found: Ints,
) -> Ints:  # pragma: no cover - compiled
    """Selection fitness, tournaments, uniform crossover, jump and creep mutation of one
    generation on the coded integers, from the random numbers drawn for them (``perms``:
    the tournaments' shuffles, ``u``: crossover's (n_pairs, n_bits), jump's (n, n_bits) and
    creep's two (n, n_var) uniforms, in that order). Elitism is left to the caller, with its
    test: ``found[0]`` is 1 when a child equals ``ints[best]`` (the generation's best), else
    0 (the caller then draws the slot that receives it)."""
    n, n_var = ints.shape
    n_bits = bit_var.size
    n_pairs = (n + 1) // 2
    f = _fitness_impl(cost, ints, top, scaling, c_mult, niching, sigma_share)
    per = n // 2
    mates = np.empty(2 * n_pairs, dtype=np.int64)
    t = 0
    for row in range(perms.shape[0]):
        for q in range(per):
            if t < 2 * n_pairs:
                first, second = perms[row, 2 * q], perms[row, 2 * q + 1]
                mates[t] = first if f[first] > f[second] else second
                t += 1
    children = np.empty((n, n_var), dtype=np.int64)
    swap = np.empty(n_var, dtype=np.int64)
    for p in range(n_pairs):
        a_row, b_row = mates[2 * p], mates[2 * p + 1]
        swap[:] = 0
        for bit in range(n_bits):  # without a branch: each bit swaps with probability 1/2
            swap[bit_var[bit]] |= bit_weight[bit] * (u[p * n_bits + bit] < p_crossover)
        for k in range(n_var):
            d = (ints[a_row, k] ^ ints[b_row, k]) & swap[k]
            children[2 * p, k] = ints[a_row, k] ^ d
            if 2 * p + 1 < n:
                children[2 * p + 1, k] = ints[b_row, k] ^ d
    jump0 = n_pairs * n_bits
    for r in range(n):
        for bit in range(n_bits):
            if u[jump0 + r * n_bits + bit] < p_jump:
                children[r, bit_var[bit]] ^= bit_weight[bit]
    creep0 = jump0 + n * n_bits
    down0 = creep0 + n * n_var
    for r in range(n):
        for k in range(n_var):
            if u[creep0 + r * n_var + k] < p_creep:
                v = children[r, k] + (-1 if u[down0 + r * n_var + k] < 0.5 else 1)
                if v > top[k]:
                    v = top[k] - 1  # 2**n - 1 + 1 -> 2**n - 2
                elif v < 0:
                    v = 1  # -1 -> 1 (top >= 1)
                children[r, k] = v
    found[0] = 0
    for r in range(n):
        same = True
        for k in range(n_var):
            if children[r, k] != ints[best, k]:
                same = False
                break
        if same:
            found[0] = 1
            break
    return children
