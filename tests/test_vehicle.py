import mujoco
import numpy as np
import pytest
import yaml

from mjswarm.errors import ConfigError
from mjswarm.vehicle import (
    DEFAULT_MJCF_FILE,
    DEFAULT_VEHICLE_FILE,
    default_vehicle,
    load_vehicle,
    main,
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
