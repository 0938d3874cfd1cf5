"""Study throughput: identifications per minute with 1, 2, ... local worker processes.

Run: python benchmarks/bench_study.py [--seeds 25] [--workers 1 2]

The study is Case 1 at 5 % and 10 % noise, least squares (4 starts) and differential evolution
(population 8, 150 generations) on the paper's search domains, ``--seeds`` noise realisations:
4 x seeds identifications (100 by default), each a fraction of a second, so the figures
include the runner's overheads (process start-up, one SQLite commit per run). Each worker
count runs the whole study into a fresh database.

Printed per worker count: wall time, runs per minute, speed-up over 1 worker, parallel
efficiency (speed-up / workers), utilisation (sum of the runs' own wall times / (workers x
wall time); what is missing is start-up and scheduling) and cores used (sum of the runs' CPU
times / wall time: below the worker count when other jobs share the cores). On a machine
shared with other jobs the efficiency is a lower bound.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import tempfile
import time
from pathlib import Path

from vehid.experiments.runner import run_study

SPEC = """
name = "bench"
root_seed = 1
n_seeds = {seeds}
noise_levels = [0.05, 0.10]

[[scenarios]]
case = 1

[[strategies]]
name = "least_squares"
label = "ls"
options = {{ n_starts = 4, max_nfev = 60 }}

[[strategies]]
name = "differential_evolution"
label = "de"
options = {{ popsize = 8, maxiter = 150, tol = 1e-12 }}
"""


def _sums(db: Path) -> tuple[float, float]:
    """Sum over the runs of their own wall time and of their CPU time, s."""
    con = sqlite3.connect(db)
    try:
        busy, cpu = con.execute("SELECT SUM(total_time), SUM(cpu_time) FROM runs").fetchone()
        return float(busy or 0.0), float(cpu or 0.0)
    finally:
        con.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=25, help="noise seeds (4 runs each)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    if args.seeds < 1 or any(w < 1 for w in args.workers):
        parser.error("--seeds and --workers must be >= 1")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"cpu_count {os.cpu_count()}, load average before {load[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "bench.toml"
        spec.write_text(SPEC.format(seeds=args.seeds))
        warm = Path(tmp) / "warm.toml"
        warm.write_text(SPEC.format(seeds=1))
        # imports and the numba cache of this process, outside the timings
        run_study(warm, db_path=Path(tmp) / "warm.db", workers=1, progress=False)
        base_rate = None
        print(f"{'workers':>7} {'runs':>5} {'wall s':>8} {'runs/min':>9} {'speed-up':>9} "
              f"{'efficiency':>10} {'utilisation':>11} {'cores used':>10}")
        for w in args.workers:
            db = Path(tmp) / f"w{w}.db"
            t0 = time.perf_counter()
            summary = run_study(spec, db_path=db, workers=w, progress=False)
            wall = time.perf_counter() - t0
            rate = 60.0 * summary["ran"] / wall
            base_rate = rate if base_rate is None else base_rate
            speedup = rate / base_rate
            busy, cpu = _sums(db)
            print(f"{w:>7} {summary['ran']:>5} {wall:>8.2f} {rate:>9.0f} {speedup:>9.2f} "
                  f"{speedup / w:>10.2f} {busy / (w * wall):>11.2f} {cpu / wall:>10.2f}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average after {load[0]:.2f} (efficiency is relative to the first row)")


if __name__ == "__main__":
    main()
