"""BLAS thread limits for vehid's small dense linear algebra (threadpoolctl).

vehid's matrices are small (a few hundred rows at most: the road's ridge solves, Fisher
matrices), where a multi-threaded BLAS gains little on an idle machine and loses badly on a
busy one: with the cores oversubscribed (a study's worker processes, a test run in
parallel), OpenBLAS's spinning threads made a 282 x 282 Cholesky factorisation take 25x
longer than on one thread. Hot loops and worker processes therefore run their BLAS on one
thread. The limit is scoped (:func:`one_blas_thread`) or set for a worker process's lifetime
(:func:`limit_process_blas`); nothing is changed at ``import vehid``.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any

__all__ = ["limit_process_blas", "one_blas_thread"]

_CONTROLLER: Any = None


def _controller() -> Any:
    """The BLAS libraries of NumPy and SciPy (both loaded first), found once per process."""
    global _CONTROLLER
    if _CONTROLLER is None:
        import numpy.linalg  # noqa: F401  (load NumPy's BLAS)
        import scipy.linalg  # noqa: F401  (and SciPy's, a separate library)
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def one_blas_thread() -> AbstractContextManager[Any]:
    """Context manager: NumPy's and SciPy's BLAS run on one thread inside the block.

    Returns
    -------
    contextlib.AbstractContextManager
        The previous limits are restored on exit (about 15 µs in all).
    """
    limiter: AbstractContextManager[Any] = _controller().limit(limits=1, user_api="blas")
    return limiter


def limit_process_blas() -> None:
    """Limit NumPy's and SciPy's BLAS to one thread for the rest of this process (for the
    worker processes of a study, which already use every core between them)."""
    _controller().limit(limits=1, user_api="blas")
