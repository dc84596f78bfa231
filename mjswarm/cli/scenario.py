"""``python -m mjswarm.scenario``: list bundled scenarios, check scenario files, write circles."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mjswarm import resources
from mjswarm.cli.parsing import OneLineParser, bad_input
from mjswarm.outputs import check_outputs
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
    lines += [f"  fault: {f.describe()}" for f in sc.faults]
    return "\n".join(lines)


def _headline(path: Path) -> str:
    """The first comment line of a bundled file (its description), without the ``#``."""
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
        if line.strip():
            break
    return ""


def list_bundled() -> str:
    """The bundled scenarios, environments and compute profiles, one per line."""
    lines = ["scenarios (python -m mjswarm.play NAME):"]
    for name in resources.names("scenarios"):
        sc = load_scenario(name)
        path = resources.resolve(name, "scenarios")
        lines.append(f"  {name:<10} {sc.n_drones:>2} drone(s)  {_headline(path)}")
    lines.append("environments (--environment NAME):")
    for name in resources.names("scenarios", "environments"):
        path = resources.resolve(name, "scenarios", "environments")
        lines.append(f"  {name:<14} {_headline(path)}")
    lines.append("compute profiles (--compute-profile NAME):")
    lines.append("  " + ", ".join(resources.names("models", "compute")))
    lines.append(f"(files in {resources.data_dir('scenarios')})")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mjswarm.scenario``: ``list``, ``check FILE...`` or ``circle N [--radius R]``."""
    prog = "python -m mjswarm.scenario"
    parser = OneLineParser(prog=prog, description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the bundled scenarios, environments and compute profiles")
    check = sub.add_parser("check", help="validate scenario files, print crossings and tasks")
    check.add_argument("files", nargs="+", type=Path, help="scenario files or bundled names")
    circle = sub.add_parser("circle", help="write or print a random circle scenario")
    circle.add_argument("n", type=int, help="number of drones")
    circle.add_argument("--radius", type=float, default=10.0, help="m (default 10)")
    circle.add_argument("--seed", type=int, default=0)
    circle.add_argument("--altitude", type=float, default=1.5, help="m (default 1.5)")
    circle.add_argument("-o", "--output", type=Path, help="scenario file to write")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            print(list_bundled())
            return 0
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
