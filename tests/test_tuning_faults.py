"""Campaigns under faults (--faults): each mission flies one random fault drawn from its seed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mjswarm.errors import ConfigError
from mjswarm.scenario import base_task
from mjswarm.scenario.faults import random_fault
from tuning.campaign.objective import EvalSpec, run_spec
from tuning.campaign.settings import Settings

THETA = {"m": 4, "T": 1.5, "delta_opt": 0.1}
REPO = Path(__file__).resolve().parent.parent


def test_a_mission_objective_with_faults_flies_the_fault_drawn_from_its_seed() -> None:
    spec = EvalSpec(index=0, params=THETA, task=4, seed=11, objective="mission", faults=True)
    rec = run_spec(spec)
    assert rec.status in ("ok", "failed"), rec.reason
    sc = base_task(4)
    drawn = random_fault(sc.starts, sc.goals, sc.limits.v_max, 11)
    flown = rec.result["faults"]["flown"]
    assert len(flown) == 1 and flown[0] == {**flown[0], **drawn.to_dict()}


def test_a_mission_objective_without_faults_flies_none() -> None:
    rec = run_spec(EvalSpec(index=0, params=THETA, task=0, seed=11, objective="mission"))
    assert rec.status == "ok" and "faults" not in rec.result


def test_faults_need_a_mission_objective() -> None:
    with pytest.raises(ConfigError, match="--faults"):
        Settings(approach="random", objective="synthetic", faults=True)


def test_studies_without_faults_store_the_settings_they_stored_before() -> None:
    assert "faults" not in Settings(approach="average").identity()
    assert Settings(approach="average", faults=True).identity()["faults"] is True


def test_the_campaign_command_refuses_faults_off_the_mission_in_one_line(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "tuning.random", "--faults", "--objective", "synthetic",
         "--storage", str(tmp_path / "s.db")],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--faults" in lines[0], out.stderr
