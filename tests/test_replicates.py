"""Replicated reproductions (``--replicates`` / ``--seeds``): seed naming and parsing, bad flags,
and a replicate set killed with SIGKILL in its campaign and in its evaluation, then resumed with
nothing flown twice, at the smoke scale on real missions."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import killing
import pytest

from mjswarm.errors import ConfigError
from tuning.paper import plans
from tuning.paper import reproduce as rr
from tuning.space import initial_design

REPO = Path(__file__).resolve().parent.parent
SCALE = plans.SCALES["smoke"]
SEEDS = (1,)  # a set without seed 0: every name carries its seed


def command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "tuning.reproduce", "--out", str(out), "--scale", SCALE.name,
            "--workers", "2", "--quiet", "--seeds", ",".join(map(str, SEEDS)), *extra]  # fmt: skip


def rows(path: Path, sql: str) -> list[tuple]:
    if not path.exists():
        return []
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=5)
        try:
            return list(db.execute(sql))
        finally:
            db.close()
    except sqlite3.OperationalError:  # tables not created yet
        return []


def campaign_rows(out: Path) -> dict[tuple[str, int], tuple]:
    """(study, index) → (finished time, θ, result) of every finished campaign evaluation."""
    found = {}
    for plan in plans.plans_at(SEEDS):
        for study, idx, *row in rows(
            plans.study_path(out, plan.name),
            "SELECT study, idx, finished, m, T, delta_opt, task, seed, result FROM evaluations "
            "WHERE status != 'running'",
        ):
            found[(study, idx)] = tuple(row)
    return found


def mission_rows(out: Path) -> dict[tuple, tuple]:
    return {
        tuple(r[:4]): tuple(r[4:])
        for r in rows(plans.evaluation_path(out),
                      "SELECT set_name, size, scenario, trial, finished, result FROM missions")
    }  # fmt: skip


def kill_when(out: Path, ready) -> None:
    """Start the pipeline, SIGKILL its process group as soon as ``ready()`` holds."""
    killing.kill_when(command(out), ready, REPO)


@pytest.fixture(scope="module")
def replicate_set(tmp_path_factory):
    """Campaign seed 1 killed in its single-task campaign and in its evaluation, resumed."""
    out = tmp_path_factory.mktemp("replicates") / "results"
    single = plans.study_path(out, plans.seed_name("single", 1))
    kill_when(out, lambda: len(rows(single, "SELECT idx FROM evaluations "
                                            "WHERE status != 'running'")) >= 3)  # fmt: skip
    first = {"campaign": campaign_rows(out), "missions": mission_rows(out)}
    seeded = {plans.seed_name(p.key, 1) for p in plans.CAMPAIGNS}
    kill_when(out, lambda: sum(k[0] in seeded for k in mission_rows(out)) >= 2)
    second = {"campaign": campaign_rows(out), "missions": mission_rows(out)}
    done = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stderr
    return {"out": out, "kills": [first, second]}


def test_killed_replicate_set_resumes_with_nothing_flown_twice(replicate_set):
    out = replicate_set["out"]
    final_campaign, final_missions = campaign_rows(out), mission_rows(out)
    first, second = replicate_set["kills"]
    assert first["campaign"] and second["missions"]
    for kill in (first, second):  # stored before a kill: kept as it was, never re-flown
        for key, row in kill["campaign"].items():
            assert final_campaign[key] == row
        for key, row in kill["missions"].items():
            assert final_missions[key] == row
    repro = rr.Reproduction(out, SCALE, seeds=SEEDS)
    for plan in repro.plans:
        assert plan.name.endswith("-s1") and plan.seed == 1
        assert not plans.study_path(out, plan.key).exists()  # seed 0 was not run
        indices = sorted(i for name, i in final_campaign if name == plan.name)
        assert indices == list(range(repro.campaign_total(plan)))
    expected = {(j.set_name, j.size, j.scenario_index, j.trial)
                for j in repro.evaluation_jobs(repro.ready_sets())}  # fmt: skip
    assert set(final_missions) == expected
    per_set = len(SCALE.sizes) * SCALE.scenarios * SCALE.trials
    assert len(expected) == per_set * (len(plans.FIXED_SETS) + len(plans.CAMPAIGNS))


def test_a_rerun_of_a_finished_replicate_set_flies_nothing(replicate_set):
    out = replicate_set["out"]
    before = (campaign_rows(out), mission_rows(out))
    done = subprocess.run(command(out), cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert (campaign_rows(out), mission_rows(out)) == before


def test_the_campaign_seed_reaches_the_initial_design(replicate_set, tmp_path):
    """Seed 1's stored initial design is the Latin hypercube of seed 1, not seed 0's."""
    settings = rr.Reproduction(replicate_set["out"], SCALE, seeds=SEEDS).first("average")
    assert settings.seed == 1 and rr.Reproduction(tmp_path, SCALE).first("average").seed == 0
    study = plans.study_path(replicate_set["out"], "average-s1")
    stored = rows(study, "SELECT m, T, delta_opt, task FROM evaluations "
                         "WHERE study = 'average-s1' AND round = 0 ORDER BY idx")  # fmt: skip

    def design(seed: int) -> list[tuple]:
        points = initial_design(list(settings.tasks), settings.init_per_task, seed)
        return [(p.m, p.T, p.delta_opt, task) for p, task in points]

    assert len(stored) >= len(design(1))
    first = [tuple(r) for r in stored[: len(design(1))]]
    assert first == design(1)  # SQLite stores the design's float64 θ exactly
    assert first != design(0)


@pytest.mark.parametrize(("text", "seeds"), [
    ("0-9", tuple(range(10))), ("3", (3,)), ("0,3,5", (0, 3, 5)), ("0-2,7,1", (0, 1, 2, 7)),
])  # fmt: skip
def test_seed_lists_parse(text, seeds):
    assert plans.parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "3-1", "-1", "0-200", "1,,2", "0-1-2"])
def test_bad_seed_lists_are_refused(text):
    with pytest.raises(ConfigError, match="--seeds"):
        plans.parse_seeds(text)


def test_plans_at_names_every_set_by_its_seed():
    names = [p.name for p in plans.plans_at((0, 2))]
    keys = [p.key for p in plans.CAMPAIGNS]
    assert names == keys + [f"{k}-s2" for k in keys]
    assert len(set(names)) == len(names)
    assert all(p.key in keys for p in plans.plans_at((0, 2)))


@pytest.mark.parametrize("flags", [
    ["--replicates", "0"], ["--replicates", "101"], ["--seeds", "3-1"],
    ["--replicates", "2", "--seeds", "0-1"],
])  # fmt: skip
def test_bad_replicate_flags_are_refused_in_one_line(tmp_path, flags):
    res = subprocess.run([sys.executable, "-m", "tuning.reproduce", "--out", str(tmp_path / "o"),
                          "--scale", "smoke", *flags], cwd=REPO, capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_stored_seeds_are_read_from_the_study_files(tmp_path):
    assert plans.stored_seeds(tmp_path) == plans.DEFAULT_SEEDS  # nothing stored: seed 0
    for name in ("average.db", "average-s3.db", "average-s12.db", "average-sx.db", "single-s5.db"):
        (tmp_path / name).touch()
    assert plans.stored_seeds(tmp_path) == (0, 3, 12)


def test_a_one_seed_reproduction_finds_its_replicates_beside_it(tmp_path):
    assert plans.replicates_of(tmp_path / "results") == tmp_path / "replicates"
    assert plans.replicates_of(tmp_path / "results-desktop") == tmp_path / "replicates-desktop"
    assert plans.replicates_of(tmp_path / "mine") == tmp_path / "mine-replicates"
