"""A write that fails after the work: the result is printed anyway, the message names what could not
be written, the exit status is 3 and nothing computed is lost.

The failing target is a symbolic link to ``/dev/full`` (writes fail with ENOSPC): it passes the
check before the work, as a full disk would, and fails only when written.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from mjswarm.cli.parsing import EXIT_WRITE_FAILED
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs, publish
from mjswarm.scenario import SCENARIO_DIR

REPO = Path(__file__).resolve().parent.parent
FULL = Path("/dev/full")
needs_dev_full = pytest.mark.skipif(not FULL.exists(), reason="needs /dev/full (Linux)")


def run(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "TMPDIR": str(cwd)}
    return subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip


def full_disk_file(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.symlink_to(FULL)
    return path


@needs_dev_full
@pytest.mark.slow
def test_play_prints_the_result_when_the_recording_cannot_be_written(tmp_path: Path) -> None:
    target = full_disk_file(tmp_path / "out.rrd")
    out = run(
        "mjswarm.play", str(SCENARIO_DIR / "task0.yaml"), "--deterministic", "2", "--record",
        str(target), cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == EXIT_WRITE_FAILED, out.stderr
    assert "SUCCESS" in out.stdout and "recording:" not in out.stdout
    (line,) = out.stderr.strip().splitlines()
    assert "could not write the recording" in line and str(target) in line
    kept = Path(line.rsplit("kept at ", 1)[1])
    assert kept.is_relative_to(tmp_path) and kept.stat().st_size > 0  # the recording survives


@needs_dev_full
@pytest.mark.slow
def test_campaign_prints_its_summary_when_the_parameter_file_cannot_be_written(
    tmp_path: Path,
) -> None:
    target = full_disk_file(tmp_path / "params.yaml")
    out = run(
        "tuning.average", "--study", "s", "--storage", "s.db", "--objective", "synthetic",
        "--tasks", "0,1", "--init-per-task", "3", "--iterations", "1", "--executor", "inprocess",
        "--out", str(target), "--json", "--quiet", cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == EXIT_WRITE_FAILED, out.stderr
    summary = json.loads(out.stdout)
    assert summary["recommended"]["params"] and summary["parameter_file"] is None
    assert "could not write the parameter file" in out.stderr and "params.yaml" in out.stderr
    db = sqlite3.connect(tmp_path / "s.db")
    ok = "SELECT COUNT(*) FROM evaluations WHERE status = 'ok' AND study = 's'"
    assert db.execute(ok).fetchone()[0] == 7  # the campaign's own (not its confirmation flights)


@needs_dev_full
@pytest.mark.slow
def test_evaluation_prints_its_table_when_the_output_cannot_be_written(tmp_path: Path) -> None:
    full_disk_file(tmp_path / "ev" / "results.csv")
    params = tmp_path / "p.yaml"
    params.write_text("params: {m: 3, T: 1.0, delta_opt: 0.05}\n")
    out = run(
        "tuning.evaluate", "--params", f"a={params}", "--sizes", "2", "--scenarios", "1",
        "--trials", "1", "--deterministic", "2", "--quiet", "--out", "ev", cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == EXIT_WRITE_FAILED, out.stderr
    assert "| 2 |" in out.stdout and "1/1" in out.stdout  # the table, one successful mission
    (line,) = out.stderr.strip().splitlines()
    assert "could not write the evaluation output" in line and "results.csv" in line
    kept = Path(line.rsplit("kept in ", 1)[1])
    assert kept.is_relative_to(tmp_path) and (kept / "missions.jsonl").stat().st_size > 0


def test_publish_replaces_the_target_whole_and_leaves_nothing_on_failure(tmp_path: Path) -> None:
    staged = tmp_path / "staged.bin"
    staged.write_bytes(b"new content")
    target = tmp_path / "sub" / "target.bin"
    publish(staged, target)
    assert target.read_bytes() == b"new content" and staged.exists()
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    with pytest.raises(OSError):
        publish(staged, blocker / "target.bin")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "staged.bin", "sub"]
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["target.bin"]


def test_check_outputs_makes_the_folders_and_leaves_no_file(tmp_path: Path) -> None:
    check_outputs(
        files=[("--out", tmp_path / "a" / "b" / "p.yaml"), ("--x", None)],
        dirs=[("--dir", tmp_path / "new")],
    )
    made = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert made == ["a", "a/b", "new"]  # the folders are made, the probe files are gone
    assert all(p.is_dir() for p in tmp_path.rglob("*"))


def test_a_failed_check_removes_the_folders_it_made(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match="afile is a file, not a folder"):
        check_outputs(
            files=[("--out", tmp_path / "a" / "b" / "p.yaml"), ("--x", tmp_path / "afile" / "x")],
            dirs=[("--dir", tmp_path / "new" / "deeper")],
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (Linux)")
def test_check_outputs_tries_the_folder_instead_of_trusting_permission_bits(
    tmp_path: Path,
) -> None:
    # /proc is a folder root may write to by its mode, but no folder can be made in it.
    with pytest.raises(ConfigError, match="cannot create the folder /proc/mjswarm-nope"):
        check_outputs(files=[("--record", "/proc/mjswarm-nope/x.rrd")])
    with pytest.raises(ConfigError, match="--dir /proc/mjswarm-nope"):
        check_outputs(dirs=[("--dir", "/proc/mjswarm-nope")])


def test_check_outputs_refuses_clashes(tmp_path: Path) -> None:
    (tmp_path / "in.yaml").write_text("x")
    with pytest.raises(ConfigError, match="would overwrite the input"):
        check_outputs([("--out", tmp_path / "in.yaml")], inputs=[tmp_path / "in.yaml"])
    with pytest.raises(ConfigError, match="same file as --a"):
        check_outputs([("--a", tmp_path / "o"), ("--b", tmp_path / "." / "o")])
    with pytest.raises(ConfigError, match="dangling"):
        (tmp_path / "link").symlink_to(tmp_path / "nowhere" / "x")
        check_outputs([("--out", tmp_path / "link")])


@needs_dev_full
def test_a_recording_that_cannot_be_written_leaves_the_flight_result_intact(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from mjswarm.mission import run_mission
    from mjswarm.scenario import load_scenario

    scenario = load_scenario(SCENARIO_DIR / "task0.yaml").with_options(deterministic_iterations=2)
    target = full_disk_file(tmp_path / "full.rrd")
    result = run_mission(scenario, record_path=target)
    plain = run_mission(scenario)
    assert result.success, result.reason  # the flight, not an "error" from the failed write
    assert result.outcome() == plain.outcome()
    assert any("could not write the recording" in r.getMessage() for r in caplog.records)
