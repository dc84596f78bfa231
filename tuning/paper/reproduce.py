"""The paper at its own scale: both campaigns, the baselines and the evaluation, then the report.

``python -m tuning.reproduce --out docs/results [--scale paper|reduced|tiny] [--workers N]``
runs, each stage resumable from its SQLite file in ``--out``:

1. the campaigns (:data:`CAMPAIGNS`), one study file each: the average approach (18 initial points
   per task, N_max = 350: 458 evaluations), the single-task approach (350 rounds of 6: 2,208), and
   at the average approach's evaluation count the baselines random search and the average approach
   with one independent GP per task — at every campaign seed of ``--seeds`` (``--replicates K``:
   0..K−1), seed by seed, each seed's studies named as :func:`tuning.paper.plans.at_seed` says;
2. after each campaign, the evaluation (``evaluation.db``, :mod:`tuning.paper.evalstore`) of every
   set that is ready — the hand-tuned baseline and the paper's Table 1 sets at once, each campaign's
   recommendation when it is complete — on the same random circle scenarios and mission seeds, for
   every campaign seed (one store: the seeds' results pair mission by mission);
3. the report (``<out>.md`` and the figures in ``--out``, :mod:`tuning.paper.report`), rewritten
   after every stage from the stored data only.

Rerunning the same command continues where it stopped (nothing finished is flown again) and
regenerates the report; ``--report-only`` regenerates it without flying. Missions run in the
modelled compute mode by default, so the results do not depend on the machine or on ``--workers``:
the average approach decides :data:`BATCH` points per round whatever the worker count.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjswarm.atomica.params import ParamSet, load_param_file, parse_param_set
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from tuning.approaches.registry import make_approach
from tuning.campaign import confirm
from tuning.campaign.executor import Executor, Feed, OnDone, noting
from tuning.campaign.objective import EvalRecord, EvalSpec
from tuning.campaign.progress import ProgressLine
from tuning.paper import evaluate as ev
from tuning.paper.evalstore import EvaluationStore, StoredMission
from tuning.paper.plans import (
    DEFAULT_SEEDS,
    EVALUATION_SEED,
    FIXED_SETS,
    MISSION_WALL_LIMIT,
    CampaignPlan,
    Scale,
    evaluation_meta,
    evaluation_path,
    plans_at,
    report_path,
    rule_set_name,
    seed_name,
    settings_of,
    study_path,
)

if TYPE_CHECKING:  # the campaign machinery (torch) is imported once the command line is checked
    from tuning.approaches.base import Approach
    from tuning.campaign.loop import Campaign
    from tuning.campaign.settings import Settings

PROG = "python -m tuning.reproduce"


def approach_of(plan: CampaignPlan) -> Approach:
    """The campaign approach object of ``plan``."""
    return make_approach(plan.approach)


def set_dict(param_set: ParamSet) -> dict[str, Any]:
    """A parameter set as its parameter-file dict (JSON-ready, what ``sets`` stores)."""
    return param_set.to_yaml_dict()


class Progress:
    """One line per finished evaluation or mission (stderr) with the whole pipeline's ETA.

    On a terminal the lines scroll above a live bar of the current stage; elsewhere each is one
    complete line (:class:`tuning.campaign.progress.ProgressLine`).

    The ETA charges every remaining campaign evaluation at the mean wall time per evaluation
    measured in this run, and every remaining evaluation mission at the mean wall time per
    drone-mission measured in this run (before the first, at the campaign rate per drone of a
    base task's typical six drones).
    """

    BASE_TASK_DRONES = 6.0
    HEARTBEAT_S = 30.0  # s between calls of ``heartbeat`` (records how long the run has lasted)

    def __init__(self, enabled: bool, heartbeat: Callable[[], None] | None = None) -> None:
        self.enabled = enabled
        self.out = ProgressLine(enabled)
        self.heartbeat = heartbeat
        self._beat = time.perf_counter()
        self.t0 = time.perf_counter()
        self.campaign_left = 0  # evaluations
        self.mission_drones_left = 0.0  # Σ size over remaining evaluation missions
        self.campaign_wall = self.campaign_done = 0.0
        self.mission_wall = self.mission_drones = 0.0
        self._last = time.perf_counter()

    def _tick(self) -> float:
        now = time.perf_counter()
        dt, self._last = now - self._last, now
        return dt

    def mark(self) -> None:
        """Restart the interval clock (after work that is not an evaluation, e.g. a report)."""
        self._last = time.perf_counter()

    def eta(self) -> float:
        """Seconds of wall clock still needed (nan before anything finished)."""
        if not self.campaign_done and not self.mission_drones:
            return math.nan
        per_eval = self.campaign_wall / self.campaign_done if self.campaign_done else math.nan
        per_drone = (
            self.mission_wall / self.mission_drones
            if self.mission_drones
            else per_eval / self.BASE_TASK_DRONES
        )
        return self.campaign_left * (per_eval if self.campaign_done else 0.0) + (
            self.mission_drones_left * per_drone if math.isfinite(per_drone) else 0.0
        )

    def campaign(
        self, stage: str, done: int, total: int, record: EvalRecord, spec: EvalSpec
    ) -> None:
        """A campaign evaluation finished."""
        self.campaign_wall += self._tick()
        self.campaign_done += 1
        self.campaign_left = max(0, self.campaign_left - 1)
        what = f"{record.mission_time:.3f} s" if record.success else record.status
        p = spec.params
        self._line(
            f"{stage} {done}/{total}: task {spec.task} m={int(p['m'])} T={p['T']:.3f} "
            f"δ={p['delta_opt']:.3f} → {what}",
            (done, total, stage),
        )

    def mission(self, done: int, total: int, row: ev.MissionRow) -> None:
        """An evaluation mission finished."""
        self.mission_wall += self._tick()
        self.mission_drones += row.job.size
        self.mission_drones_left = max(0.0, self.mission_drones_left - row.job.size)
        what = f"T_m {row.mission_time:.2f} s" if row.success else f"{row.status} ({row.reason})"
        job = row.job
        self._line(
            f"evaluation {done}/{total}: {job.set_name} n={job.size} scenario "
            f"{job.scenario_index} trial {job.trial} → {what}",
            (done, total, "evaluation"),
        )

    def note(self, text: str) -> None:
        """A line about the pipeline itself."""
        self._line(text)

    def close(self) -> None:
        """Stop the live bar, if any."""
        self.out.close()

    def _line(self, text: str, unit: tuple[int, int, str] | None = None) -> None:
        if self.heartbeat is not None and time.perf_counter() - self._beat > self.HEARTBEAT_S:
            self._beat = time.perf_counter()
            self.heartbeat()
        if not self.enabled:
            return
        eta = self.eta()
        left = "ETA —" if not math.isfinite(eta) else f"ETA {_clock(eta)}"
        done, total, stage = unit if unit is not None else (None, None, "")
        line = f"[{_clock(time.perf_counter() - self.t0)} | {left}] {text}"
        self.out.update(done, total, line, stage=stage)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class _Counted:
    """An executor wrapper that reports every finished campaign evaluation to :class:`Progress`."""

    def __init__(self, inner: Executor, progress: Progress, stage: str, total: int, done: int):
        self.inner, self.progress, self.stage = inner, progress, stage
        self.total, self.done = total, done
        self.workers = inner.workers

    def run(
        self, specs: Sequence[EvalSpec], on_done: OnDone | None = None, feed: Feed | None = None
    ) -> list[EvalRecord]:
        spec_of = {s.index: s for s in specs}

        def counted(record: EvalRecord) -> None:
            if on_done is not None:
                on_done(record)
            self.done += 1
            self.progress.campaign(self.stage, self.done, self.total, record, spec_of[record.index])

        if feed is not None:
            feed = noting(feed, lambda got: spec_of.update((s.index, s) for s in got))
        return self.inner.run(specs, counted, feed)

    def close(self) -> None:
        self.inner.close()


@dataclass
class Reproduction:
    """The pipeline over one output folder; opening it checks every stored file (no flight).

    Args:
        out: output folder (studies, evaluation, figures); the report is ``<out>.md``.
        scale: the reproduction's size.
        compute: compute mode of every mission.
        compute_profile: compute profile name or file (None: the shipped default).
        confirm: candidates of each campaign's confirmation flights (None: the scale's; 0: none).
        seeds: campaign seeds (replicates): every campaign plan runs at each, seed by seed.
        watch: how each campaign is watched (:class:`tuning.watch.observers.Watch`; None: not).

    Raises:
        ConfigError: an output that cannot be written, or a stored file of other settings.
    """

    out: Path
    scale: Scale
    compute: str = "modelled"
    compute_profile: str | None = None
    confirm: int | None = None
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    watch: Any = None

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"--seeds: expected distinct campaign seeds, got {self.seeds}")
        self.seeds = tuple(sorted(self.seeds))
        self.plans = plans_at(self.seeds)
        files = [("report", report_path(self.out))]
        files += [(f"study {p.name}", study_path(self.out, p.name)) for p in self.plans]
        files += [("evaluation", evaluation_path(self.out))]
        check_outputs(files=files, dirs=[("--out", self.out)])
        from tuning.campaign.store import Study, stored_settings

        self.settings = {  # a stored study keeps the fit and overlap it was decided with
            p.name: settings_of(p, self.scale, self.compute, self.compute_profile, self.confirm)
            .for_stored(stored_settings(study_path(self.out, p.name), p.name))
            for p in self.plans
        }

        self.stored: dict[str, int] = {}  # finished evaluations per campaign when opened
        for plan in self.plans:  # refuses a bad file or other settings (Study), before any flight
            s = self.settings[plan.name]
            study = Study(study_path(self.out, plan.name), plan.name, plan.approach, s.identity())
            self.stored[plan.name] = sum(e.record is not None for e in study.evaluations())
            study.close()
        meta = evaluation_meta(self.scale, self.compute, self.compute_profile)
        path, watchers = evaluation_path(self.out), []
        if self.watch is not None:
            from tuning.watch.observers import evaluation_observers

            watchers = evaluation_observers(self.watch, path)
        self.evaluation = EvaluationStore(path, meta, watchers)
        for name, path in FIXED_SETS.items():
            self.evaluation.add_set(name, set_dict(load_param_file(path)))

    def first(self, key: str) -> Settings:
        """The settings of plan ``key`` (``average``...) at the first campaign seed."""
        return self.settings[seed_name(key, self.seeds[0])]

    def campaign(self, plan: CampaignPlan, executor: Executor) -> Campaign:
        """The campaign of ``plan`` on ``executor`` (no progress lines of its own)."""
        from tuning.campaign.loop import Campaign

        watchers: list[Any] = []
        if self.watch is not None:
            from tuning.watch.observers import observers

            watchers = observers(self.watch, study_path(self.out, plan.name), plan.name)
        return Campaign(
            approach_of(plan),
            self.settings[plan.name],
            study_path(self.out, plan.name),
            plan.name,
            self.scale.iterations,
            executor,
            progress=False,
            observers=watchers,
        )

    def campaign_total(self, plan: CampaignPlan) -> int:
        """Evaluations of ``plan``'s campaign at this scale."""
        s = self.settings[plan.name]
        per = approach_of(plan).per_iteration(s)
        return s.init_per_task * len(s.tasks) + self.scale.iterations * per

    def evaluation_jobs(self, sets: dict[str, ParamSet]) -> list[ev.MissionJob]:
        """Every mission of the evaluation grid for ``sets`` (flown or not)."""
        return ev.plan_jobs(
            sets,
            self.scale.sizes,
            self.scale.scenarios,
            self.scale.trials,
            EVALUATION_SEED,
            compute=self.compute,
            compute_profile=self.compute_profile,
            wall_limit=MISSION_WALL_LIMIT,
        )

    def run(self, executor: Executor, progress: Progress, on_stage: Callable[[str], None]) -> None:
        """Every stage in order, resuming; ``on_stage(name)`` after each (writes the report)."""
        studies_done = self.stored
        progress.campaign_left = sum(
            self.campaign_total(p) - studies_done[p.name] for p in self.plans
        )
        per_set = sum(self.scale.sizes) * self.scale.scenarios * self.scale.trials
        flown = sum(r.size for r in self.evaluation.missions())
        n_sets = len(FIXED_SETS) + len(self.plans)
        progress.mission_drones_left = max(0.0, per_set * n_sets - flown)
        for plan in self.plans:
            total = self.campaign_total(plan)
            if studies_done[plan.name] < total:
                progress.note(f"{plan.name}: {studies_done[plan.name]}/{total} evaluations stored")
            if (
                studies_done[plan.name] < total
                or plan.name not in self.evaluation.sets()
                or not self.confirmed(plan, total)
            ):
                counted = _Counted(executor, progress, plan.name, total, studies_done[plan.name])
                campaign = self.campaign(plan, counted)  # type: ignore[arg-type]
                try:
                    summary = campaign.run()  # a finished study: the final fit and recommendation
                finally:
                    for watcher in campaign.observers:
                        watcher.close()
                campaign.db.close()
                self.add_campaign_set(plan, summary)
                on_stage(plan.name)
                progress.mark()
            if self.evaluate(executor, progress):
                on_stage(f"evaluation after {plan.name}")
                progress.mark()
        on_stage("done")

    def is_complete(self) -> bool:
        """Every campaign finished and confirmed, and every mission of its sets flown."""
        sets = self.evaluation.sets()
        for plan in self.plans:
            total = self.campaign_total(plan)
            if self.stored[plan.name] < total or plan.name not in sets:
                return False
            if not self.confirmed(plan, total):
                return False
        done = self.evaluation.done_keys()
        return all(
            (j.set_name, j.size, j.scenario_index, j.trial) in done
            for j in self.evaluation_jobs(self.ready_sets())
        )

    def confirmed(self, plan: CampaignPlan, evaluations: int) -> bool:
        """Whether ``plan``'s campaign is confirmed after ``evaluations`` (or needs no flights)."""
        if self.settings[plan.name].confirmations < 1:
            return True
        name = confirm.study_name(plan.name, evaluations)
        return confirm.finished(study_path(self.out, plan.name), name)

    def add_campaign_set(self, plan: CampaignPlan, summary: dict[str, Any]) -> None:
        """Store a finished campaign's recommendation as an evaluation set.

        A set stored before is kept (its missions were flown with it), except one stored as the
        unconfirmed rule's recommendation before the confirmation changed it: that set and its
        missions are kept as ``<name>-rule`` (the rule's evaluation, for the report) and the
        confirmed one is stored. The report writes the parameter files from the stored sets.
        """
        recommended = parse_param_set(summary["recommended"], plan.name)
        new = self.evaluation.normalised(set_dict(recommended))
        rule = self.evaluation.normalised(set_dict(parse_param_set(summary["rule"], plan.name)))
        stored = self.evaluation.sets().get(plan.name)
        if stored is not None and stored != new and stored == rule:
            self.evaluation.rename_set(plan.name, rule_set_name(plan.name))
            sys.stderr.write(
                f"{PROG}: note: {plan.name}: the confirmation changed the recommendation; the "
                f"rule's set and its missions are kept as {rule_set_name(plan.name)!r}\n"
            )
            stored = None
        if stored is None:
            self.evaluation.add_set(plan.name, set_dict(recommended))
        elif stored != new:
            sys.stderr.write(
                f"{PROG}: note: {plan.name}: the recommendation recomputed now differs from the "
                "stored one; the stored set (already flown) is kept\n"
            )

    def ready_sets(self) -> dict[str, ParamSet]:
        """Sets that can be evaluated now: the fixed ones and every finished campaign's."""
        return {n: parse_param_set(p, n) for n, p in self.evaluation.sets().items()}

    def evaluate(self, executor: Executor, progress: Progress) -> int:
        """Fly every mission of the ready sets not stored yet (each stored when done); how many."""
        done = self.evaluation.done_keys()
        jobs = [
            j
            for j in self.evaluation_jobs(self.ready_sets())
            if (j.set_name, j.size, j.scenario_index, j.trial) not in done
        ]
        if not jobs:
            return 0
        progress.note(f"evaluation: {len(jobs)} missions to fly")

        def store(count: int, total: int, row: ev.MissionRow) -> None:
            self.evaluation.add_mission(
                StoredMission(
                    set_name=row.job.set_name,
                    size=row.job.size,
                    scenario=row.job.scenario_index,
                    trial=row.job.trial,
                    scenario_seed=row.job.scenario_seed,
                    seed=row.job.seed,
                    status=row.status,
                    reason=row.reason,
                    mission_time=row.mission_time,
                    result=row.result,
                    cpu_s=row.cpu_time,
                    wall_s=row.wall_time,
                    finished=time.time(),
                )
            )
            progress.mission(count, total, row)

        ev.run_jobs(jobs, executor, store)
        return len(jobs)


def checkpoint(path: Path) -> None:
    """Fold an SQLite file's write-ahead log into it, so that the file alone holds everything."""
    import sqlite3

    if not path.exists():
        return
    db = sqlite3.connect(path, timeout=30.0)
    try:
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    finally:
        db.close()


LOCK_FILE = ".reproduce.lock"  # in --out: held while a pipeline flies there


def hold_lock(out: Path) -> Any:
    """Take the folder's lock (released when the process ends, even by SIGKILL); the open file.

    Raises:
        ConfigError: another ``tuning.reproduce`` is flying into ``out``.
    """
    import fcntl

    handle = (out / LOCK_FILE).open("a")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise ConfigError(f"--out {out}: another tuning.reproduce is running there") from None
    return handle
