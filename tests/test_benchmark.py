"""The table benchmark end to end on a synthetic table: runs, resume, report, bad input."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tuning.bench.landscape import anova
from tuning.bench.report import first_reach
from tuning.space import encode
from tuning.synthetic import time_encoded
from tuning.tabular.data import FORMAT, VERSION, write
from tuning.tabular.grid import Grid

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
TASKS = (0, 3, 5)


def synthetic_table(path: Path, drop: int = 0) -> None:
    """The synthetic family (tuning.synthetic) on a 6 × 4 × 4 grid, δ index 0 of m = 2 failing."""
    grid = Grid.even(4, 4)
    rows = []
    for task in TASKS:
        for i, j, k in grid.points():
            theta = grid.params(i, j, k)
            ok = not (i == 0 and k == 0)
            t_m = float(time_encoded(encode(theta), task))
            rows.append(
                {"task": task, "i_m": i, "i_t": j, "i_d": k, "m": theta.m, "T": theta.T,
                 "delta_opt": theta.delta_opt, "seed": 0, "status": "ok" if ok else "failed",
                 "success": int(ok), "reason": None if ok else "deadlock",
                 "mission_time": t_m if ok else None, "cpu_s": 0.5 + 0.01 * j,
                 "wall_s": 1.0, "compute_s": 0.1, "code_version": "synthetic"}
            )  # fmt: skip
    meta = {"format": FORMAT, "version": VERSION, "grid": grid.to_dict(), "tasks": list(TASKS)}
    write(path, meta, rows[drop:])


def _bench(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "tuning.benchmark", "--workers", "1", "--quiet", *args]
    return subprocess.run(cmd, env=ENV, cwd=cwd, capture_output=True, text=True, timeout=600)


def test_the_benchmark_runs_resumes_and_reports_from_stored_runs(tmp_path):
    synthetic_table(tmp_path / "syn.db")
    approaches = "average,random,tpe,gp,single,tpe-single"
    args = ("--table", "syn.db", "--out", "bm", "--seeds", "0-1", "--budgets", "12",
            "--init-per-task", "2", "--approaches", approaches)  # fmt: skip
    first = _bench(*args, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert "ran 12 runs" in first.stdout
    again = _bench(*args, cwd=tmp_path)
    assert again.returncode == 0 and "ran 0 runs" in again.stdout  # nothing run twice
    replicates = REPO / "docs" / "replicates"
    if (replicates / "evaluation.db").is_file():  # the MuJoCo verdict beside the table's
        beside = _bench(*args, "--report-only", "--replicates", str(replicates), cwd=tmp_path)
        assert beside.returncode == 0, beside.stderr
        assert "## Beside the MuJoCo replicates" in (tmp_path / "bm.md").read_text()
    report = (tmp_path / "bm.md").read_text()
    for heading in ("## Final regret", "## Evaluations to reach", "## Paired across seeds",
                    "## The landscape of the table", "Importance (functional ANOVA"):  # fmt: skip
        assert heading in report
    assert "| tpe-single | per-task | 12 | 2 |" in report
    assert (tmp_path / "bm" / "regret.png").stat().st_size > 10_000
    db = sqlite3.connect(tmp_path / "bm" / "benchmark.db")
    results = [json.loads(r) for (r,) in db.execute("SELECT result FROM runs")]
    db.close()
    assert len(results) == 12
    for r in results:
        own = r["oracle_shared"] if r["family"] == "shared" else r["oracle_per_task"]
        trace = np.array([np.nan if v is None else v for v in own])
        defined = trace[np.isfinite(trace)]
        assert r["evaluations"] == 12 and len(trace) == 12
        assert np.all(defined >= 0) and np.all(np.diff(defined) <= 1e-12)
        assert r["inference"] >= 0 and np.all(np.diff(r["cpu_s"]) > 0)


def test_first_reach_counts_evaluations_until_the_threshold():
    assert first_reach([np.nan, 0.5, 0.2, 0.05, 0.0], 0.1) == 4
    assert first_reach([0.5, 0.2], 0.1) is None


def test_anova_splits_an_additive_grid_into_its_main_effects():
    m, t, d = np.meshgrid(np.arange(6.0), np.arange(4.0), np.arange(3.0), indexing="ij")
    shares = anova(3.0 * m + 0.0 * t + 1.0 * d)
    assert shares["T"] == pytest.approx(0.0, abs=1e-12)
    assert shares["m"] / shares["δ_opt"] == pytest.approx(9.0 * m.var() / d.var())
    assert shares["rest"] == pytest.approx(0.0, abs=1e-9)
    assert shares["m×T"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [(("--approaches", "nosuch"), "--approaches"), (("--budgets", "6"), "--budgets"),
     (("--seeds", "x"), "--seeds"), (("--table", "missing.db"), "no such file"),
     (("--table", "part.db"), "rows missing"), (("--replicates", "nowhere"), "--replicates")],
)  # fmt: skip
def test_bad_benchmark_input_is_one_line_and_exit_2(tmp_path, extra, needle):
    synthetic_table(tmp_path / "syn.db")
    synthetic_table(tmp_path / "part.db", drop=5)
    args = ["--table", "syn.db", "--out", "bm", "--init-per-task", "2", *extra]
    run = _bench(*args, cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and needle in run.stderr, run.stderr
    assert not (tmp_path / "bm").exists()


def _children(pid: int) -> set[int]:
    """Live child processes of ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_a_stopped_benchmark_leaves_no_worker_behind_and_resumes(tmp_path):
    import signal
    import time

    synthetic_table(tmp_path / "syn.db")
    args = ["--table", "syn.db", "--out", "bm", "--seeds", "0-3", "--budgets", "40",
            "--init-per-task", "2", "--approaches", "average"]  # fmt: skip
    cmd = [sys.executable, "-m", "tuning.benchmark", "--workers", "2", "--quiet", *args]
    proc = subprocess.Popen(cmd, env=ENV, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not list((tmp_path / "bm").glob("studies/*.db")):
        time.sleep(0.2)  # the workers have begun their runs
    workers = _children(proc.pid)
    assert workers, "the benchmark started no worker"
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in a terminal: the whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err, err
    time.sleep(2.0)
    assert not [w for w in workers if _alive(w)], "workers outlived their benchmark"
    again = _bench(*args, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    with sqlite3.connect(tmp_path / "bm" / "benchmark.db") as db:
        assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 4
