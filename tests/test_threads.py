"""BLAS thread limits (vehid._threads): scoped, restored, and per process."""

from __future__ import annotations

import subprocess
import sys

import numpy.linalg  # noqa: F401  (load NumPy's BLAS)
import scipy.linalg  # noqa: F401  (and SciPy's)
from threadpoolctl import threadpool_info

from vehid._threads import one_blas_thread


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_one_blas_thread_limits_inside_and_restores_after() -> None:
    before = _blas_threads()
    assert before, "NumPy's and SciPy's BLAS must be visible to threadpoolctl"
    with one_blas_thread():
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before


def test_limit_process_blas_sets_one_thread_for_the_process() -> None:
    code = (
        "from threadpoolctl import threadpool_info\n"
        "from vehid._threads import limit_process_blas\n"
        "limit_process_blas()\n"
        "print(sorted({i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'}))"
    )
    env_free = {"OPENBLAS_NUM_THREADS": "2", "PATH": ""}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env_free, check=True).stdout
    assert out.strip() == "[1]"
