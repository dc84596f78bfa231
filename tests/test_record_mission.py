"""Recordings of real missions: complete, consistent with the MissionResult, side-effect free."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_record import _rrd_verify, _temporal

from mjswarm.atomica.params import DEFAULT_PARAMS
from mjswarm.mission import run_mission
from mjswarm.mission.result import MissionResult
from mjswarm.review.record import drone_entity
from mjswarm.scenario import RecordingOptions, base_task

PHYSICS_HZ = 500


def scenario(rate_hz: float):
    sc = base_task(3).with_options(deterministic_iterations=3)
    return dataclasses.replace(sc, recording=RecordingOptions(rate_hz=rate_hz))


def comparable(res: MissionResult) -> dict:
    d = res.to_dict()
    d.pop("wall_time"), d.pop("cpu_time")
    for drone in d["drones"]:
        drone.pop("cpu_time")
    return d


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, MissionResult, float]:
    """A task-3 mission recorded at the physics rate (every step is a sample)."""
    path = tmp_path_factory.mktemp("rec") / "task3.rrd"
    res = run_mission(scenario(PHYSICS_HZ), DEFAULT_PARAMS, record_path=path)
    return path, res, float(PHYSICS_HZ)


def test_mission_recording_passes_rrd_verify(recorded) -> None:
    path, res, _ = recorded
    assert res.success, res.detail
    out = _rrd_verify(path)
    assert out.returncode == 0, out.stderr


def test_rows_match_the_mission_steps_at_the_recording_rate(tmp_path: Path) -> None:
    path = tmp_path / "r.rrd"
    res = run_mission(scenario(100.0), DEFAULT_PARAMS, record_path=path)
    steps, times, _ = _temporal(path, "/plots/separation/min", "Scalars:scalars")
    n_steps = round(res.sim_time * PHYSICS_HZ)
    every = PHYSICS_HZ // 100  # physics steps per recorded sample
    # Samples at steps 0, 5, 10, ... and the final state of the mission.
    assert len(steps) == n_steps // every + 1 + (n_steps % every != 0)
    assert steps[0] == 0 and steps[-1] == n_steps and np.all(np.diff(steps) > 0)
    np.testing.assert_allclose(times, steps / PHYSICS_HZ, atol=1e-9)
    poses, _, _ = _temporal(path, f"/world/drones/{drone_entity(0)}", "Transform3D:translation")
    assert len(poses) == len(steps)


def test_min_separation_series_equals_the_mission_result(recorded) -> None:
    path, res, _ = recorded
    _, _, values = _temporal(path, "/plots/separation/min", "Scalars:scalars")
    series = np.array([v[0] for v in values])
    assert float(series.min()) == pytest.approx(res.min_separation, abs=1e-12)


def test_event_log_has_every_arrival(recorded) -> None:
    path, res, _ = recorded
    _, times, texts = _temporal(path, "/events", "TextLog:text")
    arrivals = [(t, s) for t, s in zip(times, texts, strict=True) if "reached its goal" in s[0]]
    assert len(arrivals) == res.n_drones
    assert sorted(round(t, 6) for t, _ in arrivals) == sorted(
        round(a, 6) for a in res.arrival_times
    )


def test_recording_on_or_off_changes_nothing_in_the_result(recorded) -> None:
    _, with_rec, _ = recorded
    without = run_mission(scenario(PHYSICS_HZ), DEFAULT_PARAMS)
    assert comparable(with_rec) == comparable(without)
