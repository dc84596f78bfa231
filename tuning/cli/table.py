"""Command line of ``python -m tuning.table``: build (fly), export (gzip'd CSV) and show a table.

Parsing and printing only; the work is :mod:`tuning.tabular`. Bad input is one line on stderr and
exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mjswarm.atomica.params import DEFAULT_BACKEND, N_BASE_TASKS, PLANNER_BACKENDS
from mjswarm.cli.parsing import DefaultsHelpFormatter, OneLineParser, bad_input
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from mjswarm.stop import stoppable
from tuning.space import M_VALUES

PROG = "python -m tuning.table"


def _tasks(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 0,1,2, got {text!r}") from None


def parser() -> argparse.ArgumentParser:
    """The parser of the three subcommands."""
    p = OneLineParser(
        prog=PROG,
        description="tabulated base-task objective: fly, export, show",
        formatter_class=DefaultsHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser(
        "build",
        help="fly the missing rows of a table (resumable)",
        formatter_class=DefaultsHelpFormatter,
    )
    b.add_argument(
        "--out", type=Path, required=True, help="SQLite table file (resumed if it exists)"
    )
    b.add_argument(
        "--compute-profile",
        required=True,
        metavar="NAME|FILE",
        help="onboard computer whose modelled compute the missions fly",
    )
    b.add_argument("--n-T", dest="n_t", type=int, default=12, help="values of T on the grid")
    b.add_argument("--n-delta", type=int, default=12, help="values of δ_opt on the grid")
    b.add_argument("--m", type=_tasks, default=M_VALUES, help="segment counts (all: a full table)")
    b.add_argument("--tasks", type=_tasks, default=tuple(range(N_BASE_TASKS)), help="base tasks")
    b.add_argument("--planner", choices=PLANNER_BACKENDS, default=DEFAULT_BACKEND)
    b.add_argument("--workers", type=int, default=2, help="parallel missions")
    b.add_argument("--eval-timeout", type=float, default=600.0, help="wall limit per mission (s)")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    e = sub.add_parser(
        "export",
        help="write the table as a gzip'd CSV with its meta",
        formatter_class=DefaultsHelpFormatter,
    )
    e.add_argument("table", type=Path, help="SQLite table file")
    e.add_argument("--out", type=Path, help="output (default: <table>.csv.gz)")
    s = sub.add_parser("show", help="rows, failures and optima of a table")
    s.add_argument("table", type=Path, help="table file (.db or .csv.gz)")
    return p


@stoppable(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; bad input → one line, exit 2."""
    args = parser().parse_args(argv)
    try:
        if args.command == "build":
            return _build(args)
        if args.command == "export":
            return _export(args)
        return _show(args)
    except (ConfigError, ValueError) as err:
        return bad_input(PROG, str(err).splitlines()[0])


def _build(args: argparse.Namespace) -> int:
    from tuning.campaign.settings import compute_profile_spec
    from tuning.tabular.build import Request, check_tasks
    from tuning.tabular.grid import Grid

    if args.workers < 1:
        raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
    if not args.eval_timeout > 0:
        raise ConfigError(f"--eval-timeout: expected > 0 s, got {args.eval_timeout}")
    request = Request(
        Grid.even(args.n_t, args.n_delta, args.m),
        check_tasks(args.tasks),
        compute_profile_spec(args.compute_profile),
        args.planner,
        args.eval_timeout,
    )
    if args.out.exists():
        from tuning.tabular.data import load

        load(args.out)  # refuses a file that is not a table
    check_outputs(files=[("--out", args.out)])
    from tuning.campaign.executor import make_executor
    from tuning.tabular.build import build, missing

    todo = len(missing(args.out, request))
    total = request.grid.size * len(request.tasks)
    print(f"table {args.out}: {total - todo} of {total} rows stored, {todo} to fly", flush=True)
    t0 = time.perf_counter()

    def progress(done: int, n: int) -> None:
        if not args.quiet:
            rate = (time.perf_counter() - t0) / done
            print(
                f"[{done}/{n}] {rate:.2f} s wall per row, ETA {rate * (n - done):.0f} s",
                file=sys.stderr,
                flush=True,
            )

    executor = make_executor("local", args.workers)
    try:
        flown = build(args.out, request, executor, progress)
    finally:
        executor.close()
    wall = time.perf_counter() - t0
    print(f"flew {flown} rows in {wall:.0f} s wall ({args.workers} workers)")
    return 0


def _export(args: argparse.Namespace) -> int:
    from tuning.tabular.data import export, load

    table = load(args.table)
    if table.meta and not args.table.read_bytes().startswith(b"SQLite format 3"):
        raise ConfigError(f"table {args.table}: already an export (expected the SQLite file)")
    out = args.out or args.table.with_suffix(".csv.gz")
    check_outputs(files=[("--out", out)])
    n = export(args.table, out)
    missing = int((~table.flown).sum())
    print(f"wrote {out}: {n} rows" + (f" ({missing} missing)" if missing else ""))
    return 0


def _show(args: argparse.Namespace) -> int:
    from tuning.tabular.data import load
    from tuning.tabular.truth import Truth

    table = load(args.table)
    print(
        f"table {args.table}: profile {table.meta.get('profile_name')}, planner "
        f"{table.meta.get('planner')}, grid {table.grid.shape}, tasks {list(table.tasks)}"
    )
    print(
        f"rows {int(table.flown.sum())} of {table.flown.size}, failures "
        f"{int((table.flown & ~table.success).sum())}, mission CPU {table.cpu_s.sum():.0f} s"
    )
    machine = ("wall_limit", "time limit", "worker died")
    cut = [r for r in table.reasons.values() if r in machine or r.startswith("error")]
    if cut:
        print(f"{len(cut)} rows cut by a wall-clock limit or a crash: build again to fly them")
    if table.complete:
        truth = Truth(table)
        for p, task in enumerate(table.tasks):
            print(f"task {task}: optimum {truth.task_optimum[p]:.3f} s at {truth.task_argmin(p)}")
        print(f"task average: optimum {truth.average_optimum:.3f} s at {truth.average_argmin()}")
    return 0
