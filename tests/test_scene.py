import mujoco
import numpy as np
import pytest

from mjswarm.scene import FLOOR_NAME, TIMESTEP, build_scene, compile_scene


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
