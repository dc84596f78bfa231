"""SQLite study storage (stdlib ``sqlite3``, WAL): settings, every evaluation, every decision round.

One file holds any number of studies. A study is identified by its name and fixed by its settings;
reopening it with different settings raises ConfigError naming the differences. A *round* is one
decision of the optimiser (round 0 = initial design): its evaluations are inserted as ``running`` in
the same transaction as the round (with the optimiser CPU time and the GP hyperparameters it used),
before any of them runs, and each evaluation is updated as soon as it finishes. A campaign that died
therefore resumes exactly: finished evaluations are kept, ``running`` ones are run again, and the
next decision sees the same data and warm-start hyperparameters as it would have without the crash.

:func:`check_storage` refuses, before anything is written, a file that is not an SQLite database,
an SQLite database of another program, or one whose tables do not match this schema
(``PRAGMA user_version`` :data:`SCHEMA_VERSION`; files of version 0 with the same tables are
accepted).
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Protocol

from mjswarm.errors import ConfigError
from mjswarm.host import code_version
from tuning.campaign.objective import EvalRecord, EvalSpec

SCHEMA_VERSION = 1  # PRAGMA user_version of files this code writes
_SQLITE_MAGIC = b"SQLite format 3\x00"  # first 16 bytes of every SQLite 3 database
_SCHEMA = """
CREATE TABLE IF NOT EXISTS studies (
    name TEXT PRIMARY KEY, approach TEXT NOT NULL, settings TEXT NOT NULL,
    code_version TEXT, created REAL);
CREATE TABLE IF NOT EXISTS rounds (
    study TEXT NOT NULL, round INTEGER NOT NULL, n_obs INTEGER NOT NULL, refit INTEGER NOT NULL,
    optimiser_cpu_s REAL NOT NULL, model_state BLOB, created REAL,
    PRIMARY KEY (study, round));
CREATE TABLE IF NOT EXISTS evaluations (
    study TEXT NOT NULL, idx INTEGER NOT NULL, round INTEGER NOT NULL,
    m INTEGER NOT NULL, T REAL NOT NULL, delta_opt REAL NOT NULL, task INTEGER NOT NULL,
    seed INTEGER NOT NULL, objective TEXT NOT NULL, status TEXT NOT NULL, reason TEXT,
    result TEXT, reward REAL, cpu_s REAL, wall_s REAL, record_path TEXT, wall_limit REAL,
    code_version TEXT, created REAL, finished REAL,
    PRIMARY KEY (study, idx));
"""


@cache
def _schema_columns() -> dict[str, list[str]]:
    """Table -> column names of :data:`_SCHEMA`."""
    db = sqlite3.connect(":memory:")
    try:
        db.executescript(_SCHEMA)
        return _columns(db)
    finally:
        db.close()


def _columns(db: sqlite3.Connection) -> dict[str, list[str]]:
    names = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
    return {t: [c[1] for c in db.execute(f'PRAGMA table_info("{t}")')] for t in names}


def sqlite_tables(path: Path, where: str) -> tuple[dict[str, list[str]], int] | None:
    """Table → columns and ``user_version`` of the SQLite file ``path`` (opened read-only).

    None if the file is missing or empty (it becomes a new database).

    Raises:
        ConfigError: ``where``: not a file, unreadable, or not an SQLite database.
    """
    try:
        if not path.exists():
            return None
        if not path.is_file():
            raise ConfigError(f"{where}: not a file")
        with path.open("rb") as f:
            head = f.read(len(_SQLITE_MAGIC))
    except OSError as err:
        raise ConfigError(f"{where}: cannot read ({err.strerror})") from None
    if not head:
        return None  # an empty file becomes a new database
    if head != _SQLITE_MAGIC:
        raise ConfigError(f"{where}: not an SQLite database")
    try:
        db = sqlite3.connect(read_only_uri(path), uri=True)
        try:
            return _columns(db), int(db.execute("PRAGMA user_version").fetchone()[0])
        finally:
            db.close()
    except sqlite3.DatabaseError as err:
        raise ConfigError(f"{where}: not a usable SQLite database ({err})") from None


def check_storage(path: str | Path) -> None:
    """Raise ConfigError unless ``path`` is missing, empty or a study database of this schema.

    Reads only (the file is opened read-only); see the module docstring.
    """
    path = Path(path)
    where = f"storage {path}"
    info = sqlite_tables(path, where)
    if info is None:
        return
    tables, version = info
    expected = _schema_columns()
    ours = {t: c for t, c in tables.items() if t in expected}
    if tables and not ours:
        names = ", ".join(sorted(tables))
        raise ConfigError(f"{where}: an SQLite database of another program (tables: {names})")
    if version not in (0, SCHEMA_VERSION):
        raise ConfigError(
            f"{where}: study schema version {version}, this code reads {SCHEMA_VERSION}"
        )
    for table, columns in ours.items():
        if columns != expected[table]:
            raise ConfigError(
                f"{where}: incompatible study schema (table {table} has columns "
                f"{', '.join(columns)}; expected {', '.join(expected[table])})"
            )


def read_only_uri(path: Path) -> str:
    """SQLite URI reading ``path`` without writing beside it.

    A file with no ``-wal`` beside it has no writer: it is opened immutable, which leaves no
    ``-wal``/``-shm`` files next to a committed study. Otherwise it is read like a live study.
    """
    uri = f"{path.resolve().as_uri()}?mode=ro"
    return uri if path.with_name(path.name + "-wal").exists() else uri + "&immutable=1"


def study_names(path: str | Path) -> list[str]:
    """Names of the studies stored in ``path`` (read-only), in creation order; [] if none.

    Raises:
        ConfigError: ``path`` is not a study database of this schema (:func:`check_storage`).
    """
    path = Path(path)
    check_storage(path)
    if sqlite_tables(path, f"storage {path}") is None:
        return []
    db = sqlite3.connect(read_only_uri(path), uri=True)
    try:
        rows = db.execute("SELECT name FROM studies ORDER BY created, name").fetchall()
    except sqlite3.DatabaseError:
        return []
    finally:
        db.close()
    return [name for (name,) in rows]


def stored_settings(path: str | Path, name: str) -> dict[str, Any] | None:
    """The settings stored for study ``name`` in ``path`` (read-only), or None if it has none.

    Raises:
        ConfigError: ``path`` is not a study database of this schema (:func:`check_storage`).
    """
    path = Path(path)
    check_storage(path)
    if sqlite_tables(path, f"storage {path}") is None:
        return None
    db = sqlite3.connect(read_only_uri(path), uri=True)
    try:
        row = db.execute("SELECT settings FROM studies WHERE name = ?", (name,)).fetchone()
    except sqlite3.DatabaseError:
        return None  # no studies table yet
    finally:
        db.close()
    try:
        return None if row is None else json.loads(row[0])
    except (TypeError, ValueError):
        raise ConfigError(f"storage {path}: study {name!r} has unreadable settings") from None


@dataclass(frozen=True)
class StoredEval:
    """One evaluation as stored: its spec, its round and (once finished) its record."""

    spec: EvalSpec
    round: int
    status: str  # running | ok | failed | crashed | hung
    record: EvalRecord | None  # None while running
    reward: float | None  # reward with the penalty known when it finished


class StudyObserver(Protocol):
    """Told after every write of a study (a round stored, an evaluation finished): a watcher.

    Watchers (:mod:`tuning.watch`: the Optuna mirror, the Rerun campaign recording) read what
    they show from the study, so the store stays the source of truth; they never write to it.
    """

    def changed(self, study: Study) -> None:
        """``study`` was written: show what is new in it."""
        ...


class Study:
    """A named study in an SQLite file; see the module docstring.

    Args:
        path: SQLite file (created with its folder if missing).
        name: study name.
        approach: "average" or "single".
        settings: JSON-serialisable settings that fix the study (compared on reopening).
        observers: told after every write (:class:`StudyObserver`), and once when opened.
    """

    def __init__(
        self,
        path: str | Path,
        name: str,
        approach: str,
        settings: dict[str, Any],
        observers: Sequence[StudyObserver] = (),
    ):
        if not name or not isinstance(name, str):
            raise ConfigError(f"study: expected a non-empty name, got {name!r}")
        self.path, self.name, self.approach = Path(path), name, approach
        self.observers = tuple(observers)
        self.settings = json.loads(json.dumps(settings))
        check_storage(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
            if self.db.execute("PRAGMA user_version").fetchone()[0] == 0:
                self.db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            row = self.db.execute(
                "SELECT approach, settings FROM studies WHERE name = ?", (name,)
            ).fetchone()
        except sqlite3.DatabaseError as err:
            raise ConfigError(f"storage {self.path}: not a usable SQLite file ({err})") from None
        if row is None:
            self.db.execute(
                "INSERT INTO studies VALUES (?, ?, ?, ?, ?)",
                (
                    name,
                    approach,
                    json.dumps(self.settings, sort_keys=True),
                    code_version(),
                    time.time(),
                ),
            )
            self.created = True
        else:
            self.created = False
            try:
                old = {"approach": row[0], **json.loads(row[1])}
            except (TypeError, ValueError):
                raise ConfigError(
                    f"storage {self.path}: study {name!r} has unreadable settings"
                ) from None
            new = {"approach": approach, **self.settings}
            diff = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))
            if diff:
                parts = ", ".join(f"{k}: stored {old.get(k)!r}, given {new.get(k)!r}" for k in diff)
                raise ConfigError(
                    f"study {name!r} in {self.path} exists with different settings ({parts}); "
                    "use another --study name or the stored settings"
                )
        self._notify()  # a resumed study's watchers catch up with what is stored

    @classmethod
    def reader(cls, path: str | Path, name: str) -> Study:
        """Study ``name`` of ``path`` opened read-only, without watchers (nothing is written).

        Raises:
            ConfigError: ``path`` is not a study database of this schema, or has no study ``name``.
        """
        path = Path(path)
        if sqlite_tables(path, f"storage {path}") is None:
            raise ConfigError(f"storage {path}: no such study file")
        check_storage(path)
        db = sqlite3.connect(read_only_uri(path), uri=True, timeout=30.0)
        try:
            row = db.execute(
                "SELECT approach, settings FROM studies WHERE name = ?", (name,)
            ).fetchone()
        except sqlite3.DatabaseError as err:
            db.close()
            raise ConfigError(f"storage {path}: not a usable study file ({err})") from None
        if row is None:
            db.close()
            raise ConfigError(f"storage {path}: no study {name!r}")
        self = cls.__new__(cls)
        self.path, self.name, self.approach = path, name, row[0]
        self.observers, self.settings, self.db, self.created = (), json.loads(row[1]), db, False
        return self

    def _notify(self) -> None:
        for observer in self.observers:
            observer.changed(self)

    def close(self) -> None:
        """Close the connection."""
        self.db.close()

    def add_round(
        self,
        round_index: int,
        specs: Sequence[EvalSpec],
        n_obs: int,
        refit: bool,
        optimiser_cpu_s: float,
        model_state: bytes | None,
    ) -> None:
        """Store one decision and its evaluations (as ``running``) atomically."""
        now, version = time.time(), code_version()
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute(
                "INSERT INTO rounds VALUES (?, ?, ?, ?, ?, ?, ?)",
                (self.name, round_index, n_obs, int(refit), optimiser_cpu_s, model_state, now),
            )
            self.db.executemany(
                "INSERT INTO evaluations (study, idx, round, m, T, delta_opt, task, seed, "
                "objective, status, record_path, wall_limit, code_version, created) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, ?, ?)",
                [
                    (
                        self.name,
                        s.index,
                        round_index,
                        int(s.params["m"]),
                        s.params["T"],
                        s.params["delta_opt"],
                        s.task,
                        s.seed,
                        s.objective,
                        s.record_path,
                        s.wall_limit,
                        version,
                        now,
                    )
                    for s in specs
                ],
            )
        self._notify()

    def finish(self, record: EvalRecord, reward: float | None) -> None:
        """Store the outcome of a finished evaluation."""
        with self.db:
            cur = self.db.execute(
                "UPDATE evaluations SET status = ?, reason = ?, result = ?, reward = ?, "
                "cpu_s = ?, wall_s = ?, finished = ? WHERE study = ? AND idx = ?",
                (
                    record.status,
                    record.reason,
                    None if record.result is None else json.dumps(record.result),
                    reward,
                    record.cpu_s,
                    record.wall_s,
                    time.time(),
                    self.name,
                    record.index,
                ),
            )
        if cur.rowcount != 1:
            raise RuntimeError(f"evaluation {record.index} of study {self.name!r} is not stored")
        self._notify()

    def set_failure_reward(self, penalty: float | None) -> None:
        """Set the stored reward of every failed evaluation (the penalty is fixed by the design)."""
        with self.db:
            self.db.execute(
                "UPDATE evaluations SET reward = ? WHERE study = ? "
                "AND status IN ('failed', 'crashed', 'hung')",
                (penalty, self.name),
            )

    def evaluations(self) -> list[StoredEval]:
        """All evaluations of the study in index order."""
        rows = self.db.execute(
            "SELECT idx, round, m, T, delta_opt, task, seed, objective, status, reason, result, "
            "reward, cpu_s, wall_s, record_path, wall_limit FROM evaluations WHERE study = ? "
            "ORDER BY idx",
            (self.name,),
        ).fetchall()
        out = []
        for (
            idx,
            rnd,
            m,
            t_h,
            delta,
            task,
            seed,
            objective,
            status,
            reason,
            result,
            reward,
            cpu_s,
            wall_s,
            record_path,
            wall_limit,
        ) in rows:
            spec = EvalSpec(
                index=idx,
                params={"m": int(m), "T": t_h, "delta_opt": delta},
                task=task,
                seed=seed,
                objective=objective,
                record_path=record_path,
                wall_limit=wall_limit,
            )
            record = None
            if status != "running":
                record = EvalRecord(
                    index=idx,
                    status=status,
                    reason=reason,
                    result=None if result is None else json.loads(result),
                    cpu_s=cpu_s or 0.0,
                    wall_s=wall_s or 0.0,
                )
            out.append(
                StoredEval(spec=spec, round=rnd, status=status, record=record, reward=reward)
            )
        return out

    def times(self) -> dict[int, tuple[float | None, float | None]]:
        """Evaluation index → (stored as running, finished), epoch s (None if not known)."""
        rows = self.db.execute(
            "SELECT idx, created, finished FROM evaluations WHERE study = ?", (self.name,)
        ).fetchall()
        return {idx: (created, finished) for idx, created, finished in rows}

    def rounds(self) -> list[dict[str, Any]]:
        """All decision rounds in order: round, n_obs, refit, optimiser_cpu_s (no model state)."""
        rows = self.db.execute(
            "SELECT round, n_obs, refit, optimiser_cpu_s FROM rounds WHERE study = ? "
            "ORDER BY round",
            (self.name,),
        ).fetchall()
        return [
            dict(zip(("round", "n_obs", "refit", "optimiser_cpu_s"), r, strict=True)) for r in rows
        ]

    def model_state(self, round_index: int) -> bytes | None:
        """GP hyperparameters stored with round ``round_index`` (None if none)."""
        row = self.db.execute(
            "SELECT model_state FROM rounds WHERE study = ? AND round = ?",
            (self.name, round_index),
        ).fetchone()
        return None if row is None else row[0]
