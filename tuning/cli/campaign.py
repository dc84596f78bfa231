"""Command line of the campaigns: ``python -m tuning.average`` / ``single`` / ``random`` / ``tpe``.

Parsing and reporting only; the logic they drive lives in :mod:`tuning.campaign.loop` and the
approaches. Bad input is one line on stderr and exit status 2, found before torch is imported: the
campaign machinery (torch, BoTorch) is imported only once the command line, the settings and
every output have been checked.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjswarm.atomica.params import N_BASE_TASKS
from mjswarm.cli.parsing import DefaultsHelpFormatter, OneLineParser, bad_input, write_failed
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from mjswarm.scenario.environment import load_environment
from mjswarm.stop import command
from tuning.approaches.registry import make_approach
from tuning.campaign.executor import EXECUTORS, make_executor
from tuning.campaign.objective import OBJECTIVES
from tuning.campaign.settings import (
    CONFIRM_CANDIDATES,
    FIT_METHODS,
    LEVERS,
    MODELS,
    NEW_METHODS,
    STUDIES_DIR,
    Settings,
    compute_profile_spec,
    objective_spec,
)
from tuning.campaign.store import check_storage
from tuning.cli.common import add_compute_flags, add_watch_flags, watch_from_args

if TYPE_CHECKING:
    from tuning.approaches.base import Approach


DESCRIPTIONS = {"random": "random search", "tpe": "Optuna's TPE"}  # the others: multi-task BO


def _tasks(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 0,1,2, got {text!r}") from None


def campaign_parser(prog: str, approach: str) -> argparse.ArgumentParser:
    """The CLI of ``python -m tuning.average``, ``single``, ``random`` and ``tpe``."""
    p = OneLineParser(
        prog=prog,
        description=DESCRIPTIONS.get(approach, f"{approach} multi-task BO")
        + " of ATOMICA's θ = (m, T, δ_opt)",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument(
        "--study",
        help=f"study name; resumes if it exists (default: {approach}, or {approach}-independent "
        "with --model independent)",
    )
    p.add_argument(
        "--storage",
        type=Path,
        help=f"SQLite file (default: {STUDIES_DIR}/<study>.db in the working folder)",
    )
    p.add_argument(
        "--iterations",
        type=int,
        default=350,
        help="budget after the design (average, random, tpe: evaluations; single: rounds)",
    )
    p.add_argument("--init-per-task", type=int, default=18, help="initial points per task")
    p.add_argument("--rank", type=int, default=2, help="ICM task-covariance rank")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel evaluations")
    p.add_argument("--executor", choices=EXECUTORS, default="local")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--out", type=Path, help="parameter file (default: <study>.yaml beside the --storage file)"
    )
    p.add_argument(
        "--tasks", type=_tasks, default=tuple(range(N_BASE_TASKS)), help="base tasks, e.g. 0,1,2"
    )
    p.add_argument("--record-dir", type=Path, help="write a .rrd recording per evaluation here")
    p.add_argument("--json", action="store_true", help="print the final summary as one JSON line")
    p.add_argument("--beta-scale", type=float, default=0.05, help="single: β_n multiplier")
    p.add_argument("--penalty", type=float, help="failure reward (default: from initial design)")
    p.add_argument(
        "--objective",
        default="mission",
        help=f"{', '.join(OBJECTIVES)}, table:FILE (a table of tuning.table) or module:function",
    )
    p.add_argument("--eval-timeout", type=float, help="per-evaluation wall-clock limit (s)")
    p.add_argument(
        "--model", choices=MODELS, default="mtgp", help="mtgp, or independent: one GP per task"
    )
    p.add_argument(
        "--overlap",
        type=int,
        default=None,
        metavar="D",
        help="rounds decided ahead: round r+1 while rounds r−D+1..r fly, their points pending "
        "(default: a new study 1, a stored study its own)",
    )
    p.add_argument(
        "--no-overlap",
        dest="overlap",
        action="store_const",
        const=0,
        help="decide only when no evaluation flies (--overlap 0)",
    )
    p.add_argument(
        "--refit-z", type=float, default=3.0, help="refit when prediction errors exceed this"
    )
    p.add_argument("--fit-maxiter", type=int, default=50, help="L-BFGS iterations per fit")
    p.add_argument(
        "--fit-method",
        choices=FIT_METHODS,
        default=None,
        help="hyperparameter fit: dense (analytic gradient on at most 500 observations; new "
        "studies) or autograd (gpytorch's on all of them; studies stored before the option)",
    )
    p.add_argument(
        "--method",
        default=None,
        help=f"the method: paper, or levers joined by + ({', '.join(LEVERS)}; tuning.single: "
        f"design, race); default: a new study {NEW_METHODS['average']} (tuning.single "
        f"{NEW_METHODS['single']}), a stored study its own (docs/tuning.md)",
    )
    p.add_argument("--polish", type=int, default=3, help="grid maxima polished by gradient")
    p.add_argument(
        "--recommend",
        choices=("average", "single"),
        default="average",
        help="random: write one shared set or one set per task",
    )
    p.add_argument(
        "--confirm",
        type=int,
        default=None,
        help="θ flown on the objective at the end to choose the recommendation (rule's θ and "
        f"the next-ranked evaluated ones; 0: the rule's θ unflown; default {CONFIRM_CANDIDATES}, "
        "0 for tuning.average's racing methods, whose recommendation is flown on every task)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--environment", type=Path, help="environment block file to tune under")
    p.add_argument(
        "--faults",
        action="store_true",
        help="score θ under faults: every mission flies one random fault drawn from its seed "
        "(docs/flying.md#faults-in-flight); not the default",
    )
    add_compute_flags(p)
    add_watch_flags(p)
    return p


def default_study(approach: str, model: str) -> str:
    """The study name when ``--study`` is not given: the approach's, and the model's if not MTGP."""
    return approach if model == "mtgp" else f"{approach}-{model}"


def campaign_main(approach: Approach | str, argv: Sequence[str] | None = None) -> int:
    """Run the CLI for ``approach`` (an approach or its name); bad input → one line, exit 2.

    With a name, the approach's module (and torch) is imported only after every check passed.
    """
    name = approach if isinstance(approach, str) else approach.name
    prog = f"python -m tuning.{name}"
    return command(prog, lambda: _campaign_main(approach, name, prog, argv))


def _campaign_main(
    approach: Approach | str, name: str, prog: str, argv: Sequence[str] | None
) -> int:
    args = campaign_parser(prog, name).parse_args(argv)
    executor, watchers = None, []
    try:
        if args.workers < 1:
            raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ConfigError("--address: only with --executor ray")
        settings = Settings(
            approach=name,
            tasks=args.tasks,
            init_per_task=args.init_per_task,
            rank=args.rank,
            seed=args.seed,
            objective=objective_spec(args.objective),
            penalty=args.penalty,
            beta_scale=args.beta_scale,
            batch=args.workers if name == "average" else 1,
            model=args.model,
            overlap=args.overlap,
            refit_z=args.refit_z,
            fit_maxiter=args.fit_maxiter,
            fit_method=args.fit_method,
            method=args.method,
            polish=args.polish,
            recommend=args.recommend,
            eval_timeout=args.eval_timeout,
            environment=None
            if args.environment is None
            else load_environment(args.environment).to_dict(),
            faults=args.faults,
            compute=args.compute,
            compute_profile=compute_profile_spec(args.compute_profile),
            confirm=args.confirm,
        )
        study = args.study if args.study is not None else default_study(name, args.model)
        if not study.strip():
            raise ConfigError("--study: expected a name, got an empty one")
        storage = args.storage or STUDIES_DIR / f"{study}.db"
        out = args.out or storage.parent / f"{study}.yaml"
        watch = watch_from_args(args)
        rrd = watch.recording(storage, study)
        check_outputs(
            files=[("--storage", storage), ("--out", out), ("plot", out.with_suffix(".png"))]
            + ([("--record-campaign", rrd)] if rrd is not None else []),
            dirs=[("--record-dir", args.record_dir)],
        )
        check_storage(storage)
        if isinstance(approach, str):
            approach = make_approach(approach)
        from tuning.campaign.loop import Campaign
        from tuning.watch.observers import finish, observers

        executor = make_executor(args.executor, args.workers, args.address)
        watchers = observers(watch, storage, study)
        campaign = Campaign(
            approach,
            settings,
            storage,
            study,
            args.iterations,
            executor,
            record_dir=args.record_dir,
            progress=not args.quiet,
            observers=watchers,
        )
        summary = campaign.run()
        finish(watchers, summary)
        watchers = []
    except (ConfigError, ValueError) as err:
        return bad_input(prog, str(err).splitlines()[0])
    finally:
        if executor is not None:
            executor.close()
        for w in watchers:  # a campaign that stopped: what it showed so far stays
            w.close()
    status = 0
    try:
        png = campaign.write_outputs(summary, out)
        summary["parameter_file"], summary["plot"] = str(out), str(png)
    except OSError as err:  # the evaluations are in the study; rerunning writes the files
        summary["parameter_file"] = summary["plot"] = None
        path = err.filename or out
        status = write_failed(prog, "the parameter file or plot", path, err, "the study has it all")
    if args.json:
        print(json.dumps(summary))
    else:
        _print_table(summary)
    return status


def _print_table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    from tuning.campaign.loop import _fmt_theta

    table = Table(title=f"{summary['approach']} study {summary['study']}")
    table.add_column("task")
    table.add_column("best observed (s)")
    table.add_column("θ")
    for task, best in summary["best_observed"].items():
        if best is None:
            table.add_row(task, "no success", "")
        else:
            table.add_row(task, f"{best['mission_time']:.3f}", _fmt_theta(best["params"]))
    console = Console(soft_wrap=True)  # lines are never wrapped (a log file reads line by line)
    console.print(table)
    console.print(f"recommended: {summary['recommended']}")
    console.print(
        f"evaluations {summary['evaluations']} (failures {summary['failures']}), CPU s: "
        f"evaluations {summary['eval_cpu_s']:.1f}, optimiser {summary['optimiser_cpu_s']:.1f}"
    )
    if summary["parameter_file"] is not None:
        console.print(f"parameter file {summary['parameter_file']}, plot {summary['plot']}")
