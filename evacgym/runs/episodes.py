"""A store of controller episodes, so that a long door-control comparison resumes where it stopped.

A door-control episode (:func:`evacgym.agents.door_controllers.run_episode`) is not one evacuation
run of :mod:`evacgym.runs.store` (its doors move, a policy may drive them), so it has a store of its
own: one SQLite row per finished episode, keyed by :func:`episode_key`, each row its own
transaction (WAL journal, ``synchronous=FULL``), so a killed comparison loses only the episodes in
flight. Episodes that ended in an error are not kept (a rerun tries them again).

The key hashes everything the episode depends on:

* the env's keyword arguments and the controller's kind and keyword arguments (canonical JSON);
* a trained policy by the **contents** of its file (``model``: a path is replaced by the SHA-256 of
  the file), so a retrained model is never read back as the old one, and a moved one still is;
* the env's ``reading`` by its contents (a name or a reading JSON file is resolved to the reading's
  fields), so an edited reading file is not read back as the old one;
* the crowd seed;
* the engine version and evacgym's version: an episode of another release is rerun, not reused.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import sqlite3
from pathlib import Path
from typing import Any, Iterable, Mapping

__all__ = ["EpisodeStore", "episode_key"]

_TABLE = ("CREATE TABLE IF NOT EXISTS episodes (key TEXT PRIMARY KEY, job TEXT NOT NULL, "
          "episode TEXT NOT NULL, created_at TEXT NOT NULL)")

_FILE_HASHES: dict[tuple[str, int, int], str] = {}


def _file_sha256(path: str | os.PathLike) -> str:
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise ValueError(f"model {str(path)!r}: cannot read it ({exc.strerror})") from None
    memo = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if memo not in _FILE_HASHES:
        _FILE_HASHES[memo] = hashlib.sha256(p.read_bytes()).hexdigest()
    return _FILE_HASHES[memo]


def _versions() -> dict[str, str]:
    from .. import ENGINE_VERSION, __version__

    return {"evacgym": __version__, "engine": ENGINE_VERSION}


def episode_key(env_kwargs: Mapping[str, Any], spec: tuple[str, Mapping[str, Any]], seed: int) -> str:
    """The hash that identifies one episode: env, controller (a ``model`` by its file's contents),
    crowd seed and versions (see the module doc)."""
    kind, kwargs = spec
    kw = dict(kwargs)
    if kw.get("model") is not None:
        kw["model"] = {"sha256": _file_sha256(kw["model"])}
    env = dict(env_kwargs)
    if env.get("reading") is not None:
        from ..sfm.readings import get_reading

        env["reading"] = get_reading(env["reading"]).to_dict()
    payload = {"env": env, "controller": [kind, kw], "seed": int(seed), **_versions()}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


class EpisodeStore:
    """Finished door-control episodes by :func:`episode_key` in one SQLite file.

    Args:
        path: the file (created with its folder when missing). A folder, or a file that is not this
            store's SQLite, is a one-line ``ValueError``.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"episode store {str(path)!r} is a folder, not a file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = sqlite3.connect(str(self.path), timeout=60.0, isolation_level=None)
        try:
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.execute("PRAGMA synchronous=FULL")
            self._con.execute(_TABLE)
        except sqlite3.DatabaseError as exc:
            self._con.close()
            raise ValueError(f"episode store {str(path)!r} is not an SQLite file ({exc})") from None

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> "EpisodeStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __len__(self) -> int:
        return int(self._con.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def get_many(self, keys: Iterable[str]) -> dict[str, dict]:
        """The stored episodes among ``keys``, by key."""
        out: dict[str, dict] = {}
        keys = list(dict.fromkeys(keys))
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            q = f"SELECT key, episode FROM episodes WHERE key IN ({','.join('?' * len(chunk))})"
            out.update({k: json.loads(e) for k, e in self._con.execute(q, chunk)})
        return out

    def put(self, key: str, job: tuple, episode: Mapping[str, Any]) -> bool:
        """Keep one finished episode (its own transaction); an episode with an ``error`` is not kept.
        Returns whether it was written."""
        if episode.get("error"):
            return False
        env_kwargs, (kind, kwargs), seed = job
        job_text = json.dumps({"env": dict(env_kwargs), "controller": [kind, dict(kwargs)], "seed": int(seed)},
                              sort_keys=True, default=str)
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        self._con.execute("INSERT OR REPLACE INTO episodes VALUES (?, ?, ?, ?)",
                          (key, job_text, json.dumps(dict(episode), sort_keys=True), now))
        return True
