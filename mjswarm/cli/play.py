"""``python -m mjswarm.play``: fly one mission, print its outcome, write a Rerun recording.

Examples::

    python -m mjswarm.play scenarios/task3.yaml
    python -m mjswarm.play scenarios/circle12.yaml --params tuning/defaults/paper_single.yaml
    python -m mjswarm.play --circle 8 --radius 10 --seed 3 --json --no-record
    python -m mjswarm.play task3 --spawn        # watch it fly in a Rerun viewer
    python -m mjswarm.play task3 --viewer       # watch it fly in MuJoCo's viewer, in real time
    python -m mjswarm.play task5 --fault '{drone: 0, kind: rotor, at: 1.5, rotor: 2, k: 0.0}'
    python -m mjswarm.play circle12 --random-fault 3   # one fault drawn from seed 3

A scenario is a file or the name of a bundled one (``python -m mjswarm.scenario list``).

Exit status: 0 when the mission ran (also when it failed as a flight), 2 on bad input (checked,
recording path and live view included, before anything flies), 3 when the mission ran and its
result was printed but the recording could not be written (it is then kept in the temporary
folder the message names).
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from mjswarm.atomica.compute import ComputeMode, resolve_profile
from mjswarm.atomica.params import PLANNER_BACKENDS, ParamSet, load_param_file
from mjswarm.cli.parsing import OneLineParser, bad_input, write_failed
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs, publish
from mjswarm.review.live import PassiveViewer, RerunLive, Watches, check_live
from mjswarm.scenario import Scenario, circle_scenario, load_scenario
from mjswarm.scenario.environment import load_environment
from mjswarm.scenario.faults import parse_fault, random_fault
from mjswarm.stop import Stopped, stoppable

if TYPE_CHECKING:  # the mission (MuJoCo, CasADi) is imported only once the input is checked
    from mjswarm.mission.result import MissionResult

PROG = "python -m mjswarm.play"
RECORDINGS_DIR = Path("recordings")  # default output folder, relative to the working directory


def build_parser() -> OneLineParser:
    """The play command's flags."""
    p = OneLineParser(prog=PROG, description="Fly one mission in MuJoCo and report its outcome.")
    p.add_argument(
        "scenario", nargs="?", type=Path, help="scenario YAML file, or a bundled name (task3)"
    )
    p.add_argument("--circle", type=int, metavar="N", help="fly a random circle of N drones")
    p.add_argument("--radius", type=float, default=10.0, help="circle radius, m (default 10)")
    p.add_argument("--params", type=Path, metavar="FILE", help="parameter file (one θ or per task)")
    p.add_argument("--seed", type=int, help="seed (start jitter, circle layout)")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--record", type=Path, metavar="PATH", help="write the recording here")
    rec.add_argument("--no-record", action="store_true", help="write no recording")
    p.add_argument("--deterministic", type=int, metavar="K", help="K CCP iterations, no clock")
    p.add_argument(
        "--compute",
        choices=[c.value for c in ComputeMode],
        help="how CCP iterations are charged: modelled (default: from a compute profile, no "
        "clock, the same result on any machine) or measured (this machine's CPU time)",
    )
    p.add_argument(
        "--compute-profile",
        metavar="NAME|FILE",
        help="compute profile of the modelled budget (default: the shipped 'default'; write "
        "one for this computer with python -m mjswarm.calibrate)",
    )
    p.add_argument(
        "--compute-scale",
        type=float,
        help="speed of the onboard computer relative to the profile (measured: to this "
        "machine); the budget is delta_opt x scale (default 1.0)",
    )
    p.add_argument("--wall-limit", type=float, metavar="S", help="wall-clock limit, s")
    p.add_argument("--planner", choices=PLANNER_BACKENDS, help="ATOMICA subproblem solver")
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="processes planning the replans due at one instant (default 1; the same outcome "
        "for any N)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object, nothing else")
    p.add_argument(
        "--environment",
        type=Path,
        metavar="FILE|NAME",
        help="environment block to fly in (a file, or a bundled one: wind, downwash, all, ...)",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="ENTRY",
        help="inject a fault, an entry of a faults: block in YAML flow style, e.g. "
        "'{drone: 1, kind: silent, at: 1.0}' (repeatable; added to the scenario's faults)",
    )
    p.add_argument(
        "--random-fault",
        type=int,
        metavar="SEED",
        help="inject one fault whose drone, kind, time and fields are drawn from SEED",
    )
    live = p.add_mutually_exclusive_group()
    live.add_argument(
        "--spawn", action="store_true", help="watch it fly: stream to a new Rerun viewer"
    )
    live.add_argument(
        "--connect",
        metavar="ADDR",
        help="watch it fly: stream to the Rerun viewer open at ADDR (HOST:PORT, default port "
        "9876, or rerun+http://HOST:PORT/proxy)",
    )
    p.add_argument(
        "--viewer",
        action="store_true",
        help="watch it fly in MuJoCo's passive viewer, paced to real time",
    )
    return p


def _scenario(args) -> Scenario:
    if (args.scenario is None) == (args.circle is None):
        raise ConfigError("give a scenario file or --circle N (exactly one)")
    if args.circle is not None:
        seed = 0 if args.seed is None else args.seed
        try:
            return circle_scenario(args.circle, args.radius, seed)
        except ValueError as err:
            raise ConfigError(f"--circle: {err}") from None
    return load_scenario(args.scenario)


def _checked(changes: dict, key: str, value: Any, ok: Callable[[Any], bool], message: str) -> None:
    """Put a flag's ``value`` (unless None) in ``changes`` under ``key``; ConfigError if not ok."""
    if value is None:
        return
    if not ok(value):
        raise ConfigError(f"{message}, got {value}")
    changes[key] = value


def _positive(x: float) -> bool:
    return math.isfinite(x) and x > 0


def _options(sc: Scenario, args) -> Scenario:
    changes: dict = {}
    _checked(changes, "seed", args.seed, lambda v: v >= 0, "--seed: expected an integer >= 0")
    _checked(changes, "deterministic_iterations", args.deterministic, lambda v: v >= 1,
             "--deterministic: expected K >= 1")  # fmt: skip
    _checked(changes, "compute_scale", args.compute_scale, _positive,
             "--compute-scale: expected a number > 0")  # fmt: skip
    if args.planner is not None:
        changes["planner"] = args.planner
    if args.compute is not None:
        changes["compute"] = args.compute
    if args.compute_profile is not None:
        try:
            resolve_profile(args.compute_profile)
        except ConfigError as err:
            raise ConfigError(f"--compute-profile: {err}") from None
        changes["compute_profile"] = args.compute_profile
    _checked(changes, "workers", args.workers, lambda v: v >= 1,
             "--workers: expected an integer >= 1")  # fmt: skip
    _checked(changes, "wall_limit", args.wall_limit, _positive,
             "--wall-limit: expected seconds > 0")  # fmt: skip
    sc = sc.with_options(**changes) if changes else sc
    resolve_profile(sc.sim.compute_profile).check(sc.sim.planner, sc.sim.compute)
    return sc


def _faults(sc: Scenario, args) -> Scenario:
    """The scenario with the faults of --fault and --random-fault added to its own."""
    added = []
    for k, text in enumerate(args.fault):
        try:
            raw = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ConfigError(f"--fault {text!r}: not YAML ({type(err).__name__})") from None
        added.append(parse_fault(raw, f"--fault[{k}]", sc.n_drones))
    if args.random_fault is not None:
        if args.random_fault < 0:
            raise ConfigError(f"--random-fault: expected a seed >= 0, got {args.random_fault}")
        v_max = sc.limits.v_max
        added.append(random_fault(sc.starts, sc.goals, v_max, args.random_fault))
    return sc.with_faults(sc.faults + tuple(added)) if added else sc


def _record_path(sc: Scenario, args) -> Path | None:
    if args.no_record or not sc.recording.enabled and args.record is None:
        return None
    if args.record is not None:
        return args.record
    if sc.recording.path is not None:
        return Path(sc.recording.path)
    return RECORDINGS_DIR / f"{sc.name}-{sc.sim.seed}.rrd"


def summary(result: MissionResult, record: Path | None) -> str:
    """Readable multi-line outcome of a mission."""
    r = result
    head = (
        f"SUCCESS  mission time {r.mission_time:.2f} s"
        if r.success
        else f"FAILED   {r.reason}: {r.detail}"
    )
    sep = "n/a" if not math.isfinite(r.min_separation) else f"{r.min_separation:.3f} m"
    lines = [
        f"{r.scenario}: {r.n_drones} drone(s), seed {r.seed}",
        head,
        f"min separation {sep}, sim {r.sim_time:.2f} s, wall {r.wall_time:.1f} s, "
        f"planner compute {r.compute_time:.2f} s ({r.compute}, profile {r.compute_profile}), "
        f"host CPU {r.cpu_time:.1f} s",
        f"replans {r.replans}, rejected {r.rejected_plans}, CCP iterations {r.ccp_iterations} "
        f"({r.accepted_iterations} accepted), starved {r.starvation}, resyncs {r.resyncs}",
        "drone  task  m    T[s]   δ[s]   arrival[s]  replans  rejected  cpu[s]",
    ]
    for i, d in enumerate(r.drones):
        arr = "—" if d.arrival_time is None else f"{d.arrival_time:.2f}"
        p = d.params
        lines.append(
            f"{i:>5}  {d.task:>4}  {p['m']:<3}  {p['T']:<5.3f}  {p['delta_opt']:<5.3f}  "
            f"{arr:>10}  {d.replans:>7}  {d.rejected_plans:>8}  {d.cpu_time:>6.2f}"
        )
    if r.environment is not None:
        lines.append(f"environment: {', '.join(r.environment)}")
    for f in (r.faults or {}).get("flown", ()):
        when = "" if f["time"] is None else f" at {f['time']:.2f} s"
        lines.append(f"fault: drone {f['drone']} {f['kind']} at {f['at']:g} s → {f['outcome']}"
                     f"{when} ({f['reason']})")  # fmt: skip
    if r.faults is not None:
        lines.append(
            f"faults: {r.faults['healthy_arrived']}/{len(r.faults['healthy'])} healthy drones "
            f"at goal, {r.faults['faulty_contacts']} contact(s) with faulty drones"
        )
    if record is not None:
        lines.append(f"recording: {record}  (review: rerun {record})")
    return "\n".join(lines)


@stoppable(PROG, resumable=False)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        sc = _faults(_options(_scenario(args), args), args)
        if args.environment is not None:
            sc = sc.with_environment(load_environment(args.environment))
        params: ParamSet | None = load_param_file(args.params) if args.params else None
        record = _record_path(sc, args)
        url = check_live(args.spawn, args.connect, args.viewer)
        check_outputs([("--record", record)], inputs=[args.scenario, args.params])
    except ConfigError as err:
        return bad_input(PROG, str(err))
    from mjswarm.mission import run_mission

    watch = _watch(args, url)

    staging = None if record is None else Path(tempfile.mkdtemp(prefix="mjswarm-play-"))
    staged = None if staging is None else staging / record.name
    try:
        result = run_mission(sc, params, record_path=staged, watch=watch)
    except OSError as err:  # the recording failed inside the mission, which then has no result
        return write_failed(PROG, "the recording", staged, err, "the mission result is lost")
    except Stopped:  # Ctrl-C or SIGTERM: no result, no recording left behind
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        if watch is not None:
            watch.close()
        raise
    status, written = 0, record
    if staged is not None:
        try:
            publish(staged, record)
            shutil.rmtree(staging, ignore_errors=True)
        except OSError as err:
            status = write_failed(PROG, "the recording", record, err, f"it is kept at {staged}")
            written = None
    if args.json:
        out = result.to_dict()
        out["recording"] = None if written is None else str(written)
        print(json.dumps(out))
    else:
        print(summary(result, written))
    if watch is not None:
        sys.stdout.flush()
        watch.close()  # MuJoCo's window stays open at the final state until the user closes it
    return status


def _watch(args, url: str | None) -> Watches | None:
    """The live views asked for (checked by :func:`check_live`), or None."""
    views: list = []
    if args.spawn or url is not None:
        views.append(RerunLive(url, spawn=args.spawn))
    if args.viewer:
        views.append(PassiveViewer())
    return Watches(views) if views else None
