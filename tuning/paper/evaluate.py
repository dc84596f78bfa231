"""The paper's evaluation (§5, Table 2): parameter sets flown on random circle scenarios.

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
(:mod:`tuning.campaign.executor`); a crashed evaluation never stops the evaluation.

Usage (command line in :mod:`tuning.cli.campaign`)::

    python -m tuning.evaluate --params avg=avg.yaml single=single.yaml --sizes 2 4 6 --trials 5
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.params import DEFAULT_BACKEND, ParamSet
from tuning.campaign.executor import Executor
from tuning.campaign.objective import EvalRecord, EvalSpec

DEFAULTS_DIR = Path(str(files("tuning") / "defaults"))  # package data (importlib.resources)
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
    planner: str = DEFAULT_BACKEND  # ATOMICA subproblem solver (atomica.params.PLANNER_BACKENDS)
    record_path: str | None = None  # .rrd path or None
    wall_limit: float | None = None  # s of wall clock for the mission; None = scenario default
    environment: Any = None  # EnvironmentOptions flown under; None = undisturbed
    compute: str = "modelled"  # compute model of the budget (mjswarm.atomica.compute.ComputeMode)
    compute_profile: str | None = None  # compute profile name or file; None = shipped default

    def scenario(self) -> Any:
        """The scenario this job flies, mission seed set (:class:`mjswarm.scenario.Scenario`)."""
        scenario = make_scenario(self.size, self.scenario_seed, self.deterministic)
        scenario = scenario.with_options(
            seed=self.seed,
            planner=self.planner,
            compute=self.compute,
            compute_profile=self.compute_profile,
        )
        if self.environment is not None:
            scenario = scenario.with_environment(self.environment)
        return scenario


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
        objective="tuning.paper.evaluate:fly_job",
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
    planner: str = DEFAULT_BACKEND,
    environment: Any = None,
    compute: str = "modelled",
    compute_profile: str | None = None,
    record_dir: str | Path | None = None,
    wall_limit: float | None = None,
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
                            environment=environment,
                            compute=compute,
                            compute_profile=compute_profile,
                            record_path=record,
                            wall_limit=wall_limit,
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

