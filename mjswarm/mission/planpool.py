"""The replans due at one sim instant, planned in parallel (``simulation.workers``, ``--workers``).

In the decentralized protocol a drone plans from the commits published before the instant (its
own and its neighbours'; a commit changes only when a plan is published), so the replans that fall
at the same instant are independent of each other and of their order. :class:`PlanPool` plans
them on ``workers`` processes: this one takes the first share, worker processes the rest, and the
results come back in drone order. Each is ``atomica.plan`` on the same inputs, and the planner keeps
nothing between calls but compiled problem shapes (which change no result), so a mission flies
bit for bit as with one worker. The sequential protocol (each plan sees the earlier ones' pending
commits) is planned one after another whatever ``workers`` is.

Worker processes are started once per process (``forkserver``: they fork from a clean server, not
from a mission with a recording thread) and kept for the next mission. A worker that dies is a
lost pool, not a failed flight: it is logged, and that batch and every later one are planned in
this process (the same results). As with any ``multiprocessing`` code, a script that sets
``workers`` > 1 must guard its entry point (``if __name__ == "__main__":``): the workers import it.
"""

from __future__ import annotations

import atexit
import logging
import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mjswarm import atomica, stop
from mjswarm.atomica.params import PlannerLimits, PlannerParams
from mjswarm.curves.trajectory import Trajectory

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanRequest:
    """One replan: the arguments of :func:`mjswarm.atomica.plan` (``options``: its keywords)."""

    commit: Trajectory
    t_s: float  # s, plan start on the own knot grid
    goal: np.ndarray  # (3,) m
    neighbours: Sequence[Trajectory]
    params: PlannerParams
    limits: PlannerLimits
    options: dict[str, Any] = field(default_factory=dict)


def solve(request: PlanRequest) -> atomica.PlanResult:
    """Plan one request (in whichever process runs it)."""
    r = request
    return atomica.plan(r.commit, r.t_s, r.goal, r.neighbours, r.params, r.limits, **r.options)


def solve_all(requests: Sequence[PlanRequest]) -> list[atomica.PlanResult]:
    """Plan a share of one instant's requests, in order (one message: shared commits once)."""
    return [solve(r) for r in requests]


def _warm() -> None:
    """Worker start-up: import the planner and load its kernels before the first request.

    Signals are ignored: the mission's process stops, and with it its pool.
    """
    stop.ignore_in_worker()
    import mjswarm.atomica.registry  # noqa: F401, PLC0415 - the import is the warm-up
    from mjswarm.mission.warmup import warm_kernels  # noqa: PLC0415

    warm_kernels()


class PlanPool:
    """``workers`` processes planning the replans of one instant: this one and workers − 1 more."""

    def __init__(self, workers: int) -> None:
        if workers < 2:
            raise ValueError(f"workers: expected ≥ 2 for a pool, got {workers}")
        self.workers = workers
        self.broken = False  # a worker died: every later batch is planned in this process
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            methods = multiprocessing.get_all_start_methods()
            method = "forkserver" if "forkserver" in methods else "spawn"
            self._pool = ProcessPoolExecutor(
                self.workers - 1, mp_context=multiprocessing.get_context(method), initializer=_warm
            )
        return self._pool

    def plan(self, requests: Sequence[PlanRequest]) -> list[atomica.PlanResult]:
        """The results of ``requests``, in their order; as :func:`solve` one after another would."""
        if len(requests) < 2 or self.broken:
            return solve_all(requests)
        # Contiguous shares of ⌈n / workers⌉, one message each (pickled once, the commits that
        # its requests share are sent once); this process plans the first.
        size = -(-len(requests) // self.workers)
        shares = [requests[k : k + size] for k in range(0, len(requests), size)]
        try:
            futures = [self._executor().submit(solve_all, share) for share in shares[1:]]
            results = solve_all(shares[0])
            for future in futures:
                results += future.result()
            return results
        except BrokenProcessPool as err:  # the same results, planned here
            self._lost(err)
            return solve_all(requests)

    def _lost(self, err: BaseException) -> None:
        """A worker died (killed, out of memory, or a script without a ``__main__`` guard)."""
        LOG.warning("plan pool: a worker process died (%s); planning in this process from now on",
                    err)  # fmt: skip
        self.broken = True
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        """Stop the worker processes (a later :meth:`plan` starts new ones)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


_POOLS: dict[int, PlanPool] = {}


def pool(workers: int) -> PlanPool | None:
    """This process's pool of ``workers`` processes, kept between missions (None for 1)."""
    if workers < 2:
        return None
    if workers not in _POOLS:
        _POOLS[workers] = PlanPool(workers)
    return _POOLS[workers]


@atexit.register
def close_all() -> None:
    """Stop every pool's workers."""
    for p in _POOLS.values():
        p.close()
