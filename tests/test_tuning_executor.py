import os

import pytest

from tuning.campaign.executor import WORKER_NICENESS, InProcessExecutor, LocalExecutor
from tuning.campaign.objective import EvalSpec


def specs(objective, n=4, wall_limit=None):
    return [
        EvalSpec(
            index=i,
            params={"m": 2 + i, "T": 0.5 + 0.2 * i, "delta_opt": 0.05},
            task=i % 3,
            seed=i,
            objective=objective,
            wall_limit=wall_limit,
        )
        for i in range(n)
    ]


@pytest.fixture(scope="module")
def pool():
    ex = LocalExecutor(workers=2)
    yield ex
    ex.close()


def test_local_pool_gives_the_in_process_answers(pool):
    seen = []
    local = pool.run(specs("synthetic"), seen.append)
    inproc = InProcessExecutor().run(specs("synthetic"))
    assert [r.result for r in local] == [r.result for r in inproc]
    assert sorted(r.index for r in seen) == [0, 1, 2, 3]


@pytest.mark.skipif(not hasattr(os, "getpriority"), reason="POSIX scheduling priorities")
def test_pool_workers_yield_the_cpu_to_the_campaign(pool):
    pool.run(specs("synthetic", n=2))
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    for worker in pool._pool:
        assert os.getpriority(os.PRIO_PROCESS, worker.proc.pid) == min(19, ours + WORKER_NICENESS)


@pytest.mark.parametrize("kind", ["inprocess", "local"])
def test_crash_is_a_failure_and_the_batch_goes_on(kind, pool):
    ex = pool if kind == "local" else InProcessExecutor()
    records = ex.run(specs("tuning.synthetic:crash"))
    assert [r.status for r in records] == ["ok", "crashed", "ok", "ok"]
    assert "synthetic crash" in records[1].reason


@pytest.mark.parametrize("kind", ["inprocess", "local"])
def test_hang_hits_the_time_limit(kind, pool):
    ex = pool if kind == "local" else InProcessExecutor()
    records = ex.run(specs("tuning.synthetic:hang", wall_limit=1.0))
    assert [r.status for r in records] == ["ok", "hung", "ok", "ok"]
    assert "time limit" in records[1].reason


def test_worker_death_is_a_failure_and_the_pool_recovers(pool):
    records = pool.run(specs("tuning.synthetic:die"))
    assert [r.status for r in records] == ["ok", "crashed", "ok", "ok"]
    assert "worker died" in records[1].reason
    assert all(r.status == "ok" for r in pool.run(specs("synthetic")))


@pytest.mark.parametrize("kind", ["inprocess", "local"])
def test_a_fed_spec_takes_the_first_free_worker_and_every_record_comes_back(kind, pool):
    slow, fast = specs("tuning.synthetic:uneven", n=2)  # index 0 sleeps 0.6 s, index 1 0.02 s
    fed = specs("synthetic", n=4)[2:]
    order = []

    def feed(idle):  # one more spec after each finished evaluation, none before the first
        if not order:
            return None if idle else []
        return [fed.pop(0)] if fed else None

    ex = pool if kind == "local" else InProcessExecutor()
    records = ex.run([slow, fast], lambda r: order.append(r.index), feed)
    assert [r.index for r in records] == [0, 1, 2, 3]  # in the order the specs came
    assert sorted(order) == [0, 1, 2, 3] and all(r.status == "ok" for r in records)
    if kind == "local":  # the fed specs flew on the fast one's worker while the slow one flew
        assert order.index(3) < order.index(0)


def test_a_feed_that_brings_nothing_while_nothing_flies_is_an_error(pool):
    with pytest.raises(RuntimeError, match="no specs while nothing was flying"):
        pool.run([], None, lambda idle: [])


RAY_LISTENERS = """
import json, psutil
from tuning.campaign.executor import RayExecutor
from tuning.campaign.objective import EvalSpec
ex = RayExecutor(workers=1)
spec = EvalSpec(index=0, params={"m": 3, "T": 1.0, "delta_opt": 0.05}, task=0, seed=0,
                objective="synthetic")
status = ex.run([spec])[0].status
tree = [psutil.Process(), *psutil.Process().children(recursive=True)]
addrs = []
for proc in tree:
    try:
        conns = proc.net_connections(kind="inet")
    except psutil.Error:
        continue
    addrs += [c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN]
ex.close()
print(json.dumps({"status": status, "listen": addrs}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("ray_imported_first", [False, True])
def test_local_ray_listens_on_loopback_only(tmp_path, ray_imported_first: bool) -> None:
    pytest.importorskip("ray")
    import ipaddress
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": str(root), "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)
    code = ("import ray\n" if ray_imported_first else "") + RAY_LISTENERS
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == "ok"
    assert out["listen"], "no listening socket found: the check would prove nothing"
    assert all(ipaddress.ip_address(a.removeprefix("::ffff:")).is_loopback for a in out["listen"])
