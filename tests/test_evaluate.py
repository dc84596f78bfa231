import contextlib
import csv
import io
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from mjswarm.atomica.params import (
    DEFAULT_BACKEND,
    DEFAULT_PARAMS,
    N_BASE_TASKS,
    ParamSet,
    PlannerParams,
    load_param_file,
    write_param_file,
)
from tuning import evaluate as evaluate_command
from tuning.campaign.executor import InProcessExecutor
from tuning.paper import evaluate

REPO = Path(__file__).resolve().parent.parent
SIZES = (2, 3)


def per_task_set() -> ParamSet:
    """A per-task set with a different θ for every base task."""
    return ParamSet(
        per_task={
            t: PlannerParams(m=3 + t % 2, T=1.0 + 0.1 * t, delta_opt=0.05 + 0.01 * t)
            for t in range(N_BASE_TASKS)
        }
    )


def seed_with_mixed_tasks(size: int) -> int:
    """Smallest evaluation seed whose first scenario of ``size`` has drones of different tasks."""
    for seed in range(200):
        scenario = evaluate.make_scenario(size, evaluate.scenario_seed(seed, size, 0))
        if len(set(scenario.tasks().tolist())) > 1:
            return seed
    pytest.fail(f"no seed below 200 gives a {size}-drone scenario with mixed base tasks")


def run_main(argv):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = evaluate_command.main(argv)
    return code, out.getvalue()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Two sizes, one scenario, one trial, two sets (shared baseline and per-task)."""
    tmp = tmp_path_factory.mktemp("evaluate")
    per_task_file = tmp / "per_task.yaml"
    write_param_file(per_task_file, per_task_set())
    seed = seed_with_mixed_tasks(max(SIZES))
    out = tmp / "out"
    argv = [
        "--params",
        f"base={evaluate.DEFAULT_SETS['hand_tuned']}",
        f"pertask={per_task_file}",
        "--sizes",
        *map(str, SIZES),
        "--scenarios",
        "1",
        "--trials",
        "1",
        "--seed",
        str(seed),
        "--deterministic",
        "3",
        "--out",
        str(out),
        "--json",
        "--quiet",
    ]
    code, stdout = run_main(argv)
    assert code == 0
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    missions = [json.loads(line) for line in (out / "missions.jsonl").read_text().splitlines()]
    return {
        "out": out,
        "summary": json.loads(stdout),
        "stdout": stdout,
        "rows": rows,
        "missions": missions,
    }


def test_hand_tuned_file_equals_default_params():
    assert load_param_file(evaluate.DEFAULT_SETS["hand_tuned"]) == ParamSet(shared=DEFAULT_PARAMS)


def test_paper_sets_load_as_average_and_per_task():
    average = load_param_file(evaluate.DEFAULT_SETS["paper_average"])
    single = load_param_file(evaluate.DEFAULT_SETS["paper_single"])
    assert average.shared is not None
    assert single.per_task is not None and sorted(single.per_task) == list(range(N_BASE_TASKS))


def test_tiny_evaluation_writes_all_files(tiny):
    out = tiny["out"]
    for name in ("results.csv", "missions.jsonl", "table.md", "mission_time.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "mission_time.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert tiny["stdout"].count("\n") == 1, "--json prints exactly one line"
    n_missions = len(SIZES) * 2
    assert len(tiny["rows"]) == len(tiny["missions"]) == tiny["summary"]["missions"] == n_missions
    assert set(tiny["rows"][0]) == set(evaluate.CSV_FIELDS)
    assert {(r["set"], int(r["size"])) for r in tiny["rows"]} == {
        (s, n) for s in ("base", "pertask") for n in SIZES
    }


def parse_table(text):
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    table = {}
    for line in lines[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        size = int(cells[0])
        for col, value in zip(header[1:], cells[1:], strict=True):
            name, what = col.split(" ", 1)
            table[(name, size, what)] = value
    return table


def test_table_means_equal_csv_means(tiny):
    table = parse_table((tiny["out"] / "table.md").read_text())
    groups = defaultdict(list)
    for row in tiny["rows"]:
        groups[(row["set"], int(row["size"]))].append(row)
    assert groups
    for (name, size), rows in groups.items():
        times = [float(r["mission_time"]) for r in rows if r["success"] == "true"]
        assert table[(name, size, "success")] == f"{len(times)}/{len(rows)}"
        cell = table[(name, size, "T_m [s]")]
        if not times:
            assert cell == "—"
        else:
            assert float(cell.split("±")[0]) == pytest.approx(np.mean(times), abs=0.005)
        summary = next(
            c for c in tiny["summary"]["cells"] if c["set"] == name and c["size"] == size
        )
        assert summary["successes"] == len(times) and summary["flown"] == len(rows)


def test_per_task_set_gives_each_drone_its_base_task_theta(tiny):
    expected = per_task_set()
    distinct = set()
    flown = [m for m in tiny["missions"] if m["set"] == "pertask"]
    assert flown
    for mission in flown:
        assert mission["result"] is not None, mission["reason"]
        for drone in mission["result"]["drones"]:
            assert drone["params"] == expected.for_task(drone["task"]).as_dict()
            distinct.add(drone["task"])
    assert len(distinct) > 1, "the chosen seed should give drones of different base tasks"
    for mission in (m for m in tiny["missions"] if m["set"] == "base"):
        assert all(d["params"] == DEFAULT_PARAMS.as_dict() for d in mission["result"]["drones"])


def test_every_set_flies_the_same_missions(tiny):
    by_key = defaultdict(list)
    for mission in tiny["missions"]:
        by_key[(mission["size"], mission["scenario"], mission["trial"])].append(mission)
    for key, missions in by_key.items():
        assert {m["set"] for m in missions} == {"base", "pertask"}, key
        assert len({m["seed"] for m in missions}) == 1, key
        assert len({m["result"]["scenario"] for m in missions}) == 1, key
        tasks = {tuple(d["task"] for d in m["result"]["drones"]) for m in missions}
        assert len(tasks) == 1, key


def test_plan_gives_identical_scenarios_to_every_set():
    sets = {
        "a": ParamSet(shared=DEFAULT_PARAMS),
        "b": ParamSet(shared=PlannerParams(m=3, T=1.0, delta_opt=0.05)),
        "c": per_task_set(),
    }
    jobs = evaluate.plan_jobs(sets, sizes=(2, 4), scenarios=2, trials=2, seed=7)
    assert len(jobs) == 2 * 2 * 2 * len(sets)
    groups = defaultdict(list)
    for job in jobs:
        groups[(job.size, job.scenario_index, job.trial)].append(job)
    starts = {}
    for key, group in groups.items():
        assert [j.set_name for j in group] == list(sets)
        scenarios = [j.scenario() for j in group]
        for other in scenarios[1:]:
            np.testing.assert_array_equal(other.starts, scenarios[0].starts)
            np.testing.assert_array_equal(other.goals, scenarios[0].goals)
            np.testing.assert_array_equal(
                other.initial_positions(), scenarios[0].initial_positions()
            )
        starts[key] = scenarios[0]
    # scenarios of a size differ, trials of a scenario differ only by the start jitter
    a, b = starts[(4, 0, 0)], starts[(4, 1, 0)]
    assert not np.array_equal(a.starts, b.starts)
    c = starts[(4, 0, 1)]
    np.testing.assert_array_equal(a.starts, c.starts)
    jitter = np.abs(a.initial_positions() - c.initial_positions())
    assert 0 < jitter.max() <= 2 * evaluate.START_JITTER
    # the plan depends on the seeds only: planning again gives the same scenarios
    again = evaluate.plan_jobs(sets, sizes=(2, 4), scenarios=2, trials=2, seed=7)
    assert [(j.scenario_seed, j.seed) for j in again] == [(j.scenario_seed, j.seed) for j in jobs]
    other = evaluate.plan_jobs(sets, sizes=(4,), scenarios=1, trials=1, seed=8)
    assert not np.array_equal(other[0].scenario().starts, a.starts)


def test_seeds_are_distinct_across_sizes_scenarios_and_trials():
    jobs = evaluate.plan_jobs(
        {"a": ParamSet(shared=DEFAULT_PARAMS)}, sizes=(1, 2, 12), scenarios=12, trials=11, seed=3
    )
    assert len({j.scenario_seed for j in jobs}) == 3 * 12
    assert len({j.seed for j in jobs}) == len(jobs)


def fake_fly(job, *_):
    if job.trial == 1:
        raise RuntimeError("solver exploded")
    t_m = 10.0 + 0.37 * job.size + 0.11 * job.trial + 0.05 * job.scenario_index
    return {
        "scenario": "fake",
        "success": True,
        "reason": None,
        "mission_time": t_m,
        "min_separation": 1.0,
        "cpu_time": 0.1,
        "replans": 3,
        "rejected_plans": 0,
        "drones": [],
    }


def test_crashed_mission_is_a_failed_row_and_the_evaluation_goes_on(tmp_path, monkeypatch):
    monkeypatch.setattr(evaluate, "fly_job", fake_fly)
    jobs = evaluate.plan_jobs(
        {"a": ParamSet(shared=DEFAULT_PARAMS)}, sizes=(2, 4), scenarios=2, trials=3, seed=0
    )
    rows = evaluate.run_jobs(jobs, InProcessExecutor())
    assert [r.job for r in rows] == jobs
    crashed = [r for r in rows if r.job.trial == 1]
    assert crashed and all(r.status == "crashed" and not r.success for r in crashed)
    assert all("solver exploded" in r.reason for r in crashed)
    assert all(r.success for r in rows if r.job.trial != 1)
    paths = evaluate.write_outputs(tmp_path, rows)
    table = parse_table(Path(paths["table"]).read_text())
    for cell in evaluate.summarise(rows):
        assert cell.flown == 6 and cell.successes == 4
        assert table[("a", cell.size, "success")] == "4/6"
        times = [r.mission_time for r in rows if r.success and r.job.size == cell.size]
        lo, hi = stats.t.interval(0.95, len(times) - 1, np.mean(times), stats.sem(times))
        assert cell.mean == pytest.approx(np.mean(times))
        assert cell.ci95 == pytest.approx((hi - lo) / 2)
    with open(paths["csv"]) as f:
        failed = [r for r in csv.DictReader(f) if r["success"] == "false"]
    assert len(failed) == len(crashed) and all(r["mission_time"] == "" for r in failed)


def test_t_interval_without_spread_or_with_one_value():
    assert evaluate.t_interval([3.0]) == (3.0, None)
    mean, half = evaluate.t_interval([2.0, 2.0, 2.0])
    assert mean == 2.0 and half == 0.0
    with pytest.raises(ValueError, match="values"):
        evaluate.t_interval([])


def bad_inputs(tmp_path):
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("params: {m: 99, T: 1.0, delta_opt: 0.1}\n")
    only_task5 = tmp_path / "only5.yaml"
    write_param_file(only_task5, ParamSet(per_task={5: DEFAULT_PARAMS}))
    good = str(evaluate.DEFAULT_SETS["hand_tuned"])
    return {
        "unknown flag": ["--bogus"],
        "NAME=FILE malformed": ["--params", "noequals"],
        "empty name": ["--params", f"={good}"],
        "missing file": ["--params", f"a={tmp_path / 'missing.yaml'}"],
        "invalid file": ["--params", f"a={bad_yaml}"],
        "repeated name": ["--params", f"a={good}", f"a={good}"],
        "size < 1": ["--params", f"a={good}", "--sizes", "0"],
        "size not an int": ["--params", f"a={good}", "--sizes", "two"],
        "trials < 1": ["--params", f"a={good}", "--trials", "0"],
        "workers < 1": ["--params", f"a={good}", "--workers", "0"],
        "per-task set without a needed task": ["--params", f"a={only_task5}", "--sizes", "1"],
    }


@pytest.mark.parametrize(
    "case",
    [
        "unknown flag",
        "NAME=FILE malformed",
        "empty name",
        "missing file",
        "invalid file",
        "repeated name",
        "size < 1",
        "size not an int",
        "trials < 1",
        "workers < 1",
        "per-task set without a needed task",
    ],
)
def test_bad_input_is_one_line_and_exit_2(case, tmp_path, capsys):
    argv = bad_inputs(tmp_path)[case] + ["--out", str(tmp_path / "out")]
    try:
        code = evaluate_command.main(argv)
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err
    assert not (tmp_path / "out" / "results.csv").exists()


def test_cli_module_bad_size_exits_2_with_one_line():
    proc = subprocess.run(
        [sys.executable, "-m", "tuning.evaluate", "--sizes", "0"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--sizes" in proc.stderr
    assert proc.stdout == ""


def test_planner_choice_reaches_every_mission():
    sets = {"a": ParamSet(shared=DEFAULT_PARAMS)}
    jobs = evaluate.plan_jobs(sets, sizes=(2, 3), scenarios=1, trials=1, seed=0, planner="ipopt")
    assert {job.scenario().sim.planner for job in jobs} == {"ipopt"}
    default = evaluate.plan_jobs(sets, sizes=(2,), scenarios=1, trials=1, seed=0)
    assert default[0].scenario().sim.planner == DEFAULT_BACKEND


def test_compute_options_reach_every_mission(tmp_path):
    sets = {"a": ParamSet(shared=DEFAULT_PARAMS)}
    jobs = evaluate.plan_jobs(
        sets, sizes=(2, 3), scenarios=1, trials=1, seed=0, compute="measured",
        compute_profile="default",
    )  # fmt: skip
    assert {(j.scenario().sim.compute, j.scenario().sim.compute_profile) for j in jobs} == {
        ("measured", "default")
    }
    assert evaluate.plan_jobs(sets, sizes=(2,), scenarios=1, trials=1, seed=0)[
        0
    ].scenario().sim.compute == "modelled"
