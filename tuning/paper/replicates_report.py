"""The report's section on campaign seeds: the verdicts, computed across seeds from the stores.

With several campaign seeds (``--replicates K``) the section holds, per approach, the spread over
seeds of the evaluation's mean T_m and success rate; per comparison, the per-seed paired
differences with their across-seed interval, Wilcoxon p, win rate and verdict
(:mod:`tuning.paper.replicates`); the recommended θ per seed; and the convergence band over
seeds (figure ``convergence_seeds.png``). With one seed it says that no verdict can be drawn
from it, and where the seed falls among a replicated reproduction's seeds when one is stored.
"""

from __future__ import annotations

import math
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tuning.paper import replicates as rp
from tuning.paper.campaigns import CampaignData, load_campaigns
from tuning.paper.compare import COMPARISONS, _theta_of
from tuning.paper.evalstore import StoredMission, read_meta, read_missions
from tuning.paper.plans import CAMPAIGNS, large_sizes, seed_name, study_path

if TYPE_CHECKING:
    from tuning.paper.reproduce import Reproduction

SPANS = ("large", "all")  # the spans of the tables: the larger half of the sizes, every size
SMALL = 4  # drones: the small swarms the paper compares (2–4)
KEYS = tuple(p.key for p in CAMPAIGNS)
FIGURE = "convergence_seeds.png"


def span_sizes(span: str, sizes: Sequence[int]) -> tuple[int, ...]:
    """The swarm sizes of ``span`` ("small": up to 4 drones; "large": the larger half; "all")."""
    if span == "small":
        return tuple(n for n in sizes if n <= SMALL)
    return large_sizes(sizes) if span == "large" else tuple(sizes)


def span_label(span: str, sizes: Sequence[int]) -> str:
    """``8–12 drones``, ``2–4 drones`` or ``all sizes``."""
    chosen = span_sizes(span, sizes)
    if span == "all" or not chosen:
        return "all sizes"
    return f"{chosen[0]}–{chosen[-1]} drones"


def comparisons_across(
    missions: Sequence[StoredMission], seeds: Sequence[int], sizes: Sequence[int]
) -> dict[tuple[str, str, str], rp.Across]:
    """(a, b, span) → a − b across ``seeds`` for every comparison of the report."""
    return {
        (a, b, span): rp.across(missions, a, b, seeds, KEYS, span_sizes(span, sizes))
        for a, b in COMPARISONS
        for span in ("small", *SPANS)
    }


def code_versions(repro: Reproduction) -> dict[int, list[str]]:
    """Campaign seed → the code versions its studies' evaluations were flown with."""
    out: dict[int, set[str]] = {}
    for plan in repro.plans:
        path = study_path(repro.out, plan.name)
        if not path.exists():
            continue
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            rows = db.execute("SELECT DISTINCT code_version FROM evaluations "
                              "WHERE code_version IS NOT NULL").fetchall()  # fmt: skip
        except sqlite3.OperationalError:
            rows = []
        finally:
            db.close()
        out.setdefault(plan.seed, set()).update(v for (v,) in rows)
    return {seed: sorted(v) for seed, v in sorted(out.items())}


def _theta_rows(repro: Reproduction, sets: dict[str, dict[str, Any]]) -> list[str]:
    """Table: per approach, the recommended θ over seeds (mean ± SE, range)."""
    from mjswarm.atomica.params import parse_param_set

    lines = ["| approach | seeds | m | T [s] | δ_opt [s] |", "|---|---:|---|---|---|"]
    for plan in CAMPAIGNS:
        values: dict[str, list[float]] = {"m": [], "T": [], "delta_opt": []}
        for seed in repro.seeds:
            raw = sets.get(seed_name(plan.key, seed))
            if raw is None:
                continue
            ps = parse_param_set(raw, plan.key)
            thetas = [_theta_of(ps, None)] if ps.shared is not None else [
                _theta_of(ps, t) for t in sorted(ps.per_task or {})]  # fmt: skip
            for key in values:
                values[key].append(float(np.mean([th[key] for th in thetas if th])))
        if not values["m"]:
            continue
        cells = []
        for key in ("m", "T", "delta_opt"):
            s = rp.Spread(tuple(values[key]))
            lo, hi = s.range
            se = "" if math.isnan(s.se) else f" ± {s.se:.2f}"
            cells.append(f"{s.mean:.2f}{se} ({lo:.2f}–{hi:.2f})")
        lines.append(f"| {plan.label} | {len(values['m'])} | " + " | ".join(cells) + " |")
    return lines


def _plot_band(path: Path, campaigns: Sequence[CampaignData]) -> None:
    """Figure: per approach, the task-mean best T_m against evaluations, mean ± SE over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for plan in CAMPAIGNS:
        traces = [c.cumulative()[2] for c in campaigns if c.plan.key == plan.key and c.finished]
        count, mean, se = rp.trace_band(traces)
        if not count.size or not np.isfinite(mean).any():
            continue
        ax.plot(count, mean, label=f"{plan.label} ({len(traces)} seeds)")
        ax.fill_between(count, mean - np.nan_to_num(se), mean + np.nan_to_num(se), alpha=0.2)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("task-mean best T_m so far [s]\n(mean ± SE over seeds)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _final_best(campaigns: Sequence[CampaignData], key: str) -> rp.Spread:
    """Over seeds, the task-mean best T_m flown by the end of campaign ``key``."""
    values = []
    for c in campaigns:
        if c.plan.key == key and c.finished:
            best = c.cumulative()[2]
            if len(best) and np.isfinite(best[-1]):
                values.append(float(best[-1]))
    return rp.Spread(tuple(values))


def _recommended_on_base(repro: Reproduction, campaigns: Sequence[CampaignData],
                         key: str) -> rp.Spread:  # fmt: skip
    """Over seeds, the base-task mean T_m of campaign ``key``'s recommendation (s).

    From its confirmation flights: the chosen candidates on the base tasks; a seed with a failed
    flight or no finished confirmation is left out.
    """
    from tuning.paper.confirm_report import flown

    values = []
    for c in campaigns:
        if c.plan.key != key:
            continue
        shortlist = flown(c, repro)
        times = [t for f in shortlist or () if f.chosen for t in f.mission_times]
        if times and not any(math.isnan(t) for t in times):
            values.append(float(np.mean(times)))
    return rp.Spread(tuple(values))


def section(repro: Reproduction, missions: Sequence[StoredMission]) -> list[str]:
    """The section "Across campaign seeds" for a reproduction of several seeds."""
    seeds, sizes = repro.seeds, repro.scale.sizes
    sets = repro.evaluation.sets()
    by_set = rp.by_set(missions)
    versions = code_versions(repro)
    flown = [s for s in seeds if all(seed_name(k, s) in by_set for k in KEYS)]
    campaigns = [c for c in load_campaigns(repro) if c.plan.seed in flown]  # whole seeds only
    _plot_band(repro.out / FIGURE, campaigns)
    lines = [
        f"## Across campaign seeds ({len(seeds)} seeds: {_seed_text(seeds)})",
        "",
        "One campaign is one draw: the tables further down are seed "
        f"{seeds[0]}'s, and their intervals over evaluation missions say how well *that "
        "campaign's* θ is known. The verdicts are here: every campaign seed is one observation "
        "(its recommendation's mean T_m on the shared evaluation missions); an interval is the "
        "95 % Student-t interval over seeds, p the two-sided Wilcoxon signed-rank test over "
        'seeds, and for "no difference shown" the difference the seeds could have detected '
        "(5 % two-sided, 80 % power, from the measured seed-to-seed spread).",
        "",
        f"- Seeds with every approach's recommendation flown: {len(flown)} of {len(seeds)}"
        + ("" if len(flown) == len(seeds) else " (the others are still running)")
        + ".",
        "- Code per seed: "
        + "; ".join(f"{s}: {', '.join(v) or '—'}" for s, v in versions.items())
        + ".",  # fmt: skip
        "",
        "### Mean T_m of each approach's recommendation, over seeds",
        "",
        "Mean ± SE over seeds (median, IQR, min–max) of the mean T_m over successful missions; "
        "success: share of missions completed, mean over seeds.",
        "",
        "| approach | " + " | ".join(span_label(s, sizes) + " [s]" for s in SPANS) + " | success |",
        "|---|" + "---|" * len(SPANS) + "---:|",
    ]
    for name in [*KEYS, "hand_tuned", "paper_average", "paper_single"]:
        if not any(rp.set_at(name, s, KEYS) in by_set for s in seeds):
            continue
        at = flown if name in KEYS else flown[:1]  # a fixed θ is one set, whatever the seed
        cols = [rp.approach_spread(by_set, name, at, KEYS, span_sizes(sp, sizes)).text()
                for sp in SPANS]  # fmt: skip
        ok = rp.success_spread(by_set, name, at, KEYS, sizes)
        fixed = "" if name in KEYS else " (fixed θ)"
        rate = "—" if not ok.n else f"{ok.mean:.0%}"
        lines.append(f"| {name}{fixed} | " + " | ".join(cols) + f" | {rate} |")
    lines += [
        "",
        "Per size, mean ± SE over seeds [s]:",
        "",
        "| approach | " + " | ".join(str(n) for n in sizes) + " |",
        "|---|" + "---:|" * len(sizes),
    ]
    for name in KEYS:
        cols = []
        for n in sizes:
            s = rp.approach_spread(by_set, name, flown, KEYS, (n,))
            cols.append("—" if not s.n else (f"{s.mean:.2f}" if s.n < 2 else
                                             f"{s.mean:.2f} ± {s.se:.2f}"))  # fmt: skip
        lines.append(f"| {name} | " + " | ".join(cols) + " |")
    lines += ["", "### Paired comparisons across seeds", "",
              "a − b, per seed the mean paired difference on the same missions (both "
              "successful); negative: a is faster.", ""]  # fmt: skip
    table = comparisons_across(missions, flown, sizes)
    for a, b in COMPARISONS:
        for span in SPANS:
            res = table[(a, b, span)]
            if not res.n:
                continue
            per_seed = ", ".join(f"{d:+.2f}" for _, d in sorted(res.diffs.items()))
            lines.append(f"- **{a} − {b}, {span_label(span, sizes)}**: {res.text()} "
                         f"(per seed: {per_seed}).")  # fmt: skip
    best = {k: _final_best(campaigns, k) for k in KEYS}
    on_base = {k: _recommended_on_base(repro, campaigns, k) for k in KEYS}
    recommended = {k: rp.approach_spread(by_set, k, flown, KEYS, sizes) for k in KEYS}
    lines += [
        "",
        "### Convergence over seeds",
        "",
        "Per approach, mean ± SE over seeds, on the base tasks: the task-mean best T_m flown "
        "during the campaign (the best point found, the *oracle* value; the figure draws it "
        "against evaluations) and the mean T_m of the θ the campaign recommends, from its "
        "confirmation flights on the same tasks (the *inference* value); and that θ on the "
        "evaluation's circles (all sizes).",
        "",
        "| approach | best flown, base tasks [s] | recommended, base tasks [s] | "
        "recommended, evaluation [s] |",
        "|---|---|---|---|",
        *[
            f"| {k} | {best[k].text()} | {on_base[k].text()} | {recommended[k].text()} |"
            for k in KEYS
        ],  # fmt: skip
        "",
        f"![convergence over seeds]({repro.out.name}/{FIGURE})",
        "",
        "### Recommended θ over seeds",
        "",
        "Mean ± SE over seeds (min–max); the single-task approach's θ averaged over its tasks.",
        "",
        *_theta_rows(repro, sets),
    ]
    return lines


def _seed_text(seeds: Sequence[int]) -> str:
    if list(seeds) == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def seeds_in(missions: Sequence[StoredMission]) -> list[int]:
    """The campaign seeds at which every approach's recommendation has missions stored."""
    names = {m.set_name for m in missions}
    found = set()
    for name in names:
        key, _, seed = name.rpartition("-s")
        if key in KEYS and seed.isdigit():
            found.add(int(seed))
        elif name in KEYS:
            found.add(0)
    return sorted(s for s in found if all(seed_name(k, s) in names for k in KEYS))


def one_seed_note(repro: Reproduction, missions: Sequence[StoredMission],
                  replicated: Path, link: str) -> list[str]:  # fmt: skip
    """For a one-seed reproduction: no verdict, and where its seed falls among ``replicated``'s.

    ``replicated``: the evaluation database of a replicated reproduction on the same onboard
    computer (compared on the missions both flew: same size, scenario, trial and mission seed).
    """
    lines = [
        "## One campaign seed",
        "",
        f"This reproduction ran campaign seed {repro.seeds[0]} only. Its intervals are over "
        "evaluation missions: they say how well this campaign's θ is known, not whether one "
        "approach beats another, and no verdict is drawn from them (a comparison of approaches "
        "is a statement across independent campaign seeds).",
    ]
    other = read_missions(replicated) if replicated.is_file() else []
    meta = read_meta(replicated) if other else None
    keys = {(m.size, m.scenario, m.trial, m.seed) for m in other}
    shared = [m for m in missions if (m.size, m.scenario, m.trial, m.seed) in keys]
    seeds = seeds_in(other)
    if not shared or not seeds or meta is None:
        return lines
    here, there = rp.by_set(shared), rp.by_set(other)
    lines += ["", f"Where it falls among the {len(seeds)} campaign seeds of the [replicated "
              f"reproduction]({link}) on the same onboard computer, on the evaluation missions "
              "both flew:", ""]  # fmt: skip
    sizes = tuple(meta.get("sizes", ()))
    for key in KEYS:
        for span in SPANS:
            chosen = span_sizes(span, sizes)
            mine = rp.approach_spread(here, key, [repro.seeds[0]], KEYS, chosen)
            spread = rp.approach_spread(there, key, seeds, KEYS, chosen)
            if mine.n and spread.n:
                lines.append(f"- {key}, {span_label(span, sizes)}: {mine.mean:.2f} s, "
                             f"{rp.rank_in(mine.mean, spread)}.")  # fmt: skip
    return lines
