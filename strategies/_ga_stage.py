"""Compiled bookkeeping of one stage of the multi-stage GA (:mod:`.multistage_ga`).

A stage keeps its population as the coded integers, shape (N_pop, n_params), int64. Between
two objective calls a generation needs, besides the random draws (made by the caller with
the ``numpy.random.Generator``), three compiled calls: the next generation
(:func:`.ga_operators._generation_impl`, which also tells whether the generation's best is
among the children: Carroll's elitism then leaves them as they are), and

- :func:`lookup`: put the elite back (if the caller drew a slot for it), find every
  individual in the stage's cost cache and decode the unseen ones, in order of first
  appearance, for one batched objective call;
- :func:`record`: store their costs, give every individual its cost, and update the stage's
  best, its stagnation count and its history.

The cache
---------
Within a stage the genotype fixes the phenotype, so a cost once computed is reused. The
cache is an open-addressing hash table on the integers of a row: ``rows`` (R, n_params)
holds every distinct individual seen in the stage, in order of first appearance, ``costs``
(R,) their costs, and ``table`` (T,) int64 the index into ``rows`` of each occupied slot
(-1 free), T a power of two, at least twice R, probed linearly from the row's hash. Rows
added by a :func:`lookup` are the last ``counts[NEW]`` ones; :func:`record` fills their
costs in the same order. :class:`StageCache` grows the arrays (doubling) before a lookup
could overflow them.

State
-----
``counts`` (int64, length ``N_COUNTS``) carries the integers from call to call:
``ROWS`` rows in the cache, ``NEW`` rows the last lookup added, ``SINCE`` generations since
the best improved, ``CACHED`` evaluations served from the cache so far, ``BEST`` the index
of the generation's best individual. ``best`` (float64, length 1) is the stage's best cost.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["N_COUNTS", "StageCache", "lookup", "record"]

ROWS, NEW, SINCE, CACHED, BEST = range(5)
N_COUNTS = 5

Ints = NDArray[np.int64]
Floats = NDArray[np.float64]


@numba.njit(cache=True)
def _hash(ints: Ints, r: int) -> np.uint64:  # pragma: no cover - compiled
    """A 64-bit hash of row ``r`` of ``ints`` (xor, multiply, xor-shift per value)."""
    h = np.uint64(0x9E3779B97F4A7C15)
    for k in range(ints.shape[1]):
        h ^= np.uint64(ints[r, k])
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(31)
    return h


@numba.njit(cache=True)
def _same(a: Ints, i: int, b: Ints, j: int) -> bool:  # pragma: no cover - compiled
    for k in range(a.shape[1]):
        if a[i, k] != b[j, k]:
            return False
    return True


@numba.njit(cache=True)
def _decode_row(
    ints: Ints, r: int, lower: Floats, width: Floats, upper: Floats, top: Ints, out: Floats,
    o: int,
) -> None:  # pragma: no cover - compiled
    """``out[o] = ga_operators._decode(ints[r])``: ``lower + width * (i / top)``, and
    ``upper`` exactly at ``i = top``, in the same arithmetic as the NumPy expression."""
    for k in range(ints.shape[1]):
        v = ints[r, k]
        out[o, k] = upper[k] if v == top[k] else lower[k] + width[k] * (v / top[k])


@numba.njit(cache=True)
def rehash(table: Ints, rows: Ints, n_rows: int) -> None:  # pragma: no cover - compiled
    """Fill an empty ``table`` (all -1) with the first ``n_rows`` rows of ``rows``."""
    mask = np.uint64(table.size - 1)
    for j in range(n_rows):
        s = np.int64(_hash(rows, j) & mask)
        while table[s] >= 0:
            s = (s + 1) & (table.size - 1)
        table[s] = j


@numba.njit(cache=True)
def lookup(
    ints: Ints,
    slot: int,
    elite: Ints,
    e: int,
    table: Ints,
    rows: Ints,
    counts: Ints,
    lower: Floats,
    width: Floats,
    upper: Floats,
    top: Ints,
    index: Ints,
    x_new: Floats,
) -> int:  # pragma: no cover - compiled
    """Find the generation ``ints`` (N_pop, n_params) in the cache.

    First, if ``slot >= 0``, ``ints[slot] = elite[e]`` (elitism's replacement). Then
    ``index[i]`` is row i's index into ``rows``; a row not yet there is appended to ``rows``
    (once, however often it occurs) and its decoded parameters to ``x_new``. Returns the
    number of rows appended (also ``counts[NEW]``); ``counts[CACHED]`` grows by the others.
    Returns -1, having changed nothing, when ``rows`` has no room for N_pop more rows
    (:meth:`StageCache.reserve` makes it).
    """
    n = ints.shape[0]
    if counts[ROWS] + n > rows.shape[0]:
        return -1  # no room: StageCache.reserve, then again
    if slot >= 0:
        for k in range(ints.shape[1]):
            ints[slot, k] = elite[e, k]
    mask = np.uint64(table.size - 1)
    n_rows = counts[ROWS]
    n_new = 0
    for i in range(n):
        s = np.int64(_hash(ints, i) & mask)
        j = table[s]
        while j >= 0 and not _same(rows, j, ints, i):
            s = (s + 1) & (table.size - 1)
            j = table[s]
        if j < 0:
            j = n_rows
            for k in range(ints.shape[1]):
                rows[j, k] = ints[i, k]
            table[s] = j
            _decode_row(ints, i, lower, width, upper, top, x_new, n_new)
            n_rows += 1
            n_new += 1
        index[i] = j
    counts[ROWS] = n_rows
    counts[NEW] = n_new
    counts[CACHED] += n - n_new
    return n_new


@numba.njit(cache=True)
def record(
    new_costs: Floats,
    gen: int,
    ints: Ints,
    index: Ints,
    costs: Floats,
    counts: Ints,
    best: Floats,
    best_x: Floats,
    best_int: Ints,
    lower: Floats,
    width: Floats,
    upper: Floats,
    top: Ints,
    cost: Floats,
    hist_x: Floats,
    hist_c: Floats,
) -> int:  # pragma: no cover - compiled
    """Store the costs of the rows the last :func:`lookup` added (``new_costs``, in their
    order), give every individual its cost (``cost``, (N_pop,)), and update the stage's best
    (cost ``best[0]``, parameters ``best_x[0]``, integers ``best_int``, ``counts[SINCE]``)
    and its history (``hist_x[gen]``, ``hist_c[gen]``: the generation's best, the first of
    the lowest costs as ``argmin`` takes it). Returns ``counts[SINCE]``."""
    first = counts[ROWS] - counts[NEW]
    for q in range(new_costs.size):
        costs[first + q] = new_costs[q]
    n = ints.shape[0]
    ib = 0
    for i in range(n):
        c = costs[index[i]]
        cost[i] = c
        if c != c:  # argmin returns the first NaN
            if cost[ib] == cost[ib]:
                ib = i
        elif c < cost[ib]:
            ib = i
    counts[BEST] = ib
    if cost[ib] < best[0]:
        best[0] = cost[ib]
        _decode_row(ints, ib, lower, width, upper, top, best_x, 0)
        for k in range(ints.shape[1]):
            best_int[k] = ints[ib, k]
        counts[SINCE] = 0
    else:
        counts[SINCE] += 1
    _decode_row(ints, ib, lower, width, upper, top, hist_x, gen)
    hist_c[gen] = cost[ib]
    return counts[SINCE]


class StageCache:
    """The arrays of a stage's cost cache (see the module notes), grown on demand.

    Parameters
    ----------
    n_var : int
        Parameters per individual.
    rows : int
        Initial capacity in distinct individuals (>= 1).
    """

    def __init__(self, n_var: int, rows: int) -> None:
        self.rows = np.empty((max(int(rows), 1), n_var), dtype=np.int64)
        self.costs = np.empty(self.rows.shape[0])
        self.table = np.full(self._table_size(self.rows.shape[0]), -1, dtype=np.int64)
        self.counts = np.zeros(N_COUNTS, dtype=np.int64)

    @staticmethod
    def _table_size(rows: int) -> int:
        return 1 << max(6, (2 * rows - 1).bit_length())  # a power of two >= 2 rows

    def reserve(self, n: int) -> None:
        """Room for ``n`` more distinct individuals (doubling the capacity as needed)."""
        need = int(self.counts[ROWS]) + n
        cap = self.rows.shape[0]
        if need <= cap:
            return
        while cap < need:
            cap *= 2
        used = int(self.counts[ROWS])
        rows = np.empty((cap, self.rows.shape[1]), dtype=np.int64)
        rows[:used] = self.rows[:used]
        costs = np.empty(cap)
        costs[:used] = self.costs[:used]
        self.rows, self.costs = rows, costs
        self.table = np.full(self._table_size(cap), -1, dtype=np.int64)
        rehash(self.table, self.rows, used)
