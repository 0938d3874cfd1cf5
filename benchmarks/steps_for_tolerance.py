"""Steps for a tolerance: Newmark vs its Richardson extrapolation, and the error estimate of
``vehid converge`` against the true error.

Run: python benchmarks/steps_for_tolerance.py [--case K] [--cutoff HZ ...]

For a 200 Hz record of the case (0.5 s lead and tail, 4th-order zero-phase Butterworth
low-pass), every setting's prediction is compared with a converged truth (128 modes, 64 steps
per sample, Richardson-extrapolated); the table gives the true relative RMS error, the estimate
of :func:`vehid.model.convergence.estimate_error` and their ratio, and the cost in simulated
mode-steps relative to the paper's 3 modes at one step per sample. Machine-independent: no
timing is involved.
"""

from __future__ import annotations

import argparse

import numpy as np

import vehid
from vehid.model.convergence import estimate_error
from vehid.model.measurement import Butterworth, MeasurementChain, Sampling
from vehid.model.record_model import RecordModel

SETTINGS = (
    (3, 1, False), (8, 4, False), (16, 8, False), (32, 8, False), (32, 16, False),
    (32, 32, False), (8, 2, True), (16, 4, True), (32, 4, True), (32, 8, True),
)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=int, default=1)
    parser.add_argument("--cutoff", type=float, nargs="+", default=[10.0, 25.0])
    args = parser.parse_args()
    sc = vehid.paper_case(args.case).scenario
    theta = sc.theta()
    n_samples = int((0.5 + sc.duration + 0.5) * 200.0) + 1
    for cutoff in args.cutoff:
        chain = MeasurementChain(Sampling(200.0, n_samples), t_enter=0.5,
                                 filter=Butterworth(4, cutoff))
        truth = RecordModel(sc.replace(n_modes=128), chain, 64, extrapolate=True)
        ref = truth.predict_batch(theta[None])[0]
        print(f"Case {args.case}, 200 Hz record, {cutoff:g} Hz zero-phase low-pass")
        print(f"{'modes':>6}{'steps/sample':>14}{'Richardson':>12}{'true error':>12}"
              f"{'estimate':>10}{'ratio':>7}{'cost':>8}")
        for n, r, ext in SETTINGS:
            model = RecordModel(sc.replace(n_modes=n), chain, r, extrapolate=ext)
            true = _rms(model.predict_batch(theta[None])[0] - ref) / _rms(ref)
            est = estimate_error(model, theta).relative_error
            cost = n * r * (3 if ext else 1) / 3.0
            print(f"{n:>6}{r:>14}{('yes' if ext else 'no'):>12}{true:>12.2e}{est:>10.2e}"
                  f"{est / true:>7.2f}{cost:>8.0f}")
        print()


if __name__ == "__main__":
    main()
