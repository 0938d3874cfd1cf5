"""The EKF's CPU time per identification with exact and finite-difference transitions.

Case 1 and Case 5 (its first station layout), a 5 % noise record each (fixed seeds), the
default EKF with ``transition="exact"`` and ``transition="finite_difference"``, interleaved in
one process (A, B, A, B, ...) so that drift on a shared machine hits both alike; CPU time
(``time.process_time``), best of ``--rounds``. Pin it to one core::

    taskset -c 1 python benchmarks/bench_ekf.py --rounds 5

Prints per case: the best CPU seconds per identification of each transition, their ratio, and
the largest relative difference of the two estimates (they differ by the finite differences'
error only).

``--ab`` times the default EKF only (and runs the UKF once), for A/B runs of two checkouts
(one without the ``transition`` option), alternately, as ``benchmarks/bench_ab.py``::

    for i in 1 2 3; do PYTHONPATH=/tmp/old taskset -c 1 python benchmarks/bench_ekf.py --ab; \
                       taskset -c 1 python benchmarks/bench_ekf.py --ab; done

One line per run: the checkout's folder, then per case the EKF's best CPU seconds and the
first digits of the SHA-1 of the EKF's and the UKF's estimates (equal digits: the same bits).
"""

from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np

import vehid

TRANSITIONS = ("exact", "finite_difference")


def _objective(case: int) -> vehid.Objective:
    pc = vehid.paper_case(case)
    sc = pc.scenario
    if case == 5:
        sc = sc.replace(stations=pc.station_layouts[0])
    clean = vehid.simulate(sc).acceleration
    noisy = vehid.add_noise(clean, 0.05, rng=case)
    space = vehid.ParameterSpace.from_bounds(pc.initial_bounds)
    return vehid.Objective(sc, noisy, space)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cases", type=int, nargs="+", default=[1, 5])
    ap.add_argument("--ab", action="store_true", help="the default EKF only, for A/B runs")
    args = ap.parse_args(argv)
    if args.ab:
        _ab(args.cases, args.rounds)
        return
    for case in args.cases:
        obj = _objective(case)
        strategies = {t: vehid.get_strategy("ekf", transition=t) for t in TRANSITIONS}
        results = {t: s.identify(obj, rng=0) for t, s in strategies.items()}  # compile / load
        best = dict.fromkeys(TRANSITIONS, np.inf)
        for _ in range(args.rounds):
            for t, s in strategies.items():
                t0 = time.process_time()
                results[t] = s.identify(obj, rng=0)
                best[t] = min(best[t], time.process_time() - t0)
        ex, fd = results["exact"], results["finite_difference"]
        diff = float(np.max(np.abs(ex.x / fd.x - 1.0)))
        print(f"Case {case}: exact {best['exact']:.3f} s, finite_difference "
              f"{best['finite_difference']:.3f} s per identification (CPU, best of "
              f"{args.rounds}), ratio {best['exact'] / best['finite_difference']:.3f}; "
              f"estimates differ by {diff:.2e} (relative, max); success {ex.success} / "
              f"{fd.success}")


def _digest(x: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(x, dtype=np.float64).tobytes()).hexdigest()[:10]


def _ab(cases: list[int], rounds: int) -> None:
    out = [Path(vehid.__file__).resolve().parents[1].name]
    for case in cases:
        obj = _objective(case)
        ekf = vehid.get_strategy("ekf")
        res = ekf.identify(obj, rng=0)  # compile / load
        best = np.inf
        for _ in range(rounds):
            t0 = time.process_time()
            res = ekf.identify(obj, rng=0)
            best = min(best, time.process_time() - t0)
        ukf = vehid.get_strategy("ukf").identify(obj, rng=0)
        out.append(f"case {case}: ekf {best:.3f} s, x {_digest(res.x)}, ukf x {_digest(ukf.x)}")
    print(" | ".join(out), flush=True)


if __name__ == "__main__":
    main()
