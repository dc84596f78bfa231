"""Command lines of the tuning package: campaigns (average, single, random) and the evaluation.

Parsing and reporting only; the logic they drive lives in :mod:`tuning.campaign` (and the approach
modules) and :mod:`tuning.evaluate`. Bad input is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mjswarm.cli import OneLineParser, bad_input
from mjswarm.errors import ConfigError
from mjswarm.params import N_BASE_TASKS
from tuning.campaign import STUDIES_DIR, Approach, Campaign, Settings, _fmt_theta
from tuning.executor import EXECUTORS, make_executor
from tuning.model import MODELS
from tuning.objective import OBJECTIVES


def _tasks(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 0,1,2, got {text!r}") from None


def campaign_parser(prog: str, approach: str) -> argparse.ArgumentParser:
    """The CLI shared by ``python -m tuning.average``, ``tuning.single`` and ``tuning.random``."""
    p = OneLineParser(
        prog=prog,
        description=("random search" if approach == "random" else f"{approach} multi-task BO")
        + " of ATOMICA's θ = (m, T, δ_opt)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--study", required=True, help="study name (resumes if it exists)")
    p.add_argument("--storage", type=Path, help="SQLite file (default tuning/studies/<study>.db)")
    p.add_argument(
        "--iterations",
        type=int,
        default=350,
        help="budget after the design (average, random: evaluations; single: rounds)",
    )
    p.add_argument("--init-per-task", type=int, default=18, help="initial points per task")
    p.add_argument("--rank", type=int, default=2, help="ICM task-covariance rank")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel evaluations")
    p.add_argument("--executor", choices=EXECUTORS, default="local")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, help="parameter file (default tuning/studies/<study>.yaml)")
    p.add_argument(
        "--tasks", type=_tasks, default=tuple(range(N_BASE_TASKS)), help="base tasks, e.g. 0,1,2"
    )
    p.add_argument("--record-dir", type=Path, help="write a .rrd recording per evaluation here")
    p.add_argument("--json", action="store_true", help="print the final summary as one JSON line")
    p.add_argument("--beta-scale", type=float, default=0.05, help="single: β_n multiplier")
    p.add_argument("--penalty", type=float, help="failure reward (default: from initial design)")
    p.add_argument(
        "--objective", default="mission", help=f"{', '.join(OBJECTIVES)} or module:function"
    )
    p.add_argument("--eval-timeout", type=float, help="per-evaluation wall-clock limit (s)")
    p.add_argument(
        "--model", choices=MODELS, default="mtgp", help="mtgp, or independent: one GP per task"
    )
    p.add_argument(
        "--no-overlap",
        dest="overlap",
        action="store_false",
        help="decide only when no evaluation flies (default: decide the next round meanwhile)",
    )
    p.add_argument(
        "--refit-z", type=float, default=3.0, help="refit when prediction errors exceed this"
    )
    p.add_argument("--fit-maxiter", type=int, default=50, help="L-BFGS iterations per fit")
    p.add_argument("--polish", type=int, default=3, help="grid maxima polished by gradient")
    p.add_argument(
        "--recommend",
        choices=("average", "single"),
        default="average",
        help="random: write one shared set or one set per task",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def campaign_main(approach: Approach, argv: Sequence[str] | None = None) -> int:
    """Run the CLI for ``approach``; bad input → one-line error, exit status 2."""
    prog = f"python -m tuning.{approach.name}"
    args = campaign_parser(prog, approach.name).parse_args(argv)
    executor = None
    try:
        if args.workers < 1:
            raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ConfigError("--address: only with --executor ray")
        settings = Settings(
            approach=approach.name,
            tasks=args.tasks,
            init_per_task=args.init_per_task,
            rank=args.rank,
            seed=args.seed,
            objective=args.objective,
            penalty=args.penalty,
            beta_scale=args.beta_scale,
            batch=args.workers if approach.name == "average" else 1,
            model=args.model,
            overlap=args.overlap,
            refit_z=args.refit_z,
            fit_maxiter=args.fit_maxiter,
            polish=args.polish,
            recommend=args.recommend,
            eval_timeout=args.eval_timeout,
        )
        storage = args.storage or STUDIES_DIR / f"{args.study}.db"
        out = args.out or storage.parent / f"{args.study}.yaml"
        executor = make_executor(args.executor, args.workers, args.address)
        campaign = Campaign(
            approach,
            settings,
            storage,
            args.study,
            args.iterations,
            executor,
            record_dir=args.record_dir,
            progress=not args.quiet,
        )
        summary = campaign.run()
        png = campaign.write_outputs(summary, out)
        summary["parameter_file"], summary["plot"] = str(out), str(png)
    except (ConfigError, ValueError) as err:
        return bad_input(prog, str(err).splitlines()[0])
    finally:
        if executor is not None:
            executor.close()
    if args.json:
        print(json.dumps(summary))
    else:
        _print_table(summary)
    return 0


def _print_table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{summary['approach']} study {summary['study']}")
    table.add_column("task")
    table.add_column("best observed (s)")
    table.add_column("θ")
    for task, best in summary["best_observed"].items():
        if best is None:
            table.add_row(task, "no success", "")
        else:
            table.add_row(task, f"{best['mission_time']:.3f}", _fmt_theta(best["params"]))
    console = Console()
    console.print(table)
    console.print(f"recommended: {summary['recommended']}")
    console.print(
        f"evaluations {summary['evaluations']} (failures {summary['failures']}), CPU s: "
        f"evaluations {summary['eval_cpu_s']:.1f}, optimiser {summary['optimiser_cpu_s']:.1f}"
    )
    console.print(f"parameter file {summary['parameter_file']}, plot {summary['plot']}")
