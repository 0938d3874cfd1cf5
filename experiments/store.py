"""SQLite results store: one row per identification run, committed as soon as it finishes.

The database runs in WAL mode with ``synchronous=FULL``; every :meth:`ResultStore.insert` is
its own transaction, so a killed study loses at most the runs still in flight. ``run_key`` is
UNIQUE and rows are written with ``INSERT OR IGNORE``: a run stored twice (a resumed study, two
processes on one database) is kept once.

Array-valued columns (estimate, truth, errors, intervals, trace, ...) hold JSON text.
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["COLUMNS", "JSON_COLUMNS", "ResultStore"]

SCHEMA_VERSION = 1

#: Column name -> SQLite type of the ``runs`` table (besides the integer primary key ``id``).
COLUMNS: dict[str, str] = {
    "run_key": "TEXT NOT NULL UNIQUE",
    "spec_hash": "TEXT NOT NULL",
    "study": "TEXT NOT NULL",
    "scenario": "TEXT NOT NULL",
    "case_number": "INTEGER",
    "scenario_json": "TEXT NOT NULL",
    "strategy": "TEXT NOT NULL",
    "strategy_label": "TEXT NOT NULL",
    "options_json": "TEXT NOT NULL",
    "budget": "REAL",
    "noise": "REAL NOT NULL",
    "stations_json": "TEXT NOT NULL",
    "n_stations": "INTEGER NOT NULL",
    "n_vehicles": "INTEGER NOT NULL",
    "bounds_json": "TEXT NOT NULL",
    "cost_form": "TEXT NOT NULL",
    "root_seed": "INTEGER NOT NULL",
    "seed_index": "INTEGER NOT NULL",
    "noise_seed": "INTEGER NOT NULL",
    "strategy_seed": "INTEGER NOT NULL",
    "names_json": "TEXT NOT NULL",
    "truth_json": "TEXT NOT NULL",
    "estimate_json": "TEXT",
    "errors_json": "TEXT",
    "max_error": "REAL",
    "fun": "REAL",
    "nfev": "INTEGER",
    "nit": "INTEGER",
    "wall_time": "REAL",
    "cpu_time": "REAL",
    "total_time": "REAL",
    "success": "INTEGER NOT NULL",
    "message": "TEXT NOT NULL",
    "error": "TEXT",
    "interval_level": "REAL",
    "interval_lower_json": "TEXT",
    "interval_upper_json": "TEXT",
    "interval_source": "TEXT",
    "trace_json": "TEXT",
    "extras_json": "TEXT",
    "worker": "TEXT",
    "vehid_version": "TEXT",
    "finished_at": "TEXT",
}

#: Columns holding JSON text, decoded by :meth:`ResultStore.rows` when ``decode=True``.
JSON_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c.endswith("_json"))


class ResultStore:
    """The results database of one or more studies.

    Parameters
    ----------
    path : str or path-like
        SQLite file; created (with its folder) if missing, unless ``create=False``.
    create : bool
        If False, a missing file raises ValueError instead of being created.

    Notes
    -----
    Use as a context manager or call :meth:`close`. Only the process that runs the study
    writes; workers return rows to it.
    """

    def __init__(self, path: str | os.PathLike[str], *, create: bool = True) -> None:
        if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
            raise ValueError(f"path must be a str or os.PathLike, got {path!r}")
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise ValueError(f"results database {str(self.path)!r} does not exist")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        self._con.execute("PRAGMA busy_timeout = 60000")
        self._con.execute("PRAGMA journal_mode = WAL")
        self._con.execute("PRAGMA synchronous = FULL")
        self._create()

    # ------------------------------------------------------------------ schema
    def _create(self) -> None:
        cols = ",\n  ".join(f"{name} {kind}" for name, kind in COLUMNS.items())
        with self._transaction():
            self._con.execute(
                f"CREATE TABLE IF NOT EXISTS runs (\n  id INTEGER PRIMARY KEY,\n  {cols}\n)"
            )
            self._con.execute(
                "CREATE TABLE IF NOT EXISTS studies (spec_hash TEXT PRIMARY KEY, name TEXT, "
                "path TEXT, spec_text TEXT, n_planned INTEGER, first_run_at TEXT)"
            )
            self._con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self._con.execute(
                "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            self._con.execute("CREATE INDEX IF NOT EXISTS runs_spec ON runs (spec_hash)")
        version = self._con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if version is None or int(version[0]) != SCHEMA_VERSION:
            raise ValueError(
                f"results database {str(self.path)!r} has schema version {version and version[0]}, "
                f"this vehid writes version {SCHEMA_VERSION}"
            )

    def _transaction(self) -> Any:
        store = self

        class _Tx:
            def __enter__(self) -> None:
                store._con.execute("BEGIN IMMEDIATE")

            def __exit__(self, exc_type: Any, *args: Any) -> None:
                store._con.execute("ROLLBACK" if exc_type else "COMMIT")

        return _Tx()

    # ------------------------------------------------------------------ writing
    def record_study(self, spec_hash: str, name: str, path: str, text: str, n_planned: int) -> None:
        """Remember a study's spec (first time only)."""
        with self._transaction():
            self._con.execute(
                "INSERT OR IGNORE INTO studies VALUES (?, ?, ?, ?, ?, datetime('now'))",
                (spec_hash, name, path, text, int(n_planned)),
            )

    def insert(self, row: Mapping[str, Any]) -> bool:
        """Store one run and commit; False if its ``run_key`` was already stored.

        Raises
        ------
        ValueError
            If ``row`` has a key that is not a column, or lacks a NOT NULL column.
        """
        unknown = sorted(set(row) - set(COLUMNS))
        if unknown:
            raise ValueError(f"row has unknown column(s) {unknown}; columns: {list(COLUMNS)}")
        missing = [c for c, k in COLUMNS.items() if "NOT NULL" in k and row.get(c) is None]
        if missing:
            raise ValueError(f"row lacks required column(s) {missing}")
        names = list(row)
        sql = (
            f"INSERT OR IGNORE INTO runs ({', '.join(names)}) "
            f"VALUES ({', '.join('?' for _ in names)})"
        )
        with self._transaction():
            cur = self._con.execute(sql, [_sql_value(row[n]) for n in names])
        return cur.rowcount == 1

    def delete_errors(self, keys: Iterable[str] | None = None) -> int:
        """Delete the rows of failed runs (``error`` not NULL), optionally only ``keys``."""
        with self._transaction():
            if keys is None:
                cur = self._con.execute("DELETE FROM runs WHERE error IS NOT NULL")
            else:
                cur = self._con.executemany(
                    "DELETE FROM runs WHERE error IS NOT NULL AND run_key = ?",
                    [(k,) for k in keys],
                )
        return int(cur.rowcount)

    # ------------------------------------------------------------------ reading
    def keys(self) -> set[str]:
        """Run keys already stored."""
        return {r[0] for r in self._con.execute("SELECT run_key FROM runs")}

    def error_keys(self) -> set[str]:
        """Run keys of stored failed runs."""
        return {r[0] for r in self._con.execute("SELECT run_key FROM runs WHERE error IS NOT NULL")}

    def count(self) -> int:
        """Number of stored runs."""
        return int(self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def rows(self, *, decode: bool = True, spec_hash: str | None = None) -> list[dict[str, Any]]:
        """All runs in insertion order as dicts; JSON columns decoded when ``decode``."""
        sql = "SELECT * FROM runs"
        args: tuple[Any, ...] = ()
        if spec_hash is not None:
            sql += " WHERE spec_hash = ?"
            args = (spec_hash,)
        cur = self._con.execute(sql + " ORDER BY id", args)
        names = [d[0] for d in cur.description]
        out = []
        for values in cur:
            row = dict(zip(names, values, strict=True))
            if decode:
                for c in JSON_COLUMNS:
                    if row.get(c) is not None:
                        row[c] = json.loads(row[c])
            out.append(row)
        return out

    def studies(self) -> list[dict[str, Any]]:
        """The studies recorded in this database."""
        cur = self._con.execute("SELECT * FROM studies ORDER BY first_run_at")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, v, strict=True)) for v in cur]

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Close the connection."""
        self._con.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *args: Any) -> None:
        self.close()


def _sql_value(value: Any) -> Any:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return value.item()
    return value
