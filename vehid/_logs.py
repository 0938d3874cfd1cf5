"""Quiet third-party loggers for a block (the samplers' progress chatter, Dask's tracebacks)."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

__all__ = ["quiet_loggers"]


@contextlib.contextmanager
def quiet_loggers(*names: str, level: int = logging.CRITICAL) -> Iterator[None]:
    """Raise the named loggers, and their existing children, to ``level`` for the block, then
    restore every level.

    Parameters
    ----------
    *names : str
        Top-level logger names (``"distributed"`` covers ``"distributed.worker"``).
    level : int
        The level they get inside the block (default CRITICAL: everything below is dropped).
    """
    known = list(logging.root.manager.loggerDict)
    loggers = [logging.getLogger(n) for n in known if n.split(".")[0] in names]
    loggers += [logging.getLogger(n) for n in names if n not in known]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(level)
    try:
        yield
    finally:
        for lg, old in zip(loggers, levels, strict=True):
            lg.setLevel(old)
