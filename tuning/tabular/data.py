"""A table on disk: SQLite while it is built, a gzip'd CSV when it is committed; both load the same.

The SQLite file has two tables: ``meta`` (key → JSON value: the grid, the tasks and what fixes the
objective: the compute profile by content, the planner backend, the library versions, the host CPU)
and ``rows`` (one per task × grid point: θ, status, success, reason, mission time T_m, the
evaluation's CPU and wall time as a campaign's worker measured them, the modelled planner compute,
the code version that flew it). The export is one gzip'd CSV: a first line ``# mjswarm-table
<meta JSON>``, then a header and the rows. :func:`load` reads either into a :class:`Table` of
arrays; a file that is neither raises ValueError with one line naming what is wrong.
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import io
import json
import math
import sqlite3
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.params import PlannerParams
from tuning.tabular.grid import Grid

FORMAT = "mjswarm-table"  # meta["format"] of every table
VERSION = 1  # meta["version"] this code writes and reads
CSV_MAGIC = f"# {FORMAT} "  # first characters of an exported table
COLUMNS = (  # rows: the primary key first (task, grid indices), then what was flown and measured
    "task",
    "i_m",
    "i_t",
    "i_d",
    "m",
    "T",
    "delta_opt",
    "seed",
    "status",
    "success",
    "reason",
    "mission_time",
    "cpu_s",
    "wall_s",
    "compute_s",
    "code_version",
)
SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS rows (
    task INTEGER NOT NULL, i_m INTEGER NOT NULL, i_t INTEGER NOT NULL, i_d INTEGER NOT NULL,
    m INTEGER NOT NULL, T REAL NOT NULL, delta_opt REAL NOT NULL, seed INTEGER NOT NULL,
    status TEXT NOT NULL, success INTEGER NOT NULL, reason TEXT, mission_time REAL,
    cpu_s REAL NOT NULL, wall_s REAL NOT NULL, compute_s REAL, code_version TEXT,
    PRIMARY KEY (task, i_m, i_t, i_d));
"""


@dataclass(frozen=True)
class Table:
    """A loaded table: arrays indexed [task position, m index, T index, δ index].

    ``mission_time`` is NaN where the mission failed or the row is missing; ``flown`` says which
    rows exist; ``cpu_s`` (s) is the CPU the evaluation cost its worker (0 where missing).
    """

    grid: Grid
    tasks: tuple[int, ...]
    meta: dict[str, Any]
    flown: np.ndarray  # (n_tasks, n_m, n_T, n_δ) bool
    success: np.ndarray  # (n_tasks, n_m, n_T, n_δ) bool
    mission_time: np.ndarray  # (n_tasks, n_m, n_T, n_δ) s, NaN unless success
    cpu_s: np.ndarray  # (n_tasks, n_m, n_T, n_δ) s, evaluation CPU
    compute_s: np.ndarray  # (n_tasks, n_m, n_T, n_δ) s, modelled planner compute (NaN unknown)
    reasons: dict[tuple[int, int, int, int], str]  # failure reason of failed rows
    source: str = ""  # file it was loaded from

    @property
    def complete(self) -> bool:
        """Every task × grid point has a row."""
        return bool(self.flown.all())

    def position(self, task: int) -> int:
        """Position of base task ``task`` in :attr:`tasks`."""
        try:
            return self.tasks.index(task)
        except ValueError:
            raise ValueError(
                f"table {self.source}: has no task {task} (tasks {self.tasks})"
            ) from None

    def row(self, params: PlannerParams, task: int) -> dict[str, Any]:
        """The row of the grid point nearest to θ on ``task`` (ValueError if it is missing)."""
        i, j, k = self.grid.index(params)
        p = self.position(task)
        if not self.flown[p, i, j, k]:
            raise ValueError(
                f"table {self.source}: no row for task {task} at {self.grid.params(i, j, k)}"
            )
        success = bool(self.success[p, i, j, k])
        return {
            "params": self.grid.params(i, j, k).as_dict(),
            "success": success,
            "reason": None if success else self.reasons.get((p, i, j, k), "failed"),
            "mission_time": float(self.mission_time[p, i, j, k]) if success else None,
            "cpu_s": float(self.cpu_s[p, i, j, k]),
            "compute_time": _float_or_none(self.compute_s[p, i, j, k]),
        }

    @cached_property
    def digest(self) -> str:
        """SHA-256 (16 hex) of the grid, the tasks and every row's outcome: what a replay sees."""
        h = hashlib.sha256(json.dumps([self.grid.to_dict(), list(self.tasks)]).encode())
        for arr in (
            self.flown,
            self.success,
            np.nan_to_num(self.mission_time, nan=-1.0),
            self.cpu_s,
        ):
            h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
        return h.hexdigest()[:16]


def _float_or_none(value: float) -> float | None:
    return None if not math.isfinite(float(value)) else float(value)


def connect(path: Path) -> sqlite3.Connection:
    """Open (or create) a table database, WAL, the schema ensured."""
    db = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    db.executescript(SCHEMA)
    return db


def read_meta(db: sqlite3.Connection) -> dict[str, Any]:
    """The meta table as a dict of JSON values."""
    return {k: json.loads(v) for k, v in db.execute("SELECT key, value FROM meta")}


def _rows_of_db(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        meta = read_meta(db)
        cur = db.execute(f"SELECT {', '.join(COLUMNS)} FROM rows")
        rows = [dict(zip(COLUMNS, r, strict=True)) for r in cur]
    finally:
        db.close()
    return meta, rows


def _rows_of_csv(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    with gzip.open(path, "rt", encoding="utf-8", newline="") as fh:
        first = fh.readline()
        if not first.startswith(CSV_MAGIC):
            raise ValueError(f"the first line is not '{CSV_MAGIC.strip()} <meta>'")
        meta = json.loads(first[len(CSV_MAGIC) :])
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != COLUMNS:
            raise ValueError(f"columns {reader.fieldnames}, expected {list(COLUMNS)}")
        rows = [dict(r) for r in reader]
    return meta, rows


def load(path: str | Path) -> Table:
    """Read a table (.db or exported .csv.gz); ValueError with one line if it is not one."""
    path = Path(path)
    where = f"table {path}"
    if not path.is_file():
        raise ValueError(f"{where}: no such file")
    try:
        head = path.read_bytes()[:16]
        if head.startswith(b"SQLite format 3"):
            meta, rows = _rows_of_db(path)
        elif head.startswith(b"\x1f\x8b"):
            meta, rows = _rows_of_csv(path)
        else:
            raise ValueError("neither an SQLite table nor a gzip'd CSV export")
        return _assemble(meta, rows, str(path))
    except (
        OSError,
        EOFError,
        sqlite3.Error,
        json.JSONDecodeError,
        KeyError,
        TypeError,
        ValueError,
        csv.Error,
    ) as err:
        text = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{where}: not a usable table ({text})") from None


def _assemble(meta: dict[str, Any], rows: list[dict[str, Any]], source: str) -> Table:
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise ValueError(
            f"meta format {meta.get('format')!r} version {meta.get('version')!r}, "
            f"expected {FORMAT!r} {VERSION}"
        )
    grid = Grid.from_dict(meta["grid"])
    tasks = tuple(int(t) for t in meta["tasks"])
    shape = (len(tasks), *grid.shape)
    flown = np.zeros(shape, dtype=bool)
    success = np.zeros(shape, dtype=bool)
    t_m = np.full(shape, np.nan)
    cpu = np.zeros(shape)
    compute = np.full(shape, np.nan)
    reasons: dict[tuple[int, int, int, int], str] = {}
    for r in rows:
        key = (tasks.index(int(r["task"])), int(r["i_m"]), int(r["i_t"]), int(r["i_d"]))
        if min(key) < 0 or any(a >= b for a, b in zip(key, shape, strict=True)):
            raise ValueError(f"row {key} outside the grid")
        if grid.params(*key[1:]).as_dict() != {
            "m": int(r["m"]),
            "T": float(r["T"]),
            "delta_opt": float(r["delta_opt"]),
        }:
            raise ValueError(f"row {key}: θ does not match the grid")
        ok = str(r["success"]) in ("1", "True", "true")
        flown[key], success[key] = True, ok
        cpu[key] = float(r["cpu_s"])
        if r["compute_s"] not in (None, ""):
            compute[key] = float(r["compute_s"])
        if ok:
            t_m[key] = float(r["mission_time"])
            if not math.isfinite(t_m[key]):
                raise ValueError(f"row {key}: success without a finite mission time")
        else:
            reasons[key] = str(r["reason"] or r["status"])
    return Table(grid, tasks, meta, flown, success, t_m, cpu, compute, reasons, source)


def export(db_path: Path, out: Path) -> int:
    """Write the table ``db_path`` as a gzip'd CSV ``out`` (meta on the first line); rows written.

    gzip's header time is 0, so the same table exports to the same bytes.
    """
    meta, rows = _rows_of_db(db_path)
    _assemble(meta, rows, str(db_path))  # refuse to export a malformed table
    rows.sort(key=lambda r: (r["task"], r["i_m"], r["i_t"], r["i_d"]))
    text = io.StringIO(newline="")
    text.write(CSV_MAGIC + json.dumps(meta, sort_keys=True) + "\n")
    writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0, filename="") as fh:
        fh.write(text.getvalue().encode("utf-8"))
    return len(rows)


def write(path: Path, meta: dict[str, Any], rows: list[dict[str, Any]]) -> None:
    """Write ``meta`` and ``rows`` (dicts with :data:`COLUMNS`) to the SQLite table ``path``."""
    db = connect(path)
    try:
        with db:
            db.executemany(
                "INSERT OR REPLACE INTO meta VALUES (?, ?)",
                [(k, json.dumps(v)) for k, v in meta.items()],
            )
            db.executemany(
                f"INSERT OR REPLACE INTO rows VALUES ({', '.join('?' * len(COLUMNS))})",
                [tuple(r[c] for c in COLUMNS) for r in rows],
            )
    finally:
        db.close()
