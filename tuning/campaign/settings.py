"""A campaign's settings: what fixes its decisions, checked without importing torch.

The command lines (:mod:`tuning.cli.campaign`) build and check :class:`Settings` before the campaign
machinery (torch, BoTorch) is imported, so bad input is refused at once.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mjswarm.atomica.compute import ComputeMode, resolve_profile
from mjswarm.atomica.params import DEFAULT_BACKEND, N_BASE_TASKS
from mjswarm.errors import ConfigError
from mjswarm.scenario.environment import parse_environment
from tuning.campaign.objective import is_mission, is_table, planner_of, resolve, table_file

STUDIES_DIR = Path("studies")  # default storage folder, relative to where the command runs
APPROACHES = ("average", "single", "random", "tpe")
CONFIRM_CANDIDATES = 4  # θ flown per recommendation group at the end (tuning.campaign.confirm)
MODELS = ("mtgp", "independent")  # = tuning.model.MODELS, which imports torch (a test checks)
FIT_METHODS = ("dense", "autograd")  # = tuning.model.FIT_METHODS (a test checks)
NEW_FIT_METHOD = "dense"  # the hyperparameter fit of a new study
STORED_FIT_METHOD = "autograd"  # that of a study stored before the setting existed
NEW_OVERLAP = 1  # rounds a new study decides ahead (stored studies: their own, true = 1)


@dataclass(frozen=True)
class Method:
    """How an MTBO approach designs, models and recommends: the levers measured on the tables.

    The average approach has every lever, the single-task approach ``design`` and ``race`` (its
    recommendation for a task is the best θ flown on that task).

    ``design``: the initial design's m, ``cycle`` (the paper's: m cycles 2, 3, … within each
    task, so a design of 3 points per task never flies m ≥ 5) or ``strata`` (m a third column of
    each task's Latin hypercube: every design covers the range of m). ``warp``: the rewards the
    model sees, ``none`` (−T_m s, the paper's) or ``log`` (−ln T_m: a 30 s mission beside a 5 s
    optimum no longer sets the model's scale). ``race``: a θ whose observed-or-imputed task
    average beats the best θ flown on every task is flown on its missing tasks before a new θ is
    chosen, and the recommendation is the best θ flown on every task (the paper's: the model's
    rule over the domain).
    """

    design: str
    warp: str
    race: bool

    @classmethod
    def named(cls, name: str) -> Method:
        """``paper`` or levers joined by ``+`` (``design``, ``log``, ``race``); ValueError else."""
        levers = set() if name == "paper" else set(name.split("+"))
        if not levers <= set(LEVERS) or (name != "paper" and len(levers) != name.count("+") + 1):
            raise ValueError(name)
        return cls(
            design="strata" if "design" in levers else "cycle",
            warp="log" if "log" in levers else "none",
            race="race" in levers,
        )


LEVERS = ("design", "log", "race")  # in the order of a method's name
NEW_METHODS = {"average": "design+log+race", "single": "design+race"}  # those of a new study
APPROACH_LEVERS = {"average": LEVERS, "single": ("design", "race")}  # the levers of each
STORED_METHOD = "paper"  # that of a study stored before the setting existed


@dataclass(frozen=True)
class Settings:
    """Everything that fixes a study's decisions (stored; a resume must match it exactly)."""

    approach: str  # "average", "single", "random" or "tpe"
    tasks: tuple[int, ...] = tuple(range(N_BASE_TASKS))  # base tasks tuned over
    init_per_task: int = 18  # initial design points per task
    rank: int = 2  # ICM rank
    seed: int = 0  # design, torch and evaluation seeds
    objective: str = "mission"  # objective name or module:function
    penalty: float | None = None  # failure reward; None = from the initial design
    beta_scale: float = 0.05  # single: β_n multiplier (see tuning.single)
    batch: int = 1  # average: evaluations decided per round (= workers)
    model: str = "mtgp"  # mtgp (multi-task GP) or independent (one GP per task)
    overlap: int | None = None  # rounds ahead: r+1 decided while rounds r−d+1..r fly; None: stored
    refit_z: float = 3.0  # refit when the prediction errors since the last fit exceed this
    fit_maxiter: int = 50  # L-BFGS iterations per (warm-started) fit
    fit_method: str | None = None  # FIT_METHODS; None: the stored study's (for_stored)
    polish: int = 3  # acquisition: best-per-m grid points polished by gradient
    recommend: str = "average"  # random: which parameter file (average: shared, single: per task)
    eval_timeout: float | None = None  # s, per-evaluation wall-clock limit
    environment: dict[str, Any] | None = None  # environment block tuned under; None: undisturbed
    faults: bool = False  # every mission flies one random fault from its seed (robust tuning)
    compute: str = "modelled"  # compute model of the missions (mjswarm.atomica.compute.ComputeMode)
    compute_profile: str | None = None  # profile name or file (None: the shipped default)
    confirm: int | None = None  # candidates flown to confirm the recommendation (0: none; None:
    # CONFIRM_CANDIDATES, none under a racing method: its recommendation is flown already)
    method: str | None = None  # average, single: Method.named; None: the stored study's

    def __post_init__(self) -> None:
        if self.approach not in APPROACHES:
            raise ConfigError(
                f"approach: expected one of {', '.join(APPROACHES)}, got {self.approach!r}"
            )
        tasks = list(self.tasks)
        if (
            not tasks
            or len(set(tasks)) != len(tasks)
            or not all(isinstance(t, int) and 0 <= t < N_BASE_TASKS for t in tasks)
        ):
            raise ConfigError(
                f"--tasks: expected distinct base tasks in 0..{N_BASE_TASKS - 1}, got {tasks}"
            )
        if self.confirm is not None and not (isinstance(self.confirm, int) and self.confirm >= 0):
            raise ConfigError(f"--confirm: expected an integer ≥ 0, got {self.confirm}")
        for name in ("init_per_task", "batch", "fit_maxiter", "polish"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(
                    f"--{name.replace('_', '-')}: expected ≥ 1, got {getattr(self, name)}"
                )
        if not 1 <= self.rank <= len(tasks):
            raise ConfigError(
                f"--rank: expected 1..{len(tasks)} (number of tasks), got {self.rank}"
            )
        if self.overlap is not None:
            if isinstance(self.overlap, bool):  # studies stored before the depth: true = 1 round
                object.__setattr__(self, "overlap", int(self.overlap))
            if not (isinstance(self.overlap, int) and self.overlap >= 0):
                raise ConfigError(f"--overlap: expected an integer ≥ 0, got {self.overlap!r}")
        if self.fit_method is not None and self.fit_method not in FIT_METHODS:
            raise ConfigError(
                f"--fit-method: expected one of {', '.join(FIT_METHODS)}, got {self.fit_method!r}"
            )
        if self.method is not None:
            levers = APPROACH_LEVERS.get(self.approach, ())
            try:
                Method.named(self.method)
                if self.method != "paper" and not set(self.method.split("+")) <= set(levers):
                    raise ValueError(self.method)
            except ValueError:
                raise ConfigError(
                    f"--method: expected paper or levers joined by + ({', '.join(levers)}) for "
                    f"tuning.{self.approach}, got {self.method!r}"
                ) from None
        if self.model not in MODELS:
            raise ConfigError(f"--model: expected one of {', '.join(MODELS)}, got {self.model!r}")
        if self.recommend not in ("average", "single"):
            raise ConfigError(f"--recommend: expected average or single, got {self.recommend!r}")
        if self.approach == "tpe" and self.recommend != "average":
            raise ConfigError("--recommend: TPE recommends one θ for every task (average)")
        if not (math.isfinite(self.refit_z) and self.refit_z > 0):
            raise ConfigError(f"--refit-z: expected a finite number > 0, got {self.refit_z}")
        if not (math.isfinite(self.beta_scale) and self.beta_scale > 0):
            raise ConfigError(f"--beta-scale: expected a finite number > 0, got {self.beta_scale}")
        if self.penalty is not None and not math.isfinite(self.penalty):
            raise ConfigError(f"--penalty: expected a finite number, got {self.penalty}")
        if self.eval_timeout is not None and not self.eval_timeout > 0:
            raise ConfigError(f"--eval-timeout: expected > 0 s, got {self.eval_timeout}")
        try:
            resolve(self.objective)
        except ValueError as err:
            text = str(err)
            raise ConfigError(f"--{text}" if text.startswith("objective") else
                              f"--objective: {text}") from None  # fmt: skip
        if is_table(self.objective):
            _check_table(table_file(self.objective), tasks)
            if self.compute != "modelled" or self.compute_profile:
                raise ConfigError("--compute-profile, --compute: a table objective replays the "
                                  "compute profile it was flown on")  # fmt: skip
        if self.environment is not None:
            if not is_mission(self.objective):
                raise ConfigError("--environment: only with the mission objectives")
            parse_environment(self.environment, "--environment")
        if self.faults and not is_mission(self.objective):
            raise ConfigError("--faults: only with the mission objectives")
        if self.compute not in tuple(ComputeMode):
            modes = ", ".join(m.value for m in ComputeMode)
            raise ConfigError(f"--compute: expected one of {modes}, got {self.compute!r}")
        try:
            resolve_profile(self.compute_profile)
        except ConfigError as err:
            raise ConfigError(f"--compute-profile: {err}") from None

    @property
    def hyperfit(self) -> str:
        """The hyperparameter fit the models use (``fit_method``, a new study's if unset)."""
        return self.fit_method or NEW_FIT_METHOD

    @property
    def levers(self) -> Method:
        """The approach's method (``method``; unset: a new study's, else the paper's)."""
        return Method.named(self.method or NEW_METHODS.get(self.approach, STORED_METHOD))

    @property
    def confirmations(self) -> int:
        """Candidates of the confirmation flights (``confirm``; unset: see the field)."""
        if self.confirm is not None:
            return self.confirm
        racing = self.approach in APPROACH_LEVERS and self.levers.race
        return 0 if racing else CONFIRM_CANDIDATES

    @property
    def rounds_ahead(self) -> int:
        """Rounds decided ahead of the finished ones (``overlap``, a new study's if unset)."""
        return NEW_OVERLAP if self.overlap is None else self.overlap

    def for_stored(self, stored: dict[str, Any] | None) -> Settings:
        """These settings with ``fit_method``, ``overlap``, ``method`` unset: the stored study's.

        ``stored``: the settings stored for the study (None: a new study, which fits ``dense``
        and decides ``NEW_OVERLAP`` rounds ahead). A study stored before a setting existed keeps
        what it was decided with: the ``autograd`` fit, its overlap (true: one round ahead), the
        paper's method.
        """
        new = stored is None
        changes: dict[str, Any] = {}
        if self.fit_method is None:
            changes["fit_method"] = (
                NEW_FIT_METHOD if new else stored.get("fit_method", STORED_FIT_METHOD)
            )
        if self.overlap is None:
            changes["overlap"] = NEW_OVERLAP if new else int(stored.get("overlap", 1))
        if self.method is None:
            fresh = NEW_METHODS.get(self.approach, STORED_METHOD)
            changes["method"] = fresh if new else stored.get("method", STORED_METHOD)
        return dataclasses.replace(self, **changes) if changes else self

    def identity(self) -> dict[str, Any]:
        """Stored settings (JSON): the fields that can change this approach's decisions."""
        out = asdict(self)
        out["tasks"] = list(self.tasks)
        out.pop("approach")
        unused = {
            "average": ("beta_scale", "recommend"),
            "single": ("recommend", "batch"),
            "random": (
                "beta_scale", "batch", "model", "overlap", "refit_z", "fit_maxiter", "polish",
                "rank", "fit_method", "method",
            ),
            "tpe": (
                "beta_scale", "batch", "model", "refit_z", "fit_maxiter", "polish", "rank",
                "fit_method", "recommend", "method",
            ),
        }[self.approach]  # fmt: skip
        for key in unused:
            out.pop(key)
        if self.environment is None:
            out.pop("environment")  # studies from before the option resume unchanged
        if not self.faults:
            out.pop("faults")  # no key without --faults: stored studies match
        if "method" in out:
            out["method"] = self.method or NEW_METHODS[self.approach]
            if out["method"] == STORED_METHOD:
                out.pop("method")  # studies from before the option resume unchanged
        if "overlap" in out:
            out["overlap"] = self.rounds_ahead  # stored true equals 1 on comparison (resume)
        if "fit_method" in out:
            out["fit_method"] = self.hyperfit
            if self.hyperfit == STORED_FIT_METHOD:
                out.pop("fit_method")  # studies from before the option resume unchanged
        out.pop("confirm")  # flown after the budget, stored apart (confirm.py): no decision
        # The profile by content: a study refuses to resume under other coefficients of the
        # backends its missions can be charged from (those of the default planner always: the
        # identity of every study stored before the profiles had a third backend).
        planners = {DEFAULT_BACKEND, planner_of(self.objective) or DEFAULT_BACKEND}
        profile = resolve_profile(self.compute_profile)
        out["compute_profile"] = profile.to_dict(*sorted(planners))
        if is_table(self.objective):  # the rows a replay sees, by content
            from tuning.tabular.objective import table_of

            out["table"] = table_of(table_file(self.objective)).digest
        return out


def _check_table(path: str, tasks: list[int]) -> None:
    """ConfigError unless the table in ``path`` is complete and has every task tuned over."""
    from tuning.tabular.objective import table_of

    table = table_of(path)
    if not set(tasks) <= set(table.tasks):
        raise ConfigError(f"--tasks: the table {path} has tasks {list(table.tasks)}, not {tasks}")
    if not table.complete:
        missing = int((~table.flown).sum())
        raise ConfigError(f"--objective: table {path} misses {missing} rows (build it first)")


def objective_spec(objective: str) -> str:
    """The --objective value, a table's file made absolute (workers and resumes may cd)."""
    if is_table(objective) and table_file(objective):
        return "table:" + str(Path(table_file(objective)).resolve())
    return objective


def compute_profile_spec(spec: str | None) -> str | None:
    """The --compute-profile value, checked now, a file made absolute (workers may cd)."""
    if spec is None:
        return None
    try:
        resolve_profile(spec)
    except ConfigError as err:
        raise ConfigError(f"--compute-profile: {err}") from None
    path = Path(spec)
    return str(path.resolve()) if path.suffix in (".yaml", ".yml") or "/" in spec else spec
