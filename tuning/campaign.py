"""The campaign loop and CLI shared by the average and single-task approaches (DESIGN §9).

A campaign is a deterministic sequence of rounds. Round 0 is the initial design; every later round
builds the multi-task GP from the stored evaluations (warm-started from the hyperparameters stored
with the previous round, refitted every round below ``refit_threshold`` observations and every
``refit_every`` rounds above it, conditioned only in between), lets the approach propose a batch,
stores the batch and runs it on the executor. Every input of a decision is stored or derived from
what is stored (torch seed = f(seed, round)), so rerunning the same command resumes a killed
campaign and ends with exactly the evaluations of an uninterrupted run. A batch is decided before
any of it runs, so the answers do not depend on the executor or on which worker finishes first.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from botorch.optim import optimize_acqf_mixed

from mjswarm.cli import (
    DefaultsHelpFormatter,
    OneLineParser,
    bad_input,
    check_outputs,
    write_failed,
)
from mjswarm.errors import ConfigError
from mjswarm.params import N_BASE_TASKS, ParamSet, PlannerParams, write_param_file
from mjswarm.scenario.environment import load_environment, parse_environment
from tuning.executor import EXECUTORS, Executor, make_executor
from tuning.model import DTYPE, MultiTaskModel
from tuning.objective import (
    OBJECTIVES,
    EvalRecord,
    EvalSpec,
    is_mission,
    penalty_from,
    resolve,
    reward,
)
from tuning.space import DIM, M_ENCODED, decode, encode, initial_design
from tuning.store import StoredEval, Study, check_storage

SEED_STRIDE = 100_000  # evaluation seed = seed·SEED_STRIDE + evaluation index
STUDIES_DIR = Path(__file__).resolve().parent / "studies"  # default storage folder (git-ignored)


@dataclass(frozen=True)
class Settings:
    """Everything that fixes a study's decisions (stored; a resume must match it exactly)."""

    approach: str  # "average" or "single"
    tasks: tuple[int, ...] = tuple(range(N_BASE_TASKS))  # base tasks tuned over
    init_per_task: int = 18  # initial design points per task
    rank: int = 2  # ICM rank
    seed: int = 0  # design, torch and evaluation seeds
    objective: str = "mission"  # objective name or module:function
    penalty: float | None = None  # failure reward; None = from the initial design
    beta_scale: float = 0.2  # single: β_n multiplier (Srinivas et al. 2010 used 1/5)
    batch: int = 1  # average: evaluations decided per round (= workers)
    refit_every: int = 5  # rounds between hyperparameter refits past the threshold
    refit_threshold: int = 500  # observations below which every round refits
    fit_maxiter: int = 100  # L-BFGS iterations per (warm-started) fit
    num_restarts: int = 4  # acquisition optimiser restarts per m value
    raw_samples: int = 128  # acquisition optimiser raw samples per m value
    eval_timeout: float | None = None  # s, per-evaluation wall-clock limit
    environment: dict[str, Any] | None = None  # environment block tuned under; None: undisturbed

    def __post_init__(self) -> None:
        if self.approach not in ("average", "single"):
            raise ConfigError(f"approach: expected average or single, got {self.approach!r}")
        tasks = list(self.tasks)
        if (
            not tasks
            or len(set(tasks)) != len(tasks)
            or not all(isinstance(t, int) and 0 <= t < N_BASE_TASKS for t in tasks)
        ):
            raise ConfigError(
                f"--tasks: expected distinct base tasks in 0..{N_BASE_TASKS - 1}, got {tasks}"
            )
        for name in (
            "init_per_task",
            "batch",
            "refit_every",
            "fit_maxiter",
            "num_restarts",
            "raw_samples",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(
                    f"--{name.replace('_', '-')}: expected ≥ 1, got {getattr(self, name)}"
                )
        if self.refit_threshold < 0:
            raise ConfigError(f"--refit-threshold: expected ≥ 0, got {self.refit_threshold}")
        if not 1 <= self.rank <= len(tasks):
            raise ConfigError(
                f"--rank: expected 1..{len(tasks)} (number of tasks), got {self.rank}"
            )
        if not (math.isfinite(self.beta_scale) and self.beta_scale > 0):
            raise ConfigError(f"--beta-scale: expected a finite number > 0, got {self.beta_scale}")
        if self.penalty is not None and not math.isfinite(self.penalty):
            raise ConfigError(f"--penalty: expected a finite number, got {self.penalty}")
        if self.eval_timeout is not None and not self.eval_timeout > 0:
            raise ConfigError(f"--eval-timeout: expected > 0 s, got {self.eval_timeout}")
        try:
            resolve(self.objective)
        except ValueError as err:
            raise ConfigError(f"--{err}") from None
        if self.environment is not None:
            if not is_mission(self.objective):
                raise ConfigError("--environment: only with the mission objectives")
            parse_environment(self.environment, "--environment")

    def identity(self) -> dict[str, Any]:
        """Stored settings (JSON)."""
        out = asdict(self)
        out["tasks"] = list(self.tasks)
        out.pop("approach")
        if self.environment is None:
            out.pop("environment")  # studies from before the option resume unchanged
        if self.approach == "average":
            out.pop("beta_scale")
        return out


@dataclass
class Data:
    """Finished evaluations as model data: encoded θ (n, 3), model task (n,), reward (n,) −s."""

    x: np.ndarray
    task: np.ndarray
    y: np.ndarray
    penalty: float | None

    def __len__(self) -> int:
        return len(self.y)


class Approach(Protocol):
    """What differs between the average and the single-task approach."""

    name: str

    def batch_size(self, settings: Settings) -> int:
        """Evaluations per round."""
        ...

    def propose(
        self, model: MultiTaskModel, data: Data, settings: Settings, round_index: int, size: int
    ) -> list[tuple[np.ndarray, int]]:
        """``size`` points (encoded θ (3,), model task index) to evaluate next."""
        ...

    def recommend(self, model: MultiTaskModel, settings: Settings) -> ParamSet:
        """Recommended parameter set from the final model."""
        ...


def maximize_mixed(acq: Any, settings: Settings) -> tuple[np.ndarray, float]:
    """Maximise an acquisition over encoded θ: m by enumeration, T and δ_opt continuous.

    Returns:
        The maximiser (3,) and the acquisition value there.
    """
    bounds = torch.tensor([[0.0] * DIM, [1.0] * DIM], dtype=DTYPE)
    cand, value = optimize_acqf_mixed(
        acq,
        bounds=bounds,
        q=1,
        num_restarts=settings.num_restarts,
        raw_samples=settings.raw_samples,
        fixed_features_list=[{0: m} for m in M_ENCODED],
    )
    return cand.detach().reshape(DIM).numpy().copy(), float(value)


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
    for pool in ([e for e in done if e.round == 0], done):
        penalty = penalty_from([-e.record.mission_time for e in pool if e.record.success])
        if penalty is not None:
            return penalty
    return None


def data_from(evals: Sequence[StoredEval], settings: Settings) -> Data:
    """Model data of the finished evaluations, with the study's failure penalty applied.

    Penalty as :func:`study_penalty`; without any success every reward is 0 (a flat model).
    """
    done = [e for e in evals if e.record is not None]
    penalty = study_penalty(done, settings)
    position = {t: k for k, t in enumerate(settings.tasks)}
    x = np.array([encode(e.spec.planner_params) for e in done]).reshape(-1, DIM)
    task = np.array([position[e.spec.task] for e in done], dtype=int)
    y = np.array([reward(e.record, penalty if penalty is not None else 0.0) for e in done])
    return Data(x=x, task=task, y=y.astype(float), penalty=penalty)


def build_model(
    data: Data, settings: Settings, round_index: int, state: bytes | None
) -> tuple[MultiTaskModel, bool]:
    """The GP for the decision of ``round_index``; returns it and whether it was refitted."""
    refit = (
        state is None
        or len(data) < settings.refit_threshold
        or round_index % settings.refit_every == 0
    )
    model = MultiTaskModel(
        data.x,
        data.task,
        data.y,
        len(settings.tasks),
        settings.rank,
        state=state,
        fit=refit,
        max_iter=settings.fit_maxiter,
        seed=torch_seed(settings, round_index),
    )
    return model, refit


def _fmt_theta(p: dict[str, float]) -> str:
    return f"m={int(p['m'])} T={p['T']:.3f} δ={p['delta_opt']:.3f}"


@dataclass
class Campaign:
    """One study run to its budget with an executor; see the module docstring.

    Args:
        approach: the approach (average or single).
        settings: study settings.
        storage: SQLite file.
        study: study name.
        iterations: BO budget (average: evaluations after the design; single: rounds of T tasks).
        executor: where evaluations run (not closed here).
        record_dir: folder for .rrd recordings, or None.
        progress: print a line per finished evaluation (stderr).
    """

    approach: Approach
    settings: Settings
    storage: Path
    study: str
    iterations: int
    executor: Executor
    record_dir: Path | None = None
    progress: bool = True
    _console: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.iterations < 0:
            raise ConfigError(f"--iterations: expected ≥ 0, got {self.iterations}")
        if self.approach.name != self.settings.approach:
            raise ValueError("approach: does not match settings.approach")
        self.db = Study(self.storage, self.study, self.approach.name, self.settings.identity())
        if self.progress:
            from rich.console import Console

            self._console = Console(stderr=True, highlight=False)
        self._t0 = time.perf_counter()
        self._done_here = 0

    # -- bookkeeping ------------------------------------------------------------------------
    def _n_design(self) -> int:
        return self.settings.init_per_task * len(self.settings.tasks)

    def _total(self) -> int:
        per_round = len(self.settings.tasks) if self.approach.name == "single" else 1
        return self._n_design() + self.iterations * per_round

    def _spec(self, index: int, params: PlannerParams, task: int) -> EvalSpec:
        record = None
        if self.record_dir is not None:
            record = str(self.record_dir / f"{self.study}_{index:05d}_task{task}.rrd")
        return EvalSpec(
            index=index,
            params=params.as_dict(),
            task=task,
            seed=self.settings.seed * SEED_STRIDE + index,
            objective=self.settings.objective,
            record_path=record,
            wall_limit=self.settings.eval_timeout,
            environment=self.settings.environment,
        )

    def _on_done(self, record: EvalRecord, spec_of: dict[int, EvalSpec]) -> None:
        penalty = study_penalty(self.db.evaluations(), self.settings)
        self.db.finish(record, reward(record, penalty))
        after = study_penalty(self.db.evaluations(), self.settings)
        if after != penalty or not record.success:
            self.db.set_failure_reward(after)
        self._done_here += 1
        if self._console is None:
            return
        evals = self.db.evaluations()
        finished = [e for e in evals if e.record is not None]
        spec = spec_of[record.index]
        best = max(
            (
                -e.record.mission_time
                for e in finished
                if e.record.success and e.spec.task == spec.task
            ),
            default=None,
        )
        elapsed = time.perf_counter() - self._t0
        remaining = max(0, self._total() - len(finished))
        eta = elapsed / self._done_here * remaining
        outcome = (
            f"{record.mission_time:.3f} s"
            if record.success
            else f"[red]{record.status}[/red] ({record.reason})"
        )
        best_text = "—" if best is None else f"{-best:.3f} s"
        self._console.print(
            f"[{len(finished)}/{self._total()}] task {spec.task} {_fmt_theta(spec.params)} → "
            f"{outcome} | best on task {best_text} | ETA {eta:.0f} s"
        )

    def _execute(self, specs: Sequence[EvalSpec]) -> None:
        spec_of = {s.index: s for s in specs}
        self.executor.run(specs, lambda rec: self._on_done(rec, spec_of))

    # -- the loop -----------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Resume or start the study, run it to its budget, return the summary."""
        settings = self.settings
        evals = self.db.evaluations()
        running = [e.spec for e in evals if e.status == "running"]
        if running:  # interrupted evaluations of the last round
            self._execute(running)
        rounds = self.db.rounds()
        if not rounds:
            cpu0 = time.process_time()
            design = initial_design(list(settings.tasks), settings.init_per_task, settings.seed)
            specs = [self._spec(i, p, t) for i, (p, t) in enumerate(design)]
            self.db.add_round(0, specs, 0, False, time.process_time() - cpu0, None)
            self._execute(specs)
            rounds = self.db.rounds()
        round_index = rounds[-1]["round"] + 1
        while True:
            evals = self.db.evaluations()
            remaining = self._total() - len(evals)
            if remaining <= 0:
                break
            cpu0 = time.process_time()
            data = data_from(evals, settings)
            model, refit = build_model(
                data, settings, round_index, self.db.model_state(round_index - 1)
            )
            size = min(self.approach.batch_size(settings), remaining)
            points = self.approach.propose(model, data, settings, round_index, size)
            specs = [
                self._spec(len(evals) + k, decode(x), settings.tasks[t])
                for k, (x, t) in enumerate(points)
            ]
            self.db.add_round(
                round_index,
                specs,
                len(data),
                refit,
                time.process_time() - cpu0,
                model.state_bytes(),
            )
            self._execute(specs)
            round_index += 1
        return self.summary()

    def final_model(self) -> tuple[MultiTaskModel, Data]:
        """GP of all finished evaluations (refitted, warm-started from the last round)."""
        evals = self.db.evaluations()
        data = data_from(evals, self.settings)
        last = self.db.rounds()[-1]["round"]
        state = self.db.model_state(last)
        model = MultiTaskModel(
            data.x,
            data.task,
            data.y,
            len(self.settings.tasks),
            self.settings.rank,
            state=state,
            fit=True,
            max_iter=self.settings.fit_maxiter,
            seed=torch_seed(self.settings, last + 1),
        )
        return model, data

    def summary(self) -> dict[str, Any]:
        """Recommended parameters, best observed per task, counts and CPU totals."""
        cpu0 = time.process_time()
        model, data = self.final_model()
        torch.manual_seed(torch_seed(self.settings, -1))
        param_set = self.approach.recommend(model, self.settings)
        final_cpu = time.process_time() - cpu0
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
        from mjswarm.params import parse_param_set

        param_set = parse_param_set(summary["recommended"], "recommendation")
        comment = (
            f"{self.approach.name} MTBO study {self.study!r}, {summary['evaluations']} evaluations"
        )
        write_param_file(out, param_set, comment)
        png = out.with_suffix(".png")
        plot_convergence(self.db.evaluations(), self.db.rounds(), self.settings, png, self.study)
        return png


def plot_convergence(
    evals: Sequence[StoredEval],
    rounds: Sequence[dict[str, Any]],
    settings: Settings,
    path: Path,
    title: str,
) -> None:
    """Best mission time so far per task against evaluations and against CPU time (PNG).

    The CPU axis is the campaign's cumulative cost in evaluation order: each evaluation's CPU time
    plus the optimiser CPU time of the round that chose it (the paper's cost comparison).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    optimiser = {r["round"]: r["optimiser_cpu_s"] for r in rounds}
    cpu, charged, spent = {}, set(), 0.0
    for e in sorted(evals, key=lambda e: e.spec.index):
        if e.round not in charged:
            spent += optimiser.get(e.round, 0.0)
            charged.add(e.round)
        spent += e.record.cpu_s if e.record is not None else 0.0
        cpu[e.spec.index] = spent
    fig, (ax_n, ax_cpu) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    n_design = settings.init_per_task * len(settings.tasks)
    for t in settings.tasks:
        xs, ys, best = [], [], math.inf
        for e in evals:
            if e.spec.task != t or e.record is None:
                continue
            if e.record.success:
                best = min(best, e.record.mission_time)
            if math.isfinite(best):
                xs.append(e.spec.index)
                ys.append(best)
        if xs:
            ax_n.step(xs, ys, where="post", label=f"task {t}")
            ax_cpu.step([cpu[x] for x in xs], ys, where="post", label=f"task {t}")
    ax_n.axvline(n_design - 0.5, color="grey", linestyle=":", label="end of initial design")
    ax_n.set_xlabel("evaluation")
    ax_cpu.set_xlabel("campaign CPU time (s): evaluations + optimiser")
    ax_n.set_ylabel("best mission time so far (s)")
    fig.suptitle(title)
    ax_n.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _tasks(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 0,1,2, got {text!r}") from None


def parser(prog: str, approach: str) -> argparse.ArgumentParser:
    """The CLI shared by ``python -m tuning.average`` and ``python -m tuning.single``."""
    p = OneLineParser(
        prog=prog,
        description=f"{approach} multi-task BO of ATOMICA's θ = (m, T, δ_opt)",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--study", required=True, help="study name (resumes if it exists)")
    p.add_argument("--storage", type=Path, help="SQLite file (default tuning/studies/<study>.db)")
    p.add_argument("--iterations", type=int, default=350, help="BO iterations after the design")
    p.add_argument("--init-per-task", type=int, default=18, help="initial points per task")
    p.add_argument("--rank", type=int, default=2, help="ICM task-covariance rank")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel evaluations")
    p.add_argument("--executor", choices=EXECUTORS, default="local")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, help="parameter file (default tuning/studies/<study>.yaml)")
    p.add_argument(
        "--tasks", type=_tasks, default=tuple(range(N_BASE_TASKS)), help="base tasks, e.g. 0,1,2"
    )
    p.add_argument("--record-dir", type=Path, help="write a .rrd recording per evaluation here")
    p.add_argument("--json", action="store_true", help="print the final summary as one JSON line")
    p.add_argument("--beta-scale", type=float, default=0.2, help="single: β_n multiplier")
    p.add_argument("--penalty", type=float, help="failure reward (default: from initial design)")
    p.add_argument(
        "--objective", default="mission", help=f"{', '.join(OBJECTIVES)} or module:function"
    )
    p.add_argument("--eval-timeout", type=float, help="per-evaluation wall-clock limit (s)")
    p.add_argument(
        "--refit-every", type=int, default=5, help="rounds between refits past the threshold"
    )
    p.add_argument(
        "--refit-threshold",
        type=int,
        default=500,
        help="observations below which every round refits",
    )
    p.add_argument("--fit-maxiter", type=int, default=100, help="L-BFGS iterations per fit")
    p.add_argument("--num-restarts", type=int, default=4, help="acquisition restarts per m")
    p.add_argument("--raw-samples", type=int, default=128, help="acquisition raw samples per m")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--environment", type=Path, help="environment block file to tune under")
    return p


def environment_block(path: Path) -> dict[str, Any]:
    """The ``--environment`` file as plain data (stored with the study's settings)."""
    return load_environment(path).to_dict()


def main(approach: Approach, argv: Sequence[str] | None = None) -> int:
    """Run the CLI for ``approach``; bad input → one-line error, exit status 2."""
    prog = f"python -m tuning.{approach.name}"
    args = parser(prog, approach.name).parse_args(argv)
    executor = None
    try:
        if args.workers < 1:
            raise ConfigError(f"--workers: expected ≥ 1, got {args.workers}")
        if args.address and args.executor != "ray":
            raise ConfigError("--address: only with --executor ray")
        settings = Settings(
            approach=approach.name,
            tasks=args.tasks,
            init_per_task=args.init_per_task,
            rank=args.rank,
            seed=args.seed,
            objective=args.objective,
            penalty=args.penalty,
            beta_scale=args.beta_scale,
            batch=args.workers if approach.name == "average" else 1,
            refit_every=args.refit_every,
            refit_threshold=args.refit_threshold,
            fit_maxiter=args.fit_maxiter,
            num_restarts=args.num_restarts,
            raw_samples=args.raw_samples,
            eval_timeout=args.eval_timeout,
            environment=None if args.environment is None else environment_block(args.environment),
        )
        storage = args.storage or STUDIES_DIR / f"{args.study}.db"
        out = args.out or storage.parent / f"{args.study}.yaml"
        check_outputs(
            files=[("--storage", storage), ("--out", out), ("plot", out.with_suffix(".png"))],
            dirs=[("--record-dir", args.record_dir)],
        )
        check_storage(storage)
        executor = make_executor(args.executor, args.workers, args.address)
        campaign = Campaign(
            approach,
            settings,
            storage,
            args.study,
            args.iterations,
            executor,
            record_dir=args.record_dir,
            progress=not args.quiet,
        )
        summary = campaign.run()
    except (ConfigError, ValueError) as err:
        return bad_input(prog, str(err).splitlines()[0])
    finally:
        if executor is not None:
            executor.close()
    status = 0
    try:
        png = campaign.write_outputs(summary, out)
        summary["parameter_file"], summary["plot"] = str(out), str(png)
    except OSError as err:  # the evaluations are in the study; rerunning writes the files
        summary["parameter_file"] = summary["plot"] = None
        path = err.filename or out
        status = write_failed(prog, "the parameter file or plot", path, err, "the study has it all")
    if args.json:
        print(json.dumps(summary))
    else:
        _print_table(summary)
    return status


def _print_table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{summary['approach']} study {summary['study']}")
    table.add_column("task")
    table.add_column("best observed (s)")
    table.add_column("θ")
    for task, best in summary["best_observed"].items():
        if best is None:
            table.add_row(task, "no success", "")
        else:
            table.add_row(task, f"{best['mission_time']:.3f}", _fmt_theta(best["params"]))
    console = Console()
    console.print(table)
    console.print(f"recommended: {summary['recommended']}")
    console.print(
        f"evaluations {summary['evaluations']} (failures {summary['failures']}), CPU s: "
        f"evaluations {summary['eval_cpu_s']:.1f}, optimiser {summary['optimiser_cpu_s']:.1f}"
    )
    if summary["parameter_file"] is not None:
        console.print(f"parameter file {summary['parameter_file']}, plot {summary['plot']}")
