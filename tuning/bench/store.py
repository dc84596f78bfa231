"""The benchmark's results file and the driver that fills it, resumably.

``<out>/benchmark.db`` (SQLite) holds one row per finished run (its :class:`RunResult` as JSON)
and a meta row naming the table (path and digest) the runs were made on; a file made on another
table is refused. Runs still missing are run ``workers`` at a time in spawned processes (each on
one torch thread, as a campaign decides); a campaign run killed midway resumes from its study
file in ``<out>/studies``. Nothing is run twice: a finished run is stored before the next starts.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sqlite3
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from mjswarm import stop
from mjswarm.errors import ConfigError
from tuning.bench.runs import RunResult, RunSpec, run
from tuning.tabular.objective import table_of

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (key TEXT PRIMARY KEY, result TEXT NOT NULL);
"""


def results_path(out: Path) -> Path:
    """The results file of the benchmark folder ``out``."""
    return out / "benchmark.db"


def _open(out: Path, table: str) -> sqlite3.Connection:
    out.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(results_path(out), timeout=30.0, isolation_level=None)
    db.executescript(SCHEMA)
    digest = table_of(table).digest
    row = db.execute("SELECT value FROM meta WHERE key = 'table'").fetchone()
    if row is None:
        db.execute(
            "INSERT INTO meta VALUES ('table', ?)",
            (json.dumps({"digest": digest, "file": Path(table).name}),),
        )
    elif json.loads(row[0])["digest"] != digest:
        db.close()
        raise ConfigError(
            f"{results_path(out)}: made on another table "
            f"({json.loads(row[0])['file']}); use another --out"
        )
    return db


def stored(out: Path) -> tuple[dict[str, object], list[RunResult]]:
    """The meta and every finished run of the benchmark in ``out`` (read-only)."""
    path = results_path(out)
    if not path.is_file():
        raise ConfigError(f"{path}: no benchmark results (run without --report-only)")
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        meta = {k: json.loads(v) for k, v in db.execute("SELECT key, value FROM meta")}
        runs = [
            RunResult.from_dict(json.loads(r))
            for (r,) in db.execute("SELECT result FROM runs ORDER BY key")
        ]
    finally:
        db.close()
    return meta, runs


def _one(spec: RunSpec, studies: str) -> dict[str, object]:
    import torch  # noqa: PLC0415 - the worker decides on one thread, as a campaign does

    torch.set_num_threads(1)
    return run(spec, Path(studies)).to_dict()


def run_all(
    out: Path,
    specs: Sequence[RunSpec],
    workers: int,
    on_done: Callable[[RunResult, int, int], None] | None = None,
    failed: list[str] | None = None,
) -> int:
    """Run every spec not stored yet in ``out``, ``workers`` at a time; returns how many ran.

    A run that raises is left out (and run again next time); its key and error go to ``failed``.
    """
    failed = [] if failed is None else failed
    if not specs:
        return 0
    db = _open(out, specs[0].table)
    try:
        have = {k for (k,) in db.execute("SELECT key FROM runs")}
        todo = [s for s in specs if s.key not in have]
        if not todo:
            return 0
        studies = str(out / "studies")
        env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        os.environ.update(env)  # spawned workers inherit one BLAS thread
        ctx = mp.get_context("spawn")
        done = 0
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=stop.ignore_in_worker)
        try:
            keys = {pool.submit(_one, s, studies): s.key for s in todo}
            pending = set(keys)
            while pending:
                finished, pending = wait(pending, stop.POLL_S, return_when=FIRST_COMPLETED)
                for fut in finished:
                    try:
                        result = RunResult.from_dict(fut.result())
                    except Exception as err:  # noqa: BLE001 - one run's failure ends no other
                        failed.append(f"{keys[fut]}: {type(err).__name__}: {err}".splitlines()[0])
                        continue
                    db.execute(
                        "INSERT OR REPLACE INTO runs VALUES (?, ?)",
                        (result.key, json.dumps(result.to_dict())),
                    )
                    done += 1
                    if on_done is not None:
                        on_done(result, done, len(todo))
                stop.check()  # finished runs are stored; the running ones resume from their study
        finally:
            _shut(pool)
        return done
    finally:
        db.close()


def _shut(pool: ProcessPoolExecutor) -> None:
    """Shut ``pool`` down: after a stop request its workers are killed at once.

    SIGKILL, not SIGTERM: the workers ignore SIGINT and SIGTERM (:func:`stop.ignore_in_worker`,
    so that a Ctrl-C to the process group reaches only the owner), so a terminate would leave
    each finishing its run and then waiting for work forever. A killed run loses nothing: its
    campaign study holds every evaluation, and the run resumes from it.
    """
    if stop.requested() is not None:
        kill = getattr(pool, "kill_workers", None)  # Python ≥ 3.14
        if kill is not None:
            kill()
        else:
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.kill()
    pool.shutdown(wait=True, cancel_futures=True)  # joins the killed workers: at once


def add_wall(out: Path, table: str, seconds: float) -> float:
    """Add ``seconds`` of the command's wall time to the stored total; returns the total (s)."""
    db = _open(out, table)
    try:
        row = db.execute("SELECT value FROM meta WHERE key = 'wall_s'").fetchone()
        total = (json.loads(row[0]) if row else 0.0) + seconds
        db.execute("INSERT OR REPLACE INTO meta VALUES ('wall_s', ?)", (json.dumps(total),))
        return total
    finally:
        db.close()
