"""tuning.reproduce: the whole pipeline at the smoke scale on real missions, killed twice with
SIGKILL and resumed; the report's tables recomputed here from results.csv and the databases; bad
input. (Model-proposed rounds, their kill and resume: test_tuning_campaign, test_tuning_e2e.)"""

from __future__ import annotations

import csv
import json
import math
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import killing
import pytest
from scipy import stats

from mjswarm.atomica.params import load_param_file
from tuning.campaign.store import Study
from tuning.paper import campaigns, compare, plans
from tuning.paper import report as rp
from tuning.paper import reproduce as rr
from tuning.paper.evalstore import EvaluationStore, StoredMission, check_evaluation_storage

REPO = Path(__file__).resolve().parent.parent
SCALE = plans.SCALES["smoke"]  # the initial design only: the pipeline, not the tuner (tested apart)


def command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "tuning.reproduce", "--out", str(out), "--scale", SCALE.name,
            "--workers", "2", "--quiet", *extra]  # fmt: skip


def count(path: Path, sql: str) -> int:
    if not path.exists():
        return 0
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=5)
        try:
            return int(db.execute(sql).fetchone()[0])
        finally:
            db.close()
    except sqlite3.OperationalError:  # tables not created yet
        return 0


def finished_rows(out: Path) -> dict[tuple[str, int], tuple]:
    """(study, index) → (finished time, result) of every finished campaign evaluation."""
    rows = {}
    for plan in plans.CAMPAIGNS:
        path = plans.study_path(out, plan.name)
        if not path.exists():
            continue
        db = sqlite3.connect(path)
        try:
            for idx, fin, res in db.execute(
                "SELECT idx, finished, result FROM evaluations WHERE status != 'running' "
                "AND study = ?",
                (plan.name,),
            ):
                rows[(plan.name, idx)] = (fin, res)
        finally:
            db.close()
    return rows


def mission_rows(out: Path) -> dict[tuple, tuple]:
    path = plans.evaluation_path(out)
    if not path.exists():
        return {}
    db = sqlite3.connect(path)
    try:
        return {
            tuple(r[:4]): tuple(r[4:])
            for r in db.execute(
                "SELECT set_name, size, scenario, trial, finished, result FROM missions"
            )
        }
    finally:
        db.close()


def kill_when(out: Path, ready) -> None:
    """Start the pipeline, SIGKILL its process group as soon as ``ready()`` holds."""
    killing.kill_when(command(out), ready, REPO)


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    """A smoke reproduction killed in the evaluation and in the single-task campaign, resumed."""
    out = tmp_path_factory.mktemp("repro") / "results"
    evaluation, single = plans.evaluation_path(out), plans.study_path(out, "single")
    kill_when(out, lambda: count(evaluation, "SELECT COUNT(*) FROM missions") >= 3)
    first = {"campaign": finished_rows(out), "missions": mission_rows(out)}
    kill_when(out, lambda: count(single, "SELECT COUNT(*) FROM evaluations "
                                         "WHERE status != 'running'") >= 3)  # fmt: skip
    second = {"campaign": finished_rows(out), "missions": mission_rows(out)}
    done = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stderr
    return {"out": out, "kills": [first, second]}


def test_killed_twice_loses_and_repeats_nothing(pipeline):
    out = pipeline["out"]
    final_campaign, final_missions = finished_rows(out), mission_rows(out)
    first, second = pipeline["kills"]
    per_set = len(SCALE.sizes) * SCALE.scenarios * SCALE.trials
    # The first kill hit the evaluation after the average campaign, the second the single-task one.
    assert 0 < len(first["missions"]) < per_set * (len(plans.FIXED_SETS) + 1)
    assert 0 < sum(k[0] == "single" for k in second["campaign"]) < rr.Reproduction(
        out, SCALE).campaign_total(plans.CAMPAIGNS[1])  # fmt: skip
    for kill in (first, second):  # what was stored before a kill is kept as it was, not re-flown
        for key, row in kill["campaign"].items():
            assert final_campaign[key] == row
        for key, row in kill["missions"].items():
            assert final_missions[key] == row
    repro = rr.Reproduction(out, SCALE)
    for plan in plans.CAMPAIGNS:
        indices = sorted(i for name, i in final_campaign if name == plan.name)
        assert indices == list(range(repro.campaign_total(plan)))
        assert count(plans.study_path(out, plan.name),
                     "SELECT COUNT(*) FROM evaluations WHERE status = 'running'") == 0  # fmt: skip
    expected = {
        (j.set_name, j.size, j.scenario_index, j.trial)
        for j in repro.evaluation_jobs(repro.ready_sets())
    }
    assert set(final_missions) == expected
    assert len(expected) == per_set * (len(plans.FIXED_SETS) + len(plans.CAMPAIGNS))


def test_missions_were_flown_in_mujoco_and_are_reported(pipeline):
    rows = list(csv.DictReader((pipeline["out"] / "results.csv").open()))
    assert len(rows) == len(mission_rows(pipeline["out"]))
    ok = [r for r in rows if r["success"] == "true"]
    assert ok, "some evaluation mission succeeds"
    for r in ok:  # d_min is 0.4 m; the soak's target for the worst separation is 0.35 m
        assert float(r["mission_time"]) > 0.0
        assert float(r["min_separation"]) >= 0.35
    for png in ("mission_time.png", "convergence.png", "paired.png", "convergence_single.png"):
        assert (pipeline["out"] / png).stat().st_size > 1000


def _table(text: str, heading: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the first Markdown table after ``heading``."""
    part = text.split(heading, 1)[1]
    lines = [ln for ln in part.splitlines() if ln.startswith("|")]
    first = part.splitlines().index(lines[0])
    block = []
    for ln in part.splitlines()[first:]:
        if not ln.startswith("|"):
            break
        block.append([c.strip() for c in ln.strip("|").split("|")])
    return block[0], block[2:]


def _expected_cell(times: list[float], flown: int) -> str:
    if not times:
        return f"— (0/{flown})"
    mean = sum(times) / len(times)
    if len(times) < 2:
        return f"{mean:.2f} ({len(times)}/{flown})"
    sd = math.sqrt(sum((t - mean) ** 2 for t in times) / (len(times) - 1))
    half = stats.t.ppf(0.975, len(times) - 1) * sd / math.sqrt(len(times))
    return f"{mean:.2f} ± {half:.2f} ({len(times)}/{flown})"


def test_table2_equals_values_recomputed_from_the_csv(pipeline):
    text = plans.report_path(pipeline["out"]).read_text()
    header, rows = _table(text, "## Mission time by swarm size")
    labels = {v: k for k, v in rp.set_labels(campaigns.load_campaigns(rr.Reproduction(
        pipeline["out"], SCALE))).items()}  # fmt: skip
    csv_rows = list(csv.DictReader((pipeline["out"] / "results.csv").open()))
    paper = compare.paper_table2()
    checked = 0
    for row in rows:
        size = int(row[0])
        for label, cell in zip(header[1:], row[1:], strict=True):
            if label.startswith("paper: "):
                assert float(cell) == paper[label.removeprefix("paper: ")][size]
                continue
            mine = [r for r in csv_rows if r["set"] == labels[label] and int(r["size"]) == size]
            times = [float(r["mission_time"]) for r in mine if r["success"] == "true"]
            assert cell == _expected_cell(times, len(mine))
            checked += 1
    assert checked == len(SCALE.sizes) * (len(plans.FIXED_SETS) + len(plans.CAMPAIGNS))


def test_paired_differences_equal_values_recomputed_from_the_csv(pipeline):
    text = plans.report_path(pipeline["out"]).read_text()
    _, rows = _table(text, "## Single-task − average, paired")
    by = {(r["set"], r["size"], r["scenario"], r["trial"]): r
          for r in csv.DictReader((pipeline["out"] / "results.csv").open())}  # fmt: skip
    for row in rows:
        size = row[0]
        diffs, flown = [], 0
        for (name, n, k, j), r in by.items():
            if name != "single" or n != size:
                continue
            other = by[("average", n, k, j)]
            flown += 1
            if r["success"] == other["success"] == "true":
                diffs.append(float(r["mission_time"]) - float(other["mission_time"]))
        assert row[1] == f"{len(diffs)}/{flown}"
        if len(diffs) >= 2:
            mean = sum(diffs) / len(diffs)
            sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1))
            half = stats.t.ppf(0.975, len(diffs) - 1) * sd / math.sqrt(len(diffs))
            assert row[2] == f"{mean:+.2f} ± {half:.2f}"


def test_table1_and_cost_table_equal_the_databases(pipeline):
    out = pipeline["out"]
    text = plans.report_path(out).read_text()
    _, rows = _table(text, "## Parameters found")
    db = sqlite3.connect(plans.evaluation_path(out))
    sets = {n: json.loads(p) for n, p in db.execute("SELECT name, params FROM sets")}
    db.close()
    shown = {}
    current = None
    for r in rows:
        current = r[0] or current
        shown[(current, r[1])] = r[2:5]
    for plan in plans.CAMPAIGNS:
        stored = sets[plan.name]
        per_task = stored.get("per_task") or {"all": stored["params"]}
        for task, theta in per_task.items():
            cell = shown[(plan.label, str(task))]
            assert cell == [str(theta["m"]), f"{theta['T']:.3f}", f"{theta['delta_opt']:.3f}"]
        # The parameter file the report points to is the stored set.
        written = load_param_file(out / f"{plan.name}_params.yaml").to_yaml_dict()
        assert json.loads(json.dumps(written)) == stored
    _, cost = _table(text, "## Convergence and cost")
    for plan, row in zip(plans.CAMPAIGNS, cost, strict=True):
        path = plans.study_path(out, plan.name)
        mine = f"study = '{plan.name}'"  # the campaign's own, not its confirmation flights
        n = count(path, f"SELECT COUNT(*) FROM evaluations WHERE status != 'running' AND {mine}")
        cpu = count(path, f"SELECT ROUND(SUM(cpu_s)) FROM evaluations WHERE {mine}")
        distinct = count(path, "SELECT COUNT(*) FROM (SELECT DISTINCT task, m, T, delta_opt "
                               f"FROM evaluations WHERE {mine})")  # fmt: skip
        assert row[0] == plan.label
        assert row[1] == f"{n}/{rr.Reproduction(out, SCALE).campaign_total(plan)}"
        assert int(row[3]) == n - distinct
        assert abs(float(row[4]) - cpu) <= 1


def test_rerun_of_a_finished_pipeline_flies_nothing_and_rewrites_the_report(pipeline):
    out = pipeline["out"]
    report = plans.report_path(out)
    report.unlink()
    before = finished_rows(out), mission_rows(out)
    done = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert (finished_rows(out), mission_rows(out)) == before
    assert "**Status: complete.**" in report.read_text()


def test_verify_reflies_stored_missions_identically_on_the_cpu_that_stored_them(pipeline):
    out = pipeline["out"]
    before = finished_rows(out), mission_rows(out)
    done = subprocess.run(command(out, "--verify", "5"), cwd=REPO, capture_output=True,
                          text=True, timeout=900)  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])["verify"]
    assert summary["missions"] == 5
    assert "evaluation" in summary["by_source"] and len(summary["by_source"]) >= 2
    # Flown here a moment ago by the same code: the modelled mode is bit-identical on one CPU.
    assert summary["identical"] == 5 and summary["success_flips"] == 0
    assert summary["drift_s"]["nonzero"] == 0
    assert summary["stored_on"] == [summary["reflown_on"]]
    assert summary["fields_differing"] == {} and summary["library_changes"] == []
    assert summary["host_differences"] == {"cpu": {"same": 5}, "libraries": {"same": 5},
                                           "code": {"same": 5}}  # fmt: skip
    assert summary["stored_code"] == [summary["reflown_code"]]
    assert (finished_rows(out), mission_rows(out)) == before  # nothing stored changed


def test_every_stored_mission_names_the_cpu_that_flew_it(pipeline):
    from mjswarm.host import cpu_description

    hosts = {json.loads(r[1])["host"] for r in mission_rows(pipeline["out"]).values() if r[1]}
    hosts |= {json.loads(r[1])["host"] for r in finished_rows(pipeline["out"]).values() if r[1]}
    assert hosts == {cpu_description()}
    runs = EvaluationStore(plans.evaluation_path(pipeline["out"]), plans.evaluation_meta(
        SCALE, "modelled", None)).runs()  # fmt: skip
    assert all(cpu_description() in r["host"] for r in runs)


# -- bad input: one line, exit 2, nothing flown ---------------------------------------------
def _bad(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tuning.reproduce", "--quiet", *argv], cwd=REPO,
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def _one_line_exit_2(res: subprocess.CompletedProcess, needle: str) -> None:
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], res.stderr


def test_verify_without_missions_or_with_a_bad_count_is_refused(tmp_path):
    _one_line_exit_2(_bad(["--out", str(tmp_path), "--verify", "0"]), "--verify")
    _one_line_exit_2(_bad(["--out", str(tmp_path), "--verify", "3"]), "no stored missions")
    _one_line_exit_2(_bad(["--out", str(tmp_path / "none"), "--verify", "3"]), "no such folder")


def test_unknown_scale_is_refused(tmp_path):
    _one_line_exit_2(_bad(["--out", str(tmp_path / "r"), "--scale", "huge"]), "--scale")
    assert not (tmp_path / "r").exists()


def test_output_folder_that_cannot_be_written_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    _one_line_exit_2(_bad(["--out", str(blocker / "r"), "--scale", SCALE.name]), "--out")


def test_study_from_other_settings_is_refused_before_anything_flies(tmp_path):
    out = tmp_path / "r"
    other = plans.settings_of(plans.CAMPAIGNS[1], plans.SCALES["reduced"], "modelled", None)
    Study(plans.study_path(out, "single"), "single", "single", other.identity()).close()
    res = _bad(["--out", str(out), "--scale", SCALE.name])
    _one_line_exit_2(res, "different settings")
    assert "init_per_task" in res.stderr
    assert count(plans.study_path(out, "average"), "SELECT COUNT(*) FROM evaluations") == 0
    assert not plans.evaluation_path(out).exists()


def test_evaluation_from_other_settings_is_refused(tmp_path):
    out = tmp_path / "r"
    meta = plans.evaluation_meta(plans.SCALES["reduced"], "modelled", None)
    EvaluationStore(plans.evaluation_path(out), meta).close()
    _one_line_exit_2(_bad(["--out", str(out), "--scale", SCALE.name]), "other settings")
    for plan in plans.CAMPAIGNS:
        assert count(plans.study_path(out, plan.name), "SELECT COUNT(*) FROM evaluations") == 0


def test_a_study_file_of_another_kind_is_refused(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "random.db").write_text("hello")
    _one_line_exit_2(_bad(["--out", str(out), "--scale", SCALE.name]), "not an SQLite database")


def test_bad_workers_and_address_are_refused(tmp_path):
    _one_line_exit_2(_bad(["--out", str(tmp_path / "r"), "--workers", "0"]), "--workers")
    _one_line_exit_2(_bad(["--out", str(tmp_path / "r"), "--address", "x:1"]), "--address")


# -- the evaluation store and the statistics, without flying -------------------------------
def _mission(name, size, k, j, t):
    return StoredMission(name, size, k, j, 1, 2, "ok" if t else "failed", None if t else "deadlock",
                         t, None, 1.0, 1.0, time.time())  # fmt: skip


def test_paired_differences_skip_failures_and_unmatched_missions():
    rows = [
        _mission("single", 2, 0, 0, 10.0), _mission("average", 2, 0, 0, 11.0),
        _mission("single", 2, 0, 1, 12.0), _mission("average", 2, 0, 1, 12.5),
        _mission("single", 2, 1, 0, None), _mission("average", 2, 1, 0, 9.0),
        _mission("single", 4, 0, 0, 10.0),  # no partner
    ]  # fmt: skip
    pairs = compare.paired(rows, "single", "average")
    assert set(pairs) == {2}
    s = pairs[2]
    assert (s.n, s.flown) == (2, 3)
    assert s.mean == pytest.approx(-0.75)
    assert s.ci95 == pytest.approx(stats.t.ppf(0.975, 1) * math.sqrt(0.125) / math.sqrt(2))


def test_table2_counts_failures_against_success_only():
    cells = compare.table2([_mission("a", 2, 0, 0, 10.0), _mission("a", 2, 0, 1, None)])
    cell = cells[("a", 2)]
    assert (cell.n, cell.flown, cell.mean, cell.ci95) == (1, 2, 10.0, None)
    assert cell.text() == "10.00 (1/2)"


def test_evaluation_store_keeps_sets_and_refuses_a_changed_one(tmp_path):
    path = tmp_path / "e.db"
    store = EvaluationStore(path, {"a": 1})
    per_task = {"per_task": {0: {"m": 3, "T": 1.0, "delta_opt": 0.1}}}
    store.add_set("s", per_task)
    store.add_set("s", per_task)  # the same again: fine
    assert store.sets()["s"] == per_task  # integer task keys survive the JSON round trip
    with pytest.raises(Exception, match="was flown with"):
        store.add_set("s", {"params": {"m": 3, "T": 1.0, "delta_opt": 0.2}})
    store.add_mission(_mission("s", 2, 0, 0, 10.0))
    with pytest.raises(sqlite3.IntegrityError):
        store.add_mission(_mission("s", 2, 0, 0, 10.0))
    store.close()
    with pytest.raises(Exception, match="other settings"):
        EvaluationStore(path, {"a": 2})
    other = tmp_path / "o.db"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.close()
    with pytest.raises(Exception, match="not an evaluation database"):
        check_evaluation_storage(other)


def test_scales_paper_and_reduced_sizes():
    repro_sizes = {}
    for name in ("paper", "reduced"):
        s = plans.SCALES[name]
        average = s.init_per_task * 6 + s.iterations
        single = s.init_per_task * 6 + s.iterations * 6
        repro_sizes[name] = (average, single, len(s.sizes) * s.scenarios * s.trials)
    assert repro_sizes["paper"] == (458, 2208, 90)
    ratio = repro_sizes["reduced"][1] / repro_sizes["paper"][1]
    assert 0.05 < ratio < 0.2


def test_a_second_pipeline_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    lock = rr.hold_lock(out)
    try:
        res = _bad(["--out", str(out), "--scale", SCALE.name])
        _one_line_exit_2(res, "another tuning.reproduce")
    finally:
        lock.close()
    rr.hold_lock(out).close()  # released: free again


def test_every_recommendation_is_its_confirmation_s_best_flown_candidate(pipeline):
    """The evaluated sets are the confirmed ones; the report's table is the stored flights."""
    out = pipeline["out"]
    repro = rr.Reproduction(out, SCALE)
    sets = repro.evaluation.sets()
    _, table = _table(plans.report_path(out).read_text(), "## Recommendations flown")
    shown = {(r[0], r[1], r[3]): (r[4], r[5]) for r in table}
    labels = {p.name: p.label for p in plans.CAMPAIGNS}
    for plan in plans.CAMPAIGNS:
        total = repro.campaign_total(plan)
        assert repro.confirmed(plan, total)
        db = sqlite3.connect(plans.study_path(out, plan.name))
        try:
            flights = db.execute(
                "SELECT m, T, delta_opt, status, result FROM evaluations "
                "WHERE study = ? ORDER BY idx",
                (f"{plan.name}/confirm@{total}",),
            ).fetchall()
        finally:
            db.close()
        assert flights and all(f[3] in ("ok", "failed") for f in flights)
        by_theta: dict[tuple, list] = {}
        for m, t, d, status, result in flights:
            by_theta.setdefault((m, t, d), []).append(
                json.loads(result)["mission_time"] if status == "ok" else None
            )
        param_set = load_param_file(out / f"{plan.name}_params.yaml")
        chosen = {(p.m, p.T, p.delta_opt) for p in ([param_set.shared] if param_set.shared
                                                    else param_set.per_task.values())}  # fmt: skip
        assert chosen <= set(by_theta)  # the recommendation is a flown candidate
        if param_set.shared is not None:  # one group: the best flown mean (all succeeded here)
            means = {k: sum(v) / len(v) for k, v in by_theta.items() if None not in v}
            assert min(means, key=means.get) in chosen
        assert set(sets) >= {plan.name}
        for (m, t, d), times in by_theta.items():
            if param_set.shared is None or None in times:
                continue
            cell = shown[(labels[plan.name], "all", f"m {m}, T {t:.3f}, δ {d:.3f}")]
            assert cell[0] == f"{sum(times) / len(times):.3f}"
            assert (cell[1] == "**yes**") == ((m, t, d) in chosen)
