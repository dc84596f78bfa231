"""`python -m mjswarm.play`: JSON output, recordings, one-line errors with exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mjswarm.atomica.params import ParamSet, PlannerParams, write_param_file
from mjswarm.scenario import SCENARIO_DIR

REPO = Path(__file__).resolve().parent.parent
JSON_FIELDS = {
    "success", "reason", "mission_time", "min_separation", "arrival_times", "n_drones",
    "replans", "rejected_plans", "cpu_time",
}  # fmt: skip


def play(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjswarm.play", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_json_output_parses_and_holds_the_fields(tmp_path: Path) -> None:
    params = tmp_path / "p.yaml"
    write_param_file(params, ParamSet(shared=PlannerParams(m=3, T=1.2, delta_opt=0.05)))
    out = play(
        str(SCENARIO_DIR / "task1.yaml"), "--params", str(params), "--json", "--no-record",
        "--deterministic", "3",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1
    res = json.loads(lines[0])
    assert JSON_FIELDS <= set(res)
    assert res["success"] is True and res["n_drones"] == 2
    assert all(d["params"] == {"m": 3, "T": 1.2, "delta_opt": 0.05} for d in res["drones"])


def test_default_recording_lands_in_recordings_folder(tmp_path: Path) -> None:
    out = play(str(SCENARIO_DIR / "task0.yaml"), "--deterministic", "2", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "SUCCESS" in out.stdout
    assert (tmp_path / "recordings" / "task0-0.rrd").stat().st_size > 0


def test_circle_from_the_command_line() -> None:
    out = play("--circle", "3", "--radius", "4", "--seed", "2", "--json", "--no-record",
               "--deterministic", "3")  # fmt: skip
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["n_drones"] == 3 and res["scenario"] == "circle3-r4-s2"


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("case", "needle"),
    [
        ("malformed", "YAML"),
        ("unknown_field", "colour"),
        ("wrong_type", "start"),
        ("nan", "nan"),
        ("too_close", "d_min"),
        ("params_out_of_domain", "m"),
        ("missing_file", "missing.yaml"),
        ("bad_flag", "--frobnicate"),
        ("no_scenario", "scenario"),
        ("bad_param_file", "delta_opt"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, case: str, needle: str) -> None:
    two = "drones:\n  - {start: [0, 0, 1.5], goal: [4, 0, 1.5]}\n"
    texts = {
        "malformed": "drones: [\n",
        "unknown_field": two + "colour: red\n",
        "wrong_type": "drones:\n  - {start: 3, goal: [4, 0, 1.5]}\n",
        "nan": "drones:\n  - {start: [.nan, 0, 1.5], goal: [4, 0, 1]}\n",
        "too_close": two + "  - {start: [0.1, 0, 1.5], goal: [0, 4, 1.5]}\n",
        "params_out_of_domain": two + "params: {m: 9, T: 1, delta_opt: 0.1}\n",
    }
    task0 = str(SCENARIO_DIR / "task0.yaml")
    if case in texts:
        args = [write(tmp_path, "a.yaml", texts[case])]
    elif case == "missing_file":
        args = [str(tmp_path / "missing.yaml")]
    elif case == "bad_flag":
        args = [task0, "--frobnicate"]
    elif case == "no_scenario":
        args = []
    else:
        bad = write(tmp_path, "p.yaml", "params: {m: 3, T: 1.0, delta_opt: 5}\n")
        args = [task0, "--params", bad]
    out = play(*args, "--no-record")
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert needle in lines[0]
    assert "Traceback" not in out.stderr
    assert out.stdout == ""
