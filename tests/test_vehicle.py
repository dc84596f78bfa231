import mujoco
import numpy as np
import pytest
import yaml

from mjswarm.cli.vehicle import main
from mjswarm.errors import ConfigError
from mjswarm.flight.vehicle import (
    DEFAULT_MJCF_FILE,
    DEFAULT_VEHICLE_FILE,
    default_vehicle,
    load_vehicle,
    vehicle_mjcf,
)


def _standalone(motor_lag=False):
    return mujoco.MjModel.from_xml_string(vehicle_mjcf(motor_lag=motor_lag))


def test_checked_in_mjcf_equals_generated():
    assert DEFAULT_MJCF_FILE.read_text() == vehicle_mjcf(load_vehicle(DEFAULT_VEHICLE_FILE))
    assert main(["--check"]) == 0


def test_checked_in_mjcf_compiles_standalone_with_yaml_mass_and_inertia():
    v = default_vehicle()
    model = mujoco.MjModel.from_xml_path(str(DEFAULT_MJCF_FILE))
    assert model.nu == 4 and model.nbody == 2
    assert model.body_mass[1] == pytest.approx(v.mass)
    np.testing.assert_allclose(model.body_inertia[1], v.inertia)
    np.testing.assert_allclose(model.actuator_ctrlrange, [[v.thrust_min, v.thrust_max]] * 4)


@pytest.mark.parametrize("motor_lag", [False, True])
def test_allocation_from_yaml_matches_mjcf_gears(motor_lag):
    """Unit rotor command in MuJoCo produces exactly the allocation column's wrench."""
    v = default_vehicle()
    model = _standalone(motor_lag)
    data = mujoco.MjData(model)
    for rotor in range(4):
        mujoco.mj_resetData(model, data)
        data.ctrl[:] = 0.0
        data.ctrl[rotor] = v.thrust_max
        if motor_lag:
            data.act[:] = data.ctrl
        mujoco.mj_forward(model, data)
        force_world = data.qfrc_actuator[0:3]
        torque_body = data.qfrc_actuator[3:6]
        got = np.array([force_world[2], *torque_body]) / v.thrust_max
        np.testing.assert_allclose(got, v.allocation[:, rotor], atol=1e-12)
        np.testing.assert_allclose(force_world[:2], 0.0, atol=1e-12)


def test_allocation_inverse_roundtrips_and_hover_is_uniform():
    v = default_vehicle()
    np.testing.assert_allclose(v.allocation @ v.allocation_inv, np.eye(4), atol=1e-9)
    f = v.allocation_inv @ np.array([v.mass * 9.81, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(f, v.hover_thrust)


def test_rotor_positions_follow_motor_order_names():
    v = default_vehicle()
    for name, p in zip(v.motor_order, v.rotor_positions, strict=True):
        assert (p[0] > 0) == name.startswith("front")
        assert (p[1] > 0) == name.endswith("left")


def test_allocation_arrays_are_read_only():
    with pytest.raises(ValueError):
        default_vehicle().allocation[0, 0] = 2.0


def _write(tmp_path, **changes):
    raw = yaml.safe_load(DEFAULT_VEHICLE_FILE.read_text())
    raw.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del raw[key]
    path = tmp_path / "vehicle.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"mass": -1.0}, "mass"),
        ({"inertia": [1e-5, 1e-5]}, "inertia"),
        ({"thrust_max": 0.0}, "thrust"),
        ({"thrust_max": 0.05}, "thrust_max"),
        ({"yaw_signs": [1, 1, -1, 1]}, "yaw_signs"),
        ({"motor_order": ["front_right"] * 4}, "motor_order"),
        ({"motor_tau": float("nan")}, "motor_tau"),
        ({"arm": None}, "missing"),
        ({"colour": "red"}, "unknown"),
    ],
)
def test_bad_vehicle_file_raises_config_error_naming_field(tmp_path, changes, field):
    path = _write(tmp_path, **changes)
    with pytest.raises(ConfigError, match=field) as err:
        load_vehicle(path)
    assert str(path) in str(err.value)


def test_unreadable_vehicle_file_raises_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_vehicle(tmp_path / "nope.yaml")


SCENE_FILE = DEFAULT_MJCF_FILE.parent / "scene.xml"


def _body_geoms(model, body: int) -> list[tuple]:
    ids = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    return [
        (
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g),
            int(model.geom_type[g]),
            tuple(model.geom_size[g]),
            tuple(model.geom_pos[g]),
            tuple(model.geom_quat[g]),
            int(model.geom_contype[g]),
            int(model.geom_conaffinity[g]),
        )
        for g in ids
    ]


def test_scene_holds_exactly_the_vehicle_of_cf2_xml():
    scene = mujoco.MjModel.from_xml_path(str(SCENE_FILE))
    vehicle = mujoco.MjModel.from_xml_path(str(DEFAULT_MJCF_FILE))
    body = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_BODY, "cf2")
    assert body == 1 and scene.nbody == vehicle.nbody
    assert scene.body_mass[body] == vehicle.body_mass[1]
    np.testing.assert_array_equal(scene.body_inertia[body], vehicle.body_inertia[1])
    np.testing.assert_array_equal(scene.body_ipos[body], vehicle.body_ipos[1])
    assert _body_geoms(scene, body) == _body_geoms(vehicle, 1)
    np.testing.assert_array_equal(scene.actuator_gear, vehicle.actuator_gear)
    np.testing.assert_array_equal(scene.actuator_ctrlrange, vehicle.actuator_ctrlrange)
    assert scene.opt.timestep == vehicle.opt.timestep


def test_scene_adds_floor_light_and_a_camera_on_the_vehicle():
    scene = mujoco.MjModel.from_xml_path(str(SCENE_FILE))
    floor = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert floor >= 0 and scene.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
    assert scene.nlight >= 1 and scene.ncam == 1
    assert scene.cam_mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY
    assert scene.cam_targetbodyid[0] == mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_BODY, "cf2")


def test_vehicle_rests_on_the_scene_floor_and_stays_in_view():
    scene = mujoco.MjModel.from_xml_path(str(SCENE_FILE))
    data = mujoco.MjData(scene)
    box = mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, "collision")
    floor_z = scene.geom_pos[mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, "floor")][2]
    mujoco.mj_forward(scene, data)
    assert data.geom_xpos[box][2] - scene.geom_size[box][2] == pytest.approx(floor_z, abs=1e-9)
    for _ in range(1000):  # 2 s unpowered: it lies on the floor, it does not fall through
        mujoco.mj_step(scene, data)
    assert abs(data.qpos[2]) < 0.01 and np.linalg.norm(data.qpos[:2]) < 0.01
