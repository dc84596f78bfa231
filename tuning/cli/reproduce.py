"""``python -m tuning.reproduce``: the paper end to end, its ``--verify`` and its ``--sweep``.

Parsing and checking only: the pipeline is :mod:`tuning.paper.reproduce`, the sweep's speeds
:mod:`tuning.paper.sweep`, the re-flown missions :mod:`tuning.paper.verify`. Bad input is one line
and exit status 2, before anything flies; Ctrl-C is one line and exit status 130.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from mjswarm.cli.parsing import DefaultsHelpFormatter, OneLineParser, bad_input
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from mjswarm.stop import stoppable
from tuning.campaign.executor import EXECUTORS, make_executor
from tuning.campaign.settings import CONFIRM_CANDIDATES, compute_profile_spec
from tuning.cli.common import add_compute_flags, add_watch_flags, watch_from_args
from tuning.paper import sweep as sw
from tuning.paper.plans import (
    DEFAULT_SEEDS,
    MAX_SEEDS,
    SCALES,
    evaluation_path,
    parse_seeds,
    plans_at,
    report_path,
    study_path,
)
from tuning.paper.reproduce import PROG, Progress, Reproduction, checkpoint, hold_lock


def parser() -> argparse.ArgumentParser:
    """The command line."""
    p = OneLineParser(
        prog=PROG,
        description="reproduce the paper: both MTBO campaigns, the baselines, the evaluation, "
        "and the report written from the stored data (resumable)",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument(
        "--out",
        type=Path,
        help="folder of the studies, evaluation and figures; the report is <out>.md "
        "(default: docs/results; with --sweep docs/sweep)",
    )
    p.add_argument(
        "--scale",
        choices=SCALES,
        help="paper, reduced (~1/10), tiny, smoke (default: paper; --sweep: reduced)",
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="the compute sweep: the reproduction at several onboard speeds "
        "(tuning.sweep), in <out>/speed-<s>/, and its report <out>.md",
    )
    p.add_argument("--speeds", metavar="S,S,...",
                   help="with --sweep: onboard speedups over the calibration machine "
                   "(default: 0.1,0.25,0.64,1.73,3)")  # fmt: skip
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel missions")
    p.add_argument("--executor", choices=EXECUTORS, default="local")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--report-only", action="store_true",
                   help="write the report from what is stored; fly nothing")  # fmt: skip
    p.add_argument("--confirm", type=int, metavar="K",
                   help="candidates flown to confirm each campaign's recommendation "
                   f"(default: {CONFIRM_CANDIDATES}; tiny scale {SCALES['tiny'].confirm}; "
                   "0: none)")  # fmt: skip
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--replicates", type=int, metavar="K",
                       help="run every campaign at campaign seeds 0..K-1 (replicates; seed 0 is "
                       "the one-seed reproduction's), all flown on the same evaluation missions "
                       "(default: 1)")  # fmt: skip
    seeds.add_argument("--seeds", metavar="SPEC",
                       help="the campaign seeds instead: 0-9, 0,3,5 or 0-4,7")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--verify", type=int, metavar="N",
                   help="re-fly N stored missions of --out as they were flown and report "
                   "the drift (identical outcomes, success flips, T_m drift, CPUs)")  # fmt: skip
    add_compute_flags(p)
    add_watch_flags(p, campaign=False)
    return p


def verify_main(args: argparse.Namespace) -> int:
    """``--verify N``: re-fly N stored missions of ``--out``; a summary and one JSON line."""
    from tuning.paper.verify import print_summary, verify  # imports MuJoCo: input checked first

    if args.verify < 1:
        return bad_input(PROG, f"--verify: expected ≥ 1 missions, got {args.verify}")
    if args.workers < 1:
        return bad_input(PROG, f"--workers: expected ≥ 1, got {args.workers}")
    if not args.out.is_dir():
        return bad_input(PROG, f"--out {args.out}: no such folder")
    studies = [study_path(args.out, plan.name) for plan in plans_at(args.seed_list)]
    executor = make_executor(args.executor, args.workers, args.address)
    try:
        summary = verify(evaluation_path(args.out), studies, args.verify, executor.run)
    except ConfigError as err:
        return bad_input(PROG, str(err).splitlines()[0])
    finally:
        executor.close()
    print_summary(summary, print)
    return 0


def seeds_of(args: argparse.Namespace) -> tuple[int, ...]:
    """The campaign seeds of ``--replicates`` / ``--seeds`` (default: seed 0 alone).

    Raises:
        ConfigError: a count out of range or a bad seed list.
    """
    if args.replicates is not None:
        if not 1 <= args.replicates <= MAX_SEEDS:
            raise ConfigError(f"--replicates: expected 1..{MAX_SEEDS}, got {args.replicates}")
        return tuple(range(args.replicates))
    return DEFAULT_SEEDS if args.seeds is None else parse_seeds(args.seeds)


def seed_flags(seeds: tuple[int, ...]) -> list[str]:
    """``--seeds`` flags that give ``seeds`` back (none for the default)."""
    return [] if seeds == DEFAULT_SEEDS else ["--seeds", ",".join(map(str, seeds))]


@stoppable(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tuning.reproduce``: bad input → one line, exit status 2, before any flight."""
    args = parser().parse_args(argv)
    try:
        args.seed_list = seeds_of(args)
    except ConfigError as err:
        return bad_input(PROG, str(err))
    if args.sweep:
        return sweep_main(args)
    if args.speeds is not None:
        return bad_input(PROG, "--speeds: only with --sweep")
    args.out = Path("docs/results") if args.out is None else args.out
    args.scale = "paper" if args.scale is None else args.scale
    if args.verify is not None:
        return verify_main(args)
    try:
        if args.workers < 1:
            raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ConfigError("--address: only with --executor ray")
        scale = SCALES[args.scale]
        profile = compute_profile_spec(args.compute_profile)
        watch = None if args.report_only else watch_from_args(args)  # a report writes no mirror
        repro = Reproduction(args.out, scale, args.compute, profile, args.confirm,
                             args.seed_list, watch)  # fmt: skip
    except (ConfigError, ValueError) as err:
        return bad_input(PROG, str(err).splitlines()[0])

    def report(stage: str) -> None:
        from tuning.paper import regimes, sweep_report  # imports torch: once the input is checked
        from tuning.paper.report import write_report

        if run_id is not None:
            repro.evaluation.end_stage(run_id, stage)
        for plan in repro.plans:
            checkpoint(study_path(repro.out, plan.name))
        repro.evaluation.checkpoint()
        appendix: list[str] = []
        for part in (regimes.section(repro), sweep_report.section(repro.out)):
            appendix += ([""] if appendix and part else []) + part
        path = write_report(repro, appendix)
        progress.note(f"report {path} written ({stage})")

    run_id = None
    if args.report_only:
        progress = Progress(enabled=not args.quiet)
        report("report only")
        progress.close()
        return 0
    try:
        lock = hold_lock(repro.out)
    except ConfigError as err:
        return bad_input(PROG, str(err))
    executor = make_executor(args.executor, args.workers, args.address)
    run_id = repro.evaluation.start_run(scale.name, args.workers, args.executor)
    progress = Progress(not args.quiet, lambda: repro.evaluation.touch_run(run_id))
    try:
        repro.run(executor, progress, report)
    finally:
        progress.close()
        executor.close()
        lock.close()
    repro.evaluation.close()
    return 0


def sweep_main(args: argparse.Namespace) -> int:
    """``--sweep``: bad input → one line, exit status 2, before anything flies; Ctrl-C → 130."""
    from tuning.paper.sweep_report import write_sweep_report  # imports torch: input checked first

    prog = f"{PROG} --sweep"
    out: Path = sw.DEFAULT_OUT if args.out is None else args.out
    scale: str = sw.DEFAULT_SCALE if args.scale is None else args.scale
    try:
        if args.verify is not None:
            raise ConfigError("--verify: not with --sweep (verify one speed's folder)")
        if args.compute != "modelled":
            raise ConfigError("--compute: a sweep is modelled-mode only (the speed is modelled)")
        if args.compute_profile is not None:
            raise ConfigError("--compute-profile: not with --sweep (each speed has its own)")
        if args.workers < 1:
            raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ConfigError("--address: only with --executor ray")
        speeds = sw.DEFAULT_SPEEDS if args.speeds is None else sw.parse_speeds(args.speeds)
        check_outputs(files=[("report", report_path(out)), ("figure", out / "sweep.png")],
                      dirs=[("--out", out)])  # fmt: skip
        repros = [sw.open_speed(out, s, scale, args.confirm, args.seed_list)
                  for s in speeds]  # files checked  # fmt: skip
        done = [sw.is_complete(r) for r in repros]
        for r in repros:
            r.evaluation.close()
    except (ConfigError, ValueError) as err:
        return bad_input(prog, str(err).splitlines()[0])
    common = ["--scale", scale, "--workers", str(args.workers), "--executor", args.executor]
    common += ["--address", args.address] if args.address else []
    common += ["--quiet"] if args.quiet else []
    common += ["--confirm", str(args.confirm)] if args.confirm is not None else []
    common += seed_flags(args.seed_list)
    lock = None
    try:
        if not args.report_only:
            lock = hold_lock(out)
    except ConfigError as err:
        return bad_input(prog, str(err))
    try:
        for k, (speed, complete) in enumerate(zip(speeds, done, strict=True), start=1):
            only = args.report_only or complete
            if not args.quiet:
                what = "complete: report only" if complete else "report only" if only else "run"
                sys.stderr.write(f"sweep: speed {sw.label(speed)} ({k}/{len(speeds)}, {what}): "
                                 f"{sw.speed_dir(out, speed)}\n")  # fmt: skip
            status = main(["--out", str(sw.speed_dir(out, speed)), "--compute-profile",
                           str(sw.profile_path(out, speed)), *common,
                           *(["--report-only"] if only else [])])  # fmt: skip
            if status:
                return status  # the sub-run said why (one line), e.g. 130 after Ctrl-C
            if not only or k == len(speeds):
                path = write_sweep_report(out, speeds, scale, args.confirm, args.seed_list)
                if not args.quiet:
                    sys.stderr.write(f"sweep: report {path} written\n")
    finally:
        if lock is not None:
            lock.close()
    return 0
