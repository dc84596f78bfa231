"""The tabulated objective: grid snapping, resumable builds, replay = MuJoCo, ground truth."""

from __future__ import annotations

import gzip
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjswarm.atomica.params import PlannerParams
from tuning.approaches.registry import make_approach
from tuning.campaign.executor import InProcessExecutor
from tuning.campaign.loop import Campaign
from tuning.campaign.objective import CHARGED_CPU, EvalSpec, reward, run_spec
from tuning.campaign.settings import Settings, objective_spec
from tuning.tabular import objective as table_objective
from tuning.tabular.build import Request, build
from tuning.tabular.data import COLUMNS, FORMAT, VERSION, export, load, write
from tuning.tabular.grid import Grid
from tuning.tabular.truth import Truth

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
TINY = Grid.even(2, 2, (2, 3))  # 2 m × 2 T × 2 δ_opt


def test_a_grid_point_snaps_to_itself_and_a_proposal_to_its_nearest_neighbour():
    grid = Grid.even(12, 12)
    for i, j, k in [(0, 0, 0), (5, 11, 11), (2, 6, 3)]:
        assert grid.nearest(grid.params(i, j, k)) == grid.params(i, j, k)
    t, d = grid.t_values, grid.delta_values
    near = PlannerParams(m=4, T=t[3] + 0.4 * (t[4] - t[3]), delta_opt=d[7] + 0.6 * (d[8] - d[7]))
    assert grid.index(near) == (2, 3, 8)
    assert grid.nearest(PlannerParams(m=7, T=2.0, delta_opt=0.01)) == grid.params(5, 11, 0)
    assert TINY.nearest(PlannerParams(m=6, T=1.2, delta_opt=0.11)).m == 3


@pytest.fixture(scope="module")
def tiny_table(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 × 2 × 2 table of tasks 0 and 1 on the desktop profile, flown in this process."""
    path = tmp_path_factory.mktemp("table") / "tiny.db"
    request = Request(TINY, (0, 1), "desktop")
    assert build(path, request, InProcessExecutor()) == 16
    return path


def test_a_table_campaign_sees_the_rewards_a_mujoco_campaign_flies(tiny_table: Path, tmp_path):
    settings = Settings(
        approach="random",
        tasks=(0, 1),
        init_per_task=2,
        seed=3,
        objective=objective_spec(f"table:{tiny_table}"),
        confirm=0,
    )
    campaign = Campaign(
        make_approach("random"),
        settings,
        tmp_path / "s.db",
        "replay",
        2,
        InProcessExecutor(),
        progress=False,
    )
    campaign.run()
    evals = campaign.db.evaluations()
    table = load(tiny_table)
    assert len(evals) == 6
    penalty = -100.0
    for e in evals:
        params = e.spec.planner_params
        assert TINY.nearest(params) == params  # the store holds the grid point looked up
        flown = run_spec(
            EvalSpec(
                index=e.spec.index,
                params=e.spec.params,
                task=e.spec.task,
                seed=e.spec.seed,
                compute_profile="desktop",
            )
        )
        assert flown.status == e.record.status
        assert flown.mission_time == e.record.mission_time
        assert reward(flown, penalty) == reward(e.record, penalty)
        assert e.record.cpu_s == table.row(params, e.spec.task)["cpu_s"]
        assert e.record.result[CHARGED_CPU] == e.record.cpu_s


def test_the_export_loads_as_the_database_it_came_from(tiny_table: Path, tmp_path):
    out = tmp_path / "tiny.csv.gz"
    assert export(tiny_table, out) == 16
    a, b = load(tiny_table), load(out)
    assert a.digest == b.digest and a.meta == b.meta
    np.testing.assert_array_equal(a.mission_time, b.mission_time)
    before = out.read_bytes()
    export(tiny_table, out)
    assert out.read_bytes() == before  # the same table exports to the same bytes


def _build_cmd(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "tuning.table",
        "build",
        "--out",
        str(out),
        "--compute-profile",
        "desktop",
        "--n-T",
        "2",
        "--n-delta",
        "3",
        "--m",
        "2",
        "--tasks",
        "0",
        "--workers",
        "1",
        "--quiet",
    ]


def _rows(path: Path) -> dict[tuple[int, ...], float]:
    db = sqlite3.connect(path)
    try:
        if not db.execute("SELECT 1 FROM sqlite_master WHERE name = 'rows'").fetchone():
            return {}
        return {
            tuple(r[:4]): r[4] for r in db.execute("SELECT task, i_m, i_t, i_d, cpu_s FROM rows")
        }
    finally:
        db.close()


def test_a_killed_build_rerun_flies_only_the_missing_rows(tmp_path):
    out = tmp_path / "t.db"
    proc = subprocess.Popen(
        _build_cmd(out),
        env=ENV,
        cwd=tmp_path,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(_rows(out)) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = _rows(out)
    assert 2 <= len(before) < 6, "the build was not killed in the middle"
    rerun = subprocess.run(
        _build_cmd(out), env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(before)} of 6 rows stored, {6 - len(before)} to fly" in rerun.stdout
    assert f"flew {6 - len(before)} rows" in rerun.stdout
    after = _rows(out)
    assert len(after) == 6 and all(after[k] == v for k, v in before.items())
    again = subprocess.run(_build_cmd(out), env=ENV, cwd=tmp_path, capture_output=True, text=True)
    assert "0 to fly" in again.stdout and _rows(out) == after


def synthetic_table(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A table of known T_m (tasks 0..2, 6 × 4 × 3 grid, failures at δ index 0 of m = 2).

    Returns the mission times (3, 6, 4, 3) s with NaN at failures and the success mask.
    """
    grid = Grid.even(4, 3)
    tasks = (0, 1, 2)
    rng = np.random.default_rng(5)
    t_m = 10.0 + rng.uniform(0.0, 5.0, (3, *grid.shape))
    t_m[0, 2, 1, 1], t_m[1, 4, 3, 2], t_m[2, 2, 1, 1] = 1.0, 2.0, 3.0  # the optima
    ok = np.ones_like(t_m, dtype=bool)
    ok[:, 0, :, 0] = False
    rows = []
    for p, task in enumerate(tasks):
        for i, j, k in grid.points():
            theta = grid.params(i, j, k)
            rows.append(
                {
                    "task": task,
                    "i_m": i,
                    "i_t": j,
                    "i_d": k,
                    "m": theta.m,
                    "T": theta.T,
                    "delta_opt": theta.delta_opt,
                    "seed": 0,
                    "status": "ok" if ok[p, i, j, k] else "failed",
                    "success": int(ok[p, i, j, k]),
                    "reason": None if ok[p, i, j, k] else "deadlock",
                    "mission_time": float(t_m[p, i, j, k]) if ok[p, i, j, k] else None,
                    "cpu_s": 1.0,
                    "wall_s": 1.0,
                    "compute_s": 0.1,
                    "code_version": "x",
                }
            )
    meta = {"format": FORMAT, "version": VERSION, "grid": grid.to_dict(), "tasks": list(tasks)}
    write(path, meta, rows)
    return np.where(ok, t_m, np.nan), ok


def test_regrets_on_a_synthetic_table_are_measured_from_its_known_optima(tmp_path):
    t_m, ok = synthetic_table(tmp_path / "syn.db")
    truth = Truth(load(tmp_path / "syn.db"))
    grid = truth.table.grid
    np.testing.assert_allclose(truth.task_optimum, [1.0, 2.0, 3.0])
    assert truth.task_argmin(1) == grid.params(4, 3, 2)
    hi, lo = np.nanmax(t_m[0]), np.nanmin(t_m[0])
    assert truth.failure_time[0] == pytest.approx(hi + 0.1 * (hi - lo))
    best = grid.params(2, 1, 1)  # tasks 0 and 2 at their optimum: the best shared θ
    scores = np.where(ok, t_m, truth.failure_time[:, None, None, None])
    assert truth.average_optimum == pytest.approx(scores.mean(axis=0).min())
    assert truth.average_argmin() == best and truth.shared_regret(best) == 0.0
    failing = grid.params(0, 2, 0)
    assert truth.shared_regret(failing) == pytest.approx(
        truth.failure_time.mean() - truth.average_optimum
    )
    per_task = {0: best, 1: grid.params(4, 3, 2), 2: best}
    assert truth.per_task_regret(per_task) == 0.0
    off = PlannerParams(m=4, T=grid.t_values[1] + 0.01, delta_opt=grid.delta_values[1] - 0.01)
    assert truth.shared_regret(off) == truth.shared_regret(best)  # scored at its grid point
    evals = [(failing, 0), (grid.params(1, 1, 1), 1), (best, 2), (grid.params(4, 3, 2), 1)]
    shared, tasks = truth.oracle_traces(evals)
    assert np.all(np.diff(shared) <= 0) and shared[2] == 0.0
    assert np.isnan(tasks[:2]).all()  # not every task has an evaluation yet
    gap0 = truth.failure_time[0] - 1.0  # task 0 saw only a failure
    assert tasks[2] == pytest.approx((gap0 + scores[1, 1, 1, 1] - 2.0 + 0.0) / 3)
    assert tasks[3] == pytest.approx(gap0 / 3)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *args], env=ENV, cwd=cwd, capture_output=True, text=True, timeout=120
    )


def _one_line_exit_2(run: subprocess.CompletedProcess[str], needle: str) -> None:
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and needle in run.stderr, run.stderr
    assert "Traceback" not in run.stderr


@pytest.mark.parametrize("content", [None, b"not a table\n", b"\x1f\x8b garbage", "sqlite"])
def test_a_missing_or_malformed_table_is_one_line_and_exit_2(tmp_path, content):
    path = tmp_path / "bad.db"
    if content == "sqlite":
        sqlite3.connect(path).execute("CREATE TABLE other (x)").connection.close()
    elif content is not None:
        path.write_bytes(content)
    elif path.exists():
        path.unlink()
    run = _cli(
        "tuning.average",
        "--objective",
        f"table:{path.name}",
        "--iterations",
        "1",
        "--workers",
        "1",
        cwd=tmp_path,
    )
    _one_line_exit_2(run, "--objective: table")
    _one_line_exit_2(_cli("tuning.table", "show", path.name, cwd=tmp_path), "table")


def test_a_truncated_export_is_refused(tiny_table: Path, tmp_path):
    out = tmp_path / "t.csv.gz"
    export(tiny_table, out)
    lines = gzip.decompress(out.read_bytes()).decode().splitlines()
    broken = "\n".join(lines[:3] + ["0,9,0,0,2,0.3,0.01,0,ok,1,,5.0,1.0,1.0,0.1,x"]) + "\n"
    out.write_bytes(gzip.compress(broken.encode()))
    with pytest.raises(ValueError, match="outside the grid"):
        load(out)
    with pytest.raises(ValueError, match="no such file"):
        table_objective.table_of(tmp_path / "none.db")


def test_bad_build_flags_are_one_line_and_exit_2(tmp_path):
    base = ["tuning.table", "build", "--out", "t.db", "--compute-profile", "desktop"]
    _one_line_exit_2(_cli(*base, "--n-T", "1", cwd=tmp_path), "--n-T")
    _one_line_exit_2(_cli(*base, "--m", "9", cwd=tmp_path), "--m")
    _one_line_exit_2(_cli(*base[:4], "--compute-profile", "nosuch", cwd=tmp_path), "profile")
    assert not (tmp_path / "t.db").exists()


def test_a_campaign_refuses_a_table_without_its_tasks_or_with_rows_missing(tiny_table, tmp_path):
    from mjswarm.errors import ConfigError

    table = objective_spec(f"table:{tiny_table}")
    with pytest.raises(ConfigError, match="--tasks: the table"):
        Settings(approach="random", tasks=(0, 1, 2), objective=table)
    with pytest.raises(ConfigError, match="--compute-profile"):
        Settings(approach="random", tasks=(0, 1), objective=table, compute_profile="desktop")
    db = sqlite3.connect(tiny_table)
    rows = db.execute("SELECT * FROM rows").fetchall()
    meta = db.execute("SELECT key, value FROM meta").fetchall()
    db.close()
    part = sqlite3.connect(tmp_path / "part.db")
    part.executescript("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);")
    part.executemany("INSERT INTO meta VALUES (?, ?)", meta)
    part.execute(f"CREATE TABLE rows ({', '.join(COLUMNS)})")
    part.executemany(f"INSERT INTO rows VALUES ({', '.join('?' * len(COLUMNS))})", rows[1:])
    part.commit()
    part.close()
    with pytest.raises(ConfigError, match="misses 1 rows"):
        Settings(approach="random", tasks=(0, 1), objective=f"table:{tmp_path / 'part.db'}")
