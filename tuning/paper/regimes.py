"""The reproduction beside the same pipeline flown on other onboard computers (report section).

The paper's findings depend on the onboard computer: where δ_opt does nothing and no θ fails
(a fast computer) the tuning problem is another one than where the budget binds. A reproduction
in ``<base>`` is compared point by point with its *siblings*: the folders beside it named
``<base>`` or ``<base>-<profile>`` that hold an evaluation database of the same scale, each
opened under the compute profile its evaluation stored (matched by content to a shipped profile;
one that matches none is skipped with a note). Everything is read from the stored data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from mjswarm.atomica.compute import resolve_profile, shipped_profiles
from mjswarm.atomica.params import DEFAULT_BACKEND
from tuning.paper import compare, plans, replicates_report
from tuning.paper import replicates as rp
from tuning.paper import sweep_report as sr
from tuning.paper.evalstore import read_meta
from tuning.watch.importance import evaluations_importance, shares_text
from tuning.watch.observers import has_optuna

if TYPE_CHECKING:
    from tuning.paper.reproduce import Reproduction

POINTS = (  # (a, b, sizes): the paper's comparisons, paired T_m(a) − T_m(b) on the same missions
    ("single", "average", "large"),
    ("average", "independent", "all"),
    ("average", "random", "all"),
)


def profile_named(stored: dict[str, Any]) -> str | None:
    """The shipped profile whose content is ``stored`` (None if none is)."""
    for name in shipped_profiles():
        if resolve_profile(name).to_dict(DEFAULT_BACKEND) == stored:
            return name
    return None


def siblings(repro: Reproduction) -> tuple[list[Reproduction], list[str]]:
    """The sibling reproductions of ``repro`` (opened, no flight) and notes on skipped folders."""
    from tuning.paper.plans import evaluation_path
    from tuning.paper.reproduce import Reproduction

    here = repro.out.resolve()
    base = here.name
    own = resolve_profile(repro.compute_profile).name
    if base.endswith(f"-{own}"):
        base = base[: -len(own) - 1]
    found, notes = [], []
    for folder in sorted(here.parent.glob(f"{base}*")):
        if folder.resolve() == here or not evaluation_path(folder).is_file():
            continue
        meta = read_meta(evaluation_path(folder))
        if meta is None or list(meta.get("sizes", [])) != list(repro.scale.sizes):
            continue
        name = profile_named(meta.get("compute_profile", {}))
        if name is None:
            notes.append(f"{folder.name}: its compute profile is none of the shipped ones")
            continue
        if folder.name not in (base, f"{base}-{name}"):
            continue
        found.append(Reproduction(folder, repro.scale, meta.get("compute", "modelled"), name,
                                  seeds=plans.stored_seeds(folder)))  # fmt: skip
    return found, notes


def _cell(s: compare.Stat, a: str, b: str) -> str:
    if s.mean is None:
        return "—"
    return f"{compare._signed(s)} ({s.n}/{s.flown}; {compare.one_campaign(s, a, b)})"


def _theta(raw: dict[str, Any] | None, name: str) -> str:
    if raw is None:
        return "not finished"
    th = sr.theta_of(raw, name)
    m = f"{th.mean['m']:.1f}" if th.per_task else f"{th.mean['m']:.0f}"
    text = f"m {m}, T {th.mean['T']:.3f}, δ {th.mean['delta_opt']:.3f}"
    return text + (" (mean over tasks)" if th.per_task else "")


def section(repro: Reproduction) -> list[str]:
    """The section's lines (none without a sibling)."""
    others, notes = siblings(repro)
    if not others and not notes:
        return []
    regimes = [repro, *others]
    profiles = [resolve_profile(r.compute_profile) for r in regimes]
    data = [sr.load_speed(r, p.speedup) for r, p in zip(regimes, profiles, strict=True)]
    sizes = repro.scale.sizes
    large = plans.large_sizes(sizes)
    heads = [f"`{p.name}` ({p.speedup:g}×, [{r.out.name}/]({r.out.name}/))"
             for r, p in zip(regimes, profiles, strict=True)]  # fmt: skip
    lines = [
        "## The same pipeline on other onboard computers",
        "",
        "Point by point beside the reproductions of the same scale flown on other onboard "
        "computers (`tuning.paper.regimes`). Paired differences: mean ± 95 % half-width (pairs "
        "both successful / flown; whether the interval excludes 0).",
        "",
        "| | " + " | ".join(heads) + " |",
        "|---|" + "---|" * len(regimes),
    ]

    def row(label: str, cells: Sequence[str]) -> None:
        lines.append(f"| {label} | " + " | ".join(cells) + " |")

    row("failed campaign evaluations", [
        ", ".join(f"{c.plan.name} {sum(not e.record.success for e in c.finished)}/"
                  f"{len(c.finished)}" for c in d.campaigns) for d in data])  # fmt: skip
    row("recommendations", [
        ", ".join(f"{c.plan.name} " + ("confirmed" if r.confirmed(c.plan, c.total) else "rule's")
                  for c in d.campaigns if c.complete) or "—"
        for d, r in zip(data, regimes, strict=True)])  # fmt: skip
    if has_optuna():  # the dashboard extra
        for k, plan in enumerate(data[0].campaigns):
            cells = [shares_text(evaluations_importance(d.campaigns[k].finished)) for d in data]
            row(f"importance m, T, δ_opt (PED-ANOVA): {plan.plan.label}", cells)
    for plan in data[0].campaigns:
        name = plan.plan.name
        row(f"Table 1: {plan.plan.label}",
            [_theta(r.evaluation.sets().get(name), name) for r in regimes])  # fmt: skip
    for name in (
        "hand_tuned",
        "paper_average",
        "paper_single",
        *[c.plan.name for c in data[0].campaigns],
    ):
        cells = []
        for d, r in zip(data, regimes, strict=True):
            s = d.large_time.get(name)
            mine = [m for m in r.evaluation.missions() if m.set_name == name]
            text = "—" if s is None or s.mean is None else f"{s.mean:.2f} ± {s.ci95 or 0:.2f}"
            if mine:
                text += f" ({sum(m.success for m in mine)}/{len(mine)} of all sizes succeeded)"
            cells.append(text)
        row(f"Table 2: {name}, T_m at {sr.span_text(large)} drones [s]", cells)
    for a, b, span in POINTS:
        chosen = large if span == "large" else sizes
        cells = []
        for r in regimes:
            missions = r.evaluation.missions()
            cells.append(_cell(compare.paired_over(missions, a, b, chosen), a, b))
        where = sr.span_text(chosen) + " drones"
        row(f"{a} − {b}, {where}, seed {regimes[0].seeds[0]}'s campaign [s]", cells)
        if any(len(r.seeds) > 1 for r in regimes):
            row(f"{a} − {b}, {where}, across campaign seeds",
                [_across(r, a, b, chosen).text() for r in regimes])  # fmt: skip
    lines += ["", *[f"- {text}" for text in changes(regimes, sizes, large)]]
    lines += [f"- Skipped: {n}." for n in notes]
    return lines


def _across(repro: Reproduction, a: str, b: str, sizes: Sequence[int]) -> rp.Across:
    """The difference a − b across the seeds of ``repro`` whose sets are all flown."""
    missions = repro.evaluation.missions()
    seeds = replicates_report.seeds_in(missions)
    return rp.across(missions, a, b, seeds, replicates_report.KEYS, sizes)


def changes(regimes: Sequence[Reproduction], sizes: Sequence[int], large: Sequence[int]
            ) -> list[str]:  # fmt: skip
    """Sentences on what changed between the first regime and each other one.

    A verdict per regime comes from its campaign seeds only (:mod:`tuning.paper.replicates`);
    with one seed in a regime the sentence gives the difference and draws no verdict.
    """
    out = []
    first = regimes[0]
    name0 = resolve_profile(first.compute_profile).name
    for other in regimes[1:]:
        name1 = resolve_profile(other.compute_profile).name
        for a, b, span in POINTS:
            chosen = large if span == "large" else sizes
            r0, r1 = _across(first, a, b, chosen), _across(other, a, b, chosen)
            if not r0.n or not r1.n:
                continue
            if r0.n < 2 or r1.n < 2:
                verdict = ("no verdict: one campaign seed in a regime, and one campaign is one "
                           "draw")  # fmt: skip
            elif r0.verdict == r1.verdict:
                verdict = f"across seeds the same verdict on both ({r0.verdict})"
            else:
                verdict = f"across seeds {r1.verdict} on `{name1}`, {r0.verdict} on `{name0}`"
            out.append(
                f"{a} − {b} ({sr.span_text(chosen)} drones): {r0.mean:+.2f} s on `{name0}` "
                f"({r0.n} seed{'s' * (r0.n > 1)}) against {r1.mean:+.2f} s on `{name1}` "
                f"({r1.n} seed{'s' * (r1.n > 1)}); {verdict}."
            )
    return out
