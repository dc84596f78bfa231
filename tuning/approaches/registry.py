"""The approaches by name: each one's module (and with it torch) is imported only when asked for."""

from __future__ import annotations

from typing import TYPE_CHECKING

from tuning.campaign.settings import APPROACHES

if TYPE_CHECKING:
    from tuning.approaches.base import Approach


def make_approach(name: str) -> Approach:
    """The approach object of ``name`` (one of :data:`~tuning.campaign.settings.APPROACHES`)."""
    if name == "average":
        from tuning.approaches.average import AverageApproach

        return AverageApproach()
    if name == "single":
        from tuning.approaches.single import SingleTaskApproach

        return SingleTaskApproach()
    if name == "random":
        from tuning.approaches.random import RandomApproach

        return RandomApproach()
    if name == "tpe":
        from tuning.approaches.tpe import TPEApproach

        return TPEApproach()
    raise ValueError(f"approach: expected one of {', '.join(APPROACHES)}, got {name!r}")
