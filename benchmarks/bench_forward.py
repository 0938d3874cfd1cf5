"""Forward-model speed: microseconds per evaluation of the batched kernel vs the plain reference.

Run: python benchmarks/bench_forward.py [--repeat R]

Absolute times drift on shared machines, so every figure is also given as the ratio to the
plain per-time-step NumPy reference (vehid.reference), which solves the same equations. The
one-off numba compile cost is measured in a fresh process with an empty cache directory, and
the warm start (cache hit) in a second fresh process.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import vehid
from vehid.reference import reference_simulate

_STARTUP = (
    "import time; t0 = time.perf_counter(); import vehid; sc = vehid.paper_case({case}).scenario; "
    "vehid.simulate_batch(sc, sc.theta()[None]); vehid.simulate(sc); "
    "print(time.perf_counter() - t0)"
)


def _startup_seconds(cache_dir: str, case: int = 1) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", _STARTUP.format(case=case)],
        env=env, capture_output=True, text=True, check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def _per_eval_us(scenario: vehid.Scenario, batch: int, repeat: int) -> float:
    rng = np.random.default_rng(0)
    theta = scenario.theta() * rng.uniform(0.8, 1.2, size=(batch, 4 * scenario.n_vehicles))
    vehid.simulate_batch(scenario, theta[:1])  # compile / load
    n_calls = max(1, int(3000 / batch))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n_calls):
            vehid.simulate_batch(scenario, theta)
        best = min(best, (time.perf_counter() - t0) / (n_calls * batch))
    return best * 1e6


def _reference_us(scenario: vehid.Scenario, repeat: int) -> float:
    theta = scenario.theta()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        reference_simulate(scenario, theta)
        best = min(best, time.perf_counter() - t0)
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        cold = _startup_seconds(cache)
        warm = _startup_seconds(cache)
    print(
        f"numba compile + first call (empty cache): {cold:.2f} s; "
        f"warm start (cached): {warm:.2f} s"
    )
    print(f"{'scenario':<34}{'batch':>7}{'us/eval':>12}{'reference us':>15}{'speed-up':>11}")
    cases = ((1, "Case 1 (1 vehicle, 1 station)"), (5, "Case 5 (3 vehicles, 6 stations)"))
    for case, label in cases:
        sc = vehid.paper_case(case).scenario
        if case == 5:
            sc = sc.replace(stations=vehid.cases.STATION_LAYOUTS[6])
        ref = _reference_us(sc, max(1, args.repeat // 2))
        for batch in (1, 30, 1000):
            us = _per_eval_us(sc, batch, args.repeat)
            print(f"{label:<34}{batch:>7}{us:>12.2f}{ref:>15.0f}{ref / us:>10.0f}x")


if __name__ == "__main__":
    main()
