"""SQLite storage of an evaluation (the paper's Table 2 missions): resumable, one row per mission.

``tuning.evaluate`` flies a fixed list of missions and writes files at the end; the reproduction
(:mod:`tuning.paper.reproduce`) flies them over hours and sessions, so every finished mission is
stored at once and a rerun flies only the missing ones. A file holds:

- ``meta``: the settings that fix the missions (sizes, scenarios, trials, seed, compute mode and
  profile by content, planner, wall limit); reopening with other settings is refused;
- ``sets``: each parameter set's θ as flown (JSON of the parameter file), fixed when first stored:
  a rerun whose set differs is refused, so no table mixes missions of two θ;
- ``missions``: (set, size, scenario, trial) → status, reason, mission result (JSON), CPU and wall
  time of the evaluation (s, host measurements), code version and time of finishing;
- ``runs``: one row per invocation of the pipeline (start, end, scale, host, code version).
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjswarm.errors import ConfigError
from mjswarm.host import host_description
from tuning.campaign.store import code_version, read_only_uri, sqlite_tables

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sets (name TEXT PRIMARY KEY, params TEXT NOT NULL, created REAL);
CREATE TABLE IF NOT EXISTS missions (
    set_name TEXT NOT NULL, size INTEGER NOT NULL, scenario INTEGER NOT NULL,
    trial INTEGER NOT NULL, scenario_seed INTEGER NOT NULL, seed INTEGER NOT NULL,
    status TEXT NOT NULL, reason TEXT, mission_time REAL, result TEXT,
    cpu_s REAL NOT NULL, wall_s REAL NOT NULL, code_version TEXT, finished REAL,
    PRIMARY KEY (set_name, size, scenario, trial));
CREATE TABLE IF NOT EXISTS runs (
    started REAL NOT NULL, ended REAL, scale TEXT, workers INTEGER, executor TEXT,
    host TEXT, code_version TEXT, stages TEXT);
"""
TABLES = {"meta", "sets", "missions", "runs"}


@dataclass(frozen=True)
class StoredMission:
    """One finished mission of the evaluation as stored."""

    set_name: str
    size: int
    scenario: int
    trial: int
    scenario_seed: int
    seed: int
    status: str  # ok | failed | crashed | hung
    reason: str | None
    mission_time: float | None  # s, None unless ok
    result: dict[str, Any] | None  # the MissionResult dict (None if the evaluation crashed)
    cpu_s: float  # s, host CPU of the evaluation
    wall_s: float  # s, host wall time of the evaluation
    finished: float  # Unix time the row was stored

    @property
    def success(self) -> bool:
        """True if the mission completed."""
        return self.status == "ok"

    @property
    def key(self) -> tuple[str, int, int, int]:
        """(set, size, scenario, trial): the row's identity."""
        return (self.set_name, self.size, self.scenario, self.trial)


class EvaluationStore:
    """An evaluation in an SQLite file; see the module docstring.

    Args:
        path: SQLite file (created with its folder).
        meta: JSON-serialisable settings of the missions (compared on reopening).

    Raises:
        ConfigError: the file is not an evaluation database, or holds other settings.
    """

    def __init__(
        self, path: str | Path, meta: dict[str, Any], observers: Sequence[Any] = ()
    ) -> None:
        self.path = Path(path)
        self.observers = tuple(observers)  # told after every write: changed(store)
        check_evaluation_storage(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        meta = json.loads(json.dumps(meta))
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.executescript(_SCHEMA)
            stored = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as err:
            raise ConfigError(f"evaluation storage {self.path}: not usable ({err})") from None
        if not stored:
            with self.db:
                self.db.executemany(
                    "INSERT INTO meta VALUES (?, ?)",
                    [(k, json.dumps(v, sort_keys=True)) for k, v in meta.items()],
                )
            self._notify()
            return
        old = {k: json.loads(v) for k, v in stored.items()}
        diff = sorted(k for k in old.keys() | meta.keys() if old.get(k) != meta.get(k))
        if diff:
            parts = ", ".join(f"{k}: stored {_short(old.get(k))}, given {_short(meta.get(k))}"
                              for k in diff)  # fmt: skip
            raise ConfigError(
                f"evaluation storage {self.path} holds an evaluation with other settings ({parts})"
            )
        self._notify()

    @classmethod
    def reader(cls, path: str | Path) -> EvaluationStore:
        """The evaluation in ``path`` opened read-only, without watchers (nothing is written).

        Raises:
            ConfigError: ``path`` is missing or not an evaluation database.
        """
        path = Path(path)
        if sqlite_tables(path, f"evaluation storage {path}") is None:
            raise ConfigError(f"evaluation storage {path}: no such file")
        check_evaluation_storage(path)
        self = cls.__new__(cls)
        self.path, self.observers = path, ()
        self.db = sqlite3.connect(read_only_uri(path), uri=True, timeout=30.0)
        return self

    def _notify(self) -> None:
        for observer in self.observers:
            observer.changed(self)

    def meta(self) -> dict[str, Any]:
        """The settings that fix the missions (the ``meta`` table)."""
        return {k: json.loads(v) for k, v in self.db.execute("SELECT key, value FROM meta")}

    def checkpoint(self) -> None:
        """Fold the write-ahead log into the file, so that the file alone can be copied."""
        self.db.execute("PRAGMA wal_checkpoint(TRUNCATE)")

    def close(self) -> None:
        """Checkpoint and close (and the watchers)."""
        self.checkpoint()
        self.db.close()
        for observer in self.observers:
            observer.close()

    # -- parameter sets -----------------------------------------------------------------------
    def sets(self) -> dict[str, dict[str, Any]]:
        """Stored parameter sets: name → parameter-file dict, in the order they were stored."""
        rows = self.db.execute("SELECT name, params FROM sets ORDER BY rowid").fetchall()
        return {name: _restore(json.loads(params)) for name, params in rows}

    @staticmethod
    def normalised(params: dict[str, Any]) -> dict[str, Any]:
        """``params`` as :meth:`sets` returns it after a round trip through the file."""
        return _restore(json.loads(json.dumps(params)))

    def add_set(self, name: str, params: dict[str, Any]) -> None:
        """Store set ``name`` (its parameter-file dict); the same θ again is a no-op.

        Raises:
            ConfigError: ``name`` is stored with other values.
        """
        params = self.normalised(params)
        stored = self.sets().get(name)
        if stored is None:
            with self.db:
                self.db.execute(
                    "INSERT INTO sets VALUES (?, ?, ?)",
                    (name, json.dumps(params, sort_keys=True), time.time()),
                )
            self._notify()
        elif stored != params:
            raise ConfigError(
                f"evaluation storage {self.path}: set {name!r} was flown with {_short(stored)}, "
                f"now given {_short(params)}"
            )

    def rename_set(self, old: str, new: str) -> None:
        """Rename set ``old`` and its missions to ``new`` (one transaction).

        Raises:
            ConfigError: ``old`` is not stored or ``new`` is.
        """
        names = self.sets()
        if old not in names or new in names:
            raise ConfigError(
                f"evaluation storage {self.path}: cannot rename set {old!r} to {new!r}"
            )
        with self.db:
            self.db.execute("UPDATE sets SET name = ? WHERE name = ?", (new, old))
            self.db.execute("UPDATE missions SET set_name = ? WHERE set_name = ?", (new, old))

    # -- missions -----------------------------------------------------------------------------
    def add_mission(self, row: StoredMission) -> None:
        """Store a finished mission (once: a second row with the same key is an error)."""
        with self.db:
            self.db.execute(
                "INSERT INTO missions VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    row.set_name,
                    row.size,
                    row.scenario,
                    row.trial,
                    row.scenario_seed,
                    row.seed,
                    row.status,
                    row.reason,
                    row.mission_time,
                    None if row.result is None else json.dumps(row.result),
                    row.cpu_s,
                    row.wall_s,
                    code_version(),
                    row.finished,
                ),
            )
        self._notify()

    def missions(self) -> list[StoredMission]:
        """Every stored mission, ordered by set (as stored), size, scenario, trial."""
        rows = self.db.execute(
            "SELECT m.set_name, size, scenario, trial, scenario_seed, seed, status, reason, "
            "mission_time, result, cpu_s, wall_s, finished FROM missions m "
            "LEFT JOIN sets s ON s.name = m.set_name "
            "ORDER BY s.rowid, size, scenario, trial"
        ).fetchall()
        return [_mission(r) for r in rows]

    def done_keys(self) -> set[tuple[str, int, int, int]]:
        """(set, size, scenario, trial) of the stored missions."""
        return {tuple(r) for r in self.db.execute(
            "SELECT set_name, size, scenario, trial FROM missions")}  # type: ignore[misc]  # fmt: skip

    # -- runs ---------------------------------------------------------------------------------
    def start_run(self, scale: str, workers: int, executor: str) -> int:
        """Record the start of an invocation; returns its row id."""
        host = host_description()
        with self.db:
            cur = self.db.execute(
                "INSERT INTO runs (started, scale, workers, executor, host, code_version, stages) "
                "VALUES (?, ?, ?, ?, ?, ?, '[]')",
                (time.time(), scale, workers, executor, host, code_version()),
            )
        return int(cur.lastrowid or 0)

    def end_stage(self, run_id: int, stage: str) -> None:
        """Note that ``stage`` finished in run ``run_id`` (the run's end time moves with it)."""
        (stages,) = self.db.execute("SELECT stages FROM runs WHERE rowid = ?", (run_id,)).fetchone()
        done = [*json.loads(stages), [stage, time.time()]]
        with self.db:
            self.db.execute(
                "UPDATE runs SET stages = ?, ended = ? WHERE rowid = ?",
                (json.dumps(done), time.time(), run_id),
            )

    def touch_run(self, run_id: int) -> None:
        """Move run ``run_id``'s end time to now (a killed run still says how long it lasted)."""
        with self.db:
            self.db.execute("UPDATE runs SET ended = ? WHERE rowid = ?", (time.time(), run_id))

    def runs(self) -> list[dict[str, Any]]:
        """Every invocation: started, ended (Unix s), scale, workers, executor, code version."""
        rows = self.db.execute(
            "SELECT started, ended, scale, workers, executor, host, code_version, stages "
            "FROM runs ORDER BY started"
        ).fetchall()
        keys = ("started", "ended", "scale", "workers", "executor", "host", "code_version")
        return [{**dict(zip(keys, r[:7], strict=True)), "stages": json.loads(r[7])} for r in rows]


def check_evaluation_storage(path: Path) -> None:
    """Raise ConfigError unless ``path`` is missing, empty or an evaluation database (read only)."""
    where = f"evaluation storage {path}"
    info = sqlite_tables(path, where)
    tables = {} if info is None else info[0]
    if tables and set(tables) != TABLES:
        names = ", ".join(sorted(tables))
        raise ConfigError(f"{where}: not an evaluation database (tables: {names})")


def _restore(params: dict[str, Any]) -> dict[str, Any]:
    """A parameter-file dict read back from JSON: per-task keys are integers again."""
    if isinstance(params.get("per_task"), dict):
        return {**params, "per_task": {int(k): v for k, v in params["per_task"].items()}}
    return params


def _short(value: Any, limit: int = 120) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def read_missions(path: Path) -> list[StoredMission]:
    """Every mission of the evaluation database ``path``, read-only (none if unreadable)."""
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            rows = db.execute(
                "SELECT set_name, size, scenario, trial, scenario_seed, seed, status, reason, "
                "mission_time, result, cpu_s, wall_s, finished FROM missions "
                "ORDER BY set_name, size, scenario, trial"
            ).fetchall()
        finally:
            db.close()
    except sqlite3.DatabaseError:
        return []
    return [_mission(r) for r in rows]


def _mission(row: Sequence[Any]) -> StoredMission:
    """A :class:`StoredMission` from a row of the ``missions`` columns (the result as JSON)."""
    return StoredMission(*row[:9], None if row[9] is None else json.loads(row[9]), *row[10:])


def read_meta(path: Path) -> dict[str, Any] | None:
    """The ``meta`` table of the evaluation database ``path``, read-only (None if unreadable)."""
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            return {k: json.loads(v) for k, v in db.execute("SELECT key, value FROM meta")}
        finally:
            db.close()
    except sqlite3.DatabaseError:
        return None
