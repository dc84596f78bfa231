import math

import numpy as np
import pytest

from mjswarm import monitor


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
