import mujoco
import numpy as np
import pytest

from mjswarm.flight.scene import FLOOR_NAME, TIMESTEP, build_scene, compile_scene
from mjswarm.flight.vehicle import default_vehicle


def _starts(n):
    return np.column_stack([np.arange(n) * 0.5, np.zeros(n), np.full(n, 1.0)])


@pytest.mark.parametrize("n", [1, 6, 12])
def test_scene_compiles_with_one_free_body_per_drone_and_rk4(n):
    model = compile_scene(build_scene(_starts(n)))
    assert model.nq == 7 * n and model.nv == 6 * n and model.nu == 4 * n
    assert model.nbody == n + 1  # world + one body per drone
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == TIMESTEP
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qpos.reshape(n, 7)[:, :3], _starts(n))


def test_only_drone_drone_and_drone_floor_pairs_pass_the_collision_filter():
    model = compile_scene(build_scene(_starts(3)))
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_NAME)
    checked = []
    for a in range(model.ngeom):
        for b in range(a + 1, model.ngeom):
            ta, ca = model.geom_contype[a], model.geom_conaffinity[a]
            tb, cb = model.geom_contype[b], model.geom_conaffinity[b]
            if (ta & cb) or (tb & ca):
                checked.append((a, b))
    collision = [g for g in range(model.ngeom) if model.geom(g).name.endswith("/collision")]
    assert len(collision) == 3
    want = {(a, b) for a in collision for b in collision if a < b}
    want |= {(min(floor, g), max(floor, g)) for g in collision}
    assert set(checked) == want


def test_start_yaw_sets_heading():
    data_model = compile_scene(build_scene(_starts(2), yaws=[0.0, 1.0]))
    data = mujoco.MjData(data_model)
    quat = data.qpos.reshape(2, 7)[:, 3:]
    np.testing.assert_allclose(2 * np.arctan2(quat[:, 3], quat[:, 0]), [0.0, 1.0])


def test_motor_lag_scene_uses_filterexact_with_vehicle_tau():
    model = compile_scene(build_scene(_starts(2), motor_lag=True))
    assert model.na == 8
    assert np.all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_FILTEREXACT)
    np.testing.assert_allclose(model.actuator_dynprm[:, 0], 0.03)


@pytest.mark.parametrize(
    ("starts", "yaws", "name"),
    [
        (np.zeros((0, 3)), None, "starts: empty"),
        (np.zeros((2, 2)), None, "starts"),
        (np.zeros(3), None, "starts"),
        ([[0.0, 0.0, np.nan]], None, "starts"),
        ("abc", None, "starts"),
        (np.zeros((2, 3)), np.zeros(3), "yaws"),
        (np.zeros((2, 3)), [0.0, np.inf], "yaws"),
    ],
)
def test_build_scene_rejects_bad_input_naming_the_argument(starts, yaws, name):
    with pytest.raises(ValueError, match=name):
        build_scene(starts, yaws)


def _fly_open_loop(model, ctrl_of, thrusts, motor_lag):
    """Step ``model`` with rotor thrusts (steps, N, 4) mapped to ctrl by ``ctrl_of``."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    n = thrusts.shape[1]
    data.qvel.reshape(n, 6)[:] = rng.normal(scale=0.3, size=(n, 6))
    if motor_lag:
        data.act[:] = ctrl_of(np.full((n, 4), 0.08)).ravel()
    for f in thrusts:
        data.ctrl[:] = ctrl_of(f).ravel()
        mujoco.mj_step(model, data)
    return data


@pytest.mark.parametrize("motor_lag", [False, True])
def test_wrench_actuation_moves_drones_exactly_like_rotor_actuators(motor_lag):
    """The lean scene's wrench actuators (ctrl = A f) give the rotor actuators' dynamics."""
    v = default_vehicle()
    starts = _starts(3)
    rng = np.random.default_rng(7)
    thrusts = rng.uniform(0.05, 0.12, size=(150, 3, 4))  # tumbling, all different
    rotors = compile_scene(build_scene(starts, motor_lag=motor_lag, actuation="rotors"))
    wrench = compile_scene(build_scene(starts, motor_lag=motor_lag))
    assert rotors.nu == wrench.nu == 12
    assert [wrench.actuator(a).name for a in range(4)] == [
        "drone0/thrust",
        "drone0/mx",
        "drone0/my",
        "drone0/mz",
    ]
    a = rotors.opt, wrench.opt
    assert a[0].integrator == a[1].integrator and a[0].timestep == a[1].timestep
    ref = _fly_open_loop(rotors, lambda f: f, thrusts, motor_lag)
    got = _fly_open_loop(wrench, lambda f: f @ v.allocation.T, thrusts, motor_lag)
    assert np.abs(ref.qvel).max() > 1.0  # the drones really tumble
    np.testing.assert_allclose(got.qpos, ref.qpos, rtol=0, atol=1e-10)
    np.testing.assert_allclose(got.qvel, ref.qvel, rtol=0, atol=1e-9)


def test_visual_geoms_only_on_request_and_they_never_collide():
    lean = compile_scene(build_scene(_starts(2)))
    full = compile_scene(build_scene(_starts(2), visual=True))
    assert lean.ngeom == 3  # floor + one collision box per drone
    assert full.ngeom > lean.ngeom
    extra = [g for g in range(full.ngeom) if not full.geom(g).name.endswith(("collision", "floor"))]
    assert extra and all(full.geom_contype[g] == full.geom_conaffinity[g] == 0 for g in extra)
    np.testing.assert_allclose(full.body_mass, lean.body_mass)
    np.testing.assert_allclose(full.body_inertia, lean.body_inertia)


def test_build_scene_rejects_unknown_actuation():
    with pytest.raises(ValueError, match="actuation"):
        build_scene(_starts(1), actuation="jets")
