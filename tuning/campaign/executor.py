"""Where evaluations run: in this process, a local pool of worker processes, or a Ray cluster.

Every executor has the same contract (:class:`Executor`): ``run(specs, on_done, feed)`` evaluates
:class:`~tuning.campaign.objective.EvalSpec` s, calls ``on_done(record)`` as soon as each one
finishes (the campaign stores it immediately) and returns the records in the order the specs came.
A spec that raises, kills its worker or exceeds its wall-clock limit comes back as a ``crashed`` /
``hung`` record; the executor keeps going. Records depend only on the specs, so all executors give
the same answers for the same deterministic objective.

``feed`` (optional) brings more specs while the first ones fly, so that a worker that frees starts
the next evaluation at once instead of waiting for the slowest of a batch: the executor calls
``feed(idle)`` after every finished evaluation and, while a worker is free and nothing is queued,
every :data:`FEED_POLL` seconds. It returns the specs to queue (none yet: ``[]``) or None when
there will be no more; with ``idle`` true nothing is flying or queued, and it must then answer
(wait for its specs, or return None).

The local pool's workers run at a lower scheduling priority (:data:`WORKER_NICENESS`) than the
campaign's process: its decision is what the next evaluations wait for, so when the workers fill
every core it takes the CPU it needs at once and the workers keep the rest. Records do not depend
on it (a mission's compute is modelled, or measured in its own CPU time).

A local Ray instance (no ``address``) listens on loopback only: its dashboard is off, and Ray binds
its servers (GCS, raylet, object manager, workers, runtime-env agent) to the node address, which is
127.0.0.1 when multi-node clustering is off (:data:`RAY_LOCAL_ONLY`, set before ``import ray``).
"""

from __future__ import annotations

import ipaddress
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

from mjswarm import stop
from tuning.campaign.objective import EvalRecord, EvalSpec, failure_record, run_spec

OnDone = Callable[[EvalRecord], None]
Feed = Callable[[bool], Sequence[EvalSpec] | None]
FEED_POLL = 0.01  # s between calls of a feed while a worker waits for it
EXECUTORS = ("inprocess", "local", "ray")
WORKER_NICENESS = 10  # local pool workers: POSIX nice increment (CFS weight 110 against 1024)
RAY_LOCAL_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}  # Ray: no clustering, node IP loopback


class Executor(Protocol):
    """Runs batches of evaluations; see the module docstring for the contract."""

    workers: int

    def run(
        self, specs: Sequence[EvalSpec], on_done: OnDone | None = None, feed: Feed | None = None
    ) -> list[EvalRecord]:
        """Evaluate ``specs`` and what ``feed`` brings; records in the order the specs came."""
        ...

    def close(self) -> None:
        """Release workers."""
        ...


def noting(feed: Feed, note: Callable[[Sequence[EvalSpec]], None]) -> Feed:
    """``feed`` with every batch of specs it brings shown to ``note`` first.

    For wrappers that map records back to their specs (the campaign's progress, the pipeline's).
    """

    def noted(idle: bool) -> Sequence[EvalSpec] | None:
        got = feed(idle)
        if got:
            note(got)
        return got

    return noted


class _Timeout(BaseException):  # not caught by run_spec
    pass


class _Queue:
    """Specs waiting for a worker, refilled from the feed; every spec's position kept."""

    def __init__(self, specs: Sequence[EvalSpec], feed: Feed | None) -> None:
        self.items = list(specs)
        self.order = [s.index for s in specs]
        self._feed = feed
        self.open = feed is not None  # the feed may still bring specs

    def pull(self, idle: bool) -> None:
        """Ask the feed for more (``idle``: nothing flies or waits, so it must answer)."""
        if not self.open:
            return
        assert self._feed is not None
        more = self._feed(idle and not self.items)
        if more is None:
            self.open = False
            return
        if idle and not self.items and not more:
            raise RuntimeError("feed: returned no specs while nothing was flying")
        self.items.extend(more)
        self.order.extend(s.index for s in more)

    def poll_after(self, free: bool) -> float | None:
        """Seconds until the feed should be asked again (None: only when an evaluation ends)."""
        return FEED_POLL if self.open and free and not self.items else None


def _soonest(*timeouts: float | None) -> float | None:
    given = [t for t in timeouts if t is not None]
    return min(given) if given else None


class InProcessExecutor:
    """Runs evaluations one after another in this process (limit via SIGALRM on the main thread)."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(1, int(workers))

    def run(
        self, specs: Sequence[EvalSpec], on_done: OnDone | None = None, feed: Feed | None = None
    ) -> list[EvalRecord]:
        """Evaluate ``specs`` (and what ``feed`` brings) one after another."""
        queue, records = _Queue(specs, feed), []
        while True:
            stop.check()
            queue.pull(idle=True)  # nothing flies between two evaluations here
            if not queue.items:
                return records
            record = self._run_one(queue.items.pop(0))
            if on_done is not None:
                on_done(record)
            records.append(record)

    def _run_one(self, spec: EvalSpec) -> EvalRecord:
        use_alarm = (
            spec.wall_limit is not None and threading.current_thread() is threading.main_thread()
        )
        if not use_alarm:
            return run_spec(spec)

        def on_alarm(signum: int, frame: Any) -> None:
            raise _Timeout

        start = time.perf_counter()
        previous = signal.signal(signal.SIGALRM, on_alarm)
        try:
            signal.setitimer(signal.ITIMER_REAL, float(spec.wall_limit))
            return run_spec(spec)
        except _Timeout:
            wall = time.perf_counter() - start
            return failure_record(spec, "hung", f"time limit {spec.wall_limit:g} s", wall)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)

    def close(self) -> None:
        """Nothing to release."""


def _worker_main(conn: Connection) -> None:
    """Loop of a pool worker: receive a spec, send back its record; None stops."""
    stop.ignore_in_worker()  # the parent handles Ctrl-C and SIGTERM, and stops its workers
    if hasattr(os, "nice"):  # POSIX; elsewhere the workers keep the campaign's priority
        os.nice(WORKER_NICENESS)
    while True:
        try:
            spec = conn.recv()
        except EOFError:
            return
        if spec is None:
            return
        record = run_spec(spec)
        try:
            conn.send(record)
        except OSError:  # the owner is gone (killed, or stopped without waiting): so are we
            return


class _Worker:
    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.spec: EvalSpec | None = None
        self.started = 0.0

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5.0)
        self.conn.close()


class LocalExecutor:
    """A pool of ``workers`` persistent spawned processes; a hung or dead worker is replaced."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, int(workers or os.cpu_count() or 1))
        self._ctx = mp.get_context("spawn")  # no fork of a process holding torch threads
        self._pool: list[_Worker] = []

    def _ensure(self) -> None:
        self._pool = [w if w.proc.is_alive() else self._replace(w) for w in self._pool]
        while len(self._pool) < self.workers:
            self._pool.append(_Worker(self._ctx))

    def _replace(self, worker: _Worker) -> _Worker:
        worker.kill()
        return _Worker(self._ctx)

    def run(
        self, specs: Sequence[EvalSpec], on_done: OnDone | None = None, feed: Feed | None = None
    ) -> list[EvalRecord]:
        """Evaluate ``specs`` (and what ``feed`` brings) on the pool, ``workers`` at a time."""
        self._ensure()
        queue = _Queue(specs, feed)
        done: dict[int, EvalRecord] = {}

        def finish(record: EvalRecord) -> None:
            done[record.index] = record
            if on_done is not None:
                on_done(record)

        while True:
            queue.pull(idle=all(w.spec is None for w in self._pool))
            for worker in self._pool:
                if worker.spec is None and queue.items:
                    worker.spec, worker.started = queue.items.pop(0), time.perf_counter()
                    worker.conn.send(worker.spec)
            busy = [w for w in self._pool if w.spec is not None]
            if not busy:
                break
            now = time.perf_counter()
            deadlines = [
                w.started + w.spec.wall_limit - now for w in busy if w.spec.wall_limit is not None
            ]
            timeout = _soonest(
                max(0.0, min(deadlines)) if deadlines else None,
                queue.poll_after(len(busy) < len(self._pool)),
            )
            waits: list[Any] = [w.conn for w in busy] + [w.proc.sentinel for w in busy]
            wake = stop.wakeup_fd()
            ready = wait(waits + ([] if wake is None else [wake]), timeout)
            now = time.perf_counter()
            for i, worker in enumerate(self._pool):
                spec = worker.spec
                if spec is None:
                    continue
                wall = now - worker.started
                if worker.conn in ready:
                    try:
                        record = worker.conn.recv()
                    except (EOFError, OSError):
                        record = None
                    if record is not None:
                        worker.spec = None
                        finish(record)
                        continue
                if stop.requested() is not None:
                    continue  # a worker that died of the signal failed nothing
                if worker.conn in ready or worker.proc.sentinel in ready:
                    worker.proc.join(timeout=5.0)
                    code = worker.proc.exitcode
                    finish(failure_record(spec, "crashed", f"worker died (exit code {code})", wall))
                    self._pool[i] = self._replace(worker)
                elif spec.wall_limit is not None and wall >= spec.wall_limit:
                    reason = f"time limit {spec.wall_limit:g} s"
                    finish(failure_record(spec, "hung", reason, wall))
                    self._pool[i] = self._replace(worker)
            stop.check()  # what finished is stored; close() then ends the flying ones at once
        return [done[i] for i in queue.order]

    def close(self) -> None:
        """Stop all workers (after a stop request at once: what they fly is flown again)."""
        stopping = stop.requested() is not None
        for worker in self._pool:
            try:
                worker.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            if not stopping:
                worker.proc.join(timeout=2.0)
            worker.kill()
        self._pool = []


class RayExecutor:
    """Evaluations as Ray tasks on a cluster (``address``) or a local ``workers``-CPU instance."""

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self._environ = {k: os.environ.get(k) for k in RAY_LOCAL_ONLY}
        self._clustering: bool | None = None  # Ray's flag before a local start, restored by close
        if not address:
            os.environ.update(RAY_LOCAL_ONLY)  # read when ray is imported, inherited by its nodes
        try:
            import ray
        except ImportError:
            raise ValueError("executor: ray is not installed (pip install mjswarm[ray])") from None
        self._ray = ray
        self.workers = max(1, int(workers or os.cpu_count() or 1))
        self._owns = not ray.is_initialized()
        if self._owns:
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address:
                ray.init(address=address, **kwargs)
            else:
                self._clustering = _set_ray_clustering(False)  # ray may have been imported first
                node = ray.util.get_node_ip_address()
                if not ipaddress.ip_address(node).is_loopback:
                    raise ValueError(
                        f"executor: a local Ray instance would listen on {node}, not on loopback; "
                        "set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 before importing ray"
                    )
                ray.init(num_cpus=self.workers, dashboard_host=node, **kwargs)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(run_spec)

    def run(
        self, specs: Sequence[EvalSpec], on_done: OnDone | None = None, feed: Feed | None = None
    ) -> list[EvalRecord]:
        """Evaluate ``specs`` (and what ``feed`` brings) as Ray tasks, ``workers`` in flight."""
        ray = self._ray
        queue = _Queue(specs, feed)
        flight: dict[Any, tuple[EvalSpec, float]] = {}
        done: dict[int, EvalRecord] = {}

        def finish(record: EvalRecord) -> None:
            done[record.index] = record
            if on_done is not None:
                on_done(record)

        while True:
            queue.pull(idle=not flight)
            while queue.items and len(flight) < self.workers:
                spec = queue.items.pop(0)
                flight[self._remote.remote(spec)] = (spec, time.perf_counter())
            if not flight:
                break
            now = time.perf_counter()
            limits = [
                s.wall_limit - (now - t0) for s, t0 in flight.values() if s.wall_limit is not None
            ]
            timeout = _soonest(
                max(0.0, min(limits)) if limits else None,
                queue.poll_after(len(flight) < self.workers),
            )
            timeout = stop.POLL_S if timeout is None else min(timeout, stop.POLL_S)
            ready, _ = ray.wait(list(flight), num_returns=1, timeout=timeout)
            now = time.perf_counter()
            for ref in ready:
                spec, t0 = flight.pop(ref)
                try:
                    finish(ray.get(ref))
                except Exception as err:  # noqa: BLE001 - worker death, task error
                    reason = f"worker died ({type(err).__name__})"
                    finish(failure_record(spec, "crashed", reason, now - t0))
            for ref, (spec, t0) in list(flight.items()):
                if spec.wall_limit is not None and now - t0 >= spec.wall_limit:
                    ray.cancel(ref, force=True)
                    flight.pop(ref)
                    reason = f"time limit {spec.wall_limit:g} s"
                    finish(failure_record(spec, "hung", reason, now - t0))
            if stop.requested() is not None:
                for ref in flight:
                    ray.cancel(ref, force=True)
                stop.check()
        return [done[i] for i in queue.order]

    def close(self) -> None:
        """Shut down the Ray instance if this executor started it; restore Ray's clustering flag."""
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        if self._clustering is not None:
            _set_ray_clustering(self._clustering)
            self._clustering = None
        for key, value in self._environ.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _set_ray_clustering(enabled: bool) -> bool | None:
    """Set the flag Ray's driver read from RAY_LOCAL_ONLY at import; return its old value.

    The flag is private to Ray (``ray._private.ray_constants``); if it has moved, None is returned
    and the caller's check of the node address refuses to start a non-loopback instance.
    """
    try:
        from ray._private import ray_constants
    except ImportError:
        return None
    old = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if old is None:
        return None
    ray_constants.ENABLE_RAY_CLUSTER = enabled
    return bool(old)


def make_executor(kind: str, workers: int | None = None, address: str | None = None) -> Executor:
    """Executor by name: ``inprocess``, ``local`` or ``ray``."""
    if kind == "inprocess":
        return InProcessExecutor(workers or 1)
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(workers, address)
    raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
