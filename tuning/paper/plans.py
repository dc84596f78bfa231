"""What the reproduction runs and where it keeps it: scales, campaign plans, seeds, file paths.

A reproduction runs every campaign plan at one or more campaign seeds (replicates): the plan at
seed 0 keeps its own name (``average``, its study ``average.db``, its evaluation set ``average``),
at seed k ≥ 1 it is named ``<name>-s<k>`` (``average-s3.db``, set ``average-s3``). Every seed's
sets are flown on the same evaluation missions (one ``evaluation.db``), so the per-seed results
pair across seeds.

Shared by the pipeline (:mod:`tuning.paper.reproduce`), its report and the sweep, which read the
plans and paths without importing the pipeline.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjswarm.atomica.compute import resolve_profile
from mjswarm.atomica.params import DEFAULT_BACKEND
from mjswarm.errors import ConfigError
from tuning.campaign.settings import CONFIRM_CANDIDATES, Settings
from tuning.paper import evaluate as ev


@dataclass(frozen=True)
class Scale:
    """Size of a reproduction: campaign budgets and the evaluation grid."""

    name: str
    init_per_task: int  # initial design points per base task (paper: 18)
    iterations: int  # N_max (paper: 350): evaluations after the design; single: rounds of 6
    sizes: tuple[int, ...]  # swarm sizes of the evaluation (paper: 2..12 by 2)
    scenarios: int  # random circle scenarios per size (paper: 3)
    trials: int  # mission seeds per scenario (paper: 5)
    confirm: int = CONFIRM_CANDIDATES  # candidates flown to confirm each recommendation


SCALES: dict[str, Scale] = {
    "paper": Scale("paper", 18, 350, ev.DEFAULT_SIZES, 3, 5),
    "reduced": Scale("reduced", 3, 35, ev.DEFAULT_SIZES, 3, 1),  # ~1/10 of the campaigns' cost
    "tiny": Scale("tiny", 1, 1, (2, 4), 1, 2, 2),  # the whole pipeline in a few minutes (tests)
    # The pipeline's mechanics in about a minute: the initial design only (no model-proposed
    # round), two circles per size. The sweep's tests run it at two speeds.
    "smoke": Scale("smoke", 1, 0, (2, 4), 2, 1, 2),
}


@dataclass(frozen=True)
class CampaignPlan:
    """One campaign of the reproduction: its study (and set) name, approach and GP model."""

    name: str  # study name, storage <out>/<name>.db and evaluation set name
    approach: str  # average | single | random
    model: str  # mtgp | independent (unused by random)
    label: str  # how the report names it
    seed: int = 0  # campaign seed: initial design, torch and mission seeds
    base: str = ""  # the plan's name at seed 0 ("": ``name``, a seed-0 plan)

    @property
    def key(self) -> str:
        """The plan's name at seed 0: what it is whatever its seed (``average``, ``single``)."""
        return self.base or self.name


def seed_name(key: str, seed: int) -> str:
    """The study and set name of plan ``key`` at campaign seed ``seed`` (``average-s3``)."""
    if seed < 0:
        raise ValueError(f"campaign seed: expected ≥ 0, got {seed}")
    return key if seed == 0 else f"{key}-s{seed}"


def at_seed(plan: CampaignPlan, seed: int) -> CampaignPlan:
    """``plan`` at campaign seed ``seed``: named ``<name>-s<seed>`` unless the seed is 0."""
    return dataclasses.replace(plan, name=seed_name(plan.key, seed), seed=seed, base=plan.key)


def plans_at(seeds: Sequence[int]) -> tuple[CampaignPlan, ...]:
    """Every campaign plan at every seed, seed by seed (the order the pipeline flies them)."""
    return tuple(at_seed(plan, seed) for seed in seeds for plan in CAMPAIGNS)


def parse_seeds(text: str) -> tuple[int, ...]:
    """``--seeds``: ``0-9``, ``0,2,5`` or a mix (``0-4,7``): distinct seeds ≥ 0, sorted.

    Raises:
        ConfigError: naming the first bad item.
    """
    seeds: set[int] = set()
    for item in (t.strip() for t in text.split(",")):
        lo, sep, hi = item.partition("-")
        try:
            first, last = int(lo), int(hi if sep else lo)
        except ValueError:
            raise ConfigError(f"--seeds: {item!r}: expected a seed or a range such as 0-9"
                              ) from None
        if first < 0 or last < first:
            raise ConfigError(f"--seeds: {item!r}: expected seeds ≥ 0, a range low-high")
        if last - first >= MAX_SEEDS:
            raise ConfigError(f"--seeds: {item!r}: more than {MAX_SEEDS} seeds")
        seeds.update(range(first, last + 1))
    if len(seeds) > MAX_SEEDS:
        raise ConfigError(f"--seeds: more than {MAX_SEEDS} seeds")
    return tuple(sorted(seeds))


CAMPAIGNS: tuple[CampaignPlan, ...] = (
    CampaignPlan("average", "average", "mtgp", "average MTBO"),
    CampaignPlan("single", "single", "mtgp", "single-task MTBO"),
    CampaignPlan("random", "random", "mtgp", "random search"),
    CampaignPlan("independent", "average", "independent", "average, independent GPs"),
)
FIXED_SETS: dict[str, Path] = dict(ev.DEFAULT_SETS)  # hand-tuned and the paper's Table 1 sets
DEFAULT_SEEDS = (0,)  # one-seed reproduction; at a seed average, single, independent share a design
MAX_SEEDS = 100  # campaign seeds of one reproduction, at most
EVALUATION_SEED = 0  # fixes the evaluation's circle scenarios and mission seeds
BATCH = 2  # average approach: points decided per round (fixed: decisions independent of --workers)
EVAL_TIMEOUT = 900.0  # s of wall clock per campaign evaluation: a safety net, never reached here
MISSION_WALL_LIMIT = 1800.0  # s of wall clock per evaluation mission (same)


def rule_set_name(campaign: str) -> str:
    """Evaluation set of a campaign's unconfirmed rule, when it was flown before confirmation."""
    return f"{campaign}-rule"


def study_path(out: Path, name: str) -> Path:
    """The SQLite file of campaign ``name``."""
    return out / f"{name}.db"


def evaluation_path(out: Path) -> Path:
    """The SQLite file of the evaluation."""
    return out / "evaluation.db"


def large_sizes(sizes: Sequence[int]) -> tuple[int, ...]:
    """The larger half of the evaluation's swarm sizes (8, 10, 12 of 2..12)."""
    ordered = sorted(sizes)
    return tuple(ordered[len(ordered) // 2 :]) or tuple(ordered)


def stored_seeds(out: Path) -> tuple[int, ...]:
    """The campaign seeds whose average study is stored in ``out`` (``average.db``: 0)."""
    seeds = set()
    for path in out.glob("average*.db"):
        tail = path.stem.removeprefix("average")
        if tail == "":
            seeds.add(0)
        elif tail.startswith("-s") and tail[2:].isdigit():
            seeds.add(int(tail[2:]))
    return tuple(sorted(seeds)) or DEFAULT_SEEDS


def replicates_of(out: Path) -> Path:
    """The folder of the replicated reproduction beside the one-seed reproduction ``out``.

    ``docs/results`` → ``docs/replicates``, ``docs/results-desktop`` → ``docs/replicates-desktop``
    (a folder not named ``results…`` gets ``<name>-replicates``).
    """
    name = out.name
    if name.startswith("results"):
        return out.parent / ("replicates" + name.removeprefix("results"))
    return out.parent / f"{name}-replicates"


def report_path(out: Path) -> Path:
    """The report: ``<out>.md`` beside the folder (``docs/results`` → ``docs/results.md``)."""
    return out.with_name(out.name + ".md")


def settings_of(
    plan: CampaignPlan, scale: Scale, compute: str, profile: str | None, confirm: int | None = None
) -> Settings:
    """The study settings of ``plan`` at ``scale`` (every other setting is the paper's default).

    ``confirm``: candidates of the confirmation flights (None: the scale's).
    """
    return Settings(
        approach=plan.approach,
        init_per_task=scale.init_per_task,
        seed=plan.seed,
        batch=BATCH,
        model=plan.model,
        recommend="average",
        eval_timeout=EVAL_TIMEOUT,
        compute=compute,
        compute_profile=profile,
        confirm=scale.confirm if confirm is None else confirm,
        method="paper" if plan.approach == "average" else None,
    )


def evaluation_meta(scale: Scale, compute: str, profile: str | None) -> dict[str, Any]:
    """What fixes the evaluation's missions (stored in ``evaluation.db``, compared on resume)."""
    return {
        "sizes": list(scale.sizes),
        "scenarios": scale.scenarios,
        "trials": scale.trials,
        "seed": EVALUATION_SEED,
        "radius": ev.RADIUS,
        "start_jitter": ev.START_JITTER,
        "planner": DEFAULT_BACKEND,
        "compute": compute,
        "compute_profile": resolve_profile(profile).to_dict(DEFAULT_BACKEND),
        "wall_limit": MISSION_WALL_LIMIT,
    }
