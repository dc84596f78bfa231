"""Flags shared by the tuning command lines."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from mjswarm.atomica.compute import ComputeMode
from mjswarm.errors import ConfigError

if TYPE_CHECKING:
    from tuning.watch.observers import Watch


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


def add_watch_flags(p: argparse.ArgumentParser, campaign: bool = True) -> None:
    """--optuna / --no-optuna (the dashboard mirror); with ``campaign``: the Rerun campaign view."""
    p.add_argument(
        "--optuna",
        metavar="URL",
        help="Optuna storage of the mirror (default: <study>.optuna.db beside the --storage file, "
        "when optuna is installed: pip install 'mjswarm[dashboard]')",
    )
    p.add_argument("--no-optuna", action="store_true", help="no Optuna mirror")
    if not campaign:
        return
    p.add_argument(
        "--record-campaign",
        nargs="?",
        const="",
        metavar="FILE",
        help="write the campaign's Rerun view (default file: <study>.rrd beside --storage)",
    )
    p.add_argument("--spawn", action="store_true", help="stream the campaign view to a new viewer")
    p.add_argument("--connect", metavar="ADDR", help="stream the campaign view to a viewer there")


def watch_from_args(args: argparse.Namespace) -> Watch:
    """The :class:`~tuning.watch.observers.Watch` of the flags of :func:`add_watch_flags`.

    Raises:
        ConfigError: --optuna and --no-optuna together, --optuna without optuna installed,
            --optuna not an SQLAlchemy URL, or a live view that cannot work here.
    """
    from mjswarm.review.live import check_live
    from tuning.watch.observers import Watch, has_optuna

    if args.optuna is not None:
        if args.no_optuna:
            raise ConfigError("--optuna: not with --no-optuna")
        if "://" not in args.optuna:
            raise ConfigError(f"--optuna {args.optuna}: expected a URL like sqlite:///file.db")
        if not has_optuna():
            raise ConfigError("--optuna: optuna is not installed (pip install mjswarm[dashboard])")
    spawn, connect = getattr(args, "spawn", False), getattr(args, "connect", None)
    url = check_live(spawn, connect, viewer=False)
    return Watch(
        optuna=None if args.no_optuna else (args.optuna or ""),
        record=getattr(args, "record_campaign", None),
        url=url,
        spawn=spawn,
    )
