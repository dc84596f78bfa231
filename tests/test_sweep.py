"""tuning.reproduce --sweep at the smoke scale (the initial design only), two speeds, on real
missions: interrupted with Ctrl-C and resumed; a rerun flies nothing and rewrites the same report;
the report's tables recomputed here from the databases; bad input refused with one line before
anything flies."""

from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scipy import stats
from test_reproduce import _table, count, finished_rows, mission_rows

from mjswarm.atomica.compute import load_profile
from tuning.cli import reproduce as reproduce_command
from tuning.paper import plans, sweep_report
from tuning.paper import reproduce as rr
from tuning.paper import sweep as sw

REPO = Path(__file__).resolve().parent.parent
SPEEDS = (0.5, 3.0)
SMOKE = plans.SCALES["smoke"]
LARGE = (4,)  # the larger half of the smoke evaluation's sizes (2, 4)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]


def command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "tuning.reproduce", "--sweep", "--out", str(out), "--scale",
            "smoke", "--speeds", ",".join(map(sw.label, SPEEDS)), "--workers", "2", "--quiet",
            "--confirm", "0", *extra]  # fmt: skip (confirmation: tested in test_reproduce)


def snapshot(out: Path) -> dict[float, tuple]:
    """Per speed: finished campaign rows, evaluation missions and the number of runs stored."""
    return {
        s: (finished_rows(sw.speed_dir(out, s)), mission_rows(sw.speed_dir(out, s)),
            count(plans.evaluation_path(sw.speed_dir(out, s)), "SELECT COUNT(*) FROM runs"))
        for s in SPEEDS
    }  # fmt: skip


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A smoke sweep interrupted by Ctrl-C in the first speed's first campaign, then resumed."""
    out = tmp_path_factory.mktemp("sweep") / "sweep"
    first = plans.study_path(sw.speed_dir(out, SPEEDS[0]), "average")
    proc = subprocess.Popen(command(out), cwd=REPO, start_new_session=True, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                            )  # fmt: skip (Ctrl-C reaches it even if pytest runs with it ignored)
    t0 = time.monotonic()
    try:
        while count(first, "SELECT COUNT(*) FROM evaluations WHERE status != 'running'") < 2:
            assert proc.poll() is None, f"finished before the interrupt: {proc.stderr.read()!r}"
            assert time.monotonic() - t0 < 600
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    interrupted = {"status": proc.returncode, "stderr": err, "rows": finished_rows(first.parent)}
    t1 = time.monotonic()
    done = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=2400)
    assert done.returncode == 0, done.stderr
    return {"out": out, "interrupted": interrupted, "resume_s": time.monotonic() - t1}


def test_ctrl_c_stops_with_one_line_and_status_130(sweep):
    status, err = sweep["interrupted"]["status"], sweep["interrupted"]["stderr"]
    assert status == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted (SIGINT); run the same command again" in lines[0], err


def test_every_speed_is_a_complete_reproduction_with_its_own_profile(sweep):
    out = sweep["out"]
    kept = sweep["interrupted"]["rows"]
    assert kept and all(finished_rows(sw.speed_dir(out, SPEEDS[0]))[k] == v
                        for k, v in kept.items())  # fmt: skip
    for speed in SPEEDS:
        profile = load_profile(sw.profile_path(out, speed))
        assert (profile.name, profile.speedup) == (f"speed-{sw.label(speed)}", speed)
        repro = sw.open_speed(out, speed, "smoke", 0)
        assert sw.is_complete(repro)
        assert repro.evaluation.missions()
        for m in repro.evaluation.missions():  # flown on this speed's profile
            assert m.result is None or m.result["compute_profile"] == profile.name
        repro.evaluation.close()
        assert "**Status: complete.**" in plans.report_path(sw.speed_dir(out, speed)).read_text()
    assert "**Status: complete.**" in plans.report_path(out).read_text()
    assert (out / "sweep.png").stat().st_size > 10_000


def test_the_speed_divides_what_each_ccp_iteration_is_charged(sweep):
    slow, fast = (_results(sweep["out"], s) for s in SPEEDS)
    same = [k for k in slow if slow[k]["accepted_iterations"] == fast[k]["accepted_iterations"]]
    assert same  # small swarms: the CCP converges within the budget at both speeds
    for key in same:
        ratio = slow[key]["compute_time"] / fast[key]["compute_time"]
        assert ratio == pytest.approx(SPEEDS[1] / SPEEDS[0], rel=1e-9), key


def _results(out: Path, speed: float) -> dict[tuple, dict]:
    db = sqlite3.connect(plans.evaluation_path(sw.speed_dir(out, speed)))
    try:
        return {tuple(r[:4]): json.loads(r[4]) for r in db.execute(
            "SELECT set_name, size, scenario, trial, result FROM missions WHERE status = 'ok'")}
    finally:
        db.close()


def test_rerun_of_a_finished_sweep_flies_nothing_and_rewrites_the_same_report(sweep):
    out = sweep["out"]
    report = plans.report_path(out)
    text = report.read_text()
    report.unlink()
    before = snapshot(out)
    done = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert snapshot(out) == before  # not even a run is recorded: complete speeds are report-only
    assert report.read_text() == text


def _stored(folder: Path) -> tuple[dict, dict]:
    db = sqlite3.connect(plans.evaluation_path(folder))
    try:
        sets = {n: json.loads(p) for n, p in db.execute("SELECT name, params FROM sets")}
        missions = {tuple(r[:4]): r[4:] for r in db.execute(
            "SELECT set_name, size, scenario, trial, status, mission_time FROM missions")}
    finally:
        db.close()
    return sets, missions


def _paired_cells(missions: dict, a: str, b: str, sizes) -> list[str]:
    diffs, flown = [], 0
    for (name, size, k, j), (status, t_m) in missions.items():
        if name != a or size not in sizes or (b, size, k, j) not in missions:
            continue
        flown += 1
        other_status, other_t = missions[(b, size, k, j)]
        if status == other_status == "ok":
            diffs.append(t_m - other_t)
    if not diffs:
        return ["—", f"0/{flown}"]
    mean = sum(diffs) / len(diffs)
    if len(diffs) < 2:
        return [f"{mean:+.2f}", f"{len(diffs)}/{flown}"]
    sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1))
    half = stats.t.ppf(0.975, len(diffs) - 1) * sd / math.sqrt(len(diffs))
    return [f"{mean:+.2f} ± {half:.2f}", f"{len(diffs)}/{flown}"]


def test_comparisons_table_equals_values_recomputed_from_the_databases(sweep):
    out = sweep["out"]
    text = plans.report_path(out).read_text()
    header, rows = _table(text, "## Comparisons against onboard speed")
    assert header[1] == "single − average, 4 drones [s]"
    assert [r[0] for r in rows] == [sw.label(s) for s in SPEEDS]
    pairs = 0
    for speed, row in zip(SPEEDS, rows, strict=True):
        _, missions = _stored(sw.speed_dir(out, speed))
        assert row[1:3] == _paired_cells(missions, "single", "average", LARGE)
        assert row[4] == "one seed: no verdict"  # one campaign seed per speed
        assert row[5:7] == _paired_cells(missions, "average", "independent", SMOKE.sizes)
        pairs += int(row[6].split("/")[1])
        for name, cell in zip(("paper_average", "paper_single", "hand_tuned"), row[9:12],
                              strict=True):  # fmt: skip
            mine = [st for (n, *_), (st, _) in missions.items() if n == name]
            ok = sum(st == "ok" for st in mine)
            assert cell == f"{100 * ok / len(mine):.1f} % ({ok}/{len(mine)})"
    assert pairs == len(SPEEDS) * len(SMOKE.sizes) * SMOKE.scenarios * SMOKE.trials


def test_theta_tables_equal_the_stored_sets(sweep):
    out = sweep["out"]
    text = plans.report_path(out).read_text()
    _, rows = _table(text, "## Tuned θ against onboard speed")
    shown = {(r[0], r[1]): r[2:5] for r in rows}
    _, per_task = _table(text, "Single-task θ per base task")
    per_task_shown = {(r[0], r[1]): r[2:5] for r in per_task}
    for speed in SPEEDS:
        sets, _ = _stored(sw.speed_dir(out, speed))
        s = sw.label(speed)
        for plan in plans.CAMPAIGNS:
            stored = sets[plan.name]
            if plan.name != "single":
                theta = stored["params"]
                assert shown[(s, plan.label)] == [str(theta["m"]), f"{theta['T']:.3f}",
                                                  f"{theta['delta_opt']:.3f}"]  # fmt: skip
                continue
            thetas = list(stored["per_task"].values())
            mean = {k: sum(t[k] for t in thetas) / len(thetas) for k in ("m", "T", "delta_opt")}
            assert shown[(s, plan.label + " (mean over tasks)")] == [
                f"{mean['m']:.1f}", f"{mean['T']:.3f}", f"{mean['delta_opt']:.3f}"]
            for task, theta in stored["per_task"].items():
                assert per_task_shown[(s, str(task))] == [
                    str(theta["m"]), f"{theta['T']:.3f}", f"{theta['delta_opt']:.3f}"]


def test_a_reproduction_beside_the_sweep_embeds_its_figure_and_tables(sweep, tmp_path):
    out = sweep["out"]
    lines = sweep_report.section(out.parent / "results")  # docs/results beside docs/sweep
    text = "\n".join(lines)
    assert lines[0] == "## The compute sweep"
    assert "(complete;" in text  # every speed's evaluation is flown (the sweep ran --confirm 0)
    assert "![compute sweep](sweep/sweep.png)" in text and (out / "sweep.png").is_file()
    own = plans.report_path(out).read_text()
    assert _table(text, "## The compute sweep") == _table(own, "## Comparisons against onboard")
    theta = "tuned θ\n| speed | campaign |" + text.split("| speed | campaign |", 1)[1]
    assert _table(theta, "tuned θ") == _table(own, "## Tuned θ against onboard speed")
    assert sweep_report.section(tmp_path / "results") == []  # no sweep beside: no section


def test_every_scale_has_its_own_evaluation_grid():
    """The sweep's report tells a stored sweep's scale by its evaluation grid alone."""
    grids = [(s.sizes, s.scenarios, s.trials) for s in plans.SCALES.values()]
    assert len(set(grids)) == len(grids)


# -- bad input: one line, exit 2, nothing written or flown -----------------------------------
def _refused(capsys, tmp_path: Path, *argv: str, needle: str) -> None:
    """In this process (fast): ``main`` refuses ``argv`` with one line, writes nothing."""
    out = tmp_path / "s"
    try:
        status = reproduce_command.main(["--quiet", "--out", str(out), "--scale", "smoke", *argv])
    except SystemExit as stop:  # argparse's own refusals
        status = stop.code
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines
    assert not out.exists()


@pytest.mark.parametrize(
    ("speeds", "needle"),
    [("", "expected speedups such as 0.1,1,3; got nothing"),
     (" , ", "expected speedups such as 0.1,1,3; got nothing"),
     ("0,1", "'0': expected a finite speedup > 0"),
     ("-1,2", "'-1': expected a finite"), ("1,abc", "'abc' is not a number"),
     ("1,,2", "'' is not a number"), ("inf,1", "'inf': expected a finite"),
     ("nan,1", "'nan': expected a finite"), ("2", "expected at least 2 speeds, got 1"),
     ("1,1.0", "'1.0' is given twice")],
)  # fmt: skip
def test_bad_speeds_are_refused_before_anything_is_written(capsys, tmp_path, speeds, needle):
    _refused(capsys, tmp_path, "--sweep", f"--speeds={speeds}", needle=f"--speeds: {needle}")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [(("--sweep", "--compute", "measured"), "--compute"),
     (("--sweep", "--compute-profile", "pi4"), "--compute-profile"),
     (("--sweep", "--verify", "3"), "--verify"), (("--sweep", "--workers", "0"), "--workers"),
     (("--speeds", "1,2"), "only with --sweep")],
)  # fmt: skip
def test_flags_that_do_not_fit_a_sweep_are_refused(capsys, tmp_path, argv, needle):
    _refused(capsys, tmp_path, *argv, needle=needle)


def test_bad_speeds_on_the_command_line_exit_2_with_one_line(tmp_path):
    res = subprocess.run([*command(tmp_path / "s"), "--speeds=0.5,-3"], cwd=REPO,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == ("python -m tuning.reproduce --sweep: error: --speeds: '-3': "
                                  "expected a finite speedup > 0")  # fmt: skip
    assert not (tmp_path / "s").exists()


def test_a_stored_profile_of_another_speed_is_refused(tmp_path):
    out = tmp_path / "s"
    sw.ensure_profile(out, 2.0)
    sw.profile_path(out, 2.0).rename(sw.profile_path(out, 1.0))
    res = subprocess.run([*command(out), "--speeds", "1,3"], cwd=REPO, capture_output=True,
                         text=True, timeout=120)  # the last --speeds counts
    assert res.returncode == 2, res.stderr
    assert "expected 'speed-1' at 1" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not sw.speed_dir(out, 1.0).exists()


def test_a_second_sweep_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    lock = rr.hold_lock(out)
    try:
        res = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=120)
    finally:
        lock.close()
    assert res.returncode == 2 and "another tuning.reproduce" in res.stderr, res.stderr
    assert count(plans.study_path(sw.speed_dir(out, SPEEDS[0]), "average"),
                 "SELECT COUNT(*) FROM evaluations") == 0  # fmt: skip
