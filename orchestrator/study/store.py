"""The results store of a study: one SQLite file, one row per point.

Why SQLite and not a Parquet dataset: rows arrive one batch at a time, in any order, over
hours, from a client that may be killed at any moment. SQLite appends a batch in one atomic
transaction (a killed client leaves the file consistent; the last unfinished transaction is
rolled back on the next open), enforces "every point exactly once" with its primary key, lets
``--resume`` ask which points are finished without reading the results, and is a single file in
the Python standard library. Parquet files are immutable: appending row by row means one file
per batch and a compaction step, and a file cut short by a kill is unreadable.
:func:`load_results` gives the table as a pandas DataFrame; ``DataFrame.to_parquet`` is one call
away for analysis elsewhere.

Table ``points``: ``point_id`` (position in :meth:`Study.points`), one column per parameter,
``status`` (``ok`` | ``error``), ``error`` (``Type: message``), ``traceback``, ``seed``,
``started`` (Unix time), ``duration_s``, ``worker`` (Dask worker address), then one column per
task output (added as outputs first appear). Lists and tables are stored as JSON text and
decoded by :func:`load_results`. Table ``meta`` holds the study's digest and defining JSON.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import time
from pathlib import Path

import numpy as np

from ..config import ConfigError
from .definition import Study, canonical_json

#: Columns every row has, besides the parameters and the task's outputs.
FIXED_COLUMNS = ("point_id", "status", "error", "traceback", "seed", "started", "duration_s",
                 "worker")

STORE_NAME = "results.sqlite"


class Store:
    """An open results store (use :meth:`create` or :meth:`open`)."""

    def __init__(self, path: Path, connection: sqlite3.Connection):
        self.path = path
        self._db = connection
        self._columns = [row[1] for row in self._db.execute("PRAGMA table_info(points)")]
        self._json = set(json.loads(self.meta("json_columns", "[]")))

    # -- opening ---------------------------------------------------------------------------
    @classmethod
    def create(cls, path, study: Study) -> "Store":
        """Create a new store for ``study`` at ``path`` (which must not exist, or be an empty
        file: see :func:`store_exists`).

        The schema and meta are written to a temporary file next to ``path``, which is then
        linked to ``path``: a store appears whole or not at all (a kill before the link leaves
        only the temporary file, which the next create replaces).
        """
        path = Path(path)
        if store_exists(path):
            raise ConfigError(f"a results store already exists at {path}.", study.path, None, None,
                              "add --resume to continue it, or choose another --out directory.")
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.new")
        temporary.unlink(missing_ok=True)
        try:
            with contextlib.closing(sqlite3.connect(temporary, isolation_level=None)) as db:
                columns = ", ".join(_quote(c) for c in [p.name for p in study.parameters])
                meta = {"digest": study.digest, "defining": canonical_json(study.defining),
                        "name": study.name, "n_points": str(len(study.points())),
                        "parameters": json.dumps([p.name for p in study.parameters]),
                        "created": str(time.time()), "json_columns": "[]"}
                db.executescript(f"""
                    BEGIN;
                    CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
                    CREATE TABLE points (point_id INTEGER PRIMARY KEY, {columns},
                        status TEXT NOT NULL, error TEXT, traceback TEXT, seed INTEGER,
                        started REAL, duration_s REAL, worker TEXT);""")
                db.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())
                db.execute("COMMIT")
            path.unlink(missing_ok=True)  # an empty file (store_exists), if any
            os.link(temporary, path)  # (fails if another process created it meanwhile)
        except FileExistsError:
            raise ConfigError(f"a results store already exists at {path}.", study.path, None, None,
                              "add --resume to continue it, or choose another --out directory.") from None
        finally:
            temporary.unlink(missing_ok=True)
        return cls(path, sqlite3.connect(path, isolation_level=None))

    @classmethod
    def open(cls, path, study: Study | None = None) -> "Store":
        """Open an existing store; with ``study``, refuse one made by a different study.

        Raises
        ------
        ConfigError
            When the file is missing, is not a study store, is damaged (SQLite's
            ``quick_check`` fails: found before any point is computed, not when its results
            would be stored), or ``study``'s digest differs (the message names the sections
            that changed).
        """
        path = Path(path)
        where = study.path if study else path
        if not path.is_file():
            raise ConfigError(f"no results store at {path}.", where, None, None,
                              "run the study without --resume first.")
        db = sqlite3.connect(path, isolation_level=None)
        try:
            problems = [row[0] for row in db.execute("PRAGMA quick_check")]
            if problems == ["ok"]:
                stored = dict(db.execute("SELECT key, value FROM meta"))
                store = cls(path, db)
        except sqlite3.DatabaseError as exc:
            db.close()
            if getattr(exc, "sqlite_errorname", "") != "SQLITE_CORRUPT":  # not SQLite, or not ours
                raise ConfigError(f"{path} is not a telecosim study store ({exc}).", where, None,
                                  None, "give the results.sqlite of a study (or its output "
                                  "directory).") from None
            problems = [str(exc)]
        if problems != ["ok"]:
            db.close()
            raise ConfigError(f"{path} is damaged (SQLite: {problems[0]}); its points cannot be "
                              "trusted.", where, None, None,
                              f"move it away and run the study again, or into another --out "
                              f"(`sqlite3 {path} .recover` may save the rows that are intact).")
        if study is not None and stored.get("digest") != study.digest:
            old = json.loads(stored.get("defining", "{}"))
            new = study.defining
            changed = sorted(k for k in set(old) | set(new)
                             if canonical_json(old.get(k)) != canonical_json(new.get(k)))
            store.close()
            raise ConfigError(
                f"the study config changed since the store {path} was made (changed: "
                f"{', '.join(changed) or 'unknown'}; digest {stored.get('digest', '?')[:12]} -> "
                f"{study.digest[:12]}). Resuming would mix results of two different studies.",
                study.path, None, None,
                "restore the old config, or run the changed study into another --out directory.")
        return store

    def close(self) -> None:
        """Close the database connection."""
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- reading ---------------------------------------------------------------------------
    def meta(self, key: str, default: str | None = None) -> str | None:
        """A value of the ``meta`` table."""
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return row[0] if row else default

    def finished_ids(self, status: str | None = None) -> set:
        """Ids of the stored points (only those with ``status`` when given)."""
        if status is None:
            rows = self._db.execute("SELECT point_id FROM points")
        else:
            rows = self._db.execute("SELECT point_id FROM points WHERE status = ?", (status,))
        return {row[0] for row in rows}

    def counts(self) -> dict:
        """Number of stored points per status."""
        return dict(self._db.execute("SELECT status, COUNT(*) FROM points GROUP BY status"))

    def frame(self):
        """All rows as a pandas DataFrame ordered by ``point_id`` (JSON columns decoded)."""
        import pandas as pd

        frame = pd.read_sql_query("SELECT * FROM points ORDER BY point_id", self._db)
        for column in self._json & set(frame.columns):
            frame[column] = [json.loads(v) if isinstance(v, str) else v for v in frame[column]]
        return frame

    # -- writing ---------------------------------------------------------------------------
    def write(self, rows: list) -> None:
        """Insert finished points in one transaction (new output columns are added first).

        Raises
        ------
        sqlite3.IntegrityError
            When a point is already stored (the runner never submits stored points).
        """
        if not rows:
            return
        prepared = [{k: self._encode(k, v) for k, v in row.items()} for row in rows]
        new = sorted({k for row in prepared for k in row} - set(self._columns))
        self._db.execute("BEGIN IMMEDIATE")
        try:
            for column in new:
                self._db.execute(f"ALTER TABLE points ADD COLUMN {_quote(column)}")
                self._columns.append(column)
            self._db.execute("UPDATE meta SET value = ? WHERE key = 'json_columns'",
                             (json.dumps(sorted(self._json)),))
            for row in prepared:
                names = list(row)
                self._db.execute(
                    f"INSERT INTO points ({', '.join(map(_quote, names))}) "
                    f"VALUES ({', '.join('?' * len(names))})", [row[n] for n in names])
            self._db.execute("COMMIT")
        except BaseException:
            self._db.execute("ROLLBACK")
            self._columns = [row[1] for row in self._db.execute("PRAGMA table_info(points)")]
            raise

    def delete(self, status: str) -> int:
        """Delete the stored points with ``status`` (for ``--retry-failed``); return how many."""
        cursor = self._db.execute("DELETE FROM points WHERE status = ?", (status,))
        return cursor.rowcount

    def _encode(self, column: str, value):
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if value is None or isinstance(value, (bool, int, float, str)):
            return value
        self._json.add(column)
        return canonical_json(value)


def store_exists(path) -> bool:
    """Whether ``path`` holds a store (or anything else that is not to be replaced): an empty
    regular file does not count. A store is created whole (:meth:`Store.create`); a 0-byte
    ``results.sqlite`` was left by an older version killed between creating the file and
    writing its schema, and holds no point."""
    path = Path(path)
    if path.is_symlink() or not path.exists():
        return path.is_symlink()
    return not (path.is_file() and path.stat().st_size == 0)


def load_results(path):
    """The results of a study as a pandas DataFrame (``path``: the store file or its directory).

    Examples
    --------
    >>> frame = load_results("out/studies/fig7_fig8")          # doctest: +SKIP
    >>> frame[frame.status == "ok"].J_symmetric_nonneg.max()   # doctest: +SKIP
    """
    path = Path(path)
    if path.is_dir():
        path = path / STORE_NAME
    with Store.open(path) as store:
        return store.frame()


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'
