"""Helpers of the experiment-runner tests: a cheap, slow-on-purpose strategy and spec writers.

The strategy lives in an importable module (not in a test file) so that worker processes and
Dask workers can import it by its ``module:Class`` target.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

import vehid
from vehid.problem.result import IdentificationResult

TEST_STRATEGY = "test_slow_search"


@dataclass(frozen=True, kw_only=True)
class SlowRandomSearch(vehid.Strategy):
    """Best of ``n_points`` uniform random candidates (one batch), then sleep ``delay`` s.

    ``fail=True`` raises instead, to exercise the error rows; ``crash=True`` kills its own
    process (SIGKILL), as the kernel's OOM killer would, to exercise infrastructure failures.
    """

    name: ClassVar[str] = TEST_STRATEGY

    n_points: int = 16
    delay: float = 0.0
    fail: bool = False
    crash: bool = False

    def _validate(self) -> None:
        n = self.n_points
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n_points must be an integer >= 1, got {self.n_points!r}")
        if not isinstance(self.delay, (int, float)) or self.delay < 0:
            raise ValueError(f"delay must be a number >= 0, got {self.delay!r}")

    def _identify(
        self, objective: vehid.Objective, rng: np.random.Generator
    ) -> IdentificationResult:
        if self.fail:
            raise RuntimeError("deliberate failure of the test strategy")
        if self.crash:
            os.kill(os.getpid(), signal.SIGKILL)
        space = objective.space
        pts = space.from_unit(rng.random((self.n_points, space.n_params)))
        cost = objective.cost_batch(pts)
        if self.delay:
            time.sleep(self.delay)
        i = int(np.argmin(cost))
        return IdentificationResult(
            x=pts[i], fun=float(cost[i]), success=True, message="best random candidate", nit=1,
            covariance=np.diag((0.1 * space.width) ** 2),
        )


def register() -> None:
    """Register the test strategy once per process (for the study subprocesses)."""
    if TEST_STRATEGY not in vehid.available_strategies():
        vehid.register_strategy(TEST_STRATEGY, SlowRandomSearch)


@contextlib.contextmanager
def registered() -> Iterator[None]:
    """The test strategy registered for the duration of the block (then removed again, so
    other test modules see only the real strategies)."""
    added = TEST_STRATEGY not in vehid.available_strategies()
    if added:
        vehid.register_strategy(TEST_STRATEGY, SlowRandomSearch)
    try:
        yield
    finally:
        if added:
            vehid.problem.strategy.unregister_strategy(TEST_STRATEGY)


def write_spec(
    path: Path,
    *,
    n_seeds: int = 3,
    noise_levels: tuple[float, ...] = (0.0, 0.05),
    delay: float = 0.0,
    extra: str = "",
    root_seed: int = 11,
) -> Path:
    """A small study on Case 1 (100 time steps, bounds ±50 % around the truth): least squares
    with a tiny budget and the test strategy."""
    levels = ", ".join(repr(v) for v in noise_levels)
    path.write_text(
        f"""
name = "test-study"
root_seed = {root_seed}
n_seeds = {n_seeds}
noise_levels = [{levels}]
trace_points = 20

[bounds]
kind = "around_truth"

[[scenarios]]
case = 1
overrides = {{ n_steps = 100 }}

[[strategies]]
name = "least_squares"
label = "ls"
options = {{ n_starts = 1, max_nfev = 10 }}

[[strategies]]
name = "{TEST_STRATEGY}"
label = "slow"
options = {{ n_points = 8, delay = {delay!r} }}
{extra}
"""
    )
    return path


#: Columns that must agree between two runs of the same plan (everything but timing/host).
DETERMINISTIC_COLUMNS: tuple[str, ...] = (
    "run_key", "scenario", "strategy", "strategy_label", "options_json", "noise",
    "stations_json", "seed_index", "noise_seed", "strategy_seed", "truth_json",
    "estimate_json", "errors_json", "max_error", "fun", "nfev", "nit", "success", "message",
    "error", "interval_lower_json", "interval_upper_json", "interval_source", "trace_json",
    "extras_json",
)


def deterministic_rows(rows: list[dict[str, Any]]) -> dict[str, tuple[Any, ...]]:
    """run_key -> the deterministic columns of a row."""
    return {r["run_key"]: tuple(r[c] for c in DETERMINISTIC_COLUMNS) for r in rows}
