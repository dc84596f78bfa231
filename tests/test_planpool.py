"""Replans of one instant planned in parallel (simulation.workers): the serial loop's outcome bit
for bit, in the decentralized protocol with and without a lossy commit link; the sequential
protocol planned one after another; a dead worker costs nothing but the pool."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mjswarm.atomica.params import DEFAULT_PARAMS
from mjswarm.mission import loop as mission
from mjswarm.mission import planpool, run_mission
from mjswarm.mission.result import outcome_of
from mjswarm.scenario import circle_scenario
from mjswarm.scenario.environment import parse_environment

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def batches(monkeypatch) -> list[int]:
    """Sizes of the batches the pool was given (the parent's side of PlanPool.plan)."""
    sizes: list[int] = []
    real = planpool.PlanPool.plan

    def spy(self, requests):
        sizes.append(len(requests))
        return real(self, requests)

    monkeypatch.setattr(planpool.PlanPool, "plan", spy)
    return sizes


def _both(scenario):
    """The outcome with one planning process and with two."""
    serial = run_mission(scenario.with_options(workers=1), DEFAULT_PARAMS)
    parallel = run_mission(scenario.with_options(workers=2), DEFAULT_PARAMS)
    return serial, parallel


def test_a_parallel_mission_flies_as_the_serial_one_bit_for_bit(batches) -> None:
    serial, parallel = _both(circle_scenario(6, 5.0, 3))
    assert serial.success and serial.replans > 0
    assert parallel.outcome() == serial.outcome()
    assert batches and max(batches) == 6  # every drone of the circle replans at the same instants


def test_over_a_lossy_delayed_commit_link_too(batches) -> None:
    link = parse_environment({"sensing": {"commit_delay": 0.05, "commit_drop": 0.2}}, "test")
    serial, parallel = _both(circle_scenario(5, 4.0, 1).with_environment(link))
    assert serial.sim_time > 0
    assert parallel.outcome() == serial.outcome()
    assert max(batches) > 1


def test_the_sequential_protocol_is_planned_one_after_another(batches) -> None:
    serial, parallel = _both(circle_scenario(4, 4.0, 2).with_options(protocol="sequential"))
    assert parallel.outcome() == serial.outcome()
    assert batches == []  # each plan sees the earlier ones' pending commits: no pool


def test_a_dead_worker_loses_the_pool_not_the_plans() -> None:
    pool = planpool.PlanPool(2)
    sc = circle_scenario(3, 4.0, 0)
    requests = [mission.Mission(sc, [DEFAULT_PARAMS] * 3, None, None, False)._request(i)[0]
                for i in range(3)]  # fmt: skip
    first = pool.plan(requests)  # starts the worker
    for proc in list(pool._executor()._processes.values()):
        os.kill(proc.pid, signal.SIGKILL)
        proc.join()
    again = pool.plan(requests)
    assert pool.broken and pool._pool is None
    for a, b in zip(first, again, strict=True):
        assert (a.trajectory.ctrl == b.trajectory.ctrl).all() and a.costs == b.costs
    assert pool.plan(requests)[0].costs == first[0].costs  # later batches: in this process
    pool.close()


def test_play_workers_flag_gives_the_same_json(tmp_path) -> None:
    def play(*flags: str) -> str:
        res = subprocess.run(
            [sys.executable, "-m", "mjswarm.play", "--circle", "4", "--radius", "4", "--json",
             "--no-record", *flags],
            capture_output=True, text=True, cwd=tmp_path, timeout=300,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        return res.stdout

    one, two = (outcome_of(json.loads(play(*f))) for f in ((), ("--workers", "2")))
    assert one == two and one["success"]
