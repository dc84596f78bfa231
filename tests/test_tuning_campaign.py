import dataclasses
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjswarm.atomica.compute import resolve_profile, write_profile
from mjswarm.atomica.params import load_param_file
from mjswarm.errors import ConfigError
from tuning.approaches.average import AverageApproach
from tuning.approaches.random import RandomApproach
from tuning.approaches.single import SingleTaskApproach, beta
from tuning.campaign.executor import InProcessExecutor, LocalExecutor
from tuning.campaign.loop import Campaign, Settings
from tuning.space import random_params
from tuning.synthetic import average_optimum, optimum, true_time
from tuning.watch.observers import has_optuna

REPO = Path(__file__).resolve().parent.parent
CHEAP = dict(fit_maxiter=20, polish=1)


def run(tmp_path, approach, iterations, name="s", executor=None, **kw):
    settings = Settings(approach=approach.name, **{**CHEAP, **kw})
    camp = Campaign(
        approach,
        settings,
        tmp_path / "db.sqlite",
        name,
        iterations,
        executor or InProcessExecutor(),
        progress=False,
    )
    return camp, camp.run()


def rows(db, study):
    with sqlite3.connect(db) as con:
        return con.execute(
            "SELECT idx, round, m, T, delta_opt, task, seed, status, reward FROM evaluations "
            "WHERE study = ? ORDER BY idx",
            (study,),
        ).fetchall()


def test_average_approach_beats_random_search(tmp_path):
    tasks, seeds = list(range(6)), [0, 1, 2]
    opt = average_optimum(tasks)
    bo, rnd = [], []
    for seed in seeds:
        camp, summary = run(
            tmp_path,
            AverageApproach(),
            12,
            name=f"a{seed}",
            seed=seed,
            init_per_task=3,
            objective="synthetic",
        )
        theta = camp.approach.recommend(*camp.final_model(), camp.settings).shared
        bo.append(np.mean([true_time(theta, t) for t in tasks]) - opt)
        rng = np.random.default_rng(seed)
        n_theta = summary["evaluations"] // len(tasks)  # same evaluations, every θ on all tasks
        rnd.append(
            min(
                np.mean([true_time(p, t) for t in tasks])
                for p in (random_params(rng) for _ in range(n_theta))
            )
            - opt
        )
    assert np.mean(bo) < np.mean(rnd), (bo, rnd)


def test_single_task_approach_beats_random_search(tmp_path):
    tasks, seeds = [0, 3, 5], [0, 1, 2]
    bo, rnd = [], []
    for seed in seeds:
        camp, summary = run(
            tmp_path,
            SingleTaskApproach(),
            4,
            name=f"s{seed}",
            seed=seed,
            tasks=tuple(tasks),
            init_per_task=3,
            objective="synthetic",
        )
        assert set(summary["recommended"]["per_task"]) == set(tasks)
        best = summary["best_observed"]  # deterministic objective: observed = true time
        bo.append(np.mean([best[str(t)]["mission_time"] - optimum(t) for t in tasks]))
        rng = np.random.default_rng(seed)
        per_task = summary["evaluations"] // len(tasks)
        rnd.append(
            np.mean(
                [
                    min(true_time(random_params(rng), t) for _ in range(per_task)) - optimum(t)
                    for t in tasks
                ]
            )
        )
    assert np.mean(bo) < np.mean(rnd), (bo, rnd)


def test_beta_grows_with_rounds_and_scales():
    assert beta(2) > beta(1) > 0
    assert beta(3, scale=1.0) == pytest.approx(20 * beta(3, scale=0.05))


def test_failures_get_the_penalty_below_the_worst_success(tmp_path):
    camp, summary = run(
        tmp_path,
        AverageApproach(),
        2,
        tasks=(2, 3),
        init_per_task=6,
        objective="synthetic-fail",
        penalty=None,
    )
    evals = camp.db.evaluations()
    ok = [-e.record.mission_time for e in evals if e.record.success]
    failed = [e for e in evals if not e.record.success]
    assert failed, "the design should hit the failure region"
    assert all(e.reward == summary["penalty"] for e in failed)
    assert summary["penalty"] < min(ok)
    assert summary["failures"] == len(failed)


def test_all_failure_initial_design_is_handled(tmp_path):
    # fail_first fails the first 12 evaluations: the whole design of 2 tasks × 6
    camp, summary = run(
        tmp_path,
        AverageApproach(),
        3,
        tasks=(0, 1),
        init_per_task=6,
        objective="tuning.synthetic:fail_first",
    )
    evals = camp.db.evaluations()
    assert all(not e.record.success for e in evals[:12])
    assert all(e.record.success for e in evals[12:]) and len(evals) == 15
    assert summary["penalty"] is not None and summary["recommended"]["params"]
    camp2, summary2 = run(
        tmp_path,
        SingleTaskApproach(),
        1,
        name="never",
        tasks=(0, 1),
        init_per_task=3,
        objective="tuning.synthetic:always_fail",
    )
    assert summary2["penalty"] is None and summary2["failures"] == summary2["evaluations"] == 8


def in_process_and_on_two_workers(tmp_path, iterations, **kw):
    """The average approach's study flown in this process ("inproc") and on a 2-worker pool."""
    run(tmp_path, AverageApproach(), iterations, name="inproc", **kw)
    pool = LocalExecutor(workers=2)
    try:
        run(tmp_path, AverageApproach(), iterations, name="local", executor=pool, **kw)
    finally:
        pool.close()


def test_executor_choice_does_not_change_the_answers(tmp_path):
    common = dict(tasks=(0, 1), init_per_task=3, objective="synthetic", batch=2)
    in_process_and_on_two_workers(tmp_path, 4, **common)
    assert rows(tmp_path / "db.sqlite", "inproc") == rows(tmp_path / "db.sqlite", "local")


def test_rounds_overlap_on_the_workers_and_store_what_one_worker_stores(tmp_path):
    """Uneven evaluations (a slow and a fast one per round): the fast one's worker starts the next
    round's point while the slow one flies, and the study is the one flown in this process."""
    common = dict(tasks=(0, 1), init_per_task=2, objective="tuning.synthetic:uneven", batch=2)
    in_process_and_on_two_workers(tmp_path, 8, **common)
    assert rows(tmp_path / "db.sqlite", "inproc") == rows(tmp_path / "db.sqlite", "local")
    with sqlite3.connect(tmp_path / "db.sqlite") as con:
        done = con.execute("SELECT round, finished - wall_s, finished FROM evaluations "
                           "WHERE study = 'local'").fetchall()  # fmt: skip
    last_of = {r: max(end for q, _, end in done if q == r) for r, _, _ in done}
    overtaken = [r for r, start, _ in done if r >= 2 and start < last_of[r - 1]]
    assert overtaken  # a point of round r started before round r − 1 had finished


def test_study_with_different_settings_is_refused(tmp_path):
    run(tmp_path, AverageApproach(), 0, tasks=(0, 1), init_per_task=2, objective="synthetic")
    with pytest.raises(ConfigError, match="different settings.*rank"):
        run(
            tmp_path,
            AverageApproach(),
            0,
            tasks=(0, 1),
            init_per_task=2,
            objective="synthetic",
            rank=1,
        )


def test_study_refuses_to_resume_under_another_compute_profile(tmp_path):
    base = dict(tasks=(0, 1), init_per_task=2, objective="synthetic")
    run(tmp_path, AverageApproach(), 0, **base)
    other = tmp_path / "other.yaml"
    faster = dataclasses.replace(resolve_profile(None), speedup=6.0)
    write_profile(other, faster)
    with pytest.raises(ConfigError, match="different settings.*compute_profile"):
        run(tmp_path, AverageApproach(), 0, compute_profile=str(other), **base)
    with pytest.raises(ConfigError, match="different settings.*compute"):
        run(tmp_path, AverageApproach(), 0, compute="measured", **base)
    run(tmp_path, AverageApproach(), 0, **base)  # the same profile resumes


def test_rerun_of_a_finished_study_evaluates_nothing_twice(tmp_path):
    common = dict(tasks=(0, 1), init_per_task=2, objective="synthetic")
    run(tmp_path, AverageApproach(), 2, **common)
    before = rows(tmp_path / "db.sqlite", "s")
    run(tmp_path, AverageApproach(), 2, **common)
    assert rows(tmp_path / "db.sqlite", "s") == before


def cli(tmp_path, module, *args):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (env.get("PYTHONPATH"), str(REPO)) if p)
    return [sys.executable, "-m", module, *args], env


def test_resume_after_sigkill_reproduces_an_uninterrupted_run(tmp_path):
    flags = [
        "--iterations",
        "6",
        "--init-per-task",
        "3",
        "--tasks",
        "0,1",
        "--objective",
        "tuning.synthetic:slow",
        "--executor",
        "inprocess",
        "--workers",
        "1",
        "--fit-maxiter",
        "30",
        "--polish",
        "2",
        "--quiet",
        "--json",
    ]
    killed_db, full_db = tmp_path / "killed.db", tmp_path / "full.db"
    cmd, env = cli(
        tmp_path,
        "tuning.average",
        "--study",
        "k",
        "--storage",
        str(killed_db),
        "--out",
        str(tmp_path / "k.yaml"),
        *flags,
    )
    proc = subprocess.Popen(
        cmd, env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if killed_db.exists():
            try:
                with sqlite3.connect(killed_db) as con:
                    done = con.execute(
                        "SELECT COUNT(*) FROM evaluations WHERE status != 'running'"
                    ).fetchone()[0]
            except sqlite3.OperationalError:
                done = 0
            if done >= 8:  # mid-way through the BO rounds
                break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(rows(killed_db, "k")) < 12, "the campaign should have been killed mid-way"
    for db in (killed_db, full_db):
        cmd, env = cli(
            tmp_path,
            "tuning.average",
            "--study",
            "k",
            "--storage",
            str(db),
            "--out",
            str(tmp_path / f"{db.stem}.yaml"),
            *flags,
        )
        subprocess.run(cmd, env=env, cwd=tmp_path, check=True, capture_output=True, timeout=300)
    assert rows(killed_db, "k") == rows(full_db, "k")
    assert len(rows(full_db, "k")) == 12
    assert load_param_file(tmp_path / "killed.yaml").shared is not None
    assert (tmp_path / "killed.png").stat().st_size > 0


def test_cli_bad_flag_is_one_line_exit_2(tmp_path):
    for args in (
        ["--study", "x", "--iterations", "many"],
        ["--study", "x", "--tasks", "0,9", "--storage", str(tmp_path / "x.db")],
        ["--study", "x", "--objective", "nope", "--storage", str(tmp_path / "x.db")],
    ):
        cmd, env = cli(tmp_path, "tuning.single", *args)
        res = subprocess.run(
            cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120
        )
        assert res.returncode == 2, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_ray_campaign_completes(tmp_path):
    pytest.importorskip("ray")
    from tuning.campaign.executor import RayExecutor

    ex = RayExecutor(workers=2)
    try:
        camp, summary = run(
            tmp_path,
            SingleTaskApproach(),
            1,
            executor=ex,
            tasks=(0, 1),
            init_per_task=2,
            objective="synthetic",
        )
    finally:
        ex.close()
    assert summary["evaluations"] == 6 and summary["failures"] == 0
    assert set(summary["recommended"]["per_task"]) == {0, 1}


@pytest.mark.parametrize("ahead", [1, 2, 3])
def test_overlap_decides_each_round_while_the_previous_ones_fly(tmp_path, ahead):
    common = dict(tasks=(0, 1), init_per_task=3, objective="synthetic", batch=2)
    camp, _ = run(tmp_path, AverageApproach(), 10, name="ov", overlap=ahead, **common)
    rounds = camp.db.rounds()
    evals = camp.db.evaluations()
    assert rounds[1]["n_obs"] == 6  # round 1: the whole design, nothing flies meanwhile
    for r in rounds[2:]:  # round r sees rounds ≤ r−1−d (at least the design); later ones pending
        seen = max(0, r["round"] - 1 - ahead)
        assert r["n_obs"] == sum(e.round <= seen for e in evals)
    camp2, _ = run(tmp_path, AverageApproach(), 6, name="seq", overlap=False, **common)
    assert [r["n_obs"] for r in camp2.db.rounds()[1:]] == [6, 8, 10]
    assert camp2.settings.rounds_ahead == 0


def test_random_search_decides_every_round_without_waiting_and_flies_the_same_points(tmp_path):
    common = dict(tasks=(0, 1), init_per_task=2, objective="synthetic")
    camp, _ = run(tmp_path, RandomApproach(), 8, name="ahead", **common)
    assert [r["n_obs"] for r in camp.db.rounds()[1:]] == [0, 0, 0, 0]  # waited for nothing
    run(tmp_path, RandomApproach(), 8, name="after", overlap=0, **common)
    strip = [row[1:] for row in rows(tmp_path / "db.sqlite", "ahead")]
    assert strip == [row[1:] for row in rows(tmp_path / "db.sqlite", "after")]


def test_a_study_resumes_with_its_stored_overlap(tmp_path):
    common = dict(tasks=(0, 1), init_per_task=3, objective="synthetic", batch=2)
    camp, _ = run(tmp_path, AverageApproach(), 2, name="new", **common)
    assert camp.settings.rounds_ahead == 1 and camp.db.settings["overlap"] == 1
    old = Settings(approach="average", **common).for_stored({"overlap": True})
    assert old.rounds_ahead == 1 and old.identity()["overlap"] == 1  # == the stored true
    run(tmp_path, AverageApproach(), 2, name="deep", overlap=3, **common)
    resumed, _ = run(tmp_path, AverageApproach(), 4, name="deep", **common)
    assert resumed.settings.rounds_ahead == 3
    with pytest.raises(ConfigError, match="different settings.*overlap"):
        run(tmp_path, AverageApproach(), 4, name="deep", overlap=1, **common)
    with pytest.raises(ConfigError, match="--overlap"):
        Settings(approach="average", overlap=-1)


@pytest.mark.parametrize("approach", [AverageApproach(), SingleTaskApproach()])
def test_independent_gp_baseline_runs_both_approaches(tmp_path, approach):
    camp, summary = run(
        tmp_path,
        approach,
        2,
        name="ind",
        tasks=(0, 1),
        init_per_task=3,
        objective="synthetic",
        model="independent",
    )
    assert summary["failures"] == 0 and summary["evaluations"] == 6 + 2 * (
        2 if approach.name == "single" else 1
    )
    assert camp.db.model_state(camp.db.rounds()[-1]["round"])


def test_random_search_flies_each_theta_on_every_task_within_the_budget(tmp_path):
    from tuning.approaches.random import RandomApproach

    camp, summary = run(
        tmp_path, RandomApproach(), 5, name="rnd", tasks=(0, 1, 2), init_per_task=2,
        objective="synthetic",
    )  # fmt: skip
    evals = camp.db.evaluations()
    assert len(evals) == 3 * 2 + 5
    by_theta = {}
    for e in evals[:9]:
        by_theta.setdefault(tuple(e.spec.params.values()), set()).add(e.spec.task)
    assert all(tasks == {0, 1, 2} for tasks in by_theta.values()) and len(by_theta) == 3
    shared = summary["recommended"]["params"]
    means = {
        th: np.mean([true_time(e.spec.planner_params, e.spec.task) for e in evals if
                     tuple(e.spec.params.values()) == th])
        for th in {tuple(e.spec.params.values()) for e in evals[:9]} | {
            tuple(e.spec.params.values()) for e in evals[9:]}
        if {e.spec.task for e in evals if tuple(e.spec.params.values()) == th} == {0, 1, 2}
    }  # fmt: skip
    assert tuple(shared.values()) == min(means, key=means.get)


def test_random_search_cli_writes_a_per_task_file(tmp_path):
    out = tmp_path / "r.yaml"
    cmd, env = cli(
        tmp_path, "tuning.random", "--study", "r", "--storage", str(tmp_path / "r.db"),
        "--objective", "synthetic", "--tasks", "0,1", "--init-per-task", "2", "--iterations", "2",
        "--executor", "inprocess", "--workers", "1", "--recommend", "single", "--out", str(out),
        "--quiet", "--json",
    )  # fmt: skip
    res = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert set(load_param_file(out).per_task) == {0, 1}


@pytest.mark.parametrize(
    "module, flags",
    [
        ("tuning.average", ["--model", "gp"]),
        ("tuning.single", ["--refit-z", "-1"]),
        ("tuning.random", ["--recommend", "both"]),
        ("tuning.random", ["--polish", "0"]),
        ("tuning.average", ["--no-overlap", "yes"]),
    ],
)
def test_new_flags_reject_bad_input_in_one_line(tmp_path, module, flags):
    cmd, env = cli(
        tmp_path, module, "--study", "x", "--storage", str(tmp_path / "x.db"),
        "--objective", "synthetic", *flags,
    )  # fmt: skip
    res = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def _command(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip


def test_a_campaign_without_study_writes_studies_approach_db_where_it_runs_and_resumes(tmp_path):
    tiny = ["--objective", "synthetic", "--init-per-task", "1", "--tasks", "0,1", "--rank", "1",
            "--executor", "inprocess", "--quiet", "--json"]  # fmt: skip
    first = _command("tuning.average", *tiny, "--iterations", "1", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    mirror = ["average.optuna.db"] if has_optuna() else []  # the dashboard extra's mirror
    assert sorted(p.name for p in (tmp_path / "studies").iterdir()) == sorted(
        ["average.db", "average.png", "average.yaml", *mirror]
    )
    assert json.loads(first.stdout)["evaluations"] == 3
    second = _command("tuning.average", *tiny, "--iterations", "2", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    summary = json.loads(second.stdout)
    assert (summary["study"], summary["evaluations"]) == ("average", 4)  # resumed: one more
    assert len(rows(tmp_path / "studies" / "average.db", "average")) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["studies"]


def test_the_settings_check_their_models_without_torch():
    from tuning.campaign.settings import MODELS as SETTINGS_MODELS
    from tuning.core.model import MODELS

    assert SETTINGS_MODELS == MODELS
