"""Session set-up: the longest test modules start first, so the xdist workers finish together.

The README runs the suite as ``pytest -n auto --dist loadfile``: whole modules go to the workers,
by default the modules with the most tests first. The suite's time is in a few modules with few
tests (a whole pipeline in one module fixture, a tuner study over twenty functions): started
last, one of them runs alone on one worker while the other idles. Longest first (the LPT rule)
keeps both busy. The order was measured (``--durations``, per module) on a 2-core machine.

``mjswarm`` is imported here, before any test module imports numpy: it pins OpenBLAS's kernels
(:mod:`mjswarm.host`), which only works before numpy loads, so that missions flown inside the
test processes run the kernels the commands run (on an AVX-512 CPU OpenBLAS would otherwise pick
its SkylakeX kernels there, and the Haswell ones in the commands' processes).
"""

from __future__ import annotations

import pytest

import mjswarm  # noqa: F401 - first: pins the numerics before numpy loads (mjswarm.host)

LONGEST_FIRST = (
    "test_sweep.py",
    "test_reproduce.py",
    "test_tuning_heldout.py",
    "test_tuning_campaign.py",
    "test_tuning_e2e.py",
    "test_environment.py",
    "test_mission_default_mode.py",
)


def pytest_configure(config: pytest.Config) -> None:
    """Keep the collection order below as the order xdist hands modules out."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest modules first (stable: every module keeps its own order)."""
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
