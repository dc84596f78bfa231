"""Missions flown the way users fly them: modelled compute budget, default backend (DESIGN §6.1).

Also measured mode on a slower computer, a drone alone over the whole θ domain, and 3-D
encounters (vertical and diagonal swaps, many-way antipodal standoffs) with both backends.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from test_mission import assert_safe_success

from mjswarm import atomica, encounters, mission
from mjswarm.mission import run_mission
from mjswarm.params import DEFAULT_PARAMS, M_RANGE
from mjswarm.scenario import Scenario, base_task, circle_scenario
from tuning.executor import LocalExecutor
from tuning.objective import EvalSpec

PAPER_CIRCLE = circle_scenario(12, radius=10.0, seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [base_task(t) for t in range(6)] + [PAPER_CIRCLE],
                         ids=lambda s: s.name)  # fmt: skip
def test_base_tasks_and_the_paper_circle_succeed_in_the_default_mode(scenario: Scenario) -> None:
    assert scenario.sim.compute == "modelled" and scenario.sim.deterministic_iterations is None
    res = run_mission(scenario, DEFAULT_PARAMS, check_invariant=True)
    assert_safe_success(res, scenario)
    assert res.compute_time > 0


def _longest_run(statuses: list[str], status: str) -> int:
    return max((len(list(g)) for k, g in itertools.groupby(statuses) if k == status), default=0)


@pytest.mark.slow
def test_measured_mode_on_a_three_times_slower_computer_keeps_every_drone_planning(
    monkeypatch,
) -> None:
    statuses: dict[int, list[str]] = {}
    real_replan = mission._Mission._replan

    def replan(self, i: int) -> None:
        real_replan(self, i)
        statuses.setdefault(i, []).append(self.drones[i].pending.result.status)

    monkeypatch.setattr(mission._Mission, "_replan", replan)
    sc = base_task(4).with_options(compute="measured", compute_scale=0.3)
    res = run_mission(sc, DEFAULT_PARAMS, check_invariant=True)
    assert res.invariant_violations == 0 and res.reason != "collision"
    assert len(statuses) == sc.n_drones
    for seq in statuses.values():
        assert "budget" in seq or "converged" in seq, seq
        # A drone starved by one slow solve tries again at its next replan (no lock-out).
        assert _longest_run(seq, "no_iteration_fits") < 10, seq


LONE_GRID = list(itertools.product(range(M_RANGE[0], M_RANGE[1] + 1), (0.3, 1.0, 2.0),
                                   (0.01, 0.05, 0.2)))  # fmt: skip


@pytest.mark.slow
def test_a_drone_alone_reaches_its_goal_at_every_theta_of_the_domain() -> None:
    specs = [
        EvalSpec(i, {"m": m, "T": t, "delta_opt": d}, 0, 0, wall_limit=600.0)
        for i, (m, t, d) in enumerate(LONE_GRID)
    ]
    ex = LocalExecutor(2)
    try:
        records = ex.run(specs)
    finally:
        ex.close()
    failed = [(s.params, r.status, r.reason) for s, r in zip(specs, records, strict=True)
              if not r.success]  # fmt: skip
    assert not failed, failed
    straight = 8.0 / 2.0
    assert all(r.mission_time >= straight for r in records)


def _diagonal_swap() -> Scenario:
    a, b = np.array([-2.0, -1.5, 0.8]), np.array([2.0, 1.5, 2.6])
    sc = encounters.vertical_swap()
    return Scenario(name="diagonal-swap", starts=np.array([a, b]), goals=np.array([b, a]),
                    drone_params=(None, None), limits=sc.limits, sim=sc.sim)  # fmt: skip


THREE_D = [encounters.vertical_swap(), _diagonal_swap(), encounters.antipodal(8, 4.0, 0)]


@pytest.mark.slow
@pytest.mark.parametrize("backend", atomica.BACKENDS)
@pytest.mark.parametrize("scenario", THREE_D, ids=lambda s: s.name)
def test_encounters_in_3d_succeed_with_both_backends(scenario: Scenario, backend: str) -> None:
    res = run_mission(scenario.with_options(planner=backend), check_invariant=True)
    assert_safe_success(res, scenario)


@pytest.mark.slow
def test_a_taller_separation_shape_flies_a_vertical_swap_safely() -> None:
    sc = encounters.vertical_swap(0.05)
    tall = dataclasses.replace(sc.limits, vertical_ratio=2.0)
    sc = Scenario(name=sc.name, starts=sc.starts, goals=sc.goals, drone_params=sc.drone_params,
                  limits=tall, sim=sc.sim)  # fmt: skip
    res = run_mission(sc, check_invariant=True)  # invariant in the ellipsoidal metric
    assert res.success and res.invariant_violations == 0, res.detail
