import math

import numpy as np
import pytest

from mjswarm.mission import monitor


@pytest.mark.parametrize("n", [1, 2, 5, 24])
def test_monitor_distances_give_the_numpy_norms_bit_for_bit(n):
    rng = np.random.default_rng(n)
    pos = rng.normal(size=(n, 3)) * 4.0
    vel = rng.normal(size=(n, 3))
    goals = rng.normal(size=(n, 3)) * 4.0
    ref = pos + rng.normal(size=(n, 3)) * 1e-3
    iu = np.triu_indices(n, 1)
    seps = np.linalg.norm(pos[iu[0]] - pos[iu[1]], axis=-1)
    sep, dist, speed, err = monitor.distances(pos, vel, goals, ref)
    assert sep == (float(seps.min()) if seps.size else math.inf)
    assert dist.tobytes() == np.linalg.norm(pos - goals, axis=1).tobytes()
    assert speed.tobytes() == np.linalg.norm(vel, axis=1).tobytes()
    assert err.tobytes() == np.linalg.norm(pos - ref, axis=1).tobytes()


def test_monitor_separation_is_nan_for_a_non_finite_position():
    pos = np.array([[0.0, 0.0, 1.0], [np.nan, 0.0, 1.0], [3.0, 0.0, 1.0]])
    sep, *_ = monitor.distances(pos, np.zeros((3, 3)), np.zeros((3, 3)), pos)
    assert math.isnan(sep)


def _state(n, rng):
    from mjswarm.flight.sim import SwarmState

    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    return SwarmState(pos=rng.normal(size=(n, 3)), vel=rng.normal(size=(n, 3)), quat=quat,
                      omega=rng.normal(size=(n, 3)))  # fmt: skip


@pytest.mark.parametrize("seed", range(6))
def test_health_finds_the_drone_the_numpy_tilt_test_finds(seed):
    rng = np.random.default_rng(seed)
    state = _state(12, rng)
    q = state.quat
    cos_tilt = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    want = int(np.argmin(cos_tilt)) if np.any(cos_tilt < 0.0) else -1
    assert monitor.health(state, 0.0) == (True, True, want)
    state.quat[:] = [1.0, 0.0, 0.0, 0.0]  # level: nothing tilted
    state.quat[[3, 7]] = [0.0, 1.0, 0.0, 0.0]  # two drones upside down: the first is named
    assert monitor.health(state, 0.0) == (True, True, 3)


BROKEN = {"pos": (False, False, -1), "quat": (False, False, -1), "vel": (True, False, -1),
          "omega": (True, False, -1)}  # fmt: skip


@pytest.mark.parametrize(("field", "want"), BROKEN.items())
def test_health_reports_non_finite_positions_before_velocities(field, want):
    state = _state(4, np.random.default_rng(0))
    state.quat[:] = [1.0, 0.0, 0.0, 0.0]
    getattr(state, field)[2, 1] = np.inf if field in ("pos", "vel") else np.nan
    assert monitor.health(state, 0.0) == want


def test_arrival_and_alarm_steps_match_their_numpy_expressions():
    """The in-place kernels do what the numpy expressions they replace do, NaN included."""
    rng = np.random.default_rng(5)
    for trial in range(300):
        n = int(rng.integers(1, 9))
        best, dist, speed = rng.random(n), rng.random(n), rng.random(n)
        arrived, alarm = rng.random(n) < 0.3, rng.random(n) < 0.5
        if trial % 3 == 0:
            dist[rng.integers(n)] = np.nan
        if trial % 4 == 0:
            best[rng.integers(n)] = np.nan
        want_best = np.minimum(best, dist)
        want_new = (dist < 0.4) & (speed < 0.5) & ~arrived
        fresh = np.ones(n, dtype=bool)
        assert monitor.arrivals(best, dist, speed, arrived, 0.4, 0.5, fresh) == want_new.sum()
        assert np.array_equal(best, want_best, equal_nan=True)
        assert np.array_equal(fresh, want_new)
        err = 0.6 * rng.random(n)
        want_fresh, want_alarm = (err > 0.3) & ~alarm, err > 0.3
        assert monitor.excursions(err, alarm, 0.3, fresh) == want_fresh.sum()
        assert np.array_equal(fresh, want_fresh) and np.array_equal(alarm, want_alarm)


def test_reference_gather_takes_each_drones_own_step_and_rejects_one_outside_its_block():
    rng = np.random.default_rng(11)
    block = rng.normal(size=(5, 7, 250, 3))
    index = rng.integers(0, 250, size=7)
    out = np.empty((5, 7, 3))
    monitor.take_reference(block, index, out)
    want = np.stack([block[:, i, index[i]] for i in range(7)], axis=1)
    assert out.tobytes() == want.tobytes()
    index[3] = 250
    with pytest.raises(IndexError):
        monitor.take_reference(block, index, out)


def test_step_monitors_measure_as_the_separate_monitors_and_update_only_sound_steps():
    """Every step: distances and health as measured apart; sound steps: the arrival and tracking
    updates as the separate kernels make them; other steps: those arrays untouched."""
    from types import SimpleNamespace

    rng = np.random.default_rng(8)
    limits = np.array([0.0, 0.05, 0.4, 0.5, 0.3])  # cos tilt, size, radius, speed, alarm
    bad = np.array([1, 3])
    kinds = set()
    for trial in range(400):
        n = int(rng.integers(1, 8))
        qpos, qvel = rng.normal(size=(n, 7)), rng.normal(size=(n, 6)) * 0.3
        qpos[:, :3] *= 0.5 + 3.0 * rng.random()
        qpos[:, 3:] = np.abs(qpos[:, 3:]) * [4.0, 1.0, 1.0, 1.0]
        qpos[:, 3:] /= np.linalg.norm(qpos[:, 3:], axis=1)[:, None]
        fault = trial % 8
        if fault == 1:
            qvel[rng.integers(n), rng.integers(6)] = np.nan
        elif fault == 2:
            qpos[rng.integers(n), 3:] = [0.0, 1.0, 0.0, 0.0]  # upside down
        counters = np.zeros(6, dtype=np.int32)
        if fault == 3:
            counters[3] = 1
        contacts = 1 if fault == 4 else 0
        pos, quat, vel, omega = qpos[:, :3], qpos[:, 3:], qvel[:, :3], qvel[:, 3:]
        state = SimpleNamespace(pos=pos, quat=quat, vel=vel, omega=omega)  # views, as a swarm's
        goals = state.pos + rng.normal(size=(n, 3)) * 0.3
        ref = state.pos + rng.normal(size=(n, 3)) * 0.3
        best, arrived, alarm = rng.random(n) * 2, rng.random(n) < 0.3, rng.random(n) < 0.5
        arrays = [best, arrived, alarm, np.zeros(n, bool), np.zeros(n, bool)]
        measured = [np.zeros(n), np.zeros(n), np.zeros(n)]
        before = [a.copy() for a in arrays]
        ok, sep, n_arr, n_exc, finite, moving, tilted = monitor.step_monitors(
            pos, vel, quat, omega, goals, ref, counters, bad, contacts, limits, *arrays, *measured
        )
        want_sep, dist, speed, err = monitor.distances(state.pos, state.vel, goals, ref)
        assert (finite, moving, tilted) == monitor.health(state, limits[0])
        assert all(a.tobytes() == b.tobytes() for a, b in zip(measured, [dist, speed, err],
                                                                 strict=True))  # fmt: skip
        assert sep == want_sep or (np.isnan(sep) and np.isnan(want_sep))
        sound = finite and moving and tilted < 0 and not counters[bad].any() and not contacts
        sound = sound and want_sep >= limits[1]
        kinds.add(sound)
        assert ok == sound
        if not ok:
            assert (n_arr, n_exc) == (0, 0)
            assert all(a.tobytes() == b.tobytes() for a, b in zip(arrays, before, strict=True))
            continue
        w_best, w_arrived, w_alarm = before[0], before[1], before[2].copy()
        fresh_a, fresh_e = np.zeros(n, bool), np.zeros(n, bool)
        assert n_arr == monitor.arrivals(w_best, dist, speed, w_arrived, 0.4, 0.5, fresh_a)
        assert n_exc == monitor.excursions(err, w_alarm, 0.3, fresh_e)
        wanted = [w_best, w_arrived, w_alarm, fresh_a, fresh_e]
        assert all(a.tobytes() == b.tobytes() for a, b in zip(arrays, wanted, strict=True))
    assert kinds == {True, False}
