"""Compose N drones, a floor and lights into one MuJoCo model with dm_control.mjcf.

Each drone is the vehicle MJCF of :mod:`mjswarm.flight.vehicle`, attached to the world through an
attachment frame that carries the free joint (a free joint inside an attached model is rejected).
Collision filtering: drone collision boxes have contype = conaffinity = 1 and the floor has
contype = 0, conaffinity = 1, so only drone–drone and drone–floor pairs are ever checked; visual
geoms collide with nothing. Options (RK4, 2 ms) are set on the composed scene because a child's
options are dropped on attach.

Simulation scenes are lean by default, because the physics step is the hot loop:

- no visual geoms (``visual=False``): recordings are made with Rerun, not MuJoCo rendering;
- wrench actuation (``actuation="wrench"``): per drone one thrust actuator along body z at the
  centre of mass (site transmission) and three body-moment actuators on the free joint (joint
  transmission, exact because free-joint angular velocity is body-frame). Driven with
  ``ctrl = A f`` (A = ``vehicle.allocation``, f the rotor thrusts) this gives the same generalised
  force as the four rotor actuators, to round-off, in every RK4 stage: the rotors' site
  transmissions each need a 3×nv Jacobian per stage, O(N²) in the swarm size, and were most of
  the step time. A first-order motor lag is linear with one τ, so lagging the wrench equals
  lagging each rotor. ``actuation="rotors"`` keeps the vehicle's own ``m1``..``m4`` motors.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mjcf

from mjswarm.flight.vehicle import GRAVITY, VehicleParams, default_vehicle, vehicle_mjcf

TIMESTEP = 0.002  # s, one physics step per 500 Hz control tick
DRONE_PREFIX = "drone"  # drone i's elements are named "drone{i}/..."
FLOOR_NAME = "floor"
ACTUATIONS = ("wrench", "rotors")
WRENCH_ACTUATORS = ("thrust", "mx", "my", "mz")  # drone i's are "drone{i}/thrust", ...
COM_SITE = "com"  # site at each drone's centre of mass (thrust actuator of wrench actuation)


def check_starts(starts: object, yaws: object = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate start positions (N, 3) m and yaws (N,) rad; ValueError naming the argument."""
    try:
        pos = np.array(starts, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("starts: expected a numeric array of shape (N, 3)") from None
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"starts: expected shape (N, 3), got {pos.shape}")
    if pos.shape[0] == 0:
        raise ValueError("starts: empty swarm; expected at least one drone")
    if not np.isfinite(pos).all():
        raise ValueError("starts: contains non-finite values")
    n = pos.shape[0]
    if yaws is None:
        yaw = np.zeros(n)
    else:
        try:
            yaw = np.array(yaws, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"yaws: expected a numeric array of shape ({n},)") from None
        if yaw.shape != (n,):
            raise ValueError(f"yaws: expected shape ({n},), got {yaw.shape}")
        if not np.isfinite(yaw).all():
            raise ValueError("yaws: contains non-finite values")
    return pos, yaw


def build_scene(
    starts: np.ndarray,
    yaws: np.ndarray | None = None,
    vehicle: VehicleParams | None = None,
    motor_lag: bool = False,
    *,
    visual: bool = False,
    actuation: str = "wrench",
) -> mjcf.RootElement:
    """MJCF of N drones at rest, level, at ``starts``, plus floor and lights.

    Args:
        starts: (N, 3) m start positions of the drones' centres of mass.
        yaws: (N,) rad start headings; default 0.
        vehicle: parameters; default the bundled cf2.
        motor_lag: first-order rotor lag (τ = vehicle.motor_tau) instead of ideal motors.
        visual: include the drones' visual geoms (for viewing the scene in MuJoCo's viewer).
        actuation: ``"wrench"`` (default, fast): actuators ``drone{i}/thrust``, ``/mx``,
            ``/my``, ``/mz`` take [T N, Mx N·m, My N·m, Mz N·m] in the body frame;
            ``"rotors"``: actuators ``drone{i}/m1``..``m4`` take rotor thrusts in N.

    Returns:
        The composed dm_control MJCF root; drone i's elements are prefixed ``drone{i}/`` and its
        four actuators come in drone-major order.
    """
    pos, yaw = check_starts(starts, yaws)
    if actuation not in ACTUATIONS:
        raise ValueError(f"actuation: expected one of {ACTUATIONS}, got {actuation!r}")
    wrench = actuation == "wrench"
    v = default_vehicle() if vehicle is None else vehicle
    root = mjcf.RootElement(model=f"swarm{pos.shape[0]}")
    root.compiler.angle = "radian"
    root.option.integrator = "RK4"
    root.option.timestep = TIMESTEP
    root.option.gravity = [0.0, 0.0, -GRAVITY]
    root.visual.headlight.ambient = [0.4, 0.4, 0.4]
    root.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    root.visual.quality.shadowsize = 2048
    root.asset.add(
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        rgb1=[0.2, 0.3, 0.4],
        rgb2=[0.1, 0.2, 0.3],
        width=512,
        height=512,
        mark="edge",
        markrgb=[0.6, 0.6, 0.6],
    )
    grid = root.asset.add(
        "material", name="grid", texture="grid", texrepeat=[1, 1], texuniform=True
    )
    root.worldbody.add("light", name="sun", pos=[0, 0, 10], dir=[0, 0, -1], directional=True)
    root.worldbody.add(
        "geom",
        name=FLOOR_NAME,
        type="plane",
        size=[0, 0, 0.05],
        material=grid,
        contype=0,
        conaffinity=1,
    )
    drone_xml = vehicle_mjcf(
        v, free_joint=False, motor_lag=motor_lag, visual=visual, actuators=not wrench
    )
    for i in range(pos.shape[0]):
        drone = mjcf.from_xml_string(drone_xml)
        drone.model = f"{DRONE_PREFIX}{i}"
        frame = root.attach(drone)
        frame.pos = pos[i]
        frame.quat = [np.cos(yaw[i] / 2), 0.0, 0.0, np.sin(yaw[i] / 2)]
        joint = frame.add("freejoint")
        frame.add("inertial", pos=[0.0, 0.0, 0.0], mass=v.mass, diaginertia=list(v.inertia))
        if wrench:
            _add_wrench_actuators(drone, joint, v, motor_lag)
    return root


def _add_wrench_actuators(
    drone: mjcf.RootElement, joint: mjcf.Element, vehicle: VehicleParams, motor_lag: bool
) -> None:
    """Thrust along body z at the CoM site plus three body moments on the free joint."""
    site = drone.worldbody.add("site", name=COM_SITE, pos=[0.0, 0.0, 0.0], size=[0.004])
    gears = np.eye(6)[2:]  # rows: force z, moment x, y, z, in the body frame
    for name, gear in zip(WRENCH_ACTUATORS, gears, strict=True):
        target = {"site": site} if name == "thrust" else {"joint": joint}
        if motor_lag:
            drone.actuator.add(
                "general",
                name=name,
                gear=gear,
                dyntype="filterexact",
                dynprm=[vehicle.motor_tau],
                gainprm=[1.0],
                **target,
            )
        else:
            drone.actuator.add("motor", name=name, gear=gear, **target)


def compile_scene(root: mjcf.RootElement) -> mujoco.MjModel:
    """Compile a composed scene into a raw MjModel (for fast ``mujoco.mj_step``)."""
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
