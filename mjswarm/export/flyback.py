"""The export flown back in MuJoCo: every drone tracks its exported pieces, nothing replans.

The same vehicle, physics and SE(3) controller as the mission (:class:`mjswarm.flight.sim.Swarm`,
the scenario's motor lag and environment). The reference is what the Crazyflie's high-level
commander gives its controller: the float32 pieces evaluated by Horner (:func:`~.poly.evaluate32`)
once per commander period and held in between; after its last piece a drone holds the end. The
flight reports the minimum separation, arrivals at the goals and the worst tracking error; a
contact, crash or instability ends it early, as a result, not an exception.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from mjswarm.export.firmware import COMMANDER_PERIOD, SEPARATION_MARGIN
from mjswarm.export.poly import evaluate32
from mjswarm.flight.control import Reference
from mjswarm.flight.disturbances import disturbances_for
from mjswarm.flight.sim import Swarm, SwarmState
from mjswarm.mission import monitor
from mjswarm.mission.thresholds import ARRIVAL_RADIUS, ARRIVAL_SPEED, MAX_TILT_COS
from mjswarm.scenario import Scenario

SETTLE_TIME = 2.0  # s flown after the longest trajectory ends (the drones hold their ends)


@dataclass(frozen=True)
class Flyback:
    """Outcome of flying an export back (serialises with :meth:`to_dict`)."""

    min_separation: float  # m, smallest centre distance of any pair at any step (inf: one drone)
    d_min: float  # m, the scenario's separation bound
    arrivals: tuple[float | None, ...]  # s per drone: first time at its goal (None: never)
    final_distance: tuple[float, ...]  # m per drone, from its goal at the end
    max_tracking_error: float  # m, largest ‖p − p_ref‖ of any drone at any step
    sim_time: float  # s flown
    failure: str | None  # contact, crash or instability that ended the flight, else None

    @property
    def below_margin(self) -> bool:
        """Separation fell below d_min − SEPARATION_MARGIN: not safe to fly as it is."""
        return self.min_separation < self.d_min - SEPARATION_MARGIN

    @property
    def all_arrived(self) -> bool:
        """Every drone reached its goal and no failure ended the flight."""
        return self.failure is None and all(a is not None for a in self.arrivals)

    def to_dict(self) -> dict:
        """Plain JSON-ready mapping (infinite separation as None)."""
        out = asdict(self)
        out["arrivals"] = list(self.arrivals)
        out["final_distance"] = list(self.final_distance)
        if not math.isfinite(self.min_separation):
            out["min_separation"] = None
        out["below_margin"] = self.below_margin
        out["all_arrived"] = self.all_arrived
        return out


def warnings(fb: Flyback) -> list[str]:
    """One WARNING line per reason not to fly the export as it is (empty: none)."""
    out = []
    if fb.failure is not None:
        out.append(f"WARNING: the fly-back failed: {fb.failure}")
    if fb.below_margin:
        out.append(
            f"WARNING: separation {fb.min_separation:.3f} m fell below d_min − "
            f"{SEPARATION_MARGIN * 100:g} cm = {fb.d_min - SEPARATION_MARGIN:.3f} m: "
            "do not fly this export as it is"
        )
    missed = [i for i, a in enumerate(fb.arrivals) if a is None]
    if missed:
        out.append(f"WARNING: drone(s) {missed} did not reach their goals in the fly-back")
    return out


def commander_reference(rows: Sequence[np.ndarray], duration: float) -> np.ndarray:
    """(5, N, S, 3) position..snap of every drone at the S commander ticks of [0, duration] s."""
    ticks = np.arange(math.ceil(duration / COMMANDER_PERIOD) + 1) * COMMANDER_PERIOD
    return np.stack([evaluate32(r, ticks, 4) for r in rows], axis=1)


def fly_back(
    scenario: Scenario, rows: Sequence[np.ndarray], starts: np.ndarray | None = None
) -> Flyback:
    """Fly the float32 pieces ``rows`` (per drone, (K, 33)) from ``starts`` (N, 3) m.

    Args:
        scenario: goals, d_min, motor lag and environment of the flight.
        rows: per drone its pieces, time 0 = the start of the flight.
        starts: (N, 3) m where the drones start at rest (default the scenario's
            initial positions); the pieces should begin there.
    """
    n = scenario.n_drones
    if len(rows) != n:
        raise ValueError(f"rows: expected pieces for {n} drones, got {len(rows)}")
    pos0 = scenario.initial_positions() if starts is None else np.asarray(starts, dtype=float)
    duration = max(float(np.sum(r[:, 0], dtype=np.float64)) for r in rows) + SETTLE_TIME
    swarm = Swarm(pos0, motor_lag=scenario.sim.motor_lag)
    swarm.disturbances = disturbances_for(
        scenario.environment, n, swarm.vehicle, swarm.dt, scenario.sim.seed
    )
    per_tick = round(COMMANDER_PERIOD / swarm.dt)
    if not math.isclose(per_tick * swarm.dt, COMMANDER_PERIOD):
        raise ValueError(f"physics step {swarm.dt} s does not divide {COMMANDER_PERIOD} s")
    ref = commander_reference(rows, duration)  # (5, N, S, 3)
    goals = scenario.goals
    arrivals: list[float | None] = [None] * n
    min_sep, max_err, failure = math.inf, 0.0, None
    steps = (ref.shape[2] - 1) * per_tick
    state = swarm.state()
    for step in range(steps):
        tick = ref[:, :, step // per_tick]
        swarm.step(Reference(tick[0], tick[1], tick[2], tick[3], tick[4], np.zeros(n)))
        t = (step + 1) * swarm.dt
        state = swarm.state()
        sep, dist, speed, err = monitor.distances(state.pos, state.vel, goals, tick[0])
        min_sep, max_err = min(min_sep, sep), max(max_err, float(err.max()))
        for i in np.flatnonzero((dist <= ARRIVAL_RADIUS) & (speed <= ARRIVAL_SPEED)):
            if arrivals[i] is None:
                arrivals[i] = round(t, 6)
        failure = _failure(swarm, state, t)
        if failure is not None:
            break
    final = np.linalg.norm(state.pos - goals, axis=1)
    return Flyback(
        min_separation=float(min_sep),
        d_min=float(scenario.limits.d_min),
        arrivals=tuple(arrivals),
        final_distance=tuple(float(x) for x in final),
        max_tracking_error=max_err,
        sim_time=round(swarm.steps * swarm.dt, 6),
        failure=failure,
    )


def _failure(swarm: Swarm, state: SwarmState, t: float) -> str | None:
    """What ended the flight at ``t`` s (contact, crash, instability), else None."""
    finite, moving, tilted = monitor.health(state, MAX_TILT_COS)
    if not finite or not moving or swarm.flagged():
        return f"simulation instability at t={t:.2f} s"
    pairs, floor = swarm.contacts()
    if pairs:
        return f"drones {pairs[0][0]} and {pairs[0][1]} touched at t={t:.2f} s"
    if floor:
        return f"drone {floor[0]} hit the floor at t={t:.2f} s"
    if tilted >= 0:
        return f"drone {tilted} tilted beyond 90° at t={t:.2f} s"
    return None
