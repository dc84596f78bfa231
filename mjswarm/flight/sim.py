"""The flight API: a swarm of N drones stepped at 500 Hz under the SE(3) controller.

``Swarm(starts)`` composes and compiles the scene, then each ``step(ref)`` runs the vectorised
controller on the current state and advances the physics by exactly one ``mujoco.mj_step``
(2 ms, RK4). State is read through zero-copy views of ``data.qpos``/``data.qvel``. The scene is
the lean simulation scene of :mod:`mjswarm.flight.scene` (wrench actuation): ``data.ctrl`` holds
each drone's [T, Mx, My, Mz] = A f for the commanded rotor thrusts f. Later parts
(the mission loop, recording) use ``state()``, ``contacts()``, ``last_thrusts`` and
``warnings()``; ``model`` and ``data`` are the raw MuJoCo objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mjswarm.flight.control import Gains, Reference, SE3Controller
from mjswarm.flight.scene import (
    DRONE_PREFIX,
    FLOOR_NAME,
    WRENCH_ACTUATORS,
    build_scene,
    check_starts,
    compile_scene,
)
from mjswarm.flight.vehicle import VehicleParams, default_vehicle

if TYPE_CHECKING:
    from mjswarm.flight.disturbances import Disturbances

_BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)
_BAD_STATE_INDEX = tuple(int(w) for w in _BAD_STATE_WARNINGS)  # into data.warning.number


@dataclass(frozen=True)
class SwarmState:
    """Snapshot of all drones' states (copies, safe to keep)."""

    pos: np.ndarray  # (N, 3) m world
    vel: np.ndarray  # (N, 3) m/s world
    quat: np.ndarray  # (N, 4) w, x, y, z (MuJoCo order), body → world
    omega: np.ndarray  # (N, 3) rad/s body frame


class Swarm:
    """N drones in one MuJoCo model, flown by one vectorised SE(3) controller.

    Args:
        starts: (N, 3) m start positions; the drones start at rest and level.
        vehicle: parameters; default the bundled cf2.
        gains: controller gains; default the DESIGN §3 starting gains.
        motor_lag: first-order rotor lag (τ = vehicle.motor_tau); rotors start at hover thrust.
        feedforward: feed Ωd and Ω̇d forward from the reference jerk and snap.
        yaws: (N,) rad start headings; default 0.
        visual: include the drones' visual geoms (only for viewing ``model`` in MuJoCo's viewer;
            the physics is the same, each step a little slower).
        disturbances: what the controller sees and the external forces of each step
            (:mod:`mjswarm.flight.disturbances`); None (default) is the undisturbed physics.

    Faults (:mod:`mjswarm.mission.faults`) act through two attributes, None unless a fault is on:
    ``rotor_scale`` (N, 4), the factor of each commanded rotor thrust that the rotor gives, and
    ``observer``, a function of the (N, 3) m positions and (N, 3) m/s velocities the controller
    would see that returns what it sees instead.
    """

    def __init__(
        self,
        starts: np.ndarray,
        vehicle: VehicleParams | None = None,
        gains: Gains | None = None,
        motor_lag: bool = False,
        feedforward: bool = True,
        yaws: np.ndarray | None = None,
        visual: bool = False,
        disturbances: Disturbances | None = None,
    ) -> None:
        pos, yaw = check_starts(starts, yaws)
        self.vehicle = default_vehicle() if vehicle is None else vehicle
        self.n: int = pos.shape[0]
        self.mjcf_root = build_scene(pos, yaw, self.vehicle, motor_lag=motor_lag, visual=visual)
        self.model: mujoco.MjModel = compile_scene(self.mjcf_root)
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self.dt: float = float(self.model.opt.timestep)
        self.steps: int = 0
        self.motor_lag = bool(motor_lag)
        self.controller = SE3Controller(self.n, self.vehicle, gains, feedforward)
        self._index_model()
        self.disturbances = disturbances
        self.rotor_scale: np.ndarray | None = None  # (N, 4) thrust factor per rotor (faults)
        self.observer: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None
        self.observer = None  # the controller's view of the state under a sensor fault
        n = self.n
        qpos = self.data.qpos.reshape(n, 7)
        qvel = self.data.qvel.reshape(n, 6)
        self._pos, self._quat = qpos[:, 0:3], qpos[:, 3:7]
        # (mjNWARNING,) MuJoCo's warning counters, a view: read per step without a lookup
        self.warning_counters = self.data.warning.number
        self.bad_warnings = np.array(_BAD_STATE_INDEX)  # the counters that mean a bad state
        self._vel, self._omega = qvel[:, 0:3], qvel[:, 3:6]
        # The current state as views of MuJoCo's arrays: every step changes it; state() copies.
        self.live_state = SwarmState(self._pos, self._vel, self._quat, self._omega)
        self._ctrl = self.data.ctrl.reshape(n, 4)  # (N, 4) [T, Mx, My, Mz] per drone
        b0 = int(self._bodies[0])
        self._xfrc = self.data.xfrc_applied[b0 : b0 + n]  # (N, 6) N, N·m world, a view
        assert np.array_equal(self._bodies, np.arange(b0, b0 + n))
        assert np.shares_memory(self._ctrl, self.data.ctrl)
        self._alloc_t = np.ascontiguousarray(self.vehicle.allocation.T)  # f row → wrench row
        self._thrusts = np.full((n, 4), self.vehicle.hover_thrust)
        np.matmul(self._thrusts, self._alloc_t, out=self._ctrl)
        if self.motor_lag:
            self.data.act[:] = self.data.ctrl
        mujoco.mj_forward(self.model, self.data)

    def _index_model(self) -> None:
        """Check the qpos/qvel/ctrl layout is drone-major and map geoms to drones."""
        m, n = self.model, self.n
        if m.nq != 7 * n or m.nv != 6 * n or m.nu != 4 * n:
            raise RuntimeError(f"scene layout: unexpected nq={m.nq}, nv={m.nv}, nu={m.nu}")
        root_to_drone = np.full(m.nbody, -1, dtype=np.int64)
        bodies: list[int] = []
        for i in range(n):
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{DRONE_PREFIX}{i}/")
            jnt = m.body_jntadr[body]
            if body < 0 or m.jnt_qposadr[jnt] != 7 * i or m.jnt_dofadr[jnt] != 6 * i:
                raise RuntimeError(f"scene layout: drone {i} state is not at its drone-major slot")
            root_to_drone[body] = i
            bodies.append(body)
        self._bodies = np.array(bodies)  # (N,) body id of each drone
        for a in range(m.nu):
            want = f"{DRONE_PREFIX}{a // 4}/{WRENCH_ACTUATORS[a % 4]}"
            if m.actuator(a).name != want:
                raise RuntimeError(
                    f"scene layout: actuator {a} is {m.actuator(a).name}, not {want}"
                )
        self._geom_drone = root_to_drone[m.body_rootid[m.geom_bodyid]]  # (ngeom,), -1 = world
        self._floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_NAME)

    @property
    def time(self) -> float:
        """Simulation time, s."""
        return float(self.data.time)

    @property
    def last_thrusts(self) -> np.ndarray:
        """Rotor thrusts commanded by the last step (N, 4) N, M1..M4 (hover before any step)."""
        return self._thrusts.copy()

    def rotor_thrusts(self) -> np.ndarray:
        """Rotor thrusts acting now (N, 4) N: commanded ones, or the lagged ones with motor lag."""
        if not self.motor_lag:
            return self._thrusts
        return self.data.act.reshape(self.n, 4) @ self.vehicle.allocation_inv.T

    def state(self) -> SwarmState:
        """Copy of the current state of all drones."""
        return SwarmState(
            pos=self._pos.copy(),
            vel=self._vel.copy(),
            quat=self._quat.copy(),
            omega=self._omega.copy(),
        )

    def step(self, ref: Reference) -> np.ndarray:
        """Run the controller on the current state, then one physics step (``dt``).

        Args:
            ref: desired flat outputs for all N drones at the current time.

        Returns:
            (N, 4) N rotor thrusts commanded for this step.
        """
        if not isinstance(ref, Reference):
            raise ValueError(f"ref: expected a Reference, got {type(ref).__name__}")
        env = self.disturbances
        pos, vel = (self._pos, self._vel) if env is None else env.observe(self._pos, self._vel)
        if self.observer is not None:
            pos, vel = self.observer(pos, vel)
        thrusts = self.controller(pos, vel, self._quat, self._omega, ref)
        if self.rotor_scale is not None:
            thrusts = thrusts * self.rotor_scale  # what faulty rotors give of the command
        np.matmul(thrusts, self._alloc_t, out=self._ctrl)  # rotor thrusts → body wrench
        self._thrusts = thrusts
        if env is not None:
            env.apply(self._xfrc, self._pos, self._vel, self._quat, self.rotor_thrusts())
        mujoco.mj_step(self.model, self.data)
        self.steps += 1
        return thrusts

    def disable_contacts(self, i: int) -> None:
        """Drone i's geoms collide with nothing from now on (a wreck taken out of the scene)."""
        geoms = np.flatnonzero(self._geom_drone == i)
        self.model.geom_contype[geoms] = 0
        self.model.geom_conaffinity[geoms] = 0

    def contacts(self) -> tuple[list[tuple[int, int]], list[int]]:
        """Contacts found in the last step's collision pass.

        Returns:
            (sorted drone pairs (i, j) with i < j in contact, sorted drones touching the floor).
        """
        ncon = self.data.ncon
        if ncon == 0:
            return [], []
        geoms = self.data.contact.geom[:ncon]
        drones = self._geom_drone[geoms]  # (ncon, 2), -1 for world geoms
        pairs: set[tuple[int, int]] = set()
        floor: set[int] = set()
        for (g1, g2), (d1, d2) in zip(geoms.tolist(), drones.tolist(), strict=True):
            if d1 >= 0 and d2 >= 0 and d1 != d2:
                pairs.add((min(d1, d2), max(d1, d2)))
            elif d1 >= 0 and g2 == self._floor_geom:
                floor.add(d1)
            elif d2 >= 0 and g1 == self._floor_geom:
                floor.add(d2)
        return sorted(pairs), sorted(floor)

    def warnings(self) -> bool:
        """True if MuJoCo flagged an unstable or non-finite state since the start."""
        if self.flagged():
            return True
        return not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())

    def flagged(self) -> bool:
        """True if MuJoCo raised one of its bad-state warnings since the start (counters only)."""
        number = self.warning_counters
        return any(number[w] for w in _BAD_STATE_INDEX)  # a few scalar reads, once per step

    def warning_messages(self) -> list[str]:
        """Names and counts of the MuJoCo warnings raised so far (for failure reasons)."""
        out = []
        for w in range(mujoco.mjtWarning.mjNWARNING):
            count = self.data.warning[w].number
            if count:
                out.append(f"{mujoco.mjtWarning(w).name} x{count}")
        return out
