"""Faults in flight: each kind changes what it should and nothing else; the others keep d_min."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_record import _rrd_verify, _temporal

from mjswarm.mission import run_mission
from mjswarm.mission.result import MissionResult
from mjswarm.review.record import drone_entity
from mjswarm.review.trace import MissionTrace
from mjswarm.scenario import Scenario, base_task
from mjswarm.scenario.faults import FaultKind, parse_faults, random_fault

D_MIN = 0.4  # m, the default limits' d_min
TRACKING = 0.02  # m, tracking margin allowed below d_min in flown separation


def with_faults(sc: Scenario, *entries: dict[str, Any]) -> Scenario:
    return sc.with_faults(parse_faults(list(entries), "test", sc.n_drones))


def flight(res: MissionResult) -> dict[str, Any]:
    """What was flown: the outcome without host measurements and without the faults entry."""
    out = res.outcome()
    out.pop("faults", None)
    return out


class Keeper:
    """A watch that keeps the finished trace (it only reads: the flight is the same)."""

    trace: MissionTrace | None = None

    def started(self, trace: Any, swarm: Any) -> None:
        """Nothing to do before the first step."""

    def stepped(self, t: float) -> None:
        """Nothing to do per step."""

    def finished(self, trace: MissionTrace, result: dict) -> None:
        self.trace = trace


def commits_of(sc: Scenario) -> tuple[MissionResult, list[tuple[int, float]]]:
    """The mission and every (drone, time s) of a published commit."""
    log: list[tuple[int, float]] = []
    res = run_mission(sc, on_commit=lambda i, t, t_s, c: log.append((i, t)))
    return res, log


def commit_log(sc: Scenario) -> tuple[MissionResult, list[tuple[int, float, float, bytes]]]:
    """The mission and every commit published: (drone, time s, t_s s, its samples' bytes)."""
    log: list[tuple[int, float, float, bytes]] = []

    def hook(i: int, t: float, t_s: float, commit: Any) -> None:
        points = commit.sample(np.linspace(t_s, t_s + 2.0, 9), 0)[0]
        log.append((i, t, t_s, points.tobytes()))

    return run_mission(sc, on_commit=hook), log


def test_a_sensor_offset_changes_no_commit_of_any_drone() -> None:
    fault = {"drone": 2, "kind": "sensor", "at": 1.0, "mode": "offset",
             "offset": [0.15, -0.1, 0.0], "duration": 1.5}  # fmt: skip
    _, with_fault = commit_log(with_faults(base_task(4), fault))
    assert with_fault == commit_log(base_task(4))[1]  # plans start from commits, not estimates


def test_a_dead_rotor_changes_no_commit_until_its_drone_falls() -> None:
    fault = {"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 2, "k": 0.0}
    res, with_fault = commit_log(with_faults(base_task(4), fault))
    fell = res.faults["flown"][0]["time"]
    _, without = commit_log(base_task(4))
    assert [c for c in with_fault if c[1] < fell] == [c for c in without if c[1] < fell]
    assert with_fault != without


def test_a_rotor_fault_with_k_one_flies_the_same_bits_as_no_fault() -> None:
    sc = base_task(4)
    fault = {"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 2, "k": 1.0}
    res = run_mission(with_faults(sc, fault))
    assert res.faults is not None and res.faults["flown"][0]["struck"]
    assert flight(res) == flight(run_mission(sc))


@pytest.mark.parametrize(
    "entry",
    [
        {"kind": "rotor", "rotor": 1, "k": 0.0},
        {"kind": "silent"},
        {"kind": "frozen"},
        {"kind": "sensor", "mode": "offset", "offset": [0.3, 0.0, 0.0], "duration": 1.0},
    ],
    ids=lambda e: e["kind"],
)
def test_a_fault_that_never_strikes_changes_nothing(entry: dict) -> None:
    sc = base_task(2)
    res = run_mission(with_faults(sc, {"drone": 1, "at": 100.0, **entry}))
    assert res.faults["flown"][0]["struck"] is False
    assert res.faults["flown"][0]["outcome"] == "not struck"
    assert flight(res) == flight(run_mission(sc))


def test_a_dead_rotor_gives_no_thrust_and_its_drone_falls_while_the_others_arrive() -> None:
    sc = with_faults(base_task(4), {"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 2, "k": 0.0})
    keeper = Keeper()
    res = run_mission(sc, watch=keeper)
    trace = keeper.trace
    before, after = trace.time < 1.0 - 1e-9, trace.time > 1.0 + 1e-9
    assert np.all(trace.thrust[before, 0, 2] > 0)
    assert np.all(trace.thrust[after, 0, 2] == 0.0)
    assert np.all(trace.thrust[after, 1:] > 0)  # the other drones' rotors are untouched
    flown = res.faults["flown"][0]
    assert flown["outcome"] == "fell" and flown["time"] > 1.0, flown
    assert res.success, res.detail
    assert res.arrival_times[0] is None and all(a is not None for a in res.arrival_times[1:])
    assert res.faults["healthy"] == [1, 2, 3] and res.faults["healthy_arrived"] == 3
    assert res.mission_time == res.faults["healthy_time"] == max(res.arrival_times[1:])


def test_a_silent_drone_publishes_nothing_during_its_silence_and_keeps_planning() -> None:
    fault = {"drone": 0, "kind": "silent", "at": 1.0, "duration": 1.5}
    res, log = commits_of(with_faults(base_task(4), fault))
    own = [t for i, t in log if i == 0]
    assert not [t for t in own if 1.0 <= t < 2.5]
    assert [t for t in own if t >= 2.5], "its link came back: it publishes again"
    assert [t for i, t in log if i != 0 and 1.0 <= t < 2.5], "the others go on publishing"
    assert res.faults["flown"][0]["unpublished"] > 0
    assert res.success and res.arrival_times[0] is not None, res.detail


def test_a_frozen_drone_stops_planning_and_holds_while_the_others_arrive() -> None:
    fault = {"drone": 0, "kind": "frozen", "at": 1.0}
    res, log = commits_of(with_faults(base_task(4), fault))
    assert not [t for i, t in log if i == 0 and t >= 1.0]
    free = run_mission(base_task(4))
    assert res.drones[0].replans < free.drones[0].replans
    assert res.faults["flown"][0]["outcome"] == "held"
    assert res.success and res.faults["healthy_arrived"] == 3, res.detail


def test_a_sensor_offset_displaces_its_drone_by_the_offset_only_while_it_lasts() -> None:
    offset = np.array([0.15, -0.1, 0.0])
    fault = {"drone": 2, "kind": "sensor", "at": 1.0, "mode": "offset",
             "offset": offset.tolist(), "duration": 1.5}  # fmt: skip
    keeper = Keeper()
    res = run_mission(with_faults(base_task(4), fault), watch=keeper)
    tr = keeper.trace
    err = tr.pos - tr.ref_pos  # (K, N, 3) m
    settled = (tr.time > 1.7) & (tr.time < 2.5)  # after the controller's transient
    np.testing.assert_allclose(err[settled, 2].mean(axis=0), -offset, atol=0.03)
    assert np.abs(err[tr.time < 1.0, 2]).max() < 0.02
    assert np.abs(err[tr.time > 3.5, 2]).max() < 0.03
    others = [0, 1, 3]
    assert np.abs(err[:, others]).max() < 0.05
    assert res.success, res.detail


def test_a_sensor_dropout_lets_its_drone_drift_from_its_reference() -> None:
    fault = {"drone": 1, "kind": "sensor", "at": 1.0, "mode": "dropout", "duration": 1.0}
    keeper = Keeper()
    run_mission(with_faults(base_task(1), fault), watch=keeper)
    tr = keeper.trace
    err = np.linalg.norm(tr.pos - tr.ref_pos, axis=2)  # (K, N) m
    assert err[tr.time < 1.0, 1].max() < 0.02
    assert err[(tr.time > 1.0) & (tr.time < 2.0), 1].max() > 0.1
    assert err[:, 0].max() < 0.05


@pytest.mark.parametrize("kind", ["silent", "frozen"])
def test_healthy_drones_keep_d_min_from_a_silent_or_frozen_drone(kind: str) -> None:
    # Six drones to their antipodes: the faulty one holds near the centre, in everyone's way.
    sc = with_faults(base_task(5), {"drone": 0, "kind": kind, "at": 1.6})
    res = run_mission(sc, check_invariant=True)
    f = res.faults
    assert f["flown"][0]["outcome"] == "held"
    assert res.invariant_violations == 0
    assert f["faulty_min_separation"] >= D_MIN - TRACKING, f
    assert f["healthy_min_separation"] >= D_MIN - TRACKING, f
    assert f["faulty_contacts"] == 0
    assert res.success and f["healthy_arrived"] == 5, res.detail


def test_a_lone_drone_that_falls_is_a_failed_result_not_an_exception() -> None:
    sc = with_faults(base_task(0), {"drone": 0, "kind": "rotor", "at": 0.5, "rotor": 0, "k": 0.0})
    res = run_mission(sc)
    assert not res.success and res.reason == "fault", (res.reason, res.detail)
    assert res.mission_time is None
    assert res.faults["flown"][0]["outcome"] == "fell"
    assert res.to_dict()["faults"] == res.faults


def test_results_without_faults_have_no_faults_entry() -> None:
    res = run_mission(base_task(0).with_options(deterministic_iterations=2))
    assert res.faults is None and "faults" not in res.to_dict()


def test_random_faults_are_reproducible_and_within_their_ranges() -> None:
    sc = base_task(5)
    draws = [random_fault(sc.starts, sc.goals, 2.0, seed) for seed in range(40)]
    assert draws == [random_fault(sc.starts, sc.goals, 2.0, seed) for seed in range(40)]
    assert {f.kind for f in draws} == set(FaultKind)
    assert len({f.drone for f in draws}) > 3
    for f in draws:
        assert 0.5 <= f.at <= 0.6 * 4.0 + 1e-9  # 8 m at 2 m/s: 4 s of straight flight
        if f.kind == FaultKind.ROTOR:
            assert 0 <= f.rotor < 4 and 0.0 <= f.k <= 1.0
    forced = random_fault(sc.starts, sc.goals, 2.0, 3, kind="frozen")
    assert forced.kind == FaultKind.FROZEN


def test_the_recording_marks_the_faulty_drone_from_the_time_of_its_fault(tmp_path: Path) -> None:
    sc = with_faults(base_task(1), {"drone": 1, "kind": "rotor", "at": 1.0, "rotor": 0, "k": 0.0})
    path = tmp_path / "fault.rrd"
    run_mission(sc, record_path=path)
    label = "Ellipsoids3D:labels"
    steps, times, _ = _temporal(path, f"/world/drones/{drone_entity(1)}/fault", label)
    assert len(steps) == 1 and times[0] == pytest.approx(1.0)
    _, _, labels = _temporal(path, f"/world/drones/{drone_entity(0)}/fault", label)
    assert labels == []
    _, _, texts = _temporal(path, "/events", "TextLog:text")
    assert any("[fault]" in str(t) and "struck" in str(t) for t in texts)
    out = _rrd_verify(path)
    assert out.returncode == 0, out.stderr
