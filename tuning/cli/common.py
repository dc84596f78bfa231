"""Flags shared by the tuning command lines."""

from __future__ import annotations

import argparse

from mjswarm.compute import ComputeMode


def add_compute_flags(p: argparse.ArgumentParser) -> None:
    """--compute and --compute-profile: the compute model of every mission flown."""
    p.add_argument(
        "--compute",
        choices=[m.value for m in ComputeMode],
        default=ComputeMode.MODELLED.value,
        help="how CCP iterations are charged: modelled (a compute profile, no clock: results "
        "independent of the machine) or measured (this machine's CPU time)",
    )
    p.add_argument(
        "--compute-profile",
        metavar="NAME|FILE",
        help="compute profile of the modelled budget (default: the shipped 'default')",
    )
