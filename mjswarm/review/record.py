"""Rerun recording of a mission: one `.rrd` file a reviewer opens with `rerun FILE`.

`write_recording` turns a `MissionTrace` (collected during the mission by a `TraceBuffer`) and the
mission result into a complete, self-contained file. Everything is written column-wise with
`send_columns` (one call per entity, never one `log` per step) on an explicit
`rr.RecordingStream`; the wall-clock `log_time`/`log_tick` timelines are off and the recording id is
derived from the content, so the same mission gives the same file.

Timelines: `sim_time` (duration, s) and `step` (sequence, physics step index); the default blueprint
opens the recording on `sim_time`.

Entity tree (N drones, `dNN` = zero-padded drone index)::

    world/floor, world/starts, world/goals, world/paths, world/crossings   static scene
    world/drones/dNN            Transform3D per sample (quaternion x, y, z, w)
    world/drones/dNN/body|arms|d_min   static body box, rotor arms, d_min/2 sphere
    world/flown/dNN             static line strip of the flown path
    world/plans/dNN             committed plans, one line strip per commit time
    world/rejected/dNN          plans discarded by the commit check
    plots/separation/{min,d_min,contact}     swarm separation against d_min, m
    plots/distance_to_goal/dNN, plots/speed/dNN, plots/tracking_error/dNN   m, m/s, m
    plots/thrust/dNN            four series, N per rotor
    plots/planner/{iterations,accepted,compute_ms,cpu_time_ms}/dNN, plots/planner/rejected_total
    events                      text log: arrivals, rejected plans, resyncs, failures, faults
    world/drones/dNN/fault      with faults: a red shell on a faulty drone from its fault's time
    world/wind, world/downwash/dNN   with an environment: wind arrow (1 m per m/s) above the
                                scene, downwash arrows at the drones (DOWNWASH_ARROW m per N)
    plots/environment/{wind,downwash/dNN,force/dNN}   m/s (x, y, z); N (z); N (x, y, z)
    mission/result, mission/scenario   static text documents (JSON / markdown)
"""

from __future__ import annotations

import hashlib
import json
import math
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mjswarm.review.trace import EventKind, MissionTrace

__all__ = ["APPLICATION_ID", "drone_entity", "recording_blueprint", "write_recording"]

APPLICATION_ID = "mjswarm"
_LEVELS = {
    EventKind.ARRIVAL: "INFO",
    EventKind.REJECTED_PLAN: "WARN",
    EventKind.RESYNC: "WARN",
    EventKind.DETOUR: "INFO",
    EventKind.FAILURE: "ERROR",
    EventKind.FAULT: "WARN",
    EventKind.INFO: "DEBUG",
}
_RED = (230, 40, 40, 255)
_FLOOR_GREY = (120, 120, 120, 255)
_FLOOR_MARGIN = 1.5  # m of floor beyond the scene's extent
_CROSS_HALF = 0.25  # m, half-length of a crossing marker's bars
DOWNWASH_ARROW = 5.0  # m of arrow per N of downwash force
_WIND_ARROW_HEIGHT = 1.0  # m above the highest start/goal where the wind arrow starts


def drone_entity(i: int) -> str:
    """Name of drone i's leaf in every per-drone entity group (`d03`)."""
    return f"d{i:02d}"


def write_recording(path: str | Path, trace: MissionTrace, result: dict[str, Any]) -> Path:
    """Write `trace` and `result` (MissionResult.to_dict()) to a complete `.rrd` file at `path`.

    Args:
        path: output file; parent directories are created.
        trace: the mission's trace (`TraceBuffer.finish()`).
        result: the mission result as a JSON-serialisable dict, stored as static text.

    Returns:
        The path written. The file is closed and complete when this returns.

    Raises:
        ValueError: if `trace` or `result` have the wrong type, or `result` is not JSON data.
    """
    if not isinstance(trace, MissionTrace):
        raise ValueError(f"trace: expected a MissionTrace, got {type(trace).__name__}")
    if not isinstance(result, dict):
        raise ValueError(f"result: expected a dict (MissionResult.to_dict()), got {type(result)}")
    try:
        result_json = json.dumps(result, indent=2, sort_keys=True, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"result: not JSON-serialisable: {exc}") from None
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)

    rec = rr.RecordingStream(
        APPLICATION_ID, recording_id=_recording_id(trace, result_json), send_properties=False
    )
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(out, default_blueprint=recording_blueprint(trace))
    strict = rr.strict_mode()
    rr.set_strict_mode(True)  # a malformed column is our bug: raise, don't warn and drop it
    try:
        rec.send_recording_name(trace.name)
        _send_scene(rec, trace)
        _send_drones(rec, trace)
        _send_series(rec, trace)
        _send_plans(rec, trace)
        _send_events(rec, trace)
        _send_documents(rec, trace, result_json)
        if trace.environment is not None:
            _send_environment(rec, trace)
        if result.get("faults"):
            _send_faults(rec, trace, result["faults"]["flown"])
    finally:
        rr.set_strict_mode(strict)
        rec.flush()
        rec.disconnect()
    return out


def recording_blueprint(trace: MissionTrace) -> rrb.Blueprint:
    """Default layout: the 3D scene beside separation, distance-to-goal, planner plots, events."""
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin="plots/separation", name="separation vs d_min (m)"),
        rrb.TimeSeriesView(origin="plots/distance_to_goal", name="distance to goal (m)"),
        rrb.Tabs(
            rrb.TimeSeriesView(
                origin="plots/planner",
                contents=["$origin/iterations/**", "$origin/accepted/**"],
                name="CCP iterations (run, accepted)",
            ),
            rrb.TimeSeriesView(
                origin="plots/planner/compute_ms", name="compute charged per replan (ms)"
            ),
            rrb.TimeSeriesView(origin="plots/planner/cpu_time_ms", name="CPU time per replan (ms)"),
            rrb.TimeSeriesView(origin="plots/planner/rejected_total", name="rejected plans"),
            rrb.TimeSeriesView(origin="plots/speed", name="speed (m/s)"),
            rrb.TimeSeriesView(origin="plots/tracking_error", name="tracking error (m)"),
            rrb.TimeSeriesView(origin="plots/thrust", name="thrust (N per rotor)"),
            *_environment_views(trace),
        ),
        rrb.Tabs(
            rrb.TextLogView(origin="events", name="events"),
            rrb.TextDocumentView(origin="mission/result", name="result"),
            rrb.TextDocumentView(origin="mission/scenario", name="scenario"),
        ),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name=f"{trace.name}: 3D"),
            plots,
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline="sim_time"),  # opens on seconds, not steps
        collapse_panels=False,
    )


# ---------------------------------------------------------------------------------------------
# content


def _times(trace: MissionTrace) -> list[rr.TimeColumn]:
    return [
        rr.TimeColumn("sim_time", duration=np.asarray(trace.time, dtype=float)),
        rr.TimeColumn("step", sequence=np.asarray(trace.step, dtype=np.int64)),
    ]


def _event_times(trace: MissionTrace, times: np.ndarray, steps: list[int | None]) -> list:
    """Time columns for plans/events: explicit steps where given, else interpolated on the trace."""
    times = np.asarray(times, dtype=float)
    if trace.n_samples >= 2:
        guess = np.rint(np.interp(times, trace.time, trace.step.astype(float)))
    elif trace.n_samples == 1:
        guess = np.full(times.shape, float(trace.step[0]))
    else:
        guess = np.zeros(times.shape)
    seq = np.array([g if s is None else s for g, s in zip(guess, steps, strict=True)], np.int64)
    return [rr.TimeColumn("sim_time", duration=times), rr.TimeColumn("step", sequence=seq)]


def _palette(n: int) -> np.ndarray:
    """(n, 4) uint8 RGBA, well separated hues (golden-angle steps), deterministic."""
    hues = (np.arange(n) * 0.618033988749895) % 1.0
    rgb = np.stack([_hsv_to_rgb(h, 0.75, 0.95) for h in hues]) if n else np.zeros((0, 3))
    return np.concatenate([np.round(rgb * 255), np.full((n, 1), 255)], axis=1).astype(np.uint8)


def _hsv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i])


def _send_scene(rec: rr.RecordingStream, trace: MissionTrace) -> None:
    n = trace.n_drones
    colors = _palette(n)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    pts = np.concatenate([trace.starts, trace.goals], axis=0)
    lo, hi = pts[:, :2].min(axis=0) - _FLOOR_MARGIN, pts[:, :2].max(axis=0) + _FLOOR_MARGIN
    rec.log(
        "world/floor",
        rr.Boxes3D(
            centers=[[*(0.5 * (lo + hi)), -0.005]],
            sizes=[[*(hi - lo), 0.01]],
            colors=[_FLOOR_GREY],
            fill_mode="solid",
        ),
        static=True,
    )
    labels = [f"{drone_entity(i)} · task {int(trace.tasks[i])}" for i in range(n)]
    rec.log(
        "world/starts",
        rr.Points3D(trace.starts, colors=colors, radii=0.06, labels=labels),
        static=True,
    )
    rec.log(
        "world/goals",
        rr.Boxes3D(centers=trace.goals, half_sizes=np.full((n, 3), 0.06), colors=colors),
        static=True,
    )
    rec.log(
        "world/paths",
        rr.LineStrips3D(np.stack([trace.starts, trace.goals], axis=1), colors=colors, radii=0.01),
        static=True,
    )
    if trace.crossings:
        bars = []
        for i, j, p in trace.crossings:
            z = 0.5 * (trace.starts[i, 2] + trace.starts[j, 2]) if p.shape == (2,) else p[2]
            c = np.array([p[0], p[1], z])
            d = _CROSS_HALF * np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0]]) / math.sqrt(2.0)
            bars += [[c - d[0], c + d[0]], [c - d[1], c + d[1]]]
        rec.log(
            "world/crossings",
            rr.LineStrips3D(np.array(bars), colors=[_RED], radii=0.02),
            static=True,
        )


def _send_drones(rec: rr.RecordingStream, trace: MissionTrace) -> None:
    n, size = trace.n_drones, trace.collision_size
    colors = _palette(n)
    q_xyzw = trace.quat[..., [1, 2, 3, 0]]  # MuJoCo w,x,y,z -> Rerun x,y,z,w
    arm = 0.5 * size / math.sqrt(2.0)  # rotor at ±arm in x and y: tip-to-tip span = size
    arms = np.array([[[arm, arm, 0.0], [-arm, -arm, 0.0]], [[arm, -arm, 0.0], [-arm, arm, 0.0]]])
    rotors = np.array([[arm, arm, 0], [-arm, arm, 0], [-arm, -arm, 0], [arm, -arm, 0]], float)
    times = _times(trace)
    for i in range(n):
        ent = f"world/drones/{drone_entity(i)}"
        color = colors[i : i + 1]
        rec.log(
            f"{ent}/body",
            rr.Boxes3D(
                half_sizes=[[0.25 * size, 0.25 * size, 0.06 * size]],
                colors=color,
                fill_mode="solid",
            ),
            static=True,
        )
        rec.log(
            f"{ent}/arms",
            rr.LineStrips3D(arms, colors=color, radii=0.008),
            static=True,
        )
        rec.log(
            f"{ent}/rotors",
            rr.Points3D(rotors, colors=color, radii=0.15 * size),
            static=True,
        )
        rec.log(
            f"{ent}/d_min",
            rr.Ellipsoids3D(
                half_sizes=[[0.5 * trace.d_min] * 3],
                colors=[(*color[0, :3], 60)],
                fill_mode="majorwireframe",
            ),
            static=True,
        )
        if trace.n_samples:
            rec.send_columns(
                ent,
                indexes=times,
                columns=rr.Transform3D.columns(
                    translation=trace.pos[:, i], quaternion=q_xyzw[:, i]
                ),
            )
            rec.log(
                f"world/flown/{drone_entity(i)}",
                rr.LineStrips3D([trace.pos[:, i]], colors=color, radii=0.012),
                static=True,
            )


def _scalar_column(values: np.ndarray, width: int = 1) -> Any:
    """Scalars column of K rows with `width` series per row from (K,) or (K, width) values."""
    col = rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=float).reshape(-1))
    if width == 1:
        return col
    return col.partition(np.full(values.shape[0], width))


def _send_series(rec: rr.RecordingStream, trace: MissionTrace) -> None:
    n, k = trace.n_drones, trace.n_samples
    if k == 0:
        return
    colors = _palette(n)
    times = _times(trace)
    sep = np.where(np.isfinite(trace.min_separation), trace.min_separation, np.nan)
    rec.log(
        "plots/separation/min",
        rr.SeriesLines(names="min separation", colors=[(30, 30, 30)]),
        static=True,
    )
    rec.log("plots/separation/d_min", rr.SeriesLines(names="d_min", colors=[_RED]), static=True)
    rec.log(
        "plots/separation/contact",
        rr.SeriesLines(names="physical size", colors=[(150, 0, 0)]),
        static=True,
    )
    rec.send_columns("plots/separation/min", indexes=times, columns=_scalar_column(sep))
    rec.send_columns(
        "plots/separation/d_min", indexes=times, columns=_scalar_column(np.full(k, trace.d_min))
    )
    rec.send_columns(
        "plots/separation/contact",
        indexes=times,
        columns=_scalar_column(np.full(k, trace.collision_size)),
    )

    dist = np.linalg.norm(trace.pos - trace.goals[None], axis=2)  # (K, N) m
    speed = np.linalg.norm(trace.vel, axis=2)  # (K, N) m/s
    err = np.linalg.norm(trace.pos - trace.ref_pos, axis=2)  # (K, N) m
    for i in range(n):
        d = drone_entity(i)
        line = rr.SeriesLines(names=d, colors=colors[i : i + 1])
        for group, values in (
            ("distance_to_goal", dist),
            ("speed", speed),
            ("tracking_error", err),
        ):
            rec.log(f"plots/{group}/{d}", line, static=True)
            rec.send_columns(
                f"plots/{group}/{d}", indexes=times, columns=_scalar_column(values[:, i])
            )
        rec.log(
            f"plots/thrust/{d}",
            rr.SeriesLines(names=[f"{d} rotor {r + 1}" for r in range(4)]),
            static=True,
        )
        rec.send_columns(
            f"plots/thrust/{d}", indexes=times, columns=_scalar_column(trace.thrust[:, i], width=4)
        )


def _send_plans(rec: rr.RecordingStream, trace: MissionTrace) -> None:
    if not trace.plans:
        return
    colors = _palette(trace.n_drones)
    order = sorted(range(len(trace.plans)), key=lambda j: trace.plans[j].time)
    plans = [trace.plans[j] for j in order]
    # swarm-wide cumulative count of rejected plans, one row per replan
    rej_times = _event_times(trace, np.array([p.time for p in plans]), [p.step for p in plans])
    rec.log(
        "plots/planner/rejected_total",
        rr.SeriesLines(names="rejected plans (cumulative)", colors=[_RED]),
        static=True,
    )
    rec.send_columns(
        "plots/planner/rejected_total",
        indexes=rej_times,
        columns=_scalar_column(np.cumsum([p.rejected for p in plans])),
    )
    for i in range(trace.n_drones):
        mine = [p for p in plans if p.drone == i]
        if not mine:
            continue
        d = drone_entity(i)
        color = colors[i : i + 1]
        times = _event_times(trace, np.array([p.time for p in mine]), [p.step for p in mine])
        for group, values, name, marker in (
            ("iterations", [p.iterations for p in mine], f"{d} run", "circle"),
            ("accepted", [p.accepted for p in mine], f"{d} accepted", "cross"),
            ("cpu_time_ms", [1e3 * p.cpu_time for p in mine], d, "circle"),
            ("compute_ms", [1e3 * p.compute_time for p in mine], d, "circle"),
        ):
            rec.log(
                f"plots/planner/{group}/{d}",
                rr.SeriesPoints(names=name, colors=color, markers=marker, marker_sizes=3.0),
                static=True,
            )
            rec.send_columns(
                f"plots/planner/{group}/{d}",
                indexes=times,
                columns=_scalar_column(np.asarray(values, dtype=float)),
            )
        for ent, subset, col in (
            (f"world/plans/{d}", [p for p in mine if not p.rejected], color),
            (f"world/rejected/{d}", [p for p in mine if p.rejected], np.array([_RED], np.uint8)),
        ):
            if not subset:
                continue
            t = _event_times(trace, np.array([p.time for p in subset]), [p.step for p in subset])
            strips = rr.LineStrips3D.columns(strips=[p.points for p in subset])
            rec.log(ent, rr.LineStrips3D.from_fields(colors=col, radii=0.02), static=True)
            rec.send_columns(ent, indexes=t, columns=strips)


def _send_events(rec: rr.RecordingStream, trace: MissionTrace) -> None:
    if not trace.events:
        return
    events = sorted(trace.events, key=lambda e: e.time)
    texts = [
        f"[{e.kind}] " + ("" if e.drone is None else f"{drone_entity(e.drone)}: ") + e.text
        for e in events
    ]
    levels = [_LEVELS[EventKind(e.kind)] for e in events]
    times = _event_times(trace, np.array([e.time for e in events]), [e.step for e in events])
    rec.send_columns("events", indexes=times, columns=rr.TextLog.columns(text=texts, level=levels))


def _send_faults(rec: rr.RecordingStream, trace: MissionTrace, flown: list[dict]) -> None:
    """Mark each drone from the moment its fault struck: a red shell labelled with the fault."""
    for f in flown:
        if not f.get("struck"):
            continue
        at = float(f["at"])
        step = np.interp(at, trace.time, trace.step) if trace.n_samples else 0.0
        rec.set_time("sim_time", duration=at)
        rec.set_time("step", sequence=int(np.rint(step)))
        rec.log(
            f"world/drones/{drone_entity(int(f['drone']))}/fault",
            rr.Ellipsoids3D(
                half_sizes=[[0.6 * trace.d_min] * 3],
                colors=[_RED],
                fill_mode="majorwireframe",
                labels=[f"{f['kind']} fault: {f['outcome']}"],
                show_labels=True,
            ),
        )
    rec.reset_time()


def _send_documents(rec: rr.RecordingStream, trace: MissionTrace, result_json: str) -> None:
    rec.log(
        "mission/result",
        rr.TextDocument(f"```json\n{result_json}\n```", media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    lines = [
        f"# {trace.name}",
        "",
        f"- drones: {trace.n_drones}, d_min = {trace.d_min} m, "
        f"physical size = {trace.collision_size} m, recorded at {trace.rate_hz} Hz",
        f"- crossings of straight start→goal paths: {len(trace.crossings)}",
        "",
        "| drone | base task | start (m) | goal (m) |",
        "|---|---|---|---|",
    ]
    for i in range(trace.n_drones):
        s, g = trace.starts[i], trace.goals[i]
        lines.append(
            f"| {drone_entity(i)} | {int(trace.tasks[i])} | "
            f"({s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f}) | ({g[0]:.2f}, {g[1]:.2f}, {g[2]:.2f}) |"
        )
    rec.log(
        "mission/scenario",
        rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON data")


def _recording_id(trace: MissionTrace, result_json: str) -> str:
    """Content-derived UUID: the same mission gives the same file; different missions differ."""
    h = hashlib.sha256()
    h.update(trace.name.encode())
    h.update(result_json.encode())
    for arr in (trace.time, trace.pos, trace.quat):
        h.update(np.ascontiguousarray(arr).tobytes())
    return str(uuid.UUID(bytes=h.digest()[:16], version=4))


def _environment_views(trace: MissionTrace) -> list[Any]:
    """Blueprint views of the disturbances (none without an environment)."""
    if trace.environment is None:
        return []
    return [
        rrb.TimeSeriesView(origin="plots/environment/wind", name="wind (m/s)"),
        rrb.TimeSeriesView(origin="plots/environment/downwash", name="downwash (N)"),
        rrb.TimeSeriesView(origin="plots/environment/force", name="external force (N)"),
    ]


def _send_environment(rec: rr.RecordingStream, trace: MissionTrace) -> None:
    """Wind vector and per-drone downwash / total external force, at the trace's samples."""
    env = trace.environment
    assert env is not None
    k, n = env.time.shape[0], trace.n_drones
    if k == 0:
        return
    times = [
        rr.TimeColumn("sim_time", duration=np.asarray(env.time, dtype=float)),
        rr.TimeColumn("step", sequence=np.asarray(env.step, dtype=np.int64)),
    ]
    colors = _palette(n)
    rec.log("plots/environment/wind", rr.SeriesLines(names=["x", "y", "z"]), static=True)
    rec.send_columns(
        "plots/environment/wind", indexes=times, columns=_scalar_column(env.wind, width=3)
    )
    pts = np.concatenate([trace.starts, trace.goals], axis=0)
    top = np.array([*pts[:, :2].mean(axis=0), pts[:, 2].max() + _WIND_ARROW_HEIGHT])
    rec.send_columns(
        "world/wind",
        indexes=times,
        columns=rr.Arrows3D.columns(vectors=env.wind, origins=np.tile(top, (k, 1))),
    )
    same_grid = trace.n_samples == k and np.array_equal(trace.step, env.step)
    for i in range(n):
        d = drone_entity(i)
        line = rr.SeriesLines(names=d, colors=colors[i : i + 1])
        rec.log(f"plots/environment/downwash/{d}", line, static=True)
        rec.send_columns(
            f"plots/environment/downwash/{d}",
            indexes=times,
            columns=_scalar_column(env.downwash[:, i, 2]),
        )
        rec.log(
            f"plots/environment/force/{d}",
            rr.SeriesLines(names=[f"{d} {a}" for a in "xyz"]),
            static=True,
        )
        rec.send_columns(
            f"plots/environment/force/{d}",
            indexes=times,
            columns=_scalar_column(env.force[:, i], width=3),
        )
        if same_grid:
            rec.send_columns(
                f"world/downwash/{d}",
                indexes=times,
                columns=rr.Arrows3D.columns(
                    vectors=DOWNWASH_ARROW * env.downwash[:, i], origins=trace.pos[:, i]
                ),
            )
