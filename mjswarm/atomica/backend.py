"""The seam between the CCP loop and a subproblem solver: the protocol every backend implements.

A backend turns one linearised ATOMICA subproblem (the :class:`Subproblem`, the current iterate
and its separating half-spaces) into candidate iterates, and reports what it did in a
:class:`SolverWork` record, from which the compute model charges the iteration (DESIGN §5.7,
§6.1). The CCP loop (``ccp.py``) verifies and accepts candidates itself; a backend never
decides acceptance.

Adding a backend: one module with a class that has ``name`` and ``open``, registered in
``BACKENDS`` (``__init__.py``); the contract tests run over every registered backend.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np

from mjswarm.atomica.problem import Subproblem


@dataclass
class SolverWork:
    """What one CCP iteration's solver did: the compute model's input (counts, no clock).

    Attributes:
        backend: the solver that ran the iteration ("ipopt" or "qp"; a QP plan can fall back to
            an Ipopt iteration).
        intervals: neighbour constraint intervals of the subproblem.
        solves: solver calls (Ipopt: warm then cold attempts; QP: working-set rounds).
        inner_iterations: Ipopt iterations summed over solves (0 for the QP).
        inner_row_iterations: Σ inner iterations × constraint rows (Ipopt).
        inner_var_iterations: Σ inner iterations × variables (Ipopt).
        qp_row_work: Σ over QP solves of rows × variables² (dense active-set work).
        qp_var_work: Σ over QP solves of variables³ (dense factorisation work).
        build_time: s of thread CPU time spent compiling a solver inside this iteration (a
            fallback built on demand); never charged.
    """

    backend: str
    intervals: int
    solves: int = 0
    inner_iterations: int = 0
    inner_row_iterations: int = 0
    inner_var_iterations: int = 0
    qp_row_work: float = 0.0
    qp_var_work: float = 0.0
    build_time: float = 0.0


@dataclass
class Step:
    """One subproblem solve in progress: candidates (lazy) and the work record they fill.

    Iterating ``candidates`` runs the solver; a backend may try several solves (warm, then cold)
    and yields each solution's scaled free variables (3 nz,) in turn, filling ``work`` as it goes.
    The loop stops iterating at the first candidate it accepts, so later solves never run.
    """

    candidates: Iterator[np.ndarray]
    work: SolverWork
    state: object = None  # backend state to keep if a candidate is accepted (warm start)


class Session(Protocol):
    """A backend opened on one replan's subproblem (holds warm-start state between iterations)."""

    def step(self, x0: np.ndarray, a_dir: np.ndarray, rhs: np.ndarray) -> Step:
        """Start solving the subproblem linearised at iterate x0 (3 nz,) by (a_dir, rhs)."""
        ...

    def accepted(self, step: Step) -> None:
        """The loop accepted a candidate of ``step``: keep what warm-starts the next one."""
        ...


class Backend(Protocol):
    """A subproblem solver: opens a session per replan (compiled per shape, cached)."""

    name: str

    def open(self, sub: Subproblem) -> tuple[Session, float]:
        """A session on ``sub`` and the s of thread CPU time spent compiling (0 when cached)."""
        ...

    def clear(self) -> None:
        """Forget every compiled solver."""
        ...


Pattern = tuple[tuple[int, ...], ...]  # intervals per own segment, per neighbour slot
ShapeT = TypeVar("ShapeT")


class ShapeCache(Generic[ShapeT]):
    """Compiled problem shapes by (m, interval pattern), built once per process.

    Never rebuild per call: building costs more than solving (DESIGN §5.5).
    """

    def __init__(self, build: Callable[[int, Pattern], ShapeT]) -> None:
        self._build = build
        self._shapes: dict[tuple[int, Pattern], ShapeT] = {}

    def get(self, m: int, pattern: Pattern) -> tuple[ShapeT, float]:
        """The shape for (m, pattern) and the s of thread CPU time spent building it (0: cached)."""
        key = (m, pattern)
        if key in self._shapes:
            return self._shapes[key], 0.0
        t0 = time.thread_time()
        shape = self._shapes[key] = self._build(m, pattern)
        return shape, time.thread_time() - t0

    def clear(self) -> None:
        """Forget every shape."""
        self._shapes.clear()
