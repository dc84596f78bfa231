import numpy as np
import pytest

from mjswarm.atomica.params import DELTA_RANGE, T_RANGE, PlannerParams
from tuning.space import M_VALUES, decode, encode, initial_design


def test_encode_decode_round_trip():
    p = PlannerParams(m=5, T=1.234, delta_opt=0.077)
    x = encode(p)
    assert np.all((0 <= x) & (x <= 1))
    q = decode(x)
    assert q.m == p.m and q.T == pytest.approx(p.T) and q.delta_opt == pytest.approx(p.delta_opt)


def test_decode_rejects_bad_shape():
    with pytest.raises(ValueError, match="x"):
        decode(np.zeros(2))


def test_initial_design_cycles_m_within_each_task_and_stratifies():
    tasks, per_task = [0, 2, 5], 12
    design = initial_design(tasks, per_task, seed=3)
    assert len(design) == len(tasks) * per_task
    assert [t for _, t in design[: len(tasks)]] == tasks  # tasks drawn cyclically
    for task in tasks:
        points = [p for p, t in design if t == task]
        ms = [p.m for p in points]
        assert ms == [M_VALUES[i % len(M_VALUES)] for i in range(per_task)]
        for values, (lo, hi) in (
            ([p.T for p in points], T_RANGE),
            ([p.delta_opt for p in points], DELTA_RANGE),
        ):
            strata = np.floor((np.array(values) - lo) / (hi - lo) * per_task).astype(int)
            assert sorted(strata) == list(range(per_task))  # one point per LHS stratum


def test_initial_design_depends_on_seed_and_rejects_empty():
    a = initial_design([0], 6, seed=0)
    b = initial_design([0], 6, seed=1)
    assert a != b and a == initial_design([0], 6, seed=0)
    with pytest.raises(ValueError, match="per_task"):
        initial_design([0], 0, seed=0)
