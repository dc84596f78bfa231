"""The registered subproblem backends, by name (``params.PLANNER_BACKENDS``), one instance each.

Apart from the package's ``__init__`` so that the CCP loop (:mod:`mjswarm.atomica.ccp`) can look a
backend up without importing the package that imports it.
"""

from __future__ import annotations

from mjswarm.atomica.backend import Backend
from mjswarm.atomica.ipopt import IpoptBackend
from mjswarm.atomica.params import PLANNER_BACKENDS
from mjswarm.atomica.qp import QPBackend
from mjswarm.atomica.socp import SOCPBackend

_IPOPT = IpoptBackend()
BACKENDS: dict[str, Backend] = {"ipopt": _IPOPT, "qp": QPBackend(_IPOPT), "socp": SOCPBackend()}
assert tuple(BACKENDS) == PLANNER_BACKENDS, "params.PLANNER_BACKENDS names the registry"


def clear_cache() -> None:
    """Forget every compiled solver (tests, memory)."""
    for backend in BACKENDS.values():
        backend.clear()
