"""Missions flown the way users fly them: modelled compute budget, default backend (DESIGN §6.1).

Also measured mode on a slower computer, the default computer's trade-off (a small budget fails,
more budget pays, the best budget is interior), and 3-D encounters (vertical and diagonal swaps,
many-way antipodal standoffs) with both backends.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from test_mission import assert_safe_success

from mjswarm import atomica
from mjswarm.atomica.params import DEFAULT_PARAMS, PlannerParams
from mjswarm.mission import loop as mission
from mjswarm.mission import run_mission
from mjswarm.scenario import Scenario, base_task, circle_scenario, encounters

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
    real_planned = mission.Mission._planned

    def planned(self, i: int, *args) -> None:
        real_planned(self, i, *args)
        statuses.setdefault(i, []).append(self.drones[i].pending.result.status)

    monkeypatch.setattr(mission.Mission, "_planned", planned)
    sc = base_task(4).with_options(compute="measured", compute_scale=0.3)
    res = run_mission(sc, DEFAULT_PARAMS, check_invariant=True)
    assert res.invariant_violations == 0 and res.reason != "collision"
    assert len(statuses) == sc.n_drones
    for seq in statuses.values():
        assert "budget" in seq or "converged" in seq, seq
        # A drone starved by one slow solve tries again at its next replan (no lock-out).
        assert _longest_run(seq, "no_iteration_fits") < 10, seq


# The default onboard computer is one on which all three parameters of θ matter
# (benchmarks/landscape.py flies the full grid). Cells picked from that grid with margins far
# above the cross-CPU drift of a mission time (< 0.4 s measured, docs/reproducibility.md).
def _fly(task: int, m: int, T: float, delta: float):
    return run_mission(base_task(task), PlannerParams(m, T, delta))


@pytest.mark.slow
def test_on_the_default_computer_a_small_budget_fails_where_a_larger_one_flies() -> None:
    starved = _fly(0, 5, 1.0, 0.01)  # one CCP iteration at m = 5 costs more than 10 ms here
    assert not starved.success and starved.reason == "deadlock"
    assert starved.accepted_iterations == 0 and starved.starvation == starved.replans
    assert _fly(0, 5, 1.0, 0.04).success


@pytest.mark.slow
def test_on_the_default_computer_more_budget_pays_and_the_best_budget_is_interior() -> None:
    # Six drones: at m = 3, T = 1.5 s, 40 ms of budget flies 0.54 s faster than 10 ms.
    small, larger = _fly(5, 3, 1.5, 0.01), _fly(5, 3, 1.5, 0.04)
    assert small.success and larger.success
    assert small.mission_time - larger.mission_time >= 0.3
    # Four drones at m = 5, T = 1 s: 10 ms starves, 200 ms pays 0.9 s of latency; 40 ms flies.
    low, mid, high = _fly(4, 5, 1.0, 0.01), _fly(4, 5, 1.0, 0.04), _fly(4, 5, 1.0, 0.2)
    assert not low.success and mid.success and high.success
    assert high.mission_time - mid.mission_time >= 0.3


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
