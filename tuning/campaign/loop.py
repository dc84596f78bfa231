"""The campaign loop shared by the approaches (average, single-task, random, TPE; DESIGN §9).

A campaign is a deterministic sequence of rounds. Round 0 is the initial design; every later round
is one *decision*: build the GP from stored evaluations, let the approach propose a batch, store the
batch (as ``running``) and fly it on the executor.

Inputs of a decision are fixed by round membership, never by timing. Without overlap, the
decision of round r+1 sees every evaluation of rounds ≤ r. With an overlap of d rounds (``overlap``,
default 1), it is made while rounds r−d+1..r fly: it sees the finished rounds ≤ r−d and takes the
later rounds' points as pending (kriging-believer) observations, so workers do not wait for the
optimiser and the answers still do not depend on the executor or on which worker finishes first.
A worker that frees early still waits when one evaluation of round r−d+1 outlasts the d rounds
after it: real missions of a bad θ fly up to ~10× longer than most. Measured, the average approach
on 2 workers (72 missions): 83 % worker utilisation one round ahead, 96 % six rounds ahead, which
decides from 12 fewer observations; the default keeps the decisions as sequential as the workers
allow. Random search draws from no data and decides every round at once.

Evaluations never wait for a round to end: the rounds are the executor's feed (:class:`_Rounds`).
A decision starts as soon as the evaluations it sees have finished, and its points queue as soon as
it is made, so a worker that frees takes the next point while the rest of its round still flies
(rounds overlap on the workers; a round waits for nothing but its decision's inputs). Rerunning the
same command resumes a killed campaign with exactly the decisions of an uninterrupted run: the
evaluations that were flying when it died are flown again while the next decision is made from the
same inputs.

Model fits are warm-started from the hyperparameters stored with the previous round and refitted
only on evidence: the standardised one-step-ahead prediction errors z_i of the observations since
the last fit (free from the Cholesky factor, z = L⁻¹y in evaluation order) should be N(0, 1) if the
hyperparameters are right; when |Σ(z_i² − 1)| / √(2k) over those k observations exceeds
``refit_z``, the model is refitted (at most ``fit_maxiter`` L-BFGS iterations), otherwise it is only
conditioned on the new data.

Decisions run on one torch (and BLAS) thread. With overlap the other cores fly missions (the
default ``--workers`` is the number of cores, which leaves none free), and the thread count changes
floating-point reductions: measured here, 1 vs 2 threads moved a decided θ by up to 1e-3, which
would make the answers depend on the machine and the executor's worker count.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from mjswarm import stop
from mjswarm.atomica.params import ParamSet, PlannerParams, write_param_file
from mjswarm.errors import ConfigError
from tuning.approaches.base import Approach, Data
from tuning.campaign import confirm
from tuning.campaign.executor import Executor, Feed, noting
from tuning.campaign.objective import (
    EvalRecord,
    EvalSpec,
    log_rewards,
    pooled_penalty,
    reward,
    snap,
)
from tuning.campaign.plot import plot_convergence
from tuning.campaign.progress import finished_line
from tuning.campaign.progress import fmt_theta as _fmt_theta  # noqa: F401 (re-exported)
from tuning.campaign.settings import APPROACHES, STUDIES_DIR, Settings  # noqa: F401 (re-exported)
from tuning.campaign.store import StoredEval, Study, StudyObserver, stored_settings
from tuning.core.model import GPModel, make_model
from tuning.space import DIM, decode, encode

SEED_STRIDE = 100_000  # evaluation seed = seed·SEED_STRIDE + evaluation index


def confirm_seed(campaign_seed: int, position: int) -> int:
    """Mission seed of every confirmation flight on task position ``position`` (one per task)."""
    return campaign_seed * SEED_STRIDE + SEED_STRIDE - 1 - position


def torch_seed(settings: Settings, round_index: int) -> int:
    """Seed of torch for the decision of ``round_index`` (derived, so resume reproduces it)."""
    return (settings.seed * 1_000_003 + round_index * 7_919) % (2**31)


def study_penalty(evals: Sequence[StoredEval], settings: Settings) -> float | None:
    """Failure reward of the study (None without any success).

    ``settings.penalty`` if given, else :func:`penalty_from` the successes of the initial design
    (round 0), else of all finished evaluations.
    """
    if settings.penalty is not None:
        return settings.penalty
    done = [e for e in evals if e.record is not None]
    rewards = [-e.record.mission_time if e.record.success else None for e in done]
    return pooled_penalty(rewards, [e.round == 0 for e in done])


def data_from(evals: Sequence[StoredEval], settings: Settings) -> Data:
    """Model data of the finished evaluations (index order), with the study's failure penalty.

    Penalty as :func:`study_penalty`; without any success every reward is 0 (a flat model).
    """
    done = [e for e in evals if e.record is not None]
    penalty = study_penalty(done, settings)
    position = {t: k for k, t in enumerate(settings.tasks)}
    x = np.array([encode(e.spec.planner_params) for e in done]).reshape(-1, DIM)
    task = np.array([position[e.spec.task] for e in done], dtype=int)
    y = np.array([reward(e.record, penalty if penalty is not None else 0.0) for e in done])
    y = y.astype(float)
    if settings.approach == "average" and settings.levers.warp == "log":
        times = [e.record.mission_time for e in done]
        warped = log_rewards(times, [e.round == 0 for e in done], settings.penalty)
        return Data(x=x, task=task, y=warped, penalty=penalty, reward=y)
    return Data(x=x, task=task, y=y, penalty=penalty)


def innovation_score(model: GPModel, since: int) -> float:
    """|Σ(z_i² − 1)| / √(2k) of the standardised prediction errors of observations ``since``…n−1.

    z = L⁻¹y: z_i is observation i's error under the posterior of observations 0…i−1, divided by
    its predictive standard deviation, so z ~ N(0, I) when the hyperparameters are right.
    """
    exact = model.exact()
    k = len(model.y) - since
    if k <= 0:
        return 0.0
    z = torch.linalg.solve_triangular(exact.chol, exact.y.unsqueeze(-1), upper=False).squeeze(-1)
    tail = z[since:]
    return float((tail.pow(2) - 1.0).sum().abs() / math.sqrt(2.0 * k))


def build_model(
    data: Data, settings: Settings, round_index: int, state: bytes | None, n_fit: int = 0
) -> tuple[GPModel, bool]:
    """The GP for the decision of ``round_index``; returns it and whether it was refitted.

    Args:
        data: observations.
        settings: study settings (model kind, rank, refit rule).
        round_index: decision round (seeds torch).
        state: hyperparameters of the previous decision, or None (cold fit).
        n_fit: observations of the last refit (the refit test looks at those after it).
    """
    torch.manual_seed(torch_seed(settings, round_index))
    model = make_model(
        settings.model,
        data.x,
        data.task,
        data.y,
        len(settings.tasks),
        settings.rank,
        state=state,
        fit=False,
        max_iter=settings.fit_maxiter,
        seed=torch_seed(settings, round_index),
        fit_method=settings.hyperfit,
    )
    refit = state is None or innovation_score(model, n_fit) > settings.refit_z
    if refit:
        warm = state is not None
        model.fit(fit_iterations(settings.fit_maxiter, len(data), warm, settings.hyperfit))
    return model, refit


def fit_iterations(maxiter: int, n_obs: int, warm: bool, method: str) -> int:
    """L-BFGS iterations of a fit: ``maxiter``; an ``autograd`` warm fit past 500 × (500/n)².

    A ``dense`` fit sees at most ``FIT_SUBSET`` observations, so its steps cost the same at any
    size. An ``autograd`` step costs ~n² to n³ (≈ 60 ms at 500, 3.5 s at 2,100 here): its
    warm-started refit past 500 observations costs about as much as one at 500 (never < 5 steps).
    """
    if method == "dense" or not warm or n_obs <= FIT_FULL_UNTIL:
        return maxiter
    return max(5, int(maxiter * (FIT_FULL_UNTIL / n_obs) ** 2))


FIT_FULL_UNTIL = 500  # observations up to which warm-started fits get all fit_maxiter iterations
DECISION_THREADS = 1  # torch / BLAS threads of a decision (see module docstring)


@dataclass(frozen=True)
class Decision:
    """Result of one decision: points (encoded θ, model task), refit flag, state, CPU time (s)."""

    points: list[tuple[np.ndarray, int]]
    n_obs: int
    refit: bool
    state: bytes | None
    cpu_s: float


def decide(
    approach: Approach,
    settings: Settings,
    evals: Sequence[StoredEval],
    pending: Sequence[StoredEval],
    round_index: int,
    size: int,
    state: bytes | None,
    n_fit: int,
) -> Decision:
    """One decision from finished ``evals`` with ``pending`` evaluations still flying (pure)."""
    threads = torch.get_num_threads()
    clock = time.thread_time if threads == 1 else time.process_time
    cpu0 = clock()
    with threadpool_limits(limits=threads, user_api="blas"):  # scipy's BLAS as torch
        decision = _decide(approach, settings, evals, pending, round_index, size, state, n_fit)
    return Decision(*decision, clock() - cpu0)


def _decide(
    approach: Approach,
    settings: Settings,
    evals: Sequence[StoredEval],
    pending: Sequence[StoredEval],
    round_index: int,
    size: int,
    state: bytes | None,
    n_fit: int,
) -> tuple[list[tuple[np.ndarray, int]], int, bool, bytes | None]:
    data = data_from(evals, settings)
    position = {t: k for k, t in enumerate(settings.tasks)}
    flying = [(encode(e.spec.planner_params), position[e.spec.task]) for e in pending]
    model, refit = None, False
    if approach.uses_model:
        model, refit = build_model(data, settings, round_index, state, n_fit)
        state = model.state_bytes()
    points = approach.propose(model, data, settings, round_index, size, flying)
    return points, len(data), refit, state


class _Background:
    """A decision run on a thread while the main thread flies a round (exceptions re-raised)."""

    def __init__(self, fn: Any, threads: int) -> None:
        self._fn, self._threads = fn, threads
        self._result: Decision | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, daemon=True)
        self._thread.start()

    def _main(self) -> None:
        torch.set_num_threads(self._threads)
        try:
            self._result = self._fn()
        except BaseException as err:  # noqa: BLE001 - re-raised in the main thread
            self._error = err

    def done(self) -> bool:
        return not self._thread.is_alive()

    def result(self) -> Decision:
        stop.join(self._thread)  # a stop request ends the wait; the daemon thread dies with us
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result


class _Rounds:
    """The campaign's rounds as the executor's feed: each decided once its inputs have finished.

    The decision of round r+1 runs on a thread as soon as every evaluation it sees has finished
    (d rounds ahead: rounds ≤ r−d, the later ones pending; without: rounds ≤ r), and its
    evaluations queue as soon as it is made: a worker that frees starts the next evaluation even
    while the rest of round r flies. The inputs are those of one round after another, so the
    decisions are too.
    """

    def __init__(self, campaign: Campaign) -> None:
        self.c = campaign
        self.job: tuple[int, _Background] | None = None
        self.spent = False  # every evaluation of the budget is stored: no round comes any more
        self._added = 0  # rounds this feed stored
        self._seen: tuple[int, int] | None = None  # (finished here, rounds added) at the last look

    def _launch(self) -> None:
        """Start the next decision if its inputs have finished (looked at once per change)."""
        c = self.c
        if self.job is not None or self._seen == (c._done_here, self._added):
            return
        self._seen = (c._done_here, self._added)
        evals, last = c.db.evaluations(), c.db.rounds()[-1]["round"]
        remaining = c._total() - len(evals)
        self.spent = remaining <= 0
        # Round 1 sees the whole design. Random search decides from no data: all its rounds at once.
        ahead = min(c.settings.rounds_ahead, last) if c.approach.uses_data else last + 1
        seen = [e for e in evals if e.round <= last - ahead]
        if self.spent or any(e.record is None for e in seen):
            return
        pending = [e for e in evals if e.round > last - ahead]
        size = min(c.approach.batch_size(c.settings), remaining)
        job = functools.partial(decide, c.approach, c.settings, seen, pending, last + 1, size,
                                c.db.model_state(last), c._n_fit())  # fmt: skip
        self.job = (last + 1, _Background(job, c.threads))

    def feed(self, idle: bool) -> list[EvalSpec] | None:
        """The next round's specs once decided (``idle``: wait for it); None when the budget is."""
        c = self.c
        self._launch()  # reads the store only after an evaluation finished or a round was added
        if self.job is None:
            return None if self.spent else []
        index, background = self.job
        if not (idle or background.done()):
            return []
        decision = background.result()
        self.job = None
        start = len(c.db.evaluations())
        specs = [c._spec(start + k, decode(x), c.settings.tasks[t])
                 for k, (x, t) in enumerate(decision.points)]  # fmt: skip
        c.db.add_round(index, specs, decision.n_obs, decision.refit, decision.cpu_s,
                       decision.state)  # fmt: skip
        self._added += 1
        self._launch()  # the next decision may have its inputs already
        return specs


@dataclass
class Campaign:
    """One study run to its budget with an executor; see the module docstring.

    Args:
        approach: the approach (average, single, random or tpe).
        settings: study settings.
        storage: SQLite file.
        study: study name.
        iterations: budget after the design (average, random: evaluations; single: rounds of T).
        executor: where evaluations run (not closed here).
        record_dir: folder for .rrd recordings, or None.
        progress: report every finished evaluation on stderr (a live bar on a terminal, one
            complete line each otherwise: :class:`tuning.campaign.progress.ProgressLine`).
        observers: watchers of the study and its confirmation (:mod:`tuning.watch`).
    """

    approach: Approach
    settings: Settings
    storage: Path
    study: str
    iterations: int
    executor: Executor
    record_dir: Path | None = None
    progress: bool = True
    observers: Sequence[StudyObserver] = ()
    _progress: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.iterations < 0:
            raise ConfigError(f"--iterations: expected ≥ 0, got {self.iterations}")
        if self.approach.name != self.settings.approach:
            raise ValueError("approach: does not match settings.approach")
        self.settings = self.settings.for_stored(stored_settings(self.storage, self.study))
        identity = self.settings.identity()
        self.db = Study(self.storage, self.study, self.approach.name, identity, self.observers)
        if self.progress:
            from tuning.campaign.progress import ProgressLine

            self._progress = ProgressLine()
        self._t0 = time.perf_counter()
        self._done_here = 0
        self.threads = DECISION_THREADS
        self._final_cache: tuple[GPModel | None, Data, ParamSet, float] | None = None

    # -- bookkeeping ------------------------------------------------------------------------
    def _n_design(self) -> int:
        return self.settings.init_per_task * len(self.settings.tasks)

    def _total(self) -> int:
        return self._n_design() + self.iterations * self.approach.per_iteration(self.settings)

    def _spec(self, index: int, params: PlannerParams, task: int) -> EvalSpec:
        record = None
        if self.record_dir is not None:
            record = str(self.record_dir / f"{self.study}_{index:05d}_task{task}.rrd")
        return EvalSpec(
            index=index,
            params=snap(self.settings.objective, params).as_dict(),  # a table's grid point
            task=task,
            seed=self.settings.seed * SEED_STRIDE + index,
            objective=self.settings.objective,
            record_path=record,
            wall_limit=self.settings.eval_timeout,
            environment=self.settings.environment,
            faults=self.settings.faults,
            compute=self.settings.compute,
            compute_profile=self.settings.compute_profile,
        )

    def _respec(self, stored: EvalSpec) -> EvalSpec:
        """A stored spec as flown: the study's environment and compute model restored.

        The store keeps θ, task and seed per evaluation; what every evaluation shares comes from
        the settings (a resumed evaluation under another compute profile would be another one).
        """
        return dataclasses.replace(
            self._spec(stored.index, stored.planner_params, stored.task),
            seed=stored.seed,
            record_path=stored.record_path,
        )

    def _on_done(self, record: EvalRecord, spec_of: dict[int, EvalSpec]) -> None:
        penalty = study_penalty(self.db.evaluations(), self.settings)
        self.db.finish(record, reward(record, penalty))
        after = study_penalty(self.db.evaluations(), self.settings)
        if after != penalty or not record.success:
            self.db.set_failure_reward(after)
        self._done_here += 1
        if self._progress is not None:
            elapsed = time.perf_counter() - self._t0
            finished_line(self._progress, self.db.evaluations(), spec_of[record.index], record,
                          self._total(), elapsed / self._done_here, self.study)  # fmt: skip

    def _execute(self, specs: Sequence[EvalSpec], feed: Feed) -> None:
        spec_of = {s.index: s for s in specs}
        more = noting(feed, lambda got: spec_of.update((s.index, s) for s in got))
        self.executor.run(specs, lambda rec: self._on_done(rec, spec_of), more)

    def _n_fit(self) -> int:
        """Observations of the last refit (0 if none): where the refit test starts looking."""
        fits = [r["n_obs"] for r in self.db.rounds() if r["refit"] and r["round"] > 0]
        return fits[-1] if fits else 0

    # -- the loop -----------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Resume or start the study, run it to its budget, return the summary."""
        try:
            return self._run()
        finally:
            if self._progress is not None:
                self._progress.close()

    def _run(self) -> dict[str, Any]:
        torch.set_num_threads(self.threads)
        if not self.db.rounds():
            design = self.approach.design(self.settings)
            specs = [self._spec(i, p, t) for i, (p, t) in enumerate(design)]
            self.db.add_round(0, specs, 0, False, 0.0, None)
        running = [self._respec(e.spec) for e in self.db.evaluations() if e.status == "running"]
        self._execute(running, _Rounds(self).feed)
        self._confirm()
        return self.summary()

    # -- confirmation (tuning.campaign.confirm) ----------------------------------------------
    def _final(self) -> tuple[GPModel | None, Data, ParamSet, float]:
        """Final model, data, the rule's recommendation and their CPU time (s), computed once."""
        if self._final_cache is None:
            cpu0 = time.process_time()
            model, data = self.final_model()
            torch.manual_seed(torch_seed(self.settings, -1))
            rule = self.approach.recommend(model, data, self.settings)
            self._final_cache = (model, data, rule, time.process_time() - cpu0)
        return self._final_cache

    def _confirmation(self, n_evals: int) -> Study:
        """The confirmation study after ``n_evals`` evaluations (opened or created empty)."""
        return confirm.open_study(self.storage, self.study, self.approach.name,
                                  self.settings.identity(), n_evals, self.observers)  # fmt: skip

    def _confirm(self) -> None:
        """Fly the shortlist of the finished budget (the stored one when resuming)."""
        if self.settings.confirmations < 1:
            return
        n_evals = len(self.db.evaluations())
        db = self._confirmation(n_evals)
        try:
            if not db.rounds():
                model, data, rule, cpu_s = self._final()
                tasks = self.settings.tasks
                candidates = confirm.shortlist(
                    rule, model, data, tasks, self.settings.confirmations
                )
                specs = [
                    self._confirm_spec(i, candidates[c].x, p)
                    for i, (c, p) in enumerate(confirm.flights(candidates))
                ]
                db.add_round(0, specs, len(data), False, cpu_s, None)
            at = {t: p for p, t in enumerate(self.settings.tasks)}
            running = [
                self._confirm_spec(e.spec.index, encode(e.spec.planner_params), at[e.spec.task])
                for e in db.evaluations()
                if e.status == "running"
            ]
            if running:
                self.executor.run(running, lambda record: db.finish(record, None))
        finally:
            db.close()

    def _confirm_spec(self, index: int, x: np.ndarray, position: int) -> EvalSpec:
        """Confirmation flight ``index``: encoded θ ``x`` on task position ``position``."""
        task = self.settings.tasks[position]
        record = None
        if self.record_dir is not None:
            record = str(self.record_dir / f"{self.study}_confirm_{index:03d}_task{task}.rrd")
        return dataclasses.replace(
            self._spec(index, decode(x), task),
            seed=confirm_seed(self.settings.seed, position),
            record_path=record,
        )

    def confirmation(self) -> list[confirm.Flown] | None:
        """The finished confirmation of the spent budget (None: not confirmed or not finished)."""
        n_evals = len(self.db.evaluations())
        name = confirm.study_name(self.study, n_evals)
        if self.settings.confirmations < 1 or not confirm.finished(self.storage, name):
            return None
        db = self._confirmation(n_evals)
        try:
            evals = db.evaluations()
        finally:
            db.close()
        shared = self._final()[2].shared is not None
        candidates = confirm.candidates_of(evals, self.settings.tasks, shared)
        penalty = study_penalty(self.db.evaluations(), self.settings)
        return confirm.outcome(candidates, [e.record for e in evals], penalty)

    def final_model(self) -> tuple[GPModel | None, Data]:
        """GP of all finished evaluations (refitted, warm-started from the last round)."""
        evals = self.db.evaluations()
        data = data_from(evals, self.settings)
        if not self.approach.uses_model:
            return None, data
        last = self.db.rounds()[-1]["round"]
        state = self.db.model_state(last)
        torch.manual_seed(torch_seed(self.settings, last + 1))
        model = make_model(
            self.settings.model,
            data.x,
            data.task,
            data.y,
            len(self.settings.tasks),
            self.settings.rank,
            state=state,
            fit=True,
            max_iter=self.settings.fit_maxiter,
            seed=torch_seed(self.settings, last + 1),
            fit_method=self.settings.hyperfit,
        )
        return model, data

    def summary(self) -> dict[str, Any]:
        """Recommended parameters, best observed per task, counts and CPU totals."""
        _, data, rule, final_cpu = self._final()
        flown = self.confirmation()
        param_set = rule if flown is None else confirm.confirmed_set(flown, self.settings.tasks)
        evals = self.db.evaluations()
        best: dict[str, Any] = {}
        for t in self.settings.tasks:
            done = [e for e in evals if e.spec.task == t and e.record is not None]
            ok = [e for e in done if e.record.success]
            top = min(ok, key=lambda e: e.record.mission_time, default=None)
            best[str(t)] = (
                None
                if top is None
                else {
                    "mission_time": top.record.mission_time,
                    "params": top.spec.params,
                    "evaluation": top.spec.index,
                }
            )
        failures = sum(1 for e in evals if e.record is not None and not e.record.success)
        return {
            "study": self.study,
            "approach": self.approach.name,
            "recommended": param_set.to_yaml_dict(),
            "rule": rule.to_yaml_dict(),
            "confirmation": None if flown is None else confirm.to_dict(flown, self.settings.tasks),
            "best_observed": best,
            "evaluations": sum(1 for e in evals if e.record is not None),
            "failures": failures,
            "penalty": data.penalty,
            "eval_cpu_s": float(sum(e.record.cpu_s for e in evals if e.record is not None)),
            "optimiser_cpu_s": float(
                sum(r["optimiser_cpu_s"] for r in self.db.rounds()) + final_cpu
            ),
        }

    def write_outputs(self, summary: dict[str, Any], out: Path) -> Path:
        """Write the parameter file ``out`` and the convergence plot next to it; returns the PNG."""
        from mjswarm.atomica.params import parse_param_set

        param_set = parse_param_set(summary["recommended"], "recommendation")
        comment = (
            f"{self.approach.name} MTBO study {self.study!r}, {summary['evaluations']} evaluations"
        )
        write_param_file(out, param_set, comment)
        png = out.with_suffix(".png")
        plot_convergence(self.db.evaluations(), self.db.rounds(), self.settings, png, self.study)
        return png
