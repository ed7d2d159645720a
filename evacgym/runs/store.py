"""The results store: one SQLite row per evacuation run, written as runs finish.

* One row per run, keyed by the task's hash (:attr:`evacgym.runs.sweep.Task.key`): the full
  scenario (layout, d, w, v_d, N), seed, ``dt``, time limit, engine options, engine version and
  source hash, every measurement of :meth:`evacgym.sfm.EvacuationResult.summary` (also kept whole as
  JSON in ``summary``), wall time and the worker that ran it.
* Each row is its own SQLite transaction (WAL journal, ``synchronous=FULL``): a run is either in
  the store completely or not at all, whenever the process is killed. Re-running a sweep skips the
  keys already present (:meth:`ResultStore.done_keys`); the primary key makes a duplicate impossible.
* Comparability: a store is pinned to one engine version and one ``dt`` (those of the first sweep
  that writes to it). Rows or sweeps with another version or ``dt`` raise
  :class:`NotComparableError` unless the store is opened with ``allow_mixed=True``, which marks it
  mixed for good (then readers should group by ``engine_version`` and ``dt``, as
  :mod:`evacgym.runs.stats` does).
* The accuracy guard: ``validated``, ``max_step_m`` and ``validation`` of
  :meth:`evacgym.sfm.EvacuationResult.summary`, and ``validation_scheme``, the meaning of the label
  (:data:`evacgym.sfm.validation.VALIDATION_SCHEME`), stamped by :meth:`ResultStore.put` on every
  row it is handed with a ``validation``. Rows stored before the domain check have it NULL and
  keep their label: their ``"ok"`` meant "the setting is in the validated table and the step check
  passed", whatever the reading, scene family, N and v_d; from scheme 2 on, ``"ok"`` also needs the
  run inside the domain the setting was validated in, else ``"extrapolated"`` (``validated`` 0).
  The label is derived from the run, not part of its physics, so it does not bump the engine
  version (which pins comparability and is in every task key): the measurements of an old and a
  new row of the same task are identical, a resumed sweep does not rerun old rows, and readers that
  count labels group by ``validation_scheme`` (the reproduce report does).
* Tasks that failed (worker deaths beyond the retry limit, crashes) go to a ``failures`` table, not
  to ``runs``; a later run of the sweep tries them again.
* :meth:`ResultStore.export` writes CSV (stdlib) or Parquet (pandas + pyarrow), atomically, with
  the mode the umask implies.
* Concurrent sweeps into one store share the work through a ``claims`` table: a task is claimed
  (its key, the claiming sweep's host and pid) right before it runs, and released when its row is
  stored or it failed. A task claimed by another live process is left to it; a claim whose process
  is gone (same host, pid no longer running) is stale and is taken over (:func:`claim_task`).
  Claims of processes on other hosts are respected until they are released.
* Bad stores fail with a one-line ``ValueError``: a folder, a file that is not SQLite (corrupt),
  a read-only file or folder (open it with ``readonly=True`` to read it).
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import os
import socket
import sqlite3
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .._fileio import atomic_path, check_link, check_writable, is_read_only

__all__ = ["ResultStore", "NotComparableError", "COLUMNS", "DETERMINISTIC_COLUMNS", "claim_task", "process_alive"]

#: Column name -> SQLite type, in table order.
COLUMNS: dict[str, str] = {
    "key": "TEXT PRIMARY KEY",
    "layout": "TEXT NOT NULL", "d": "REAL", "w": "REAL", "v_d": "REAL NOT NULL", "n_agents": "INTEGER NOT NULL",
    "seed": "INTEGER NOT NULL", "dt": "REAL NOT NULL", "time_limit": "REAL NOT NULL", "options": "TEXT NOT NULL",
    "engine_version": "TEXT NOT NULL", "engine_source": "TEXT",
    "status": "TEXT NOT NULL", "finished": "INTEGER", "flow": "REAL", "evacuated": "INTEGER", "n_target": "INTEGER",
    "t_e": "REAL", "t_end": "REAL", "mean_inner_density": "REAL", "mean_overlap": "REAL", "p_block_exit": "REAL",
    "p_block_vestibule_door": "REAL", "p_block_inside_vestibule": "REAL", "steps": "INTEGER",
    "agent_steps": "INTEGER", "error": "TEXT", "summary": "TEXT",
    "validated": "INTEGER", "max_step_m": "REAL", "validation": "TEXT",
    "design": "TEXT", "p_block": "TEXT", "validation_scheme": "INTEGER",
    "wall_time_s": "REAL", "ns_per_agent_step": "REAL", "worker": "TEXT", "created_at": "TEXT",
}

#: Columns that depend only on the task (equal on every executor); the rest are timings and provenance.
DETERMINISTIC_COLUMNS: tuple[str, ...] = tuple(
    c for c in COLUMNS if c not in ("wall_time_s", "ns_per_agent_step", "worker", "created_at")
)

_BOOL = ("finished", "validated")
#: Columns added after schema 1: a store without them gains them (NULL in its old rows).
_ADDED_COLUMNS = ("validated", "max_step_m", "validation", "design", "p_block", "validation_scheme")

_CLAIMS_TABLE = ("CREATE TABLE IF NOT EXISTS claims (key TEXT PRIMARY KEY, host TEXT NOT NULL, pid INTEGER NOT NULL, "
                 "at TEXT NOT NULL)")


def process_alive(host: str, pid: int) -> bool:
    """Whether the process ``pid`` on ``host`` may still be running: checked on this host
    (``os.kill(pid, 0)``), assumed alive on another host."""
    if host != socket.gethostname():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:
        return False
    return True


def claim_task(path: str | os.PathLike, key: str, host: str, pid: int) -> str:
    """Claim task ``key`` in the store at ``path`` for the sweep process ``(host, pid)``.

    Returns ``"claimed"`` (run it), ``"done"`` (its row is already in the store) or ``"taken"``
    (another live process holds the claim). A claim of a dead process is taken over; a claim of
    the same process (a retried task) is renewed. One ``BEGIN IMMEDIATE`` transaction, so two
    processes cannot both claim a task.
    """
    con = sqlite3.connect(str(path), timeout=60, isolation_level=None)
    try:
        con.execute("BEGIN IMMEDIATE")
        try:
            if con.execute("SELECT 1 FROM runs WHERE key = ?", (key,)).fetchone():
                con.execute("COMMIT")
                return "done"
            row = con.execute("SELECT host, pid FROM claims WHERE key = ?", (key,)).fetchone()
            if row is not None and (row[0], int(row[1])) != (host, int(pid)) and process_alive(row[0], row[1]):
                con.execute("COMMIT")
                return "taken"
            con.execute("INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?)", (key, host, int(pid), _now()))
            con.execute("COMMIT")
            return "claimed"
        except BaseException:
            con.execute("ROLLBACK")
            raise
    finally:
        con.close()


class NotComparableError(ValueError):
    """Rows of another engine version or ``dt`` than the store's are not comparable."""


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


class ResultStore:
    """A SQLite results store (see the module docstring).

    Args:
        path: the database file (created with its parent folder if missing).
        allow_mixed: accept rows of several engine versions / ``dt`` (marks the store mixed).
        readonly: open an existing store for reading only.
    """

    def __init__(self, path: str | os.PathLike, *, allow_mixed: bool = False, readonly: bool = False) -> None:
        self.path = Path(path)
        self.allow_mixed = bool(allow_mixed)
        self.readonly = bool(readonly)
        if self.path.is_dir():
            raise ValueError(f"store {str(self.path)!r} is a folder, not a results store file")
        try:
            if readonly:
                if not self.path.is_file():
                    raise ValueError(f"store {str(self.path)!r} does not exist")
                self._con = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=60)
                self._con.execute("SELECT COUNT(*) FROM runs").fetchone()
            else:
                check_link(self.path, "store")  # SQLite would write through it, outside the named folder
                if self.path.exists() and is_read_only(self.path):
                    raise ValueError(f"store {str(self.path)!r} is a read-only file")
                if not self.path.exists():
                    check_writable(self.path, "store")
                elif not os.access(self.path.parent, os.W_OK):
                    raise ValueError(f"store {str(self.path)!r} is in a read-only folder (SQLite needs to "
                                     "write its journal next to it)")
                self._con = sqlite3.connect(self.path, timeout=60)
                self._con.execute("PRAGMA journal_mode=WAL")
                self._con.execute("PRAGMA synchronous=FULL")
                cols = ", ".join(f"{k} {v}" for k, v in COLUMNS.items())
                with self._con:
                    self._con.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
                    self._con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                    self._con.execute("CREATE TABLE IF NOT EXISTS failures (key TEXT PRIMARY KEY, task TEXT NOT NULL, "
                                      "error TEXT, attempts INTEGER, at TEXT)")
                    self._con.execute(_CLAIMS_TABLE)
                    self._con.execute("CREATE INDEX IF NOT EXISTS runs_point ON runs(layout, d, w, v_d, n_agents)")
                    self._con.execute("INSERT OR IGNORE INTO meta VALUES ('schema', '1')")
                missing = set(COLUMNS) - {r[1] for r in self._con.execute("PRAGMA table_info(runs)")}
                if missing and missing <= set(_ADDED_COLUMNS):
                    with self._con:
                        for c in (c for c in _ADDED_COLUMNS if c in missing):
                            self._con.execute(f"ALTER TABLE runs ADD COLUMN {c} {COLUMNS[c]}")
                        if "p_block" in missing:  # every site kind by name, from the summary an old row kept
                            self._backfill_p_block()
                    missing = set()
                if missing:
                    raise ValueError(f"store {str(self.path)!r} is not an evacgym results store (its runs table "
                                     f"lacks {', '.join(sorted(missing))})")
        except sqlite3.DatabaseError as exc:
            raise ValueError(f"store {str(self.path)!r} cannot be used: {exc} (a corrupt file, or not an "
                             "evacgym results store)") from None
        self._con.row_factory = sqlite3.Row

    def _backfill_p_block(self) -> None:
        rows = self._con.execute("SELECT key, summary FROM runs WHERE summary IS NOT NULL").fetchall()
        for key, summary in rows:
            pb = json.loads(summary).get("p_block")
            if pb is not None:
                self._con.execute("UPDATE runs SET p_block = ? WHERE key = ?", (json.dumps(pb, sort_keys=True), key))

    # ----------------------------------------------------------------------------- context
    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __len__(self) -> int:
        return int(self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    # ------------------------------------------------------------------------ comparability
    def meta(self) -> dict[str, str]:
        return {r["key"]: r["value"] for r in self._con.execute("SELECT key, value FROM meta")}

    @property
    def engine_version(self) -> str | None:
        """The engine version the store is pinned to (``None`` before the first write)."""
        return self.meta().get("engine_version")

    @property
    def dt(self) -> float | None:
        """The step the store is pinned to (``None`` before the first write)."""
        v = self.meta().get("dt")
        return None if v is None else float(v)

    @property
    def mixed(self) -> bool:
        return self.meta().get("mixed") == "1"

    def _set_meta(self, **kv: str) -> None:
        with self._con:
            for k, v in kv.items():
                self._con.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (k, str(v)))

    def _check(self, versions: set[str], dts: set[float], what: str) -> None:
        """Raise unless rows of these engine versions and steps may join the store; pin it if new."""
        meta = self.meta()
        if meta.get("mixed") == "1":
            return
        pv, pdt = meta.get("engine_version"), meta.get("dt")
        pinned_v = {pv} if pv is not None else set()
        pinned_dt = {float(pdt)} if pdt is not None else set()
        bad_v = (versions | pinned_v) if len(versions | pinned_v) > 1 else set()
        bad_dt = (dts | pinned_dt) if len(dts | pinned_dt) > 1 else set()
        if bad_v or bad_dt:
            if self.allow_mixed:
                self._set_meta(mixed="1")
                return
            if bad_v:
                have = f"the store's engine_version {pv}" if pv else "each other"
                raise NotComparableError(
                    f"engine_version: {what} of engine version(s) {', '.join(sorted(versions))} are not comparable "
                    f"with {have} ({self.path.name}); use another store or allow mixed rows (--allow-mixed)")
            have = f"the store's dt {float(pdt):g} s" if pdt is not None else "each other"
            raise NotComparableError(
                f"dt: {what} with dt {', '.join(f'{x:g}' for x in sorted(dts))} s are not comparable with {have} "
                f"({self.path.name}); use another store or allow mixed rows (--allow-mixed)")
        if pv is None and len(versions) == 1:
            self._set_meta(engine_version=next(iter(versions)))
        if pdt is None and len(dts) == 1:
            self._set_meta(dt=repr(float(next(iter(dts)))))

    def check_tasks(self, tasks: Sequence[Any]) -> None:
        """Check (and pin, for a new store) the engine version and ``dt`` of a sweep's tasks."""
        if not tasks:
            return
        self._check({t.engine_version for t in tasks}, {float(t.dt) for t in tasks}, "tasks")

    # ------------------------------------------------------------------------------ writing
    def put(self, row: Mapping[str, Any]) -> bool:
        """Insert one row atomically; returns False if its key is already present."""
        for k in ("key", "engine_version", "dt", "layout", "status"):
            if row.get(k) is None:
                raise ValueError(f"row is missing {k!r}")
        self._check({str(row["engine_version"])}, {float(row["dt"])}, "rows")
        vals = {c: row.get(c) for c in COLUMNS}
        if isinstance(vals["options"], Mapping):
            vals["options"] = json.dumps(dict(vals["options"]), sort_keys=True, separators=(",", ":"))
        if vals["options"] is None:
            vals["options"] = "{}"
        if isinstance(vals["summary"], Mapping):
            vals["summary"] = json.dumps(vals["summary"], sort_keys=True)
        for c in _BOOL:
            if vals[c] is not None:
                vals[c] = int(bool(vals[c]))
        if vals["validation"] is not None and vals["validation_scheme"] is None:
            from ..sfm.validation import VALIDATION_SCHEME  # rows reach the store from the process that ran them

            vals["validation_scheme"] = VALIDATION_SCHEME
        vals["created_at"] = vals["created_at"] or _now()
        names = ", ".join(vals)
        marks = ", ".join("?" for _ in vals)
        with self._con:
            cur = self._con.execute(f"INSERT OR IGNORE INTO runs ({names}) VALUES ({marks})", tuple(vals.values()))
            self._con.execute("DELETE FROM failures WHERE key = ?", (row["key"],))
        return cur.rowcount == 1

    def put_failure(self, task: Any, error: str, attempts: int) -> None:
        """Record a task that could not be run (it is retried by the next run of the sweep)."""
        with self._con:
            self._con.execute("INSERT OR REPLACE INTO failures VALUES (?, ?, ?, ?, ?)",
                              (task.key, json.dumps(task.to_dict(), sort_keys=True), str(error)[:4000],
                               int(attempts), _now()))

    def release(self, key: str, host: str, pid: int) -> None:
        """Release this process's claim of ``key`` (after its row was stored, or it failed)."""
        with self._con:
            self._con.execute("DELETE FROM claims WHERE key = ? AND host = ? AND pid = ?", (key, host, int(pid)))

    def release_all(self, host: str, pid: int) -> None:
        """Release every claim of the process ``(host, pid)`` (at the end of its sweep)."""
        with self._con:
            self._con.execute("DELETE FROM claims WHERE host = ? AND pid = ?", (host, int(pid)))

    def claim_all(self, keys: Iterable[str], host: str, pid: int) -> tuple[list[str], list[str], list[str]]:
        """Claim many tasks at once: ``(claimed, done, taken)`` key lists (see :func:`claim_task`)."""
        claimed, done, taken = [], [], []
        for k in keys:
            {"claimed": claimed, "done": done, "taken": taken}[claim_task(self.path, k, host, pid)].append(k)
        return claimed, done, taken

    def claims(self) -> list[dict]:
        """The current claims (``key``, ``host``, ``pid``, ``at``)."""
        return [dict(r) for r in self._con.execute("SELECT * FROM claims ORDER BY at")]

    # ------------------------------------------------------------------------------ reading
    def done_keys(self) -> set[str]:
        """Keys of the runs in the store (a resumed sweep skips them)."""
        return {r[0] for r in self._con.execute("SELECT key FROM runs")}

    def failures(self) -> list[dict]:
        return [dict(r) for r in self._con.execute("SELECT * FROM failures ORDER BY at")]

    def rows(self, where: Mapping[str, Any] | None = None, *, engine_version: str | None = None,
             dt: float | None = None) -> list[dict]:
        """All rows (dicts, ``finished`` as bool), optionally filtered by equal column values."""
        cond, args = [], []
        for k, v in {**(where or {}), **({"engine_version": engine_version} if engine_version else {}),
                     **({"dt": dt} if dt is not None else {})}.items():
            if k not in COLUMNS:
                raise ValueError(f"unknown column {k!r}")
            if v is None:
                cond.append(f"{k} IS NULL")
            elif isinstance(v, float):
                cond.append(f"abs({k} - ?) <= 1e-12 * max(1.0, abs(?))")
                args += [v, v]
            else:
                cond.append(f"{k} = ?")
                args.append(v)
        sql = "SELECT * FROM runs" + (" WHERE " + " AND ".join(cond) if cond else "")
        sql += " ORDER BY layout, d, w, v_d, n_agents, dt, seed"
        out = []
        for r in self._con.execute(sql, args):
            d = dict(r)
            for c in _BOOL:
                if d.get(c) is not None:
                    d[c] = bool(d[c])
            out.append(d)
        return out

    def frame(self, **kw: Any):
        """The rows as a pandas ``DataFrame`` (needs pandas, the ``analysis`` extra)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ValueError("pandas is needed for DataFrames: pip install 'evacgym[analysis]'") from exc
        return pd.DataFrame(self.rows(**kw), columns=list(COLUMNS))

    def export(self, path: str | os.PathLike, **kw: Any) -> Path:
        """Write the rows to ``path`` (``.csv`` or ``.parquet``) atomically; returns the path."""
        out = Path(path)
        suffix = out.suffix.lower()
        if suffix not in (".csv", ".parquet"):
            raise ValueError(f"export path must end in .csv or .parquet, got {out.name!r}")
        with atomic_path(out, suffix=suffix) as tmp:
            if suffix == ".csv":
                rows = self.rows(**kw)
                with open(tmp, "w", newline="") as fh:
                    w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
                    w.writeheader()
                    w.writerows(rows)
            else:
                try:
                    self.frame(**kw).to_parquet(tmp, index=False)
                except ImportError as exc:
                    raise ValueError("Parquet export needs pyarrow: pip install 'evacgym[analysis]'") from exc
        return out


def deterministic(row: Mapping[str, Any]) -> dict:
    """The part of a row that must be equal whichever executor ran it."""
    return {c: row.get(c) for c in DETERMINISTIC_COLUMNS}
