"""``python -m tuning.tpe``: Optuna's TPE sampler as a campaign (store, rounds, resume, outputs)."""

from __future__ import annotations

import sqlite3
import subprocess

import numpy as np
from killing import kill_when
from test_benchmark import synthetic_table
from test_tuning_campaign import cli, rows

from mjswarm.atomica.params import load_param_file, parse_param_set
from tuning.approaches.random import RandomApproach
from tuning.approaches.tpe import TPEApproach, rounds_of
from tuning.bench.runs import RunSpec, run
from tuning.campaign.executor import InProcessExecutor
from tuning.campaign.loop import Campaign, Settings

TASKS = (0, 2, 5)


def campaign(tmp_path, approach, iterations, name="t", **kw):
    settings = Settings(approach=approach.name, tasks=TASKS, init_per_task=2,
                        objective="synthetic", **kw)  # fmt: skip
    camp = Campaign(approach, settings, tmp_path / "db.sqlite", name, iterations,
                    InProcessExecutor(), progress=False)  # fmt: skip
    return camp, camp.run()


def load_rule(summary):
    return parse_param_set(summary["rule"], "rule").shared


def flights(camp):
    return [(e.spec.params, e.spec.task) for e in camp.db.evaluations()]


def test_a_tpe_campaign_flies_its_budget_in_rounds_of_every_task(tmp_path):
    camp, summary = campaign(tmp_path, TPEApproach(), 12)
    evals = camp.db.evaluations()
    assert summary["evaluations"] == len(evals) == 2 * len(TASKS) + 12
    by_round: dict[int, list] = {}
    for e in evals:
        by_round.setdefault(e.round, []).append(e)
    assert sorted(by_round) == list(range(1 + 12 // len(TASKS)))
    for r, mine in by_round.items():
        assert len(mine) == len(TASKS) * (2 if r == 0 else 1)
        if r > 0:  # one θ on every task
            assert {e.spec.task for e in mine} == set(TASKS)
            assert len({tuple(sorted(e.spec.params.items())) for e in mine}) == 1
    flown = [e.spec.planner_params for e in evals]
    rule = load_rule(summary)
    assert rule in flown  # an evaluated θ
    assert summary["recommended"]["params"] is not None and summary["confirmation"] is not None
    assert summary["rule"]["params"] == rule.as_dict()


def test_tpe_shares_random_search_design_and_repeats_its_proposals_per_seed(tmp_path):
    tpe, _ = campaign(tmp_path, TPEApproach(), 6, name="a")
    again, _ = campaign(tmp_path, TPEApproach(), 6, name="b")
    rnd, _ = campaign(tmp_path, RandomApproach(), 6, name="r")
    design = 2 * len(TASKS)
    assert flights(tpe) == flights(again)
    assert flights(tpe)[:design] == flights(rnd)[:design]
    assert flights(tpe)[design:] != flights(rnd)[design:]


def test_rounds_are_split_where_theta_changes_or_a_task_repeats():
    x = np.array([[0.1, 0.2, 0.3]] * 4 + [[0.5, 0.5, 0.5]] * 2)
    task = np.array([0, 1, 0, 1, 0, 1])
    y = np.array([-1.0, -2.0, -3.0, -4.0, -5.0, -6.0])
    split = rounds_of(x, task, y)
    assert [values for _, values in split] == [[-1.0, -2.0], [-3.0, -4.0], [-5.0, -6.0]]
    assert [values for _, values in rounds_of(x[:3], task[:3])] == [[], []]


def test_tpe_resumes_after_sigkill_to_the_rows_of_an_uninterrupted_run(tmp_path):
    flags = ["--iterations", "8", "--init-per-task", "3", "--tasks", "0,1", "--objective",
             "tuning.synthetic:slow", "--executor", "inprocess", "--workers", "1", "--quiet",
             "--json"]  # fmt: skip
    killed_db, full_db = tmp_path / "killed.db", tmp_path / "full.db"
    cmd, env = cli(tmp_path, "tuning.tpe", "--study", "k", "--storage", str(killed_db),
                   "--out", str(tmp_path / "k.yaml"), *flags)  # fmt: skip
    def finished() -> int:  # read-only: the campaign creates its store
        try:
            with sqlite3.connect(f"{killed_db.as_uri()}?mode=ro", uri=True) as con:
                return con.execute(
                    "SELECT COUNT(*) FROM evaluations WHERE status != 'running'"
                ).fetchone()[0]
        except sqlite3.OperationalError:
            return 0

    kill_when(cmd, lambda: finished() >= 9, tmp_path, env=env)  # mid-way through the TPE rounds
    assert len(rows(killed_db, "k")) < 14, "the campaign should have been killed mid-way"
    for db in (killed_db, full_db):
        cmd, env = cli(tmp_path, "tuning.tpe", "--study", "k", "--storage", str(db),
                       "--out", str(tmp_path / f"{db.stem}.yaml"), *flags)  # fmt: skip
        subprocess.run(cmd, env=env, cwd=tmp_path, check=True, capture_output=True, timeout=300)
    assert rows(killed_db, "k") == rows(full_db, "k")
    assert len(rows(full_db, "k")) == 14
    assert load_param_file(tmp_path / "killed.yaml").shared is not None


def test_tpe_refuses_a_per_task_recommendation_in_one_line(tmp_path):
    cmd, env = cli(tmp_path, "tuning.tpe", "--recommend", "single", "--objective", "synthetic",
                   "--storage", str(tmp_path / "x.db"))  # fmt: skip
    res = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "--recommend" in res.stderr
    assert not (tmp_path / "x.db").exists()


def test_the_tpe_campaign_is_a_benchmark_approach_on_a_table(tmp_path):
    synthetic_table(tmp_path / "syn.db")
    spec = RunSpec("tpe-campaign", 0, 12, str(tmp_path / "syn.db"), init_per_task=2)
    result = run(spec, tmp_path / "studies")
    assert result.family == "shared" and result.evaluations == 12
    assert np.isfinite(result.inference) and result.inference >= 0
    assert result.oracle_shared[-1] <= result.oracle_shared[0]
