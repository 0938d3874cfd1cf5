"""The results Au, Jiang & Cheung (2004) report, transcribed from Tables 2, 4, 5, 7 and 9.

Each entry is keyed by (case, condition label) and holds the number of stages and the
identified values in theta order (M1, M2, c, k per vehicle). Percentage errors are recomputed
from these values by eq. (34) rather than copied, so a misprint in a printed error (Table 7,
4 stations, 5 % noise: M2 = 26 875 kg is a 0.46 % error, printed 0.09 %) does not propagate.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PAPER_RESULTS", "PaperResult"]


@dataclass(frozen=True)
class PaperResult:
    """One row of a results table of the paper."""

    stages: int
    values: tuple[float, ...]
    table: str


def _r(stages: int, table: str, *values: float) -> PaperResult:
    return PaperResult(stages, tuple(float(v) for v in values), table)


_C2 = "Table 4"
_C3 = "Table 5"
_C4 = "Table 7"

PAPER_RESULTS: dict[tuple[int, str], PaperResult] = {
    (1, "noise-free"): _r(3, "Table 2", 4802, 27002, 86038, 9120620),
    # Case 2: population size, 5 % noise, station at 60 m
    (2, "pop=5"): _r(4, _C2, 4778, 27052, 86728, 9118394),
    (2, "pop=10"): _r(3, _C2, 4758, 27035, 86147, 9095260),
    (2, "pop=20"): _r(3, _C2, 4790, 26942, 85267, 9106979),
    (2, "pop=30"): _r(2, _C2, 4775, 27042, 85668, 9107513),
    (2, "pop=40"): _r(2, _C2, 4774, 27035, 85806, 9118959),
    (2, "pop=60"): _r(2, _C2, 4775, 26957, 86229, 9109327),
    (2, "pop=80"): _r(2, _C2, 4792, 26963, 85845, 9141072),
    (2, "pop=100"): _r(2, _C2, 4780, 26963, 86192, 9113324),
    # Case 3: noise level, population 30, station at 60 m
    (3, "noise=5%"): _r(2, _C3, 4775, 27042, 85668, 9107513),
    (3, "noise=10%"): _r(3, _C3, 4812, 27136, 86474, 9113098),
    (3, "noise=15%"): _r(3, _C3, 4774, 26962, 85855, 9162722),
    (3, "noise=20%"): _r(3, _C3, 4783, 26783, 85491, 9127093),
    (3, "noise=25%"): _r(3, _C3, 4762, 27185, 86006, 9147911),
    # Case 4: number of stations x noise level, population 30
    (4, "stations=1 noise=5%"): _r(2, _C4, 4775, 27042, 85668, 9107513),
    (4, "stations=2 noise=5%"): _r(2, _C4, 4813, 27019, 86424, 9110873),
    (4, "stations=3 noise=5%"): _r(2, _C4, 4808, 26982, 86149, 9106786),
    (4, "stations=4 noise=5%"): _r(2, _C4, 4814, 26875, 85887, 9087109),
    (4, "stations=6 noise=5%"): _r(2, _C4, 4781, 26967, 85777, 9116734),
    (4, "stations=1 noise=10%"): _r(3, _C4, 4812, 27136, 86474, 9113098),
    (4, "stations=2 noise=10%"): _r(3, _C4, 4793, 27038, 86464, 9110588),
    (4, "stations=3 noise=10%"): _r(3, _C4, 4827, 26882, 85798, 9097493),
    (4, "stations=4 noise=10%"): _r(2, _C4, 4773, 27012, 85767, 9099936),
    (4, "stations=6 noise=10%"): _r(2, _C4, 4799, 26962, 85777, 9115070),
    (4, "stations=1 noise=20%"): _r(3, _C4, 4783, 26783, 85491, 9127093),
    (4, "stations=2 noise=20%"): _r(3, _C4, 4844, 26948, 86114, 9088694),
    (4, "stations=3 noise=20%"): _r(3, _C4, 4821, 27024, 85743, 9106786),
    (4, "stations=4 noise=20%"): _r(2, _C4, 4819, 27106, 85862, 9123056),
    (4, "stations=6 noise=20%"): _r(2, _C4, 4814, 27011, 85777, 9092955),
    # Case 5: three vehicles, 10 % noise, population 60 (Table 9; four stages in both)
    (5, "stations=2"): _r(
        4, "Table 9",
        4757, 27266, 85790, 9237977,
        3861, 23988, 73212, 8711342,
        5465, 32276, 101615, 10068262,
    ),
    (5, "stations=6"): _r(
        4, "Table 9",
        4807, 27065, 86196, 9131049,
        3881, 23979, 71482, 8709654,
        5429, 31901, 100165, 10062176,
    ),
}
