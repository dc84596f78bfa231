"""``python -m mjswarm.scenario``: check scenario files (crossings, tasks), write circles."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mjswarm.cli import OneLineParser, bad_input, check_outputs
from mjswarm.scenario.generators import circle_scenario
from mjswarm.scenario.geometry import crossing_counts
from mjswarm.scenario.schema import Scenario, load_scenario, write_scenario


def _describe(sc: Scenario) -> str:
    tasks, counts = sc.tasks(), crossing_counts(sc.starts, sc.goals)
    lines = [f"{sc.name}: {sc.n_drones} drone(s), timeout {sc.timeout():.1f} s"]
    for k in range(sc.n_drones):
        s, g = sc.starts[k], sc.goals[k]
        lines.append(
            f"  drone {k}: ({s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f}) -> ({g[0]:.2f}, {g[1]:.2f}, "
            f"{g[2]:.2f})  crossings {counts[k]}  task {tasks[k]}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mjswarm.scenario``: ``check FILE...`` or ``circle N [--radius R] [--seed S]``."""
    prog = "python -m mjswarm.scenario"
    parser = OneLineParser(prog=prog, description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate scenario files, print crossings and tasks")
    check.add_argument("files", nargs="+", type=Path)
    circle = sub.add_parser("circle", help="write or print a random circle scenario")
    circle.add_argument("n", type=int, help="number of drones")
    circle.add_argument("--radius", type=float, default=10.0, help="m (default 10)")
    circle.add_argument("--seed", type=int, default=0)
    circle.add_argument("--altitude", type=float, default=1.5, help="m (default 1.5)")
    circle.add_argument("-o", "--output", type=Path, help="scenario file to write")
    args = parser.parse_args(argv)
    try:
        if args.command == "check":
            for f in args.files:
                print(_describe(load_scenario(f)))
            return 0
        check_outputs([("--output", args.output)])
        sc = circle_scenario(args.n, args.radius, args.seed, args.altitude)
        if args.output is None:
            print(_describe(sc))
        else:
            comment = (
                f"Random circle scenario: python -m mjswarm.scenario circle {args.n} "
                f"--radius {args.radius:g} --seed {args.seed} --altitude {args.altitude:g}"
            )
            write_scenario(args.output, sc, comment=comment)
            print(f"wrote {args.output}")
        return 0
    except ValueError as err:  # ConfigError included
        return bad_input(prog, str(err))
