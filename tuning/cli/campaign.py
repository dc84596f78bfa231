"""Command lines of the tuning package: campaigns (average, single, random) and the evaluation.

Parsing and reporting only; the logic they drive lives in :mod:`tuning.campaign.loop` (and the
approach
modules) and :mod:`tuning.paper.evaluate`. Bad input is one line on stderr and exit status 2, found
before torch is imported: the campaign machinery (torch, BoTorch) is imported only once the
command line, the settings and every output have been checked.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjswarm.cli import (
    DefaultsHelpFormatter,
    OneLineParser,
    bad_input,
    check_outputs,
    publish_folder,
    write_failed,
)
from mjswarm.compute import ComputeMode, resolve_profile
from mjswarm.errors import ConfigError
from mjswarm.params import DEFAULT_BACKEND, N_BASE_TASKS, PLANNER_BACKENDS, load_param_file
from mjswarm.scenario.environment import load_environment
from tuning.approaches.registry import make_approach
from tuning.campaign.executor import EXECUTORS, make_executor
from tuning.campaign.objective import OBJECTIVES
from tuning.campaign.progress import ProgressLine
from tuning.campaign.settings import CONFIRM_CANDIDATES, MODELS, STUDIES_DIR, Settings
from tuning.campaign.store import check_storage
from tuning.paper import evaluate as ev

if TYPE_CHECKING:
    from tuning.approaches.base import Approach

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
        help="budget after the design (average, random: evaluations; single: rounds)",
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
    p.add_argument(
        "--confirm",
        type=int,
        default=CONFIRM_CANDIDATES,
        help="θ flown on the objective at the end to choose the recommendation (rule's θ and "
        "the next-ranked evaluated ones; 0: the rule's θ unflown)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--environment", type=Path, help="environment block file to tune under")
    add_compute_flags(p)
    return p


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


def compute_profile_spec(spec: str | None) -> str | None:
    """The --compute-profile value, checked now, a file made absolute (workers may cd)."""
    if spec is None:
        return None
    try:
        resolve_profile(spec)
    except ConfigError as err:
        raise ConfigError(f"--compute-profile: {err}") from None
    path = Path(spec)
    return str(path.resolve()) if path.suffix in (".yaml", ".yml") or "/" in spec else spec


def default_study(approach: str, model: str) -> str:
    """The study name when ``--study`` is not given: the approach's, and the model's if not MTGP."""
    return approach if model == "mtgp" else f"{approach}-{model}"


def campaign_main(approach: Approach | str, argv: Sequence[str] | None = None) -> int:
    """Run the CLI for ``approach`` (an approach or its name); bad input → one line, exit 2.

    With a name, the approach's module (and torch) is imported only after every check passed.
    """
    name = approach if isinstance(approach, str) else approach.name
    prog = f"python -m tuning.{name}"
    args = campaign_parser(prog, name).parse_args(argv)
    executor = None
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
            objective=args.objective,
            penalty=args.penalty,
            beta_scale=args.beta_scale,
            batch=args.workers if name == "average" else 1,
            model=args.model,
            overlap=args.overlap,
            refit_z=args.refit_z,
            fit_maxiter=args.fit_maxiter,
            polish=args.polish,
            recommend=args.recommend,
            eval_timeout=args.eval_timeout,
            environment=None
            if args.environment is None
            else load_environment(args.environment).to_dict(),
            compute=args.compute,
            compute_profile=compute_profile_spec(args.compute_profile),
            confirm=args.confirm,
        )
        study = args.study if args.study is not None else default_study(name, args.model)
        if not study.strip():
            raise ConfigError("--study: expected a name, got an empty one")
        storage = args.storage or STUDIES_DIR / f"{study}.db"
        out = args.out or storage.parent / f"{study}.yaml"
        check_outputs(
            files=[("--storage", storage), ("--out", out), ("plot", out.with_suffix(".png"))],
            dirs=[("--record-dir", args.record_dir)],
        )
        check_storage(storage)
        if isinstance(approach, str):
            approach = make_approach(approach)
        from tuning.campaign.loop import Campaign

        executor = make_executor(args.executor, args.workers, args.address)
        campaign = Campaign(
            approach,
            settings,
            storage,
            study,
            args.iterations,
            executor,
            record_dir=args.record_dir,
            progress=not args.quiet,
        )
        summary = campaign.run()
    except (ConfigError, ValueError) as err:
        return bad_input(prog, str(err).splitlines()[0])
    finally:
        if executor is not None:
            executor.close()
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


# -- python -m tuning.evaluate ----------------------------------------------------------------
def _name_file(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"expected NAME=FILE, got {text!r}")
    if not ev._NAME.fullmatch(name):
        raise argparse.ArgumentTypeError(
            f"NAME in {text!r} must start with a letter or digit and use only letters, digits, "
            "'_', '.', '-'"
        )
    return name, path


def evaluate_parser(prog: str = "python -m tuning.evaluate") -> argparse.ArgumentParser:
    """The evaluation CLI."""
    defaults = " ".join(
        f"{n}={p.relative_to(ev.DEFAULTS_DIR.parent.parent)}" for n, p in ev.DEFAULT_SETS.items()
    )
    p = OneLineParser(prog=prog, description="fly parameter sets on random circle scenarios")
    p.add_argument(
        "--params",
        nargs="+",
        type=_name_file,
        metavar="NAME=FILE",
        help=f"parameter sets to compare (default: {defaults})",
    )
    p.add_argument(
        "--sizes", nargs="+", type=int, default=list(ev.DEFAULT_SIZES), metavar="N", help="drones"
    )
    p.add_argument("--scenarios", type=int, default=3, help="random scenarios per size")
    p.add_argument("--trials", type=int, default=5, help="trials per scenario (mission seeds)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (fixes the scenarios)")
    p.add_argument("--workers", type=int, default=1, help="missions in parallel")
    p.add_argument(
        "--executor", choices=EXECUTORS, help="default: inprocess for 1 worker, else local"
    )
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--wall-limit", type=float, help="wall-clock limit per mission (s)")
    p.add_argument("--out", type=Path, default=Path("evaluation"), help="output folder")
    p.add_argument("--record-dir", type=Path, help="write a .rrd recording per mission here")
    p.add_argument("--json", action="store_true", help="print one summary JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--deterministic", type=int, help=argparse.SUPPRESS)  # fixed CCP iterations
    p.add_argument("--planner", choices=PLANNER_BACKENDS, default=DEFAULT_BACKEND,
                   help="ATOMICA subproblem solver")  # fmt: skip
    p.add_argument("--environment", type=Path, help="environment block file to fly under")
    add_compute_flags(p)
    return p


def _evaluate_progress(bar: ProgressLine) -> Callable[[int, int, ev.MissionRow], None]:
    def report(count: int, total: int, row: ev.MissionRow) -> None:
        job = row.job
        what = f"T_m {row.mission_time:.2f} s" if row.success else f"{row.status}: {row.reason}"
        bar.update(
            count,
            total,
            f"[{count}/{total}] {job.set_name} n={job.size} scenario {job.scenario_index} "
            f"trial {job.trial}: {what} ({row.wall_time:.1f} s wall)",
            stage="evaluation",
        )

    return report


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """``python -m tuning.evaluate``: bad input → one-line error, exit status 2."""
    prog = "python -m tuning.evaluate"
    args = evaluate_parser(prog).parse_args(argv)
    executor = None
    try:
        pairs = args.params or [(n, str(p)) for n, p in ev.DEFAULT_SETS.items()]
        names = [n for n, _ in pairs]
        if len(set(names)) != len(names):
            raise ValueError(f"--params: repeated NAME in {names}")
        sets = {name: load_param_file(path) for name, path in pairs}
        if args.workers < 1:
            raise ValueError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ValueError("--address: only with --executor ray")
        environment = None if args.environment is None else load_environment(args.environment)
        jobs = ev.plan_jobs(
            sets,
            args.sizes,
            args.scenarios,
            args.trials,
            args.seed,
            deterministic=args.deterministic,
            planner=args.planner,
            record_dir=args.record_dir,
            wall_limit=args.wall_limit,
            environment=environment,
            compute=args.compute,
            compute_profile=compute_profile_spec(args.compute_profile),
        )
        check_outputs(
            files=[("--out", args.out / name) for name in ev.OUTPUT_FILES.values()],
            dirs=[("--out", args.out), ("--record-dir", args.record_dir)],
            inputs=[path for _, path in pairs],
        )
        kind = args.executor or ("inprocess" if args.workers == 1 else "local")
        executor = make_executor(kind, args.workers, args.address)
    except (ConfigError, ValueError, OSError) as err:
        if executor is not None:
            executor.close()
        return bad_input(prog, str(err).splitlines()[0])
    wall0 = time.perf_counter()
    bar = ProgressLine(enabled=not args.quiet)
    try:
        rows = ev.run_jobs(jobs, executor, None if args.quiet else _evaluate_progress(bar))
    finally:
        bar.close()
        executor.close()
    wall = time.perf_counter() - wall0
    header = (
        f"Seed {args.seed}; sizes {' '.join(map(str, args.sizes))}; {args.scenarios} scenario(s) "
        f"× {args.trials} trial(s) per size; circle radius {ev.RADIUS:g} m; start jitter "
        f"{ev.START_JITTER:g} m."
        + (
            ""
            if args.deterministic is None
            else f" Deterministic planner: {args.deterministic} CCP iterations."
        )
        + f" Compute: {args.compute} (profile {resolve_profile(args.compute_profile).name})."
        + ("" if environment is None else f" Environment: {', '.join(environment.effects())}.")
    )
    status, staging = 0, Path(tempfile.mkdtemp(prefix="mjswarm-evaluate-"))
    try:  # written whole to a temporary folder first: a failed copy to --out loses nothing
        ev.write_outputs(staging, rows, header)
        publish_folder(staging, args.out)
        shutil.rmtree(staging, ignore_errors=True)
        paths = {key: str(args.out / name) for key, name in ev.OUTPUT_FILES.items()}
    except OSError as err:
        where = err.filename or args.out
        note = f"all outputs are kept in {staging}"
        status, paths = write_failed(prog, "the evaluation output", where, err, note), {}
    cells = ev.summarise(rows)
    summary = {
        "sets": {name: path for name, path in pairs},
        "sizes": list(args.sizes),
        "scenarios": args.scenarios,
        "trials": args.trials,
        "seed": args.seed,
        "deterministic": args.deterministic,
        "planner": args.planner,
        "compute": args.compute,
        "compute_profile": resolve_profile(args.compute_profile).name,
        "environment": None if environment is None else environment.to_dict(),
        "missions": len(rows),
        "successes": sum(r.success for r in rows),
        "failures": {s: sum(r.status == s for r in rows) for s in ("failed", "crashed", "hung")},
        "cpu_time": sum(r.cpu_time for r in rows),
        "wall_time": wall,
        "cells": [c.as_dict() for c in cells],
        "files": paths,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(ev.format_table(cells, header), end="")
        if paths:
            print(f"wrote {', '.join(paths.values())}")
    return status
