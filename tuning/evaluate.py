"""The paper's evaluation (§5, Table 2): parameter sets flown on random circle scenarios (CLI).

Every parameter set is flown on the *same* missions, so that the comparison is fair: for swarm size
N and scenario index k the scenario is ``circle_scenario(N, 10 m, seed=scenario_seed(S, N, k))``,
and trial j of it is flown with mission seed ``mission_seed(S, N, k, j)``. Trials differ only by
that seed, which draws a small start jitter (:data:`START_JITTER`, 0.02 m in x and y) and, outside
the deterministic planner mode, by the planner's CPU-time budget. A shared set gives every drone
the same θ; a per-task set gives each drone the θ of its base task (path crossings, DESIGN §7).

Outputs in ``--out`` DIR: ``results.csv`` (one row per mission), ``missions.jsonl`` (the full
mission result per row, per-drone θ included), ``table.md`` (mean mission time over successful
missions ± 95 % Student-t confidence half-width, success rate, per size and set) and
``mission_time.png``. A failed, crashed or hung mission is a row with ``success`` false: it adds
nothing to the mean and lowers the success rate. Missions run on the tuning executors
(:mod:`tuning.executor`); a crashed evaluation never stops the evaluation.

Usage::

    python -m tuning.evaluate --params avg=avg.yaml single=single.yaml --sizes 2 4 6 --trials 5
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.cli import OneLineParser, bad_input, check_outputs, publish_folder, write_failed
from mjswarm.errors import ConfigError
from mjswarm.params import PLANNER_BACKENDS, ParamSet, load_param_file
from mjswarm.scenario.environment import load_environment
from tuning.executor import EXECUTORS, Executor, make_executor
from tuning.objective import EvalRecord, EvalSpec

DEFAULTS_DIR = Path(__file__).resolve().parent / "defaults"
DEFAULT_SETS: dict[str, Path] = {
    "hand_tuned": DEFAULTS_DIR / "hand_tuned.yaml",  # baseline: DEFAULT_PARAMS for every drone
    "paper_average": DEFAULTS_DIR / "paper_average.yaml",  # paper Table 1, average MTBO
    "paper_single": DEFAULTS_DIR / "paper_single.yaml",  # paper Table 1, single-task MTBO
}
DEFAULT_SIZES: tuple[int, ...] = (2, 4, 6, 8, 10, 12)  # drones per swarm (paper §5.1)
RADIUS = 10.0  # m, radius of the random circle scenarios (paper §5.1)
START_JITTER = 0.02  # m, uniform start offset in x and y drawn from the mission seed
MAX_SCENARIOS = 100  # scenario indices per size that keep seeds distinct
MAX_TRIALS = 100  # trials per scenario that keep seeds distinct
MAX_SIZE = 999  # drones; keeps scenario seeds distinct across sizes
KILL_MARGIN = 30.0  # s beyond the mission's own wall limit before the executor kills it
CONFIDENCE = 0.95  # level of the mission-time confidence interval
CSV_FIELDS = (
    "set",
    "size",
    "scenario",
    "trial",
    "scenario_seed",
    "seed",
    "success",
    "status",
    "reason",
    "mission_time",
    "min_separation",
    "cpu_time",
    "planner_cpu_time",
    "wall_time",
    "replans",
    "rejected_plans",
)
OUTPUT_FILES = {  # files written to the --out folder
    "csv": "results.csv",
    "missions": "missions.jsonl",
    "table": "table.md",
    "plot": "mission_time.png",
}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def scenario_seed(seed: int, size: int, index: int) -> int:
    """Seed of scenario ``index`` of swarm size ``size`` in evaluation ``seed`` (same for all sets).

    ``seed·100000 + size·100 + index``: distinct for every (size ≤ 999, index < 100).
    """
    return int(seed) * 100_000 + int(size) * 100 + int(index)


def mission_seed(seed: int, size: int, index: int, trial: int) -> int:
    """Mission seed of trial ``trial`` of a scenario: ``scenario_seed·100 + trial`` (< 100)."""
    return scenario_seed(seed, size, index) * 100 + int(trial)


@dataclass(frozen=True)
class MissionJob:
    """One mission of the evaluation: a parameter set on one scenario, one trial; picklable."""

    set_name: str
    param_set: ParamSet
    size: int  # drones
    scenario_index: int  # k, scenario of this size
    trial: int  # j, trial of this scenario
    scenario_seed: int  # seed of circle_scenario
    seed: int  # mission seed (start jitter)
    deterministic: int | None = None  # fixed CCP iterations per replan (tests); None = CPU budget
    planner: str = "ipopt"  # ATOMICA subproblem solver (mjswarm.params.PLANNER_BACKENDS)
    record_path: str | None = None  # .rrd path or None
    wall_limit: float | None = None  # s of wall clock for the mission; None = scenario default
    environment: Any = None  # EnvironmentOptions flown under; None = undisturbed

    def scenario(self) -> Any:
        """The scenario this job flies, mission seed set (:class:`mjswarm.scenario.Scenario`)."""
        scenario = make_scenario(self.size, self.scenario_seed, self.deterministic)
        if self.environment is not None:
            scenario = scenario.with_environment(self.environment)
        return scenario.with_options(seed=self.seed, planner=self.planner)


def make_scenario(size: int, seed: int, deterministic: int | None = None) -> Any:
    """Circle scenario of ``size`` drones (radius :data:`RADIUS`) with the evaluation's options.

    Raises:
        ValueError: naming the argument (e.g. ``n_drones`` that do not fit on the circle).
    """
    from mjswarm.scenario import circle_scenario  # lazy: tuning imports without MuJoCo

    scenario = circle_scenario(size, RADIUS, seed=seed)
    return scenario.with_options(start_jitter=START_JITTER, deterministic_iterations=deterministic)


def fly_job(job: MissionJob) -> dict[str, Any]:
    """Fly one evaluation mission; the MissionResult dict (a failed flight is a result)."""
    from mjswarm.mission import run_mission

    result = run_mission(
        job.scenario(),
        job.param_set,
        job.seed,
        record_path=job.record_path,
        wall_limit=job.wall_limit,
    )
    return result.to_dict()


def _spec(index: int, job: MissionJob) -> EvalSpec:
    kill = None if job.wall_limit is None else job.wall_limit + KILL_MARGIN
    first = job.param_set.shared or next(iter(job.param_set.per_task.values()))  # type: ignore[union-attr]
    return EvalSpec(
        index=index,
        params=first.as_dict(),
        task=-1,
        seed=job.seed,
        objective="tuning.evaluate:fly_job",
        record_path=job.record_path,
        wall_limit=kill,
        payload=job,
    )


def plan_jobs(
    sets: Mapping[str, ParamSet],
    sizes: Sequence[int] = DEFAULT_SIZES,
    scenarios: int = 3,
    trials: int = 5,
    seed: int = 0,
    *,
    deterministic: int | None = None,
    planner: str = "ipopt",
    record_dir: str | Path | None = None,
    wall_limit: float | None = None,
    environment: Any = None,
) -> list[MissionJob]:
    """All missions of an evaluation, ordered by size, scenario, trial, set.

    Checks everything before anything flies: arguments, that each size fits on the circle, and
    that every per-task set covers the base tasks of every scenario's drones.

    Raises:
        ValueError: a bad argument, naming it.
        ConfigError: a per-task set without a base task that a scenario needs.
    """
    if not sets:
        raise ValueError("--params: expected at least one NAME=FILE")
    for name in sets:
        if not _NAME.fullmatch(name):
            raise ValueError(f"--params: name {name!r} must be letters, digits, '_', '.', '-'")
    if not sizes:
        raise ValueError("--sizes: expected at least one swarm size")
    for size in sizes:
        if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= MAX_SIZE:
            raise ValueError(f"--sizes: expected integers in 1..{MAX_SIZE}, got {size!r}")
    if len(set(sizes)) != len(sizes):
        raise ValueError(f"--sizes: repeated size in {list(sizes)}")
    for flag, value, hi in (
        ("--scenarios", scenarios, MAX_SCENARIOS),
        ("--trials", trials, MAX_TRIALS),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= hi:
            raise ValueError(f"{flag}: expected an integer in 1..{hi}, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--seed: expected an integer ≥ 0, got {seed!r}")
    if deterministic is not None and (not isinstance(deterministic, int) or deterministic < 1):
        raise ValueError(f"--deterministic: expected an integer ≥ 1, got {deterministic!r}")
    if wall_limit is not None and not (math.isfinite(wall_limit) and wall_limit > 0):
        raise ValueError(f"--wall-limit: expected a finite number > 0 (s), got {wall_limit!r}")
    jobs: list[MissionJob] = []
    for size in sizes:
        for k in range(scenarios):
            s_seed = scenario_seed(seed, size, k)
            try:
                scenario = make_scenario(size, s_seed, deterministic)
            except ValueError as err:
                raise ValueError(f"--sizes: size {size}: {err}") from None
            tasks = [int(t) for t in scenario.tasks()]
            for name, param_set in sets.items():
                for d, task in enumerate(tasks):
                    param_set.for_task(task, where=f"--params {name} (size {size}, drone {d})")
            for j in range(trials):
                for name, param_set in sets.items():
                    record = None
                    if record_dir is not None:
                        record = str(Path(record_dir) / f"{name}-n{size}-s{k}-t{j}.rrd")
                    jobs.append(
                        MissionJob(
                            set_name=name,
                            param_set=param_set,
                            size=size,
                            scenario_index=k,
                            trial=j,
                            scenario_seed=s_seed,
                            seed=mission_seed(seed, size, k, j),
                            deterministic=deterministic,
                            planner=planner,
                            record_path=record,
                            wall_limit=wall_limit,
                            environment=environment,
                        )
                    )
    return jobs


@dataclass(frozen=True)
class MissionRow:
    """One mission's outcome: a results.csv row plus the full mission result."""

    job: MissionJob
    status: str  # ok | failed | crashed | hung
    reason: str | None  # failure reason, None on success
    mission_time: float | None  # s, None unless success
    min_separation: float | None  # m, None for one drone or no result
    cpu_time: float  # s, CPU time of the whole evaluation in its worker
    planner_cpu_time: float | None  # s, planner CPU time of all drones
    wall_time: float  # s, wall time of the evaluation
    replans: int | None
    rejected_plans: int | None
    result: dict[str, Any] | None = field(default=None, repr=False)  # MissionResult dict

    @property
    def success(self) -> bool:
        """True if the mission completed."""
        return self.status == "ok"

    def csv_row(self) -> dict[str, Any]:
        """The results.csv row (empty strings for missing values)."""
        values = {
            "set": self.job.set_name,
            "size": self.job.size,
            "scenario": self.job.scenario_index,
            "trial": self.job.trial,
            "scenario_seed": self.job.scenario_seed,
            "seed": self.job.seed,
            "success": str(self.success).lower(),
            "status": self.status,
            "reason": self.reason,
            "mission_time": self.mission_time,
            "min_separation": self.min_separation,
            "cpu_time": round(self.cpu_time, 4),
            "planner_cpu_time": self.planner_cpu_time,
            "wall_time": round(self.wall_time, 4),
            "replans": self.replans,
            "rejected_plans": self.rejected_plans,
        }
        return {k: "" if v is None else v for k, v in values.items()}


def _row(job: MissionJob, record: EvalRecord) -> MissionRow:
    res = record.result or {}
    return MissionRow(
        job=job,
        status=record.status,
        reason=record.reason,
        mission_time=record.mission_time,
        min_separation=res.get("min_separation"),
        cpu_time=float(record.cpu_s),
        planner_cpu_time=res.get("cpu_time"),
        wall_time=float(record.wall_s),
        replans=res.get("replans"),
        rejected_plans=res.get("rejected_plans"),
        result=record.result,
    )


def run_jobs(
    jobs: Sequence[MissionJob],
    executor: Executor,
    progress: Callable[[int, int, MissionRow], None] | None = None,
) -> list[MissionRow]:
    """Fly ``jobs`` on ``executor``; rows in job order. Failures and crashes are rows."""
    specs = [_spec(i, job) for i, job in enumerate(jobs)]
    count = 0

    def on_done(record: EvalRecord) -> None:
        nonlocal count
        count += 1
        if progress is not None:
            progress(count, len(jobs), _row(jobs[record.index], record))

    records = executor.run(specs, on_done)
    return [_row(jobs[r.index], r) for r in records]


@dataclass(frozen=True)
class Cell:
    """One (set, size) cell of the table: mission-time statistics over successful missions."""

    set_name: str
    size: int
    flown: int  # missions flown
    successes: int  # successful missions
    mean: float | None  # s, mean mission time (None without successes)
    ci95: float | None  # s, 95 % t confidence half-width (None with fewer than 2 successes)
    std: float | None  # s, sample standard deviation (None with fewer than 2 successes)

    @property
    def success_rate(self) -> float:
        """Successful / flown missions."""
        return self.successes / self.flown if self.flown else 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "set": self.set_name,
            "size": self.size,
            "flown": self.flown,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "mean_mission_time": self.mean,
            "ci95": self.ci95,
            "std": self.std,
        }


def t_interval(values: Sequence[float], level: float = CONFIDENCE) -> tuple[float, float | None]:
    """Mean and Student-t confidence half-width of ``values`` (s); half-width None if n < 2.

    Raises:
        ValueError: ``values`` empty or ``level`` outside (0, 1).
    """
    from scipy import stats

    if not 0 < level < 1:
        raise ValueError(f"level: expected a number in (0, 1), got {level!r}")
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("values: expected at least one value")
    mean = float(x.mean())
    if x.size < 2:
        return mean, None
    sem = float(x.std(ddof=1)) / math.sqrt(x.size)
    return mean, float(stats.t.ppf(0.5 + level / 2, x.size - 1) * sem)


def summarise(rows: Iterable[MissionRow]) -> list[Cell]:
    """Cells per (set, size), sets in first-seen order, sizes ascending."""
    groups: dict[tuple[str, int], list[MissionRow]] = {}
    for row in rows:
        groups.setdefault((row.job.set_name, row.job.size), []).append(row)
    order = list(dict.fromkeys(name for name, _ in groups))
    cells = []
    for (name, size), group in sorted(
        groups.items(), key=lambda g: (order.index(g[0][0]), g[0][1])
    ):
        times = [r.mission_time for r in group if r.success and r.mission_time is not None]
        mean = ci = std = None
        if times:
            mean, ci = t_interval(times)
            std = float(np.std(times, ddof=1)) if len(times) > 1 else None
        cells.append(Cell(name, size, len(group), len(times), mean, ci, std))
    return cells


def write_csv(path: Path, rows: Sequence[MissionRow]) -> None:
    """results.csv: one row per mission (columns :data:`CSV_FIELDS`)."""
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for row in rows:
            writer.writerow(row.csv_row())


def write_missions(path: Path, rows: Sequence[MissionRow]) -> None:
    """missions.jsonl: per mission the job, its status and the full MissionResult dict."""
    with path.open("w") as f:
        for row in rows:
            head = {k: v for k, v in row.csv_row().items() if k in ("set", "size", "scenario")}
            entry = {
                **head,
                "trial": row.job.trial,
                "seed": row.job.seed,
                "status": row.status,
                "reason": row.reason,
                "result": row.result,
            }
            f.write(json.dumps(entry) + "\n")


def _fmt_time(cell: Cell) -> str:
    if cell.mean is None:
        return "—"
    if cell.ci95 is None:
        return f"{cell.mean:.2f}"
    return f"{cell.mean:.2f} ± {cell.ci95:.2f}"


def format_table(cells: Sequence[Cell], header: str = "") -> str:
    """The paper's Table 2 layout in Markdown: one row per swarm size, two columns per set."""
    names = list(dict.fromkeys(c.set_name for c in cells))
    sizes = sorted({c.size for c in cells})
    by_key = {(c.set_name, c.size): c for c in cells}
    cols = ["Swarm size"] + [f"{n} {what}" for n in names for what in ("T_m [s]", "success")]
    lines = [
        "# Mission time T_m by swarm size",
        "",
        "T_m: mean over successful missions ± 95 % confidence half-width (Student t, over all",
        "missions of the size pooled across scenarios and trials; no ± with fewer than two",
        "successes, — with none). success: successful / flown missions.",
    ]
    if header:
        lines += ["", header]
    lines += ["", "| " + " | ".join(cols) + " |", "|" + "---:|" * len(cols)]
    for size in sizes:
        cells_row = [str(size)]
        for name in names:
            cell = by_key.get((name, size))
            if cell is None:
                cells_row += ["", ""]
            else:
                cells_row += [_fmt_time(cell), f"{cell.successes}/{cell.flown}"]
        lines.append("| " + " | ".join(cells_row) + " |")
    return "\n".join(lines) + "\n"


def write_plot(path: Path, cells: Sequence[Cell]) -> None:
    """mission_time.png: mean mission time against swarm size, one line per set, 95 % CI bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(c.set_name for c in cells))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for i, name in enumerate(names):
        mine = sorted((c for c in cells if c.set_name == name), key=lambda c: c.size)
        offset = 0.08 * (i - (len(names) - 1) / 2)  # keep error bars apart
        x = np.array([c.size + offset for c in mine], dtype=float)
        y = np.array([np.nan if c.mean is None else c.mean for c in mine])
        err = np.array([0.0 if c.ci95 is None else c.ci95 for c in mine])
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=name)
    ax.set_xlabel("swarm size [drones]")
    ax.set_ylabel("mission time $T_m$ [s]")
    ax.set_title("Mean mission time (successful missions, 95 % CI)")
    ax.set_xticks(sorted({c.size for c in cells}))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(out: Path, rows: Sequence[MissionRow], header: str = "") -> dict[str, str]:
    """Write results.csv, missions.jsonl, table.md and mission_time.png to ``out``; their paths."""
    out.mkdir(parents=True, exist_ok=True)
    cells = summarise(rows)
    paths = {key: out / name for key, name in OUTPUT_FILES.items()}
    write_csv(paths["csv"], rows)
    write_missions(paths["missions"], rows)
    paths["table"].write_text(format_table(cells, header))
    write_plot(paths["plot"], cells)
    return {k: str(v) for k, v in paths.items()}


def _name_file(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"expected NAME=FILE, got {text!r}")
    if not _NAME.fullmatch(name):
        raise argparse.ArgumentTypeError(
            f"NAME in {text!r} must start with a letter or digit and use only letters, digits, "
            "'_', '.', '-'"
        )
    return name, path


def parser(prog: str = "python -m tuning.evaluate") -> argparse.ArgumentParser:
    """The evaluation CLI."""
    defaults = " ".join(
        f"{n}={p.relative_to(DEFAULTS_DIR.parent.parent)}" for n, p in DEFAULT_SETS.items()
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
        "--sizes", nargs="+", type=int, default=list(DEFAULT_SIZES), metavar="N", help="drones"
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
    p.add_argument("--planner", choices=PLANNER_BACKENDS, default=PLANNER_BACKENDS[0],
                   help="ATOMICA subproblem solver")  # fmt: skip
    p.add_argument("--environment", type=Path, help="environment block file to fly under")
    return p


def _progress(count: int, total: int, row: MissionRow) -> None:
    job = row.job
    what = f"T_m {row.mission_time:.2f} s" if row.success else f"{row.status}: {row.reason}"
    sys.stderr.write(
        f"[{count}/{total}] {job.set_name} n={job.size} scenario {job.scenario_index} "
        f"trial {job.trial}: {what} ({row.wall_time:.1f} s wall)\n"
    )
    sys.stderr.flush()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the evaluation CLI; bad input → one-line error, exit status 2."""
    prog = "python -m tuning.evaluate"
    args = parser(prog).parse_args(argv)
    executor = None
    try:
        pairs = args.params or [(n, str(p)) for n, p in DEFAULT_SETS.items()]
        names = [n for n, _ in pairs]
        if len(set(names)) != len(names):
            raise ValueError(f"--params: repeated NAME in {names}")
        sets = {name: load_param_file(path) for name, path in pairs}
        if args.workers < 1:
            raise ValueError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ValueError("--address: only with --executor ray")
        environment = None if args.environment is None else load_environment(args.environment)
        jobs = plan_jobs(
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
        )
        check_outputs(
            files=[("--out", args.out / name) for name in OUTPUT_FILES.values()],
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
    try:
        rows = run_jobs(jobs, executor, None if args.quiet else _progress)
    finally:
        executor.close()
    wall = time.perf_counter() - wall0
    header = (
        f"Seed {args.seed}; sizes {' '.join(map(str, args.sizes))}; {args.scenarios} scenario(s) "
        f"× {args.trials} trial(s) per size; circle radius {RADIUS:g} m; start jitter "
        f"{START_JITTER:g} m."
        + (
            ""
            if args.deterministic is None
            else f" Deterministic planner: {args.deterministic} CCP iterations."
        )
        + ("" if environment is None else f" Environment: {', '.join(environment.effects())}.")
    )
    status, staging = 0, Path(tempfile.mkdtemp(prefix="mjswarm-evaluate-"))
    try:  # written whole to a temporary folder first: a failed copy to --out loses nothing
        write_outputs(staging, rows, header)
        publish_folder(staging, args.out)
        shutil.rmtree(staging, ignore_errors=True)
        paths = {key: str(args.out / name) for key, name in OUTPUT_FILES.items()}
    except OSError as err:
        where = err.filename or args.out
        note = f"all outputs are kept in {staging}"
        status, paths = write_failed(prog, "the evaluation output", where, err, note), {}
    cells = summarise(rows)
    summary = {
        "sets": {name: path for name, path in pairs},
        "sizes": list(args.sizes),
        "scenarios": args.scenarios,
        "trials": args.trials,
        "seed": args.seed,
        "deterministic": args.deterministic,
        "planner": args.planner,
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
        print(format_table(cells, header), end="")
        if paths:
            print(f"wrote {', '.join(paths.values())}")
    return status


if __name__ == "__main__":
    from tuning import evaluate as _module  # classes pickled as tuning.evaluate, not __main__

    raise SystemExit(_module.main())
