import numpy as np
import pytest

from mjswarm.atomica.params import PlannerLimits
from mjswarm.flight.control import Reference
from mjswarm.flight.sim import Swarm, SwarmState
from mjswarm.flight.vehicle import default_vehicle

V = default_vehicle()


def _upright(swarm):
    q = swarm.state().quat
    return 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)  # R33: body z · world z


def _figure_eight(t, center, ramp=2.0, omega=1.1, amp=(1.0, 0.5, 0.3)):
    """Lissajous figure-eight whose phase rate ramps smoothly (C³) from rest; all derivatives."""
    u = np.clip(t / ramp, 0.0, 1.0)
    # phase rate φ' = ω σ(u), σ the septic smoothstep; φ = ω T Σ(u) (+ ω (t − T) after the ramp)
    sig = [35 * u**4 - 84 * u**5 + 70 * u**6 - 20 * u**7]
    sig.append((140 * u**3 - 420 * u**4 + 420 * u**5 - 140 * u**6) / ramp)
    sig.append((420 * u**2 - 1680 * u**3 + 2100 * u**4 - 840 * u**5) / ramp**2)
    sig.append((840 * u - 5040 * u**2 + 8400 * u**3 - 4200 * u**4) / ramp**3)
    integral = 7 * u**5 - 14 * u**6 + 10 * u**7 - 2.5 * u**8
    phi = omega * (ramp * integral + max(t - ramp, 0.0))
    if t >= ramp:
        sig = [1.0, 0.0, 0.0, 0.0]
    p1, p2, p3, p4 = (omega * s for s in sig)
    ax, ay, az = amp
    k = np.array([1.0, 2.0, 1.0])  # harmonic per axis
    a = np.array([ax, ay, az])
    off = np.array([0.0, 0.0, 0.0])
    # f_k(φ) = a sin(kφ): derivatives w.r.t. φ
    f = [a * np.sin(k * phi + off)]
    f.append(a * k * np.cos(k * phi))
    f.append(-a * k**2 * np.sin(k * phi))
    f.append(-a * k**3 * np.cos(k * phi))
    f.append(a * k**4 * np.sin(k * phi))
    pos = center + f[0]
    vel = f[1] * p1
    acc = f[2] * p1**2 + f[1] * p2
    jerk = f[3] * p1**3 + 3 * f[2] * p1 * p2 + f[1] * p3
    snap = f[4] * p1**4 + 6 * f[3] * p1**2 * p2 + f[2] * (3 * p2**2 + 4 * p1 * p3) + f[1] * p4
    return pos, vel, acc, jerk, snap


def _fly_figure_eight(feedforward, duration=10.0):
    center = np.array([0.0, 0.0, 1.5])
    swarm = Swarm(center[None, :], feedforward=feedforward)
    errors, speeds, accs = [], [], []
    while swarm.time < duration:
        p, v, a, j, s = _figure_eight(swarm.time, center)
        ref = Reference(p[None], v[None], a[None], j[None], s[None], np.zeros(1))
        swarm.step(ref)
        p_next = _figure_eight(swarm.time, center)[0]
        if swarm.time > 1.0:
            errors.append(np.linalg.norm(swarm.state().pos[0] - p_next))
        speeds.append(np.linalg.norm(v))
        accs.append(np.linalg.norm(a))
    assert not swarm.warnings()
    return float(np.sqrt(np.mean(np.square(errors)))), max(speeds), max(accs)


def test_figure_eight_reference_differentiates_consistently():
    center = np.zeros(3)
    h = 1e-5
    for t in (0.5, 1.3, 2.5, 4.0):
        now = _figure_eight(t, center)
        nxt = _figure_eight(t + h, center)
        for d in range(4):
            np.testing.assert_allclose((nxt[d] - now[d]) / h, now[d + 1], rtol=1e-3, atol=1e-3)


def test_hover_holds_position_within_1cm_for_10s():
    start = np.array([[0.3, -0.2, 1.0]])
    swarm = Swarm(start, yaws=np.array([0.7]))
    ref = Reference.hover(start, yaw=np.array([0.7]))
    worst = 0.0
    for _ in range(round(10.0 / swarm.dt)):
        swarm.step(ref)
        worst = max(worst, float(np.linalg.norm(swarm.state().pos - start)))
    assert swarm.time == pytest.approx(10.0)
    assert worst < 0.01


def test_hover_with_motor_lag_holds_position_after_a_nudge():
    start = np.array([[0.0, 0.0, 1.0]])
    swarm = Swarm(start, motor_lag=True)
    swarm.data.qvel[0:3] = [0.2, -0.1, 0.1]  # knock it
    ref = Reference.hover(start)
    for _ in range(round(5.0 / swarm.dt)):
        swarm.step(ref)
    assert np.linalg.norm(swarm.state().pos - start) < 0.01
    assert not swarm.warnings()


def test_figure_eight_tracked_under_1cm_and_feedforward_matters():
    limits = PlannerLimits()
    rmse_ff, vmax, amax = _fly_figure_eight(feedforward=True)
    assert vmax <= limits.v_max and amax <= limits.a_max  # the reference is within the limits
    assert vmax > 0.7 * limits.v_max and amax > 0.7 * limits.a_max  # ... and near them
    rmse_no_ff, _, _ = _fly_figure_eight(feedforward=False)
    assert rmse_ff < 0.01
    assert rmse_no_ff > 3.0 * rmse_ff


def test_1m_step_overshoots_at_most_20_percent_and_settles():
    start = np.array([[0.0, 0.0, 1.0]])
    target = start + [[1.0, 0.0, 0.0]]
    swarm = Swarm(start)
    ref = Reference.hover(target)
    xs = []
    for _ in range(round(4.0 / swarm.dt)):
        swarm.step(ref)
        xs.append(swarm.state().pos[0, 0])
    assert max(xs) - 1.0 <= 0.2
    assert max(xs) > 0.9  # it got there
    assert np.linalg.norm(swarm.state().pos - target) < 0.01
    assert np.linalg.norm(swarm.state().vel) < 0.01


def test_saturating_step_keeps_rotors_in_range_and_drone_upright():
    start = np.array([[0.0, 0.0, 1.0]])
    target = np.array([[6.0, -4.0, 4.0]])
    swarm = Swarm(start)
    ref = Reference.hover(target)
    saturated = 0
    for _ in range(round(6.0 / swarm.dt)):
        f = swarm.step(ref)
        assert np.all(f >= V.thrust_min) and np.all(f <= V.thrust_max)
        saturated += int(np.any(np.isclose(f, V.thrust_max)))
        assert _upright(swarm)[0] > 0.5
    assert saturated > 0  # the case really saturates the rotors
    assert np.linalg.norm(swarm.state().pos - target) < 0.5 * np.linalg.norm(target - start)
    assert not swarm.warnings()


@pytest.mark.parametrize("n", [1, 6, 12])
def test_swarms_of_1_6_12_fly_to_offset_targets(n):
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    starts = np.column_stack([2 * np.cos(angles), 2 * np.sin(angles), np.full(n, 1.0)])
    targets = starts + [0.2, -0.1, 0.3]
    swarm = Swarm(starts, yaws=angles)
    ref = Reference.hover(targets, yaw=angles)
    for _ in range(round(4.0 / swarm.dt)):
        swarm.step(ref)
    state = swarm.state()
    assert state.pos.shape == (n, 3)
    assert np.all(np.linalg.norm(state.pos - targets, axis=1) < 0.01)
    assert swarm.contacts() == ([], [])
    assert swarm.last_thrusts.shape == (n, 4)


def test_two_drones_flown_into_each_other_give_a_detected_contact():
    starts = np.array([[-0.5, 0.0, 1.0], [0.5, 0.0, 1.0], [0.0, 2.0, 1.0]])
    ref = Reference.hover(starts[[1, 0, 2]])  # drones 0 and 1 swap places through each other
    swarm = Swarm(starts)
    seen = set()
    for _ in range(round(1.0 / swarm.dt)):
        swarm.step(ref)
        seen.update(swarm.contacts()[0])
    assert seen == {(0, 1)}  # drone 2 stays clear


def test_drone_flown_into_the_floor_touches_it():
    starts = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5]])
    swarm = Swarm(starts)
    ref = Reference.hover(starts - [[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    touched = set()
    for _ in range(round(2.0 / swarm.dt)):
        swarm.step(ref)
        touched.update(swarm.contacts()[1])
    assert touched == {0}


def test_positive_yaw_reference_turns_the_drone_counter_clockwise():
    start = np.array([[0.0, 0.0, 1.0]])
    swarm = Swarm(start)
    ref = Reference.hover(start, yaw=np.array([0.5]))
    for _ in range(round(0.1 / swarm.dt)):
        swarm.step(ref)
    assert swarm.state().omega[0, 2] > 0
    for _ in range(round(3.0 / swarm.dt)):
        swarm.step(ref)
    q = swarm.state().quat[0]
    assert 2 * np.arctan2(q[3], q[0]) == pytest.approx(0.5, abs=1e-3)


def test_state_is_a_copy_and_steps_and_time_advance():
    start = np.array([[0.0, 0.0, 1.0]])
    swarm = Swarm(start)
    state = swarm.state()
    assert isinstance(state, SwarmState)
    state.pos[:] = 99.0
    np.testing.assert_allclose(swarm.state().pos, start)
    np.testing.assert_allclose(swarm.last_thrusts, V.hover_thrust)
    swarm.step(Reference.hover(start))
    assert swarm.steps == 1 and swarm.time == pytest.approx(swarm.dt) and swarm.dt == 0.002


def test_non_finite_state_raises_warning_flag():
    start = np.array([[0.0, 0.0, 1.0]])
    swarm = Swarm(start)
    assert not swarm.warnings()
    swarm.data.qvel[0] = np.nan
    swarm.step(Reference.hover(start))
    assert swarm.warnings()
    assert swarm.warning_messages()


def test_step_and_constructor_reject_bad_input():
    start = np.array([[0.0, 0.0, 1.0]])
    swarm = Swarm(start)
    with pytest.raises(ValueError, match="ref"):
        swarm.step(start)
    with pytest.raises(ValueError, match="ref"):
        swarm.step(Reference.hover(np.zeros((2, 3))))
    with pytest.raises(ValueError, match="starts"):
        Swarm(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="starts"):
        Swarm(np.array([[0.0, np.nan, 1.0]]))
    with pytest.raises(ValueError, match="yaws"):
        Swarm(start, yaws=np.zeros(2))
