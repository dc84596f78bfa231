"""Command line of ``python -m tuning.export``: the Optuna mirror of a study or evaluation file.

Parsing and reporting only (:func:`tuning.watch.mirror.rebuild`,
:func:`tuning.watch.importance.study_importance`). The study file is only read. Bad input is one
line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from mjswarm.cli.parsing import DefaultsHelpFormatter, OneLineParser, bad_input
from mjswarm.errors import ConfigError
from mjswarm.stop import stoppable

PROG = "python -m tuning.export"


def parser() -> argparse.ArgumentParser:
    """The command's flags."""
    p = OneLineParser(
        prog=PROG,
        description="Mirror the studies of a study file into an Optuna storage (for "
        "optuna-dashboard), or print the importance of m, T and δ_opt in one of them.",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("storage", type=Path, metavar="STUDY.db", help="the study file (read only)")
    p.add_argument(
        "--optuna",
        metavar="URL",
        help="Optuna storage to write (default: <STUDY>.optuna.db beside the study file)",
    )
    p.add_argument("--study", action="append", metavar="NAME", help="only this study (repeatable)")
    p.add_argument(
        "--importance",
        action="store_true",
        help="print the PED-ANOVA importance of m, T, δ_opt per task as JSON instead",
    )
    p.add_argument(
        "--record-campaign",
        metavar="FILE",
        type=Path,
        help="write the Rerun view of the campaign --study NAME (and its confirmations) to FILE "
        "instead; its recommendation from <study>.yaml or <study>_params.yaml beside the file",
    )
    p.add_argument("--quiet", action="store_true", help="no summary line")
    return p


def is_evaluation(path: Path) -> bool:
    """True if ``path`` is an evaluation database (:mod:`tuning.paper.evalstore`)."""
    from tuning.campaign.store import sqlite_tables
    from tuning.paper.evalstore import TABLES

    info = sqlite_tables(path, f"{path}")
    return info is not None and set(info[0]) == TABLES


def _evaluation(args: argparse.Namespace) -> int:
    """Mirror an evaluation database (no --study, no --importance: those are a campaign's)."""
    from tuning.watch.evaluation import rebuild_evaluation
    from tuning.watch.mirror import mirror_path, mirror_url
    from tuning.watch.observers import has_optuna

    for flag, value in (("--study", args.study), ("--importance", args.importance),
                        ("--record-campaign", args.record_campaign)):  # fmt: skip
        if value:
            raise ConfigError(f"{flag}: not for an evaluation")
    if args.optuna is not None and "://" not in args.optuna:
        raise ConfigError(f"--optuna {args.optuna}: expected a URL like sqlite:///file.db")
    if not has_optuna():
        raise ConfigError("optuna is not installed (pip install 'mjswarm[dashboard]')")
    url = args.optuna or mirror_url(mirror_path(args.storage))
    written = rebuild_evaluation(args.storage, url)
    if not args.quiet:
        print(f"{url}: {written} mission trials written", file=sys.stderr)
    return 0


def _record(args: argparse.Namespace, names: Sequence[str]) -> int:
    """The Rerun view of one stored campaign (``--record-campaign``)."""
    import yaml

    from mjswarm.outputs import check_outputs
    from tuning.watch.rerun_view import record_study

    if args.optuna is not None or args.importance:
        raise ConfigError("--record-campaign: not with --optuna or --importance")
    campaigns = [n for n in (args.study or names) if "/confirm@" not in n]
    if len(campaigns) != 1:
        raise ConfigError("--record-campaign: name one campaign with --study")
    check_outputs(files=[("--record-campaign", args.record_campaign)])
    name, folder = campaigns[0], args.storage.parent
    recommended = None
    for candidate in (folder / f"{name}.yaml", folder / f"{name}_params.yaml"):
        if candidate.is_file():
            recommended = yaml.safe_load(candidate.read_text())
            break
    n = record_study(args.storage, name, args.record_campaign, recommended)
    if not args.quiet:
        print(f"{args.record_campaign}: {n} evaluations of {name}", file=sys.stderr)
    return 0


@stoppable(PROG, resumable=False)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line."""
    args = parser().parse_args(argv)
    from tuning.campaign.store import study_names
    from tuning.watch.mirror import mirror_path, mirror_url
    from tuning.watch.observers import has_optuna

    try:
        if not args.storage.is_file():
            raise ConfigError(f"{args.storage}: no such study file")
        if is_evaluation(args.storage):
            return _evaluation(args)
        names = study_names(args.storage)
        if not names:
            raise ConfigError(f"{args.storage}: holds no study")
        for name in args.study or []:
            if name not in names:
                raise ConfigError(f"--study {name}: not in {args.storage} ({', '.join(names)})")
        if args.record_campaign is not None:
            return _record(args, names)
        if args.optuna is not None and "://" not in args.optuna:
            raise ConfigError(f"--optuna {args.optuna}: expected a URL like sqlite:///file.db")
        if not has_optuna():
            raise ConfigError("optuna is not installed (pip install 'mjswarm[dashboard]')")
        if args.importance:
            if args.optuna is not None:
                raise ConfigError("--importance: not with --optuna")
            if len(args.study or names) != 1:
                raise ConfigError("--importance: name one study with --study")
            from tuning.watch.importance import study_importance

            name = (args.study or names)[0]
            print(json.dumps({name: study_importance(args.storage, name)}, indent=1))
            return 0
        url = args.optuna or mirror_url(mirror_path(args.storage))
        from tuning.watch.mirror import rebuild

        written = rebuild(args.storage, url, args.study)
    except ConfigError as err:
        return bad_input(PROG, str(err).splitlines()[0])
    if not args.quiet:
        parts = ", ".join(f"{n}: {k}" for n, k in written.items())
        print(f"{url}: trials written per study ({parts})", file=sys.stderr)
    return 0
