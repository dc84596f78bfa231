"""The warm-up loads every compiled kernel a mission uses, so no timed region compiles one."""

from __future__ import annotations

import importlib

import pytest

from mjswarm.atomica.params import DEFAULT_PARAMS
from mjswarm.curves import bernstein
from mjswarm.mission import run_mission
from mjswarm.mission.warmup import warm_kernels
from mjswarm.scenario import base_task

MODULES = (
    "mjswarm.atomica.linearise",
    "mjswarm.atomica.problem",
    "mjswarm.atomica.qp",
    "mjswarm.atomica.rows",
    "mjswarm.curves.bernstein",
    "mjswarm.flight.control",
    "mjswarm.flight.se3_kernel",
    "mjswarm.mission.monitor",
    "mjswarm.curves.separation",
    "mjswarm.curves.trajectory",
)


def _signatures() -> dict[str, int]:
    """Compiled specialisations of every numba kernel of the planner and monitor modules."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for name in MODULES:
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and not value.targetoptions.get("inline"):
                out[f"{name}.{attr}"] = len(value.signatures)
    return out


@pytest.mark.skipif(not bernstein.HAVE_NUMBA, reason="the kernels are compiled by numba")
def test_a_mission_after_the_warm_up_compiles_no_kernel():
    warm_kernels()
    warmed = _signatures()
    assert warmed and all(warmed.values()), f"kernels the warm-up missed: {warmed}"
    for task in (0, 3):  # one drone, and several planning around each other
        assert run_mission(base_task(task), DEFAULT_PARAMS).success
    assert _signatures() == warmed
