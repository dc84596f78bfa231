"""Flown missions exported for Crazyflies and flown back in MuJoCo; the export command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjswarm.cli import export as cli
from mjswarm.curves.trajectory import Trajectory
from mjswarm.export.checks import refusals
from mjswarm.export.crazyswarm import read_csv
from mjswarm.export.firmware import MAX_PIECES, MIN_PIECES, REFIT_BOUND, SEPARATION_MARGIN
from mjswarm.export.flyback import fly_back, warnings
from mjswarm.export.pipeline import export_mission
from mjswarm.export.poly import poly4d_pieces
from mjswarm.export.reference import CommitLog
from mjswarm.mission import run_mission
from mjswarm.mission.thresholds import ARRIVAL_RADIUS
from mjswarm.scenario import load_scenario

pytestmark = pytest.mark.slow


def _legs(points, h: float) -> Trajectory:
    """Rest-to-rest legs through ``points`` (m), ``h`` s each."""
    pts = np.asarray(points, dtype=float)
    ctrl = np.stack([np.array([a] * 4 + [b] * 4) for a, b in zip(pts[:-1], pts[1:], strict=True)])
    return Trajectory(np.arange(len(pts)) * h, ctrl)


MISSIONS = ["task0", "task1", "task2", "task3", "task4", "task5", "circle12"]


@pytest.mark.parametrize("name", MISSIONS)
def test_mission_exports_within_the_bound_and_flies_back_keeping_d_min(name):
    sc = load_scenario(name)
    ex = export_mission(sc)
    assert ex.mission.success
    assert len(ex.drones) == sc.n_drones
    assert refusals([d.figures for d in ex.drones], ex.limits) == []
    for d in ex.drones:
        f = d.figures
        assert MIN_PIECES <= f.pieces <= MAX_PIECES, f
        assert f.pos_error <= REFIT_BOUND, f
        np.testing.assert_allclose(d.start, sc.initial_positions()[f.drone], atol=1e-12)
    fb = ex.flyback
    assert fb is not None and fb.failure is None
    assert fb.min_separation >= sc.limits.d_min - SEPARATION_MARGIN, fb
    assert not fb.below_margin
    assert fb.all_arrived, fb.arrivals
    assert max(fb.final_distance) <= ARRIVAL_RADIUS


def test_keeping_the_commits_leaves_the_mission_unchanged():
    sc = load_scenario("task4")
    log = CommitLog()
    plain = run_mission(sc).outcome()
    logged = run_mission(sc, on_commit=log).outcome()
    assert plain == logged  # the same flight (modelled compute: bit for bit)
    assert log.n_drones == sc.n_drones
    assert all(len(c) >= 2 for c in log.commits.values())  # the start hover and plans


class _KeepTrace:
    """A watch (mjswarm.review.trace.Watch) that keeps the mission's trace: what the drones
    tracked."""

    trace = None

    def started(self, trace, swarm) -> None:
        pass

    def stepped(self, t: float) -> None:
        pass

    def finished(self, trace, result) -> None:
        self.trace = trace


def test_flown_reference_is_what_the_controller_tracked():
    sc = load_scenario("task4")
    log, watch = CommitLog(), _KeepTrace()
    run_mission(sc, on_commit=log, watch=watch)
    tr = watch.trace
    assert tr is not None and tr.time.size > 100
    # A sample at step k holds the reference the step before it was controlled on (k − 1).
    dt = tr.time[-1] / tr.step[-1]  # s, the physics step
    t = np.maximum(tr.step - 1, 0) * dt
    for i, ref in enumerate(log.references()):
        np.testing.assert_allclose(ref.sample(t, 0)[0], tr.ref_pos[:, i], atol=1e-9)
    assert sum(len(c) for c in log.commits.values()) > 4 * sc.n_drones  # it did replan


def test_export_command_writes_the_files_and_reports_the_flyback(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["task2", "--out", "out"]) == 0
    out = capsys.readouterr().out
    assert "fly-back: min separation" in out and "goals reached 2/2" in out
    assert "WARNING" not in out
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["cf0.csv", "cf1.csv", "crazyflies.yaml", "export.json", "fly.py"]
    summary = json.loads((tmp_path / "out" / "export.json").read_text())
    assert [d["pieces"] for d in summary["drones"]] == [
        read_csv(tmp_path / "out" / f"cf{i}.csv").shape[0] for i in range(2)
    ]
    assert summary["flyback"]["all_arrived"] and not summary["flyback"]["below_margin"]


def test_export_command_refuses_in_one_line_per_drone_and_writes_nothing(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["task1", "--out", "out", "--bound", "1e-7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    for i, line in enumerate(err):
        assert line.startswith(f"{cli.PROG}: refused: drone {i}: refit off the flown reference")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["nosuch"], "no such scenario"),
        (["task1", "--bound", "-1"], "--bound"),
        (["task1", "--seed", "-3"], "--seed"),
    ],
)
def test_export_command_bad_input_is_one_line_and_exit_2(
    tmp_path, monkeypatch, capsys, argv, words
):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "exports").exists()


def test_flyback_flags_separation_below_d_min_minus_the_margin(tmp_path):
    # Drone 1 swerves to 0.3 m of drone 0 (d_min 0.4 m) on the way: exported as it is, flown back.
    path = tmp_path / "close.yaml"
    path.write_text(
        "name: close\ndrones:\n"
        "  - {start: [0.0, 0.0, 1.5], goal: [3.0, 0.0, 1.5]}\n"
        "  - {start: [0.0, 0.6, 1.5], goal: [3.0, 0.6, 1.5]}\n"
    )
    sc = load_scenario(path)
    straight = _legs([[0, 0, 1.5], [1.5, 0, 1.5], [3, 0, 1.5]], h=2.0)
    swerve = _legs([[0, 0.6, 1.5], [1.5, 0.3, 1.5], [3, 0.6, 1.5]], h=2.0)
    fb = fly_back(sc, [poly4d_pieces(straight), poly4d_pieces(swerve)])
    assert fb.failure is None and fb.all_arrived
    assert 0.25 < fb.min_separation < sc.limits.d_min - SEPARATION_MARGIN
    assert fb.below_margin
    (line,) = warnings(fb)
    assert line.startswith("WARNING: separation 0.") and "do not fly" in line


def test_flyback_of_a_clean_pass_has_no_warning(tmp_path):
    path = tmp_path / "apart.yaml"
    path.write_text(
        "name: apart\ndrones:\n"
        "  - {start: [0.0, 0.0, 1.5], goal: [3.0, 0.0, 1.5]}\n"
        "  - {start: [0.0, 0.6, 1.5], goal: [3.0, 0.6, 1.5]}\n"
    )
    sc = load_scenario(path)
    pairs = zip(sc.starts, sc.goals, strict=True)
    rows = [poly4d_pieces(_legs([s, (s + g) / 2, g], h=2.0)) for s, g in pairs]
    fb = fly_back(sc, rows)
    assert fb.all_arrived and not fb.below_margin and warnings(fb) == []
    assert abs(fb.min_separation - 0.6) < 0.02
