"""ATOMICA planner: one drone, one replan, by an anytime convex–concave procedure (DESIGN §5).

The package is laid out as the problem apart from its solvers:

- ``problem``: the subproblem stated once (free variables, scaling, neighbour intervals,
  hull-closest-point linearisation with the 3-D sidestep rule, cost, verification);
- ``backend``: the protocol every subproblem solver implements and the work record it reports
  for the compute model;
- ``ipopt``, ``qp``: the two backends (Ipopt on the exact problem; DAQP on a polytope QP);
- ``ccp``: the backend-agnostic CCP loop and its budget (``plan``, ``PlanResult``);
- ``registry``: the backends by name (``BACKENDS``), one instance each.

Public API: ``plan``, ``PlanResult``, ``BACKENDS``, ``guess_ctrl``, ``snap_weight``,
``clear_cache``.
"""

from __future__ import annotations

from mjswarm.atomica.backend import Backend, SolverWork
from mjswarm.atomica.ccp import Budget, PlanResult, plan
from mjswarm.atomica.linearise import SIDESTEP_ANGLE
from mjswarm.atomica.problem import guess_ctrl, snap_weight
from mjswarm.atomica.qp import POLYTOPE_FACETS, POLYTOPE_LOSS, ball_polytope
from mjswarm.atomica.registry import BACKENDS, clear_cache

__all__ = [
    "BACKENDS",
    "POLYTOPE_FACETS",
    "POLYTOPE_LOSS",
    "SIDESTEP_ANGLE",
    "Backend",
    "Budget",
    "PlanResult",
    "SolverWork",
    "ball_polytope",
    "clear_cache",
    "guess_ctrl",
    "plan",
    "snap_weight",
]
