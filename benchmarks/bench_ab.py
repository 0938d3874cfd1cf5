"""Case 1's fast path in µs per evaluation, for A/B runs of two checkouts of vehid.

Run it alternately on two checkouts, so that drift on a shared machine hits both alike::

    git worktree add /tmp/old <commit>
    for i in 1 2 3; do PYTHONPATH=/tmp/old python benchmarks/bench_ab.py; \\
                       python benchmarks/bench_ab.py; done

Each line: the checkout's folder, then the best of 5 (µs per evaluation of
``vehid.simulate_batch`` on Case 1) at batch 1, 30 and 1000.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import vehid


def main() -> None:
    sc = vehid.paper_case(1).scenario
    rng = np.random.default_rng(0)
    out = [Path(vehid.__file__).resolve().parents[1].name]
    for batch in (1, 30, 1000):
        theta = sc.theta() * rng.uniform(0.8, 1.2, size=(batch, 4))
        vehid.simulate_batch(sc, theta[:1])  # compile / load
        n_calls = max(1, 3000 // batch)
        best = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n_calls):
                vehid.simulate_batch(sc, theta)
            best = min(best, (time.perf_counter() - t0) / (n_calls * batch))
        out.append(f"{best * 1e6:.2f}")
    print(" ".join(out))


if __name__ == "__main__":
    main()
