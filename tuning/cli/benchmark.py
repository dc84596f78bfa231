"""Command line of ``python -m tuning.benchmark``: run the missing runs, then write the report.

``--out DIR`` holds the results (``DIR/benchmark.db``), the campaign studies (``DIR/studies``)
and the figure (``DIR/regret.png``); the report is ``DIR.md`` beside it. Rerunning the command
runs only what is missing and rewrites the report from everything stored. ``--replicates DIR``
places the table's verdict beside a replicated MuJoCo reproduction's (read-only). Bad input is
one line on stderr and exit status 2, before anything runs.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mjswarm.cli.parsing import DefaultsHelpFormatter, OneLineParser, bad_input
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from mjswarm.stop import stoppable

PROG = "python -m tuning.benchmark"
DEFAULT_APPROACHES = (
    "average,average-independent,random,tpe,gp,single,single-independent,random-single,"
    "tpe-single,gp-single"
)


def _ints(text: str) -> tuple[int, ...]:
    """``0-9`` or ``0,1,5`` (ranges inclusive)."""
    out: list[int] = []
    try:
        for part in text.replace(" ", "").split(","):
            lo, sep, hi = part.partition("-")
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
    except ValueError:
        msg = f"expected integers like 0-9 or 1,2,5, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    return tuple(out)


def parser() -> argparse.ArgumentParser:
    """The benchmark's parser."""
    p = OneLineParser(
        prog=PROG,
        formatter_class=DefaultsHelpFormatter,
        description="approaches, Optuna's samplers and Ax on a tabulated objective",
    )
    p.add_argument("--table", type=Path, required=True, help="table file (.db or .csv.gz)")
    p.add_argument("--out", type=Path, required=True, help="results folder; report DIR.md")
    p.add_argument("--seeds", type=_ints, default="0-9", help="seeds, e.g. 0-9 or 0,3")
    p.add_argument("--budgets", type=_ints, default="458", help="evaluations per run: 458,2208")
    p.add_argument("--approaches", default=DEFAULT_APPROACHES, help="comma-separated")
    p.add_argument("--init-per-task", type=int, default=18, help="design per task / startup trials")
    p.add_argument("--workers", type=int, default=2, help="runs in parallel")
    p.add_argument("--report-only", action="store_true", help="write the report, run nothing")
    p.add_argument(
        "--replicates",
        type=Path,
        default=None,
        metavar="DIR",
        help="a replicated reproduction folder (tuning.reproduce --out): its verdict beside ours",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


@stoppable(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; bad input → one line, exit 2."""
    args = parser().parse_args(argv)
    try:
        return _main(args, argv)
    except (ConfigError, ValueError) as err:
        return bad_input(PROG, str(err).splitlines()[0])


def _main(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from tuning.bench.runs import RunSpec, check_approach
    from tuning.tabular.objective import table_of
    from tuning.tabular.truth import Truth

    approaches = [a.strip() for a in args.approaches.split(",") if a.strip()]
    for a in approaches:
        check_approach(a)
    if args.workers < 1:
        raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
    if args.init_per_task < 1:
        raise ConfigError(f"--init-per-task: expected ≥ 1, got {args.init_per_task}")
    if any(s < 0 for s in args.seeds) or not args.seeds:
        raise ConfigError(f"--seeds: expected integers ≥ 0, got {list(args.seeds)}")
    table_path = str(args.table.resolve())
    truth = Truth(table_of(table_path))  # refuses a missing, malformed or incomplete table
    design = args.init_per_task * len(truth.table.tasks)
    for b in args.budgets:
        if b <= design:
            raise ConfigError(
                f"--budgets: {b} is not more than the design "
                f"({args.init_per_task} × {len(truth.table.tasks)} tasks)"
            )
    if args.replicates is not None:
        from tuning.bench.mujoco import check

        check(args.replicates)
    md, png = args.out.with_suffix(".md"), args.out / "regret.png"
    check_outputs(files=[("report", md), ("figure", png)], dirs=[("--out", args.out)])
    from tuning.bench import report, store

    t0 = time.perf_counter()
    failed: list[str] = []
    if not args.report_only:
        specs = [
            RunSpec(a, s, b, table_path, args.init_per_task)
            for b in args.budgets
            for a in approaches
            for s in args.seeds
        ]

        def progress(result: object, done: int, total: int) -> None:
            if not args.quiet:
                r = result
                print(
                    f"[{done}/{total}] {r.key}: oracle {r.oracle[-1]:.3f} s, inference "
                    f"{r.inference:.3f} s, {r.wall_s:.0f} s wall",
                    file=sys.stderr,
                    flush=True,
                )

        ran = store.run_all(args.out, specs, args.workers, progress, failed)
        print(f"ran {ran} runs in {time.perf_counter() - t0:.0f} s wall")
        for line in failed:
            print(f"{PROG}: run failed (run the command again to retry): {line}", file=sys.stderr)
    wall = store.add_wall(args.out, table_path, time.perf_counter() - t0)
    _, runs = store.stored(args.out)
    given = argv if argv is not None else sys.argv[1:]
    command = "python -m tuning.benchmark " + " ".join(shlex.quote(a) for a in given)
    info = {
        "command": command,
        "results": store.results_path(args.out).as_posix(),
        "wall_s": wall,
        "table": args.table.name,
    }
    report.write(md, png, runs, truth, info, args.replicates)
    print(f"wrote {md} and {png} from {len(runs)} runs")
    return 1 if failed else 0
