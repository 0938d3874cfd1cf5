"""Failure classes of a study, and the guard that ends worker processes with their parent.

A study run can fail in two ways that must not be confused:

- a **method failure**: the identification raised or returned nonsense. It is stored as an error
  row (``error`` not NULL) and counted against the method in the report;
- an **infrastructure failure**: the machinery running the identifications failed — a worker
  process was killed (out of memory, ``kill -9``), the process pool broke, the Dask scheduler
  was lost, a Dask task killed its workers (``KilledWorker``), no Dask worker joined. Nothing
  about the run is stored, so running the study again (a plain resume) runs it again.
  :class:`InfrastructureError` carries the one-line reason; ``vehid run`` prints it and exits
  with :data:`EXIT_INFRASTRUCTURE`.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

__all__ = [
    "EXIT_INFRASTRUCTURE",
    "InfrastructureError",
    "PlanError",
    "worker_initializer",
]

#: Exit code of ``vehid run`` after an infrastructure failure (2 is bad input, 130 Ctrl-C).
EXIT_INFRASTRUCTURE = 3

#: Seconds between two checks of the worker watchdog (:func:`worker_initializer`).
WATCHDOG_INTERVAL = 0.2

_PR_SET_PDEATHSIG = 1


class InfrastructureError(RuntimeError):
    """The machinery of a study failed, not a method; the message is one line.

    The runs concerned are not stored: running the study again runs them.
    """


class PlanError(ValueError):
    """A study plan that cannot be run (too many runs, runs that cannot fit in memory)."""


def _set_parent_death_signal(sig: int) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent dies; False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)) == 0
    except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
        return False


def _watchdog(parent_pid: int) -> None:
    while True:
        time.sleep(WATCHDOG_INTERVAL)
        if os.getppid() != parent_pid:  # the parent died: this process was re-parented
            os.kill(os.getpid(), signal.SIGKILL)


def worker_initializer(parent_pid: int) -> None:
    """Initializer of a study's worker processes (started with the ``spawn`` method).

    - Ctrl-C reaches the whole process group, but only the parent acts on it (it stores what
      finished, then stops its workers), so workers ignore SIGINT;
    - on Linux the kernel kills the worker when its parent dies (``prctl(PR_SET_PDEATHSIG,
      SIGKILL)``), even while it computes inside a native kernel holding the GIL;
    - a daemon thread checks every :data:`WATCHDOG_INTERVAL` s that the parent is still
      ``parent_pid`` (other systems, and the window before ``prctl`` took effect).

    Parameters
    ----------
    parent_pid : int
        Process id of the study process that started the worker.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(
        target=_watchdog, args=(parent_pid,), name="vehid-parent-watchdog", daemon=True
    ).start()
