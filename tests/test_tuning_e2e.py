"""End to end: a tiny real campaign flies MuJoCo missions and writes a parameter file that
`mjswarm.play --params` accepts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mjswarm.atomica.params import load_param_file
from mjswarm.scenario import SCENARIO_DIR

REPO = Path(__file__).resolve().parent.parent


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=REPO, capture_output=True, text=True, timeout=600
    )


@pytest.mark.parametrize("approach", ["average", "single"])
def test_tiny_real_campaign_writes_a_parameter_file_play_accepts(
    approach: str, tmp_path: Path
) -> None:
    out_file = tmp_path / "params.yaml"
    camp = run(
        "-m", f"tuning.{approach}", "--study", "e2e", "--storage", str(tmp_path / "s.db"),
        "--objective", "mission", "--tasks", "0,1", "--init-per-task", "2", "--iterations", "1",
        "--workers", "1", "--executor", "inprocess", "--out", str(out_file), "--json", "--quiet",
    )  # fmt: skip
    assert camp.returncode == 0, camp.stderr
    summary = json.loads(camp.stdout.strip().splitlines()[-1])
    assert summary["evaluations"] >= 4
    assert summary["eval_cpu_s"] > 0, "missions were flown, so evaluations cost CPU"
    params = load_param_file(out_file)
    assert (params.shared is not None) == (approach == "average")
    fly = run(
        "-m", "mjswarm.play", str(SCENARIO_DIR / "task1.yaml"), "--params", str(out_file),
        "--json", "--no-record", "--deterministic", "3",
    )  # fmt: skip
    assert fly.returncode == 0, fly.stderr
    result = json.loads(fly.stdout)
    assert result["n_drones"] == 2
    flown = {json.dumps(d["params"], sort_keys=True) for d in result["drones"]}
    assert flown == {json.dumps(params.for_task(1).as_dict(), sort_keys=True)}
