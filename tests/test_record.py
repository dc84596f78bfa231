"""Trace buffers and Rerun recordings, read back from the file with rerun.chunk.RrdReader."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import rerun_cli
from rerun.chunk import RrdReader

from mjswarm.review.record import drone_entity, write_recording
from mjswarm.review.trace import (
    EventRecord,
    MissionTrace,
    PlanRecord,
    TraceBuffer,
    synthetic_trace,
)

RERUN_BIN = str(Path(rerun_cli.__file__).parent / "rerun")  # the CLI shipped in rerun-sdk
N_DRONES = 4


def _buffer(n: int = 3, rate_hz: float = 100.0, capacity: int = 1024) -> TraceBuffer:
    starts = np.stack([np.arange(n, dtype=float), np.zeros(n), np.full(n, 1.5)], axis=1)
    goals = starts + np.array([0.0, 5.0, 0.0])
    return TraceBuffer("t", starts, goals, np.zeros(n, int), [], 0.4, 0.1, rate_hz, capacity)


def _sample(rng: np.random.Generator, n: int) -> dict:
    return {
        "pos": rng.standard_normal((n, 3)),
        "quat": rng.standard_normal((n, 4)),
        "vel": rng.standard_normal((n, 3)),
        "thrust": rng.standard_normal((n, 4)),
        "ref_pos": rng.standard_normal((n, 3)),
        "min_separation": float(rng.random()),
    }


def _rrd_verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [RERUN_BIN, "rrd", "verify", str(path)], capture_output=True, text=True, check=False
    )


def _temporal(path: Path, entity: str, component: str) -> tuple[np.ndarray, np.ndarray, list]:
    """(steps, sim_time s, values) of every temporal row of `entity`'s `component`, by step."""
    steps, times, values = [], [], []
    for chunk in RrdReader(path).stream().filter(content=entity, is_static=False).to_chunks():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        steps.append(batch.column("step").to_numpy())
        times.append(batch.column("sim_time").cast("int64").to_numpy() * 1e-9)
        values += batch.column(component).to_pylist()
    if not steps:
        return np.zeros(0, np.int64), np.zeros(0), []
    s, t = np.concatenate(steps), np.concatenate(times)
    order = np.argsort(s, kind="stable")
    return s[order], t[order], [values[j] for j in order]


def _static(path: Path, entity: str, component: str) -> list:
    for chunk in RrdReader(path).stream().filter(content=entity, is_static=True).to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == entity and component in batch.schema.names:
            return batch.column(component).to_pylist()
    raise AssertionError(f"no static {component} at {entity}")


@pytest.fixture(scope="module")
def mission() -> tuple[MissionTrace, dict]:
    trace = synthetic_trace(n_drones=N_DRONES, duration=10.0, rate_hz=100.0, seed=3)
    arrivals = {e.drone: e.time for e in trace.events if e.kind == "arrival"}
    result = {
        "success": True,
        "mission_time": max(arrivals.values()),
        "arrival_times": [arrivals[i] for i in range(N_DRONES)],
        "min_separation": float(trace.min_separation.min()),
        "failure": None,
    }
    return trace, result


@pytest.fixture(scope="module")
def rrd(mission: tuple[MissionTrace, dict], tmp_path_factory: pytest.TempPathFactory) -> Path:
    trace, result = mission
    return write_recording(tmp_path_factory.mktemp("rec") / "sub" / "mission.rrd", trace, result)


# --- TraceBuffer --------------------------------------------------------------------------------


def test_buffer_growth_beyond_capacity_keeps_data_exact() -> None:
    rng = np.random.default_rng(0)
    buf = _buffer(n=3, capacity=2)
    samples = [_sample(rng, 3) for _ in range(37)]
    for k, s in enumerate(samples):
        buf.append(0.01 * k, 5 * k, **s)
    assert buf.capacity >= 37 > 2
    tr = buf.finish()
    assert tr.n_samples == 37
    np.testing.assert_array_equal(tr.time, 0.01 * np.arange(37))
    np.testing.assert_array_equal(tr.step, 5 * np.arange(37))
    for field in ("pos", "quat", "vel", "thrust", "ref_pos"):
        np.testing.assert_array_equal(getattr(tr, field), np.stack([s[field] for s in samples]))
    np.testing.assert_array_equal(tr.min_separation, [s["min_separation"] for s in samples])


def test_buffer_append_copies_its_inputs() -> None:
    rng = np.random.default_rng(1)
    buf = _buffer(n=2)
    s = _sample(rng, 2)
    buf.append(0.0, 0, **s)
    kept = s["pos"].copy()
    s["pos"][:] = 99.0
    np.testing.assert_array_equal(buf.finish().pos[0], kept)


def test_finish_leaves_the_buffer_usable() -> None:
    rng = np.random.default_rng(2)
    buf = _buffer(n=2, capacity=1)
    buf.append(0.0, 0, **_sample(rng, 2))
    first = buf.finish()
    buf.append(0.01, 5, **_sample(rng, 2))
    assert first.n_samples == 1 and buf.finish().n_samples == 2


@pytest.mark.parametrize("rate_hz", [100.0, 50.0, 30.0, 500.0])
def test_due_samples_a_500hz_loop_at_the_configured_rate(rate_hz: float) -> None:
    rng = np.random.default_rng(0)
    buf = _buffer(n=1, rate_hz=rate_hz)
    dt, duration = 1.0 / 500.0, 3.0
    for step in range(int(round(duration / dt)) + 1):
        t = step * dt
        if buf.due(t):
            buf.append(t, step, **_sample(rng, 1))
            assert not buf.due(t), "a sample is due once per recording period"
    times = buf.finish().time
    assert len(times) == math.floor(duration * rate_hz + 1e-9) + 1
    gaps = np.diff(times)
    assert np.all(gaps > 1.0 / rate_hz - dt - 1e-9) and np.all(gaps < 1.0 / rate_hz + dt + 1e-9)
    # each sample is the first physics step at or after its grid time k / rate_hz
    grid = np.arange(len(times)) / rate_hz
    assert np.all(times >= grid - 1e-9) and np.all(times < grid + dt - 1e-9)


@pytest.mark.parametrize("arg", ["pos", "quat", "vel", "thrust", "ref_pos"])
def test_append_rejects_wrong_shapes_naming_the_argument(arg: str) -> None:
    rng = np.random.default_rng(0)
    s = _sample(rng, 3)
    s[arg] = s[arg][:2]
    with pytest.raises(ValueError, match=arg):
        _buffer(n=3).append(0.0, 0, **s)


def test_append_rejects_time_going_backwards() -> None:
    rng = np.random.default_rng(0)
    buf = _buffer(n=1)
    buf.append(1.0, 500, **_sample(rng, 1))
    with pytest.raises(ValueError, match="time"):
        buf.append(0.5, 250, **_sample(rng, 1))


@pytest.mark.parametrize(
    ("kwargs", "arg"),
    [
        ({"starts": np.zeros((2, 2))}, "starts"),
        ({"goals": np.zeros((3, 3))}, "goals"),
        ({"tasks": [0.5, 1.0]}, "tasks"),
        ({"d_min": 0.0}, "d_min"),
        ({"collision_size": math.nan}, "collision_size"),
        ({"rate_hz": -1.0}, "rate_hz"),
        ({"crossings": [(0, 7, np.zeros(2))]}, "crossings"),
    ],
)
def test_buffer_rejects_bad_scene_naming_the_argument(kwargs: dict, arg: str) -> None:
    base = {
        "name": "x",
        "starts": np.zeros((2, 3)),
        "goals": np.ones((2, 3)),
        "tasks": np.zeros(2, int),
        "crossings": [],
        "d_min": 0.4,
        "collision_size": 0.1,
    }
    with pytest.raises(ValueError, match=arg):
        TraceBuffer(**(base | kwargs))


def test_records_reject_bad_fields() -> None:
    with pytest.raises(ValueError, match="kind"):
        EventRecord(1.0, 0, "landing", "x")
    with pytest.raises(ValueError, match="points"):
        PlanRecord(1.0, 0, np.zeros((4, 2)), 1, 1, 0.01, False, "ok")
    buf = _buffer(n=2)
    with pytest.raises(ValueError, match="drone"):
        buf.add_plan(PlanRecord(1.0, 2, np.zeros((4, 3)), 1, 1, 0.01, False, "ok"))
    with pytest.raises(ValueError, match="drone"):
        buf.add_event(EventRecord(1.0, 5, "arrival", "x"))


# --- recording ----------------------------------------------------------------------------------


def test_recording_passes_rrd_verify(rrd: Path) -> None:
    proc = _rrd_verify(rrd)
    assert proc.returncode == 0, proc.stderr


def test_rrd_verify_rejects_a_truncated_file(rrd: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])
    assert _rrd_verify(cut).returncode != 0


def test_recording_has_the_expected_entities(rrd: Path) -> None:
    paths = set(RrdReader(rrd).stream().collect().schema().entity_paths())
    expected = {
        "/world/floor",
        "/world/starts",
        "/world/goals",
        "/world/paths",
        "/world/crossings",
        "/events",
        "/mission/result",
        "/mission/scenario",
        "/plots/separation/min",
        "/plots/separation/d_min",
        "/plots/planner/rejected_total",
    }
    for i in range(N_DRONES):
        d = drone_entity(i)
        expected |= {f"/world/drones/{d}", f"/world/drones/{d}/body", f"/world/flown/{d}"}
        expected |= {f"/world/plans/{d}", f"/plots/thrust/{d}", f"/plots/speed/{d}"}
        expected |= {f"/plots/distance_to_goal/{d}", f"/plots/tracking_error/{d}"}
        expected |= {f"/plots/planner/iterations/{d}", f"/plots/planner/cpu_time_ms/{d}"}
    assert expected <= paths, sorted(expected - paths)


def test_recording_contains_a_default_blueprint(rrd: Path) -> None:
    assert len(RrdReader(rrd).blueprints()) == 1


def test_default_blueprint_opens_on_the_sim_time_timeline(rrd: Path) -> None:
    reader = RrdReader(rrd)
    timelines, column = [], "TimePanelBlueprint:timeline"
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/time_panel" and column in batch.schema.names:
            timelines += batch.column(column).to_pylist()
    assert timelines == [["sim_time"]]


def test_per_sample_series_have_one_row_per_recorded_sample(rrd: Path, mission) -> None:
    trace, _ = mission
    entities = [("/plots/separation/min", "Scalars:scalars")]
    for i in range(N_DRONES):
        d = drone_entity(i)
        entities += [(f"/world/drones/{d}", "Transform3D:translation")]
        entities += [(f"/plots/{g}/{d}", "Scalars:scalars") for g in ("speed", "distance_to_goal")]
    for entity, component in entities:
        steps, times, _ = _temporal(rrd, entity, component)
        np.testing.assert_array_equal(steps, trace.step, err_msg=entity)
        np.testing.assert_allclose(times, trace.time, atol=1e-9, err_msg=entity)


def test_min_separation_series_equals_the_trace(rrd: Path, mission) -> None:
    trace, result = mission
    _, _, values = _temporal(rrd, "/plots/separation/min", "Scalars:scalars")
    series = np.array([v[0] for v in values])
    np.testing.assert_array_equal(series, trace.min_separation)
    assert series.min() == result["min_separation"]


def test_drone_poses_are_translation_and_xyzw_quaternion(rrd: Path, mission) -> None:
    trace, _ = mission
    i = 2
    ent = f"/world/drones/{drone_entity(i)}"
    _, _, trans = _temporal(rrd, ent, "Transform3D:translation")
    _, _, quat = _temporal(rrd, ent, "Transform3D:quaternion")
    np.testing.assert_allclose(np.array(trans)[:, 0], trace.pos[:, i], atol=1e-5)
    wxyz = trace.quat[:, i]
    np.testing.assert_allclose(np.array(quat)[:, 0], wxyz[:, [1, 2, 3, 0]], atol=1e-6)


def test_thrust_has_four_rotors_per_row(rrd: Path, mission) -> None:
    trace, _ = mission
    _, _, values = _temporal(rrd, f"/plots/thrust/{drone_entity(1)}", "Scalars:scalars")
    np.testing.assert_allclose(np.array(values), trace.thrust[:, 1], rtol=0, atol=0)


def test_committed_plans_are_line_strips_at_their_commit_times(rrd: Path, mission) -> None:
    trace, _ = mission
    for i in range(N_DRONES):
        mine = [p for p in trace.plans if p.drone == i and not p.rejected]
        mine.sort(key=lambda p: p.time)
        steps, times, strips = _temporal(
            rrd, f"/world/plans/{drone_entity(i)}", "LineStrips3D:strips"
        )
        assert len(strips) == len(mine) > 0
        np.testing.assert_array_equal(steps, [p.step for p in mine])
        np.testing.assert_allclose(times, [p.time for p in mine], atol=1e-9)
        for got, plan in zip(strips, mine, strict=True):
            np.testing.assert_allclose(np.array(got[0]), plan.points, atol=1e-5)
    n_rejected = sum(p.rejected for p in trace.plans)
    _, _, total = _temporal(rrd, "/plots/planner/rejected_total", "Scalars:scalars")
    assert n_rejected > 0 and max(v[0] for v in total) == n_rejected


def test_event_log_has_the_arrival_of_every_drone(rrd: Path, mission) -> None:
    trace, result = mission
    _, times, texts = _temporal(rrd, "/events", "TextLog:text")
    _, _, levels = _temporal(rrd, "/events", "TextLog:level")
    assert len(texts) == len(trace.events)
    arrivals = {}
    for t, (text,) in zip(times, texts, strict=True):
        if text.startswith("[arrival]"):
            arrivals[text.split()[1].rstrip(":")] = t
    assert set(arrivals) == {drone_entity(i) for i in range(N_DRONES)}
    for i in range(N_DRONES):
        assert arrivals[drone_entity(i)] == pytest.approx(result["arrival_times"][i], abs=1e-9)
    assert any(lv == ["WARN"] for lv in levels)  # rejected plans / resync are warnings


def test_mission_result_is_stored_as_static_json(rrd: Path, mission) -> None:
    _, result = mission
    ((doc,),) = _static(rrd, "/mission/result", "TextDocument:text")
    body = doc.split("```json\n", 1)[1].rsplit("\n```", 1)[0]
    assert json.loads(body) == result


def test_rewriting_the_same_mission_gives_the_same_data(rrd: Path, mission, tmp_path: Path) -> None:
    trace, result = mission
    again = write_recording(tmp_path / "again.rrd", trace, result)
    proc = subprocess.run(
        [RERUN_BIN, "rrd", "compare", str(rrd), str(again)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert (
        RrdReader(again).recordings()[0].recording_id == RrdReader(rrd).recordings()[0].recording_id
    )


def test_single_drone_mission_records_and_verifies(tmp_path: Path) -> None:
    trace = synthetic_trace(n_drones=1, duration=2.0)
    assert np.isinf(trace.min_separation).all()
    path = write_recording(tmp_path / "one.rrd", trace, {"success": True})
    assert _rrd_verify(path).returncode == 0
    _, _, values = _temporal(path, "/plots/separation/min", "Scalars:scalars")
    assert len(values) == trace.n_samples and all(math.isnan(v[0]) for v in values)


def test_write_recording_rejects_bad_input(mission, tmp_path: Path) -> None:
    trace, _ = mission
    with pytest.raises(ValueError, match="trace"):
        write_recording(tmp_path / "x.rrd", {"not": "a trace"}, {})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="result"):
        write_recording(tmp_path / "x.rrd", trace, {"bad": object()})


def test_events_without_a_step_get_the_physics_step_of_their_time(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    buf = _buffer(n=2)
    for k in range(11):  # 100 Hz samples of a 500 Hz loop: step = 5 k
        buf.append(0.01 * k, 5 * k, **_sample(rng, 2))
    buf.add_event(EventRecord(0.052, 1, "failure", "collision with d00"))  # no step given
    buf.add_event(EventRecord(0.03, None, "info", "explicit", step=14))
    path = write_recording(tmp_path / "ev.rrd", buf.finish(), {"success": False})
    steps, times, texts = _temporal(path, "/events", "TextLog:text")
    _, _, levels = _temporal(path, "/events", "TextLog:level")
    assert list(steps) == [14, 26]
    np.testing.assert_allclose(times, [0.03, 0.052], atol=1e-9)
    assert texts[1] == ["[failure] d01: collision with d00"] and levels[1] == ["ERROR"]
