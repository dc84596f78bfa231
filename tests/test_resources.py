"""Bundled data found through importlib.resources; bundled names and the user's own files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mjswarm import resources
from mjswarm.atomica.compute import PROFILES_DIR, resolve_profile
from mjswarm.errors import ConfigError
from mjswarm.flight.vehicle import DEFAULT_VEHICLE_FILE, MODELS_DIR
from mjswarm.scenario import SCENARIO_DIR, load_scenario
from mjswarm.scenario.environment import load_environment

REPO = Path(__file__).resolve().parent.parent


def test_a_source_checkout_finds_the_top_level_folders() -> None:
    assert resources.data_dir("models") == MODELS_DIR == REPO / "models"
    assert PROFILES_DIR == REPO / "models" / "compute"
    assert SCENARIO_DIR == REPO / "scenarios"
    assert DEFAULT_VEHICLE_FILE.is_file()
    assert resources.source_root() == REPO
    with pytest.raises(ValueError, match="bundled data"):
        resources.data_dir("tests")


def test_every_bundled_scenario_and_environment_loads_by_name() -> None:
    names = resources.names("scenarios")
    assert {f"task{k}" for k in range(6)} | {"circle12"} <= set(names)
    for name in names:
        assert load_scenario(name).n_drones >= 1
        assert load_scenario(f"{name}.yaml").n_drones == load_scenario(name).n_drones
    for name in resources.names("scenarios", "environments"):
        assert load_environment(name).effects()
    assert resources.names("models", "compute") == sorted(
        p.stem for p in PROFILES_DIR.glob("*.yaml")
    )
    assert resolve_profile(None).name  # the shipped default, whatever its name


def test_a_file_of_the_users_own_wins_over_a_bundled_name(tmp_path: Path) -> None:
    mine = tmp_path / "task3.yaml"
    mine.write_text("name: mine\ndrones:\n  - {start: [0, 0, 1.5], goal: [2, 0, 1.5]}\n")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert load_scenario("task3.yaml").name == "mine"  # the file in the working folder
        assert load_scenario("task3").name == "task3"  # the bare name: the bundled one
        assert load_scenario(mine).name == "mine"
    finally:
        os.chdir(cwd)


def test_an_unknown_name_lists_the_bundled_ones() -> None:
    with pytest.raises(ConfigError, match=r"nosuch: no such scenario file .*bundled: circle12"):
        load_scenario("nosuch")
    with pytest.raises(ConfigError, match="no such environment file"):
        load_environment("nosuch")


def test_scenario_list_shows_scenarios_environments_and_profiles(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mjswarm.scenario", "list"], cwd=tmp_path, capture_output=True,
        text=True, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    (line,) = [x for x in out.stdout.splitlines() if x.strip().startswith("task3 ")]
    assert "3 drone(s)" in line
    for word in ("scenarios", "environments", "wind", "compute profiles",
                 *resources.names("models", "compute")):  # fmt: skip
        assert word in out.stdout
