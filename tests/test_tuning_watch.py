"""Watching a campaign: the Optuna mirror equals its store (live, killed and resumed, rebuilt),
optuna-dashboard serves it while a campaign writes, the Rerun campaign view holds every evaluation,
and PED-ANOVA importance finds the parameter that matters."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

optuna = pytest.importorskip("optuna")

from rerun.chunk import RrdReader  # noqa: E402

from tuning.approaches.average import AverageApproach  # noqa: E402
from tuning.campaign.executor import InProcessExecutor  # noqa: E402
from tuning.campaign.loop import Campaign, Settings  # noqa: E402
from tuning.campaign.store import Study, study_names  # noqa: E402
from tuning.paper.evalstore import EvaluationStore, StoredMission  # noqa: E402
from tuning.watch.evaluation import EvaluationMirrorObserver  # noqa: E402
from tuning.watch.importance import (  # noqa: E402
    importance,
    landscape_importance,
    report_lines,
    shares_text,
)
from tuning.watch.mirror import (  # noqa: E402
    KEY,
    METRIC,
    MirrorObserver,
    OptunaMirror,
    mirror_url,
    rebuild,
    task_study,
)
from tuning.watch.observers import Watch, finish  # noqa: E402
from tuning.watch.rerun_view import CampaignRecording  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
RERUN_BIN = str(Path(__import__("rerun_cli").__file__).parent / "rerun")
DASHBOARD = str(Path(sys.executable).with_name("optuna-dashboard"))  # its console script
optuna.logging.set_verbosity(optuna.logging.WARNING)


def _env() -> dict[str, str]:
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    return env


def _campaign_cmd(storage: Path, *flags: str, module: str = "tuning.average") -> list[str]:
    return [
        sys.executable, "-m", module, "--study", "w", "--storage", str(storage),
        "--out", str(storage.with_suffix(".yaml")), "--tasks", "0,1", "--init-per-task", "2",
        "--executor", "inprocess", "--workers", "1", "--fit-maxiter", "20", "--polish", "1",
        "--confirm", "2", "--quiet", "--json", *flags,
    ]  # fmt: skip


def _stored_count(storage: Path, finished: bool = False) -> int:
    """Rows of study "w" in ``storage`` (only the finished ones with ``finished``)."""
    if not storage.exists():
        return 0
    where = " AND status != 'running'" if finished else ""
    try:
        with sqlite3.connect(storage, timeout=30) as con:
            sql = f"SELECT COUNT(*) FROM evaluations WHERE study = 'w'{where}"
            return con.execute(sql).fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def assert_mirror_equals_store(storage: Path, url: str) -> int:
    """Every study of ``storage`` is mirrored at ``url``: each evaluation once, with its
    θ, task, state, value and reason, in the across-task study and its task's. Returns the
    number of evaluations compared."""
    n = 0
    for name in study_names(storage):
        study = Study.reader(storage, name)
        evals = study.evaluations()
        study.close()
        n += len(evals)
        groups = [(name, evals, True)] + [
            (task_study(name, t), [e for e in evals if e.spec.task == t], False)
            for t in sorted({e.spec.task for e in evals})
        ]
        for optuna_name, mine, with_task in groups:
            mirrored = optuna.load_study(study_name=optuna_name, storage=url)
            assert mirrored.metric_names == [METRIC]
            trials = mirrored.get_trials(deepcopy=False)
            keys = [t.system_attrs[KEY] for t in trials]
            assert sorted(keys) == [e.spec.index for e in mine], f"{optuna_name}: {keys}"
            by_key = {t.system_attrs[KEY]: t for t in trials}
            for e in mine:
                t = by_key[e.spec.index]
                where = f"{optuna_name} evaluation {e.spec.index}"
                expected = {"m": e.spec.params["m"], "T": e.spec.params["T"],
                            "delta_opt": e.spec.params["delta_opt"]}  # fmt: skip
                if with_task:
                    expected["task"] = e.spec.task
                assert t.params == expected, where
                assert t.user_attrs["status"] == e.status, where
                if e.record is None:
                    assert t.state.name == "RUNNING", where
                elif e.record.success:
                    assert t.state.name == "COMPLETE", where
                    assert t.value == e.record.mission_time, where
                else:
                    assert t.state.name == "FAIL" and t.value is None, where
                    assert t.user_attrs["reason"] == e.record.reason, where
                if e.record is not None:
                    assert t.datetime_complete >= t.datetime_start, where
    return n


def _points(path: Path) -> dict[str, list[int]]:
    """Evaluation index of every θ point in a campaign recording, by entity."""
    out: dict[str, list[int]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.entity_path.startswith("/search/theta/"):
            continue
        batch = chunk.to_record_batch()
        positions = [c for c in batch.schema.names if c.endswith("Points3D:positions")]
        if not positions:
            continue
        rows = batch.column(positions[0]).to_pylist()
        seq = batch.column("evaluation").to_pylist()
        for index, row in zip(seq, rows, strict=True):
            if row:
                out.setdefault(chunk.entity_path, []).extend([index] * len(row))
    return out


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A small campaign with failures (fail_first: evaluations 0–11 collide) and a confirmation,
    watched in process by the mirror and the Rerun view."""
    tmp = tmp_path_factory.mktemp("watch")
    storage, url, rrd = tmp / "c.db", mirror_url(tmp / "c.optuna.db"), tmp / "c.rrd"
    watchers = [MirrorObserver(url), CampaignRecording(rrd, name="c")]
    settings = Settings(approach="average", tasks=(0, 1), init_per_task=4, fit_maxiter=20,
                        polish=1, objective="tuning.synthetic:fail_first", confirm=2)  # fmt: skip
    camp = Campaign(AverageApproach(), settings, storage, "c", 8, InProcessExecutor(),
                    progress=False, observers=watchers)  # fmt: skip
    summary = camp.run()
    finish(watchers, summary)
    return {"storage": storage, "url": url, "rrd": rrd, "summary": summary, "camp": camp}


def test_the_mirror_of_a_campaign_holds_every_evaluation_once_with_its_value_and_state(in_process):
    n = assert_mirror_equals_store(in_process["storage"], in_process["url"])
    evals = in_process["camp"].db.evaluations()
    assert n > len(evals) == 16, "the confirmation flights are mirrored too"
    failed = optuna.load_study(study_name="c", storage=in_process["url"]).get_trials(
        states=(optuna.trial.TrialState.FAIL,)
    )
    assert len(failed) == 12 and {t.user_attrs["reason"] for t in failed} == {"collision"}


def test_a_rebuilt_mirror_equals_the_live_one_and_a_second_rebuild_adds_nothing(
    in_process, tmp_path
):
    url = mirror_url(tmp_path / "rebuilt.optuna.db")
    written = rebuild(in_process["storage"], url)
    assert written["c"] == 16 * 2, "across tasks and per task"
    assert assert_mirror_equals_store(in_process["storage"], url) > 16
    assert set(rebuild(in_process["storage"], url).values()) == {0}
    live = optuna.load_study(study_name="c", storage=in_process["url"]).trials
    again = optuna.load_study(study_name="c", storage=url).trials
    assert [(t.params, t.value, t.state, t.datetime_complete) for t in live] == [
        (t.params, t.value, t.state, t.datetime_complete) for t in again
    ]


def test_the_campaign_recording_verifies_and_holds_one_point_per_evaluation(in_process):
    rrd = in_process["rrd"]
    verify = subprocess.run([RERUN_BIN, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    points = _points(rrd)
    failed, ok = points.get("/search/theta/failed", []), points.get("/search/theta/ok", [])
    assert sorted(failed) == list(range(12)) and sorted(ok) == list(range(12, 16))


def test_export_rebuilds_a_stored_study_and_rejects_bad_input_in_one_line(in_process, tmp_path):
    cmd = [sys.executable, "-m", "tuning.export", str(in_process["storage"])]
    url = mirror_url(tmp_path / "cli.optuna.db")
    ok = subprocess.run([*cmd, "--optuna", url], env=_env(), capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert assert_mirror_equals_store(in_process["storage"], url) > 16
    for bad in (["--optuna", "not-a-url"], ["--study", "nope"], ["--importance"]):
        res = subprocess.run([*cmd, *bad], env=_env(), capture_output=True, text=True)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    imp = subprocess.run([*cmd, "--study", "c", "--importance"], env=_env(), capture_output=True,
                         text=True)  # fmt: skip
    assert imp.returncode == 0, imp.stderr
    assert set(json.loads(imp.stdout)["c"]) == {"all", "task0", "task1"}


@pytest.mark.parametrize("flags", [["--optuna", "file.db"], ["--optuna", "sqlite:///a.db",
                                   "--no-optuna"]])  # fmt: skip
def test_campaign_watch_flags_reject_bad_input_in_one_line(tmp_path, flags):
    cmd = _campaign_cmd(tmp_path / "x.db", "--objective", "synthetic", "--iterations", "1", *flags)
    res = subprocess.run(cmd, env=_env(), cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_a_killed_and_resumed_campaign_is_mirrored_and_recorded_without_duplicates(tmp_path):
    storage = tmp_path / "k.db"
    cmd = _campaign_cmd(storage, "--objective", "tuning.synthetic:slow", "--iterations", "5",
                        "--record-campaign")  # fmt: skip
    proc = subprocess.Popen(cmd, env=_env(), cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None and _stored_count(storage, True) < 6:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _stored_count(storage, True) < 9, "the campaign should have been killed mid-way"
    subprocess.run(cmd, env=_env(), cwd=tmp_path, check=True, capture_output=True, timeout=300)
    url = mirror_url(tmp_path / "k.optuna.db")
    assert assert_mirror_equals_store(storage, url) >= 9
    assert len(optuna.load_study(study_name="w", storage=url).trials) == 9
    points = _points(tmp_path / "w.rrd")
    assert sorted(points["/search/theta/ok"]) == list(range(9)), "rewritten whole on resume"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


@pytest.fixture
def dashboard(tmp_path: Path):
    """optuna-dashboard serving an empty mirror file: (mirror file, base URL of its API)."""
    mirror = tmp_path / "d.optuna.db"
    OptunaMirror(mirror_url(mirror)).close()  # the dashboard opens the file before it is written
    port = _free_port()
    dash = subprocess.Popen(
        [DASHBOARD, mirror_url(mirror), "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                assert _get(f"{base}/api/studies")["study_summaries"] == []
                break
            except OSError:
                assert dash.poll() is None, "optuna-dashboard stopped"
                assert time.monotonic() < deadline, "optuna-dashboard did not start"
                time.sleep(0.2)  # not listening yet
        yield mirror, base
    finally:
        os.killpg(dash.pid, signal.SIGTERM)
        dash.wait(timeout=30)


def _study_id(base: str, name: str) -> int | None:
    ids = {s["study_name"]: s["study_id"] for s in _get(f"{base}/api/studies")["study_summaries"]}
    return ids.get(name)


def _start_campaign(storage: Path, mirror: Path, iterations: int, module: str = "tuning.average"
                    ) -> Any:  # fmt: skip
    """A campaign of 0.2 s evaluations (tuning.synthetic:slow) in another process."""
    cmd = _campaign_cmd(storage, "--objective", "tuning.synthetic:slow", "--iterations",
                        str(iterations), "--optuna", mirror_url(mirror), module=module)  # fmt: skip
    return subprocess.Popen(cmd, env=_env(), cwd=storage.parent, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


CACHE_S = 2.0  # optuna-dashboard 0.21 answers from its cache of a study's trials (< 100 trials)


def test_the_dashboard_lists_the_study_with_its_trials_while_the_campaign_writes(
    dashboard, tmp_path
):
    storage, (mirror, base) = tmp_path / "d.db", dashboard
    rows: list[tuple[float, int]] = []  # (time s, store rows) sampled before every request
    seen: list[tuple[float, int, int]] = []  # (time s, dashboard trials, store rows after)
    camp = _start_campaign(storage, mirror, 10)
    try:
        deadline = time.monotonic() + 240
        while camp.poll() is None and time.monotonic() < deadline:
            rows.append((time.monotonic(), _stored_count(storage)))
            study_id = _study_id(base, "w")
            if study_id is not None:
                n = len(_get(f"{base}/api/studies/{study_id}?after=0")["trials"])
                seen.append((rows[-1][0], n, _stored_count(storage)))
            time.sleep(0.2)
        assert camp.wait(timeout=120) == 0, camp.stderr.read()
    finally:
        if camp.poll() is None:
            camp.kill()
    assert len({n for _, n, _ in seen if n > 0}) >= 2, f"no trials appeared while it ran: {seen}"
    for t, n, after in seen:  # never more than stored, never older than the dashboard's cache
        floor = max((r for u, r in rows if u <= t - CACHE_S - 0.5), default=0)
        assert floor <= n <= after, (t, n, after, floor)
    time.sleep(CACHE_S + 0.5)
    final = _get(f"{base}/api/studies/{_study_id(base, 'w')}?after=0")["trials"]
    assert len(final) == _stored_count(storage) == 14
    assert {t["state"] for t in final} == {"Complete"}


def _chromium() -> str | None:
    return (
        os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    )


def test_a_headless_browser_shows_a_running_campaign_s_trials_on_the_history_chart(
    dashboard, tmp_path
):
    sync_api = pytest.importorskip("playwright.sync_api")
    if _chromium() is None:
        pytest.skip("no Chromium (set CHROMIUM to its executable)")
    storage, (mirror, base) = tmp_path / "b.db", dashboard
    camp = _start_campaign(
        storage, mirror, 200, "tuning.random"
    )  # ≥ 40 s: the page reloads every 10 s
    try:
        deadline = time.monotonic() + 120
        while (study_id := _study_id(base, "w")) is None:
            assert camp.poll() is None and time.monotonic() < deadline, "no study in the mirror"
            time.sleep(0.2)
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=_chromium(), args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(f"{base}/dashboard/studies/{study_id}", wait_until="networkidle")
            points = page.locator(".js-plotly-plot").first.locator(".scatterlayer .point")
            points.first.wait_for(timeout=90_000)  # the history chart rendered trials
            first = points.count()
            while points.count() <= first:  # the page polls the mirror: more trials appear
                assert camp.poll() is None, "the campaign ended before the chart grew"
                page.wait_for_timeout(500)
            assert page.locator(".js-plotly-plot").first.get_by_text(METRIC).count() > 0
            page.screenshot(path=str(tmp_path / "dashboard.png"))
            browser.close()
    finally:
        if camp.poll() is None:
            camp.kill()
    assert (tmp_path / "dashboard.png").stat().st_size > 10_000


def test_importance_finds_the_only_parameter_that_changes_the_mission_time():
    rng = np.random.default_rng(0)
    points = []
    for _ in range(200):
        theta = {"m": int(rng.integers(2, 8)), "T": float(rng.uniform(0.3, 2.0)),
                 "delta_opt": float(rng.uniform(0.01, 0.2))}  # fmt: skip
        points.append((theta, 8.0 + 3.0 * (theta["T"] - 1.2) ** 2))
    shares = importance(points + [(points[0][0], None)])  # a failure is left out
    assert shares["T"] > 0.8 and math.isclose(sum(shares.values()), 1.0)
    assert all(math.isnan(v) for v in importance(points[:5]).values()), "too few good points"


def test_landscape_importance_is_given_per_onboard_computer(tmp_path):
    rows = []
    for profile, key in (("slow", "delta_opt"), ("fast", "m")):
        for m in (2, 4, 6):
            for t_h in (0.5, 1.0, 1.5):
                for delta in (0.02, 0.1, 0.18):
                    theta = {"m": m, "T": t_h, "delta_opt": delta}
                    for task in (0, 1):
                        time_s = 8 + theta[key] + 0.1 * task
                        rows.append({"profile": profile, "task": task, **theta,
                                     "success": True, "mission_time": time_s})  # fmt: skip
    path = tmp_path / "landscape.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    shares = landscape_importance(path)
    assert max(shares["slow"], key=shares["slow"].get) == "delta_opt"
    assert max(shares["fast"], key=shares["fast"].get) == "m"


def test_the_report_names_each_campaign_s_importance_or_too_few_points(in_process):
    evals = in_process["camp"].db.evaluations()  # 4 successes: too few for the best 10 %
    (line,) = report_lines([("small", evals)])
    assert "small: —" in line
    assert shares_text({"m": 0.2, "T": 0.7, "delta_opt": 0.1}) == "m 0.20, T 0.70, δ_opt 0.10"


def _mission(set_name: str, size: int, trial: int, ok: bool) -> StoredMission:
    return StoredMission(
        set_name=set_name,
        size=size,
        scenario=0,
        trial=trial,
        scenario_seed=7,
        seed=trial,
        status="ok" if ok else "failed",
        reason=None if ok else "collision",
        mission_time=9.0 + trial if ok else None,
        result=None,
        cpu_s=1.0,
        wall_s=2.0,
        finished=time.time(),
    )


def test_an_evaluation_is_mirrored_per_set_as_it_is_stored_and_once_after_reopening(tmp_path):
    meta = {"sizes": [2, 4], "scenarios": 1, "trials": 3}
    url = mirror_url(tmp_path / "evaluation.optuna.db")
    store = EvaluationStore(tmp_path / "evaluation.db", meta, [EvaluationMirrorObserver(url)])
    store.add_set("a", {"params": {"m": 3, "T": 1.0, "delta_opt": 0.1}})
    for trial in range(3):
        store.add_mission(_mission("a", 2, trial, ok=trial != 1))
    store.close()
    store = EvaluationStore(tmp_path / "evaluation.db", meta, [EvaluationMirrorObserver(url)])
    store.add_mission(_mission("a", 4, 0, ok=True))  # resumed: one more
    store.close()
    study = optuna.load_study(study_name="evaluation/a", storage=url)
    assert study.user_attrs["params"] == {"params": {"m": 3, "T": 1.0, "delta_opt": 0.1}}
    got = sorted((t.params["size"], t.params["trial"], t.state.name, t.value) for t in study.trials)
    assert got == [(2, 0, "COMPLETE", 9.0), (2, 1, "FAIL", None), (2, 2, "COMPLETE", 11.0),
                   (4, 0, "COMPLETE", 9.0)]  # fmt: skip
    assert [t.user_attrs.get("reason") for t in study.trials if t.state.name == "FAIL"] == [
        "collision"
    ]


def test_the_committed_evaluation_is_rebuilt_read_only_with_every_mission_once(tmp_path):
    path = REPO / "docs" / "results" / "evaluation.db"
    before = sorted(p.name for p in path.parent.iterdir())
    url = mirror_url(tmp_path / "e.optuna.db")
    res = subprocess.run([sys.executable, "-m", "tuning.export", str(path), "--optuna", url],
                         env=_env(), capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in path.parent.iterdir()) == before, "nothing written beside it"
    store = EvaluationStore.reader(path)
    missions = store.missions()
    store.db.close()
    for name in {m.set_name for m in missions}:
        trials = optuna.load_study(study_name=f"evaluation/{name}", storage=url).trials
        mine = {(m.size, m.scenario, m.trial): m for m in missions if m.set_name == name}
        assert len(trials) == len(mine)
        for t in trials:
            m = mine[(t.params["size"], t.params["scenario"], t.params["trial"])]
            assert (t.state.name == "COMPLETE") == m.success and t.value == m.mission_time


def test_export_writes_the_campaign_view_of_a_stored_study_with_every_evaluation(
    in_process, tmp_path
):
    rrd = tmp_path / "again.rrd"
    cmd = [sys.executable, "-m", "tuning.export", str(in_process["storage"]), "--record-campaign",
           str(rrd)]  # fmt: skip
    res = subprocess.run(cmd, env=_env(), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    verify = subprocess.run([RERUN_BIN, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    assert _points(rrd) == _points(in_process["rrd"]), "the same points as the live view"


def test_a_watched_reproduction_mirrors_its_campaigns_and_its_evaluation(tmp_path):
    from tuning.paper import plans
    from tuning.paper.reproduce import Reproduction

    repro = Reproduction(tmp_path / "out", plans.SCALES["smoke"], watch=Watch())
    plan = plans.CAMPAIGNS[0]
    camp = repro.campaign(plan, InProcessExecutor())
    assert [type(w) for w in camp.observers] == [MirrorObserver]
    assert camp.observers[0].url == mirror_url(plans.study_path(repro.out, plan.name).with_name(
        f"{plan.name}.optuna.db"))  # fmt: skip
    camp.db.close()
    camp.observers[0].close()
    repro.evaluation.close()
    url = mirror_url(tmp_path / "out" / "evaluation.optuna.db")
    names = {s.study_name for s in optuna.get_all_study_summaries(url)}
    assert names == {f"evaluation/{n}" for n in plans.FIXED_SETS}, "the fixed sets, none flown"
    unwatched = Reproduction(tmp_path / "other", plans.SCALES["smoke"])
    assert unwatched.campaign(plan, InProcessExecutor()).observers == []
    unwatched.evaluation.close()
    assert not (tmp_path / "other" / "evaluation.optuna.db").exists()
