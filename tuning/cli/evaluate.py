"""``python -m tuning.evaluate``: parameter sets flown on random circles (parsing and reporting).

The evaluation itself is :mod:`tuning.paper.evaluate`. Bad input is one line on stderr and exit
status 2, found before anything flies.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from mjswarm.atomica.compute import resolve_profile
from mjswarm.atomica.params import DEFAULT_BACKEND, PLANNER_BACKENDS, load_param_file
from mjswarm.cli.parsing import OneLineParser, bad_input, write_failed
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs, publish_folder
from mjswarm.scenario.environment import load_environment
from mjswarm.stop import stoppable
from tuning.campaign.executor import EXECUTORS, make_executor
from tuning.campaign.progress import ProgressLine
from tuning.campaign.settings import compute_profile_spec
from tuning.cli.common import add_compute_flags
from tuning.paper import evaluate as ev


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


@stoppable("python -m tuning.evaluate")
def main(argv: Sequence[str] | None = None) -> int:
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
        profile = resolve_profile(compute_profile_spec(args.compute_profile))
        profile.check(args.planner, args.compute)  # the planner's coefficients, before any flight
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
