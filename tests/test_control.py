import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjswarm.flight.control import (
    HAVE_NUMBA,
    Gains,
    Reference,
    SE3Controller,
    allocate,
    quat_to_rotation,
)
from mjswarm.flight.vehicle import GRAVITY, default_vehicle, vehicle_mjcf

V = default_vehicle()


def test_quat_to_rotation_matches_mujoco():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    got = quat_to_rotation(q)
    for i in range(20):
        want = np.zeros(9)
        mujoco.mju_quat2Mat(want, q[i])
        np.testing.assert_allclose(got[i], want.reshape(3, 3), atol=1e-12)


def test_allocate_without_saturation_is_the_inverse_allocation():
    wrench = np.array([[V.mass * GRAVITY, 1e-4, -2e-4, 3e-5], [0.3, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(allocate(wrench), wrench @ V.allocation_inv.T, atol=1e-15)


wrenches = st.tuples(
    st.floats(0.0, 1.0), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(-0.01, 0.01)
)


@settings(max_examples=200, deadline=None)
@given(wrenches)
def test_allocate_stays_in_range_and_gives_priority_to_roll_pitch_then_thrust(w):
    wrench = np.array([w])
    f = allocate(wrench)[0]
    assert np.all(f >= V.thrust_min - 1e-12) and np.all(f <= V.thrust_max + 1e-12)
    got = V.allocation @ f
    want_rp = wrench[0, 1:3]
    rp_alone = V.allocation_inv[:, 1:3] @ want_rp
    if np.ptp(rp_alone) <= V.thrust_max - V.thrust_min:  # roll/pitch feasible on their own
        np.testing.assert_allclose(got[1:3], want_rp, atol=1e-12)
        lo = 4 * (V.thrust_min - rp_alone.min())
        hi = 4 * (V.thrust_max - rp_alone.max())
        assert got[0] == pytest.approx(np.clip(wrench[0, 0], lo, hi), abs=1e-12)
    # yaw is only ever reduced, never reversed or amplified
    assert got[3] * wrench[0, 3] >= -1e-15
    assert abs(got[3]) <= abs(wrench[0, 3]) + 1e-15


def test_allocate_sheds_yaw_first_when_rotors_saturate():
    hover = V.mass * GRAVITY
    wrench = np.array([[hover, 1e-3, 0.0, 5e-3]])  # far more yaw than the rotors can give
    f = allocate(wrench)[0]
    got = V.allocation @ f
    assert got[0] == pytest.approx(hover)
    assert got[1] == pytest.approx(1e-3)
    assert 0 < got[3] < 5e-3
    assert np.isclose(f, V.thrust_min).any() or np.isclose(f, V.thrust_max).any()


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_positive_moment_command_accelerates_body_positively_in_mujoco(axis, sign):
    """Catches allocation sign bugs: the commanded moment's sign shows up in MuJoCo's qacc."""
    model = mujoco.MjModel.from_xml_string(vehicle_mjcf())
    data = mujoco.MjData(model)
    moment = np.zeros(3)
    moment[axis] = sign * (2e-4 if axis < 2 else 1e-4)
    wrench = np.array([[V.mass * GRAVITY, *moment]])
    data.ctrl[:] = allocate(wrench)[0]
    mujoco.mj_forward(model, data)
    alpha = data.qacc[3:6]
    assert np.sign(alpha[axis]) == sign
    np.testing.assert_allclose(alpha[axis], moment[axis] / V.inertia[axis], rtol=1e-9)
    others = [k for k in range(3) if k != axis]
    np.testing.assert_allclose(alpha[others], 0.0, atol=1e-9)
    np.testing.assert_allclose(data.qacc[0:3], 0.0, atol=1e-9)  # thrust balances gravity


def _level(n):
    return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))


def test_controller_at_equilibrium_commands_hover_thrust():
    ctrl = SE3Controller(3)
    pos = np.array([[0.0, 0, 1], [1, 2, 3], [-1, 0, 0.5]])
    f = ctrl(pos, np.zeros((3, 3)), _level(3), np.zeros((3, 3)), Reference.hover(pos))
    np.testing.assert_allclose(f, V.hover_thrust, rtol=1e-12)


def test_controller_pushes_towards_the_reference():
    ctrl = SE3Controller(1)
    pos = np.zeros((1, 3))
    target = np.array([[0.0, 0.0, 0.1]])
    f = ctrl(pos, np.zeros((1, 3)), _level(1), np.zeros((1, 3)), Reference.hover(target))
    assert np.all(f > V.hover_thrust)
    # a target ahead (+x) pitches the nose down: positive pitch moment (body y)
    ctrl(pos, np.zeros((1, 3)), _level(1), np.zeros((1, 3)), Reference.hover([[0.1, 0, 0]]))
    assert ctrl.last_wrench[0, 2] > 0
    # a target on the left (+y) rolls left: negative roll moment (body x)
    ctrl(pos, np.zeros((1, 3)), _level(1), np.zeros((1, 3)), Reference.hover([[0, 0.1, 0]]))
    assert ctrl.last_wrench[0, 1] < 0


def test_controller_vectorised_equals_per_drone():
    rng = np.random.default_rng(1)
    n = 5
    q = rng.normal(size=(n, 4)) * [1, 0.1, 0.1, 0.3] + [3, 0, 0, 0]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    state = (rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), q, rng.normal(size=(n, 3)))
    ref = Reference(*(rng.normal(size=(n, 3)) for _ in range(5)), yaw=rng.normal(size=n))
    together = SE3Controller(n)(*state, ref)
    for i in range(n):
        one = Reference(
            ref.pos[i : i + 1],
            ref.vel[i : i + 1],
            ref.acc[i : i + 1],
            ref.jerk[i : i + 1],
            ref.snap[i : i + 1],
            ref.yaw[i : i + 1],
        )
        alone = SE3Controller(1)(*(s[i : i + 1] for s in state), one)
        np.testing.assert_allclose(together[i], alone[0], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"pos": np.zeros((2, 2))}, "reference.pos"),
        ({"pos": np.zeros((0, 3))}, "reference.pos"),
        ({"vel": np.zeros((3, 3))}, "reference.vel"),
        ({"acc": np.full((2, 3), np.nan)}, "reference.acc"),
        ({"jerk": np.full((2, 3), np.inf)}, "reference.jerk"),
        ({"snap": "fast"}, "reference.snap"),
        ({"yaw": np.zeros(3)}, "reference.yaw"),
    ],
)
def test_reference_rejects_bad_input_naming_the_field(kwargs, name):
    fields = {k: np.zeros((2, 3)) for k in ("pos", "vel", "acc", "jerk", "snap")}
    fields["yaw"] = np.zeros(2)
    fields.update(kwargs)
    with pytest.raises(ValueError, match=name):
        Reference(**fields)


def test_controller_rejects_reference_for_other_swarm_size_and_bad_n():
    ctrl = SE3Controller(2)
    with pytest.raises(ValueError, match="ref"):
        ctrl(
            np.zeros((2, 3)),
            np.zeros((2, 3)),
            _level(2),
            np.zeros((2, 3)),
            Reference.hover(np.zeros((3, 3))),
        )
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="n"):
            SE3Controller(bad)


def test_allocate_rejects_bad_wrench():
    for bad in (np.zeros((0, 4)), np.zeros((2, 3)), np.full((1, 4), np.nan)):
        with pytest.raises(ValueError, match="wrench"):
            allocate(bad)


def test_gains_reject_nonpositive_or_out_of_range():
    with pytest.raises(ValueError, match="gains.kx"):
        Gains(kx=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="gains.max_tilt"):
        Gains(max_tilt=math.pi)


def _random_case(rng, n, scale):
    """States and references from gentle (hover-like) to violent (saturating, tilt-limited)."""
    pos = rng.normal(size=(n, 3)) * scale
    vel = rng.normal(size=(n, 3)) * scale
    quat = rng.normal(size=(n, 4))
    quat[:, 0] += 3.0 / scale
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    omega = rng.normal(size=(n, 3)) * scale
    derivs = [rng.normal(size=(n, 3)) * scale for _ in range(4)]
    ref = Reference(pos + rng.normal(size=(n, 3)) * scale, *derivs, rng.normal(size=n))
    return pos, vel, quat, omega, ref


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("feedforward", [True, False])
def test_compiled_kernel_equals_numpy_path(feedforward):
    rng = np.random.default_rng(11)
    kinds = set()
    for n in (1, 4, 12):
        fast = SE3Controller(n, feedforward=feedforward, compiled=True)
        ref_ctrl = SE3Controller(n, feedforward=feedforward, compiled=False)
        assert fast.compiled and not ref_ctrl.compiled
        for _ in range(60):
            case = _random_case(rng, n, rng.choice([0.01, 0.3, 3.0]))
            got, want = fast(*case), ref_ctrl(*case)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
            np.testing.assert_allclose(fast.last_wrench, ref_ctrl.last_wrench, rtol=0, atol=1e-13)
            saturated = np.isclose(want, V.thrust_max).any() or np.isclose(want, 0.0).any()
            kinds.add(bool(saturated))
    assert kinds == {True, False}  # both the fast path and the priority allocation were compared


@pytest.mark.parametrize("compiled", [False, True] if HAVE_NUMBA else [False])
def test_each_drone_command_is_independent_of_the_others(compiled):
    """A drone flown alone gets the same command as inside a swarm (incl. tilt limiting)."""
    rng = np.random.default_rng(5)
    n = 6
    swarm_ctrl = SE3Controller(n, compiled=compiled)
    single = SE3Controller(1, compiled=compiled)
    for scale in (0.01, 0.3, 3.0):
        pos, vel, quat, omega, ref = _random_case(rng, n, scale)
        fields = [ref.pos.copy(), ref.vel.copy(), ref.acc.copy(), ref.jerk, ref.snap, ref.yaw]
        vel[0] = [0.0, 0.0, 30.0]  # drone 0: strong descent, so its tilt and floor limits act
        fields[0][1], fields[1][1] = pos[1], vel[1]  # drone 1: on its reference, nearly
        fields[2][1] = [0.0, 0.0, 0.5 - GRAVITY]  # free fall: upright but below the floor
        ref = Reference(*fields)
        got = swarm_ctrl(pos, vel, quat, omega, ref)
        for i in range(n):
            s = slice(i, i + 1)
            alone = Reference(
                ref.pos[s], ref.vel[s], ref.acc[s], ref.jerk[s], ref.snap[s], ref.yaw[s]
            )
            want = single(pos[s], vel[s], quat[s], omega[s], alone)
            np.testing.assert_allclose(got[i], want[0], rtol=0, atol=1e-13)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_feedforward_limit_test_decides_as_the_numpy_sum_of_squares_does():
    """The compiled ‖jerk‖², ‖snap‖² test sums as np.einsum does: limits one ulp either side."""
    from mjswarm.flight.control import _within_feedforward

    rng = np.random.default_rng(3)
    for _ in range(2000):
        n = int(rng.integers(1, 13))
        jerk = rng.normal(size=(n, 3)) * 10 ** rng.uniform(-2, 2, size=(n, 3))
        snap = rng.normal(size=(n, 3)) * 10 ** rng.uniform(-2, 2, size=(n, 3))
        j2 = np.einsum("nd,nd->n", jerk, jerk)
        s2 = np.einsum("nd,nd->n", snap, snap)
        if rng.random() < 0.05:
            snap[rng.integers(n), rng.integers(3)] = np.nan
            s2 = np.einsum("nd,nd->n", snap, snap)
        jlim, slim = float(j2.max()), float(s2.max())
        for jmax2 in (np.nextafter(jlim, -np.inf), jlim, np.nextafter(jlim, np.inf)):
            for smax2 in (np.nextafter(slim, -np.inf), slim, 2.0 * slim):
                want = bool(j2.max() <= jmax2 and s2.max() <= smax2)
                assert _within_feedforward(jerk, snap, jmax2, smax2) == want
