"""The report's point-by-point comparison with the paper, as sentences computed from the data."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mjswarm.atomica.params import load_param_file, parse_param_set
from tuning.paper import evaluate as ev
from tuning.paper.campaigns import CampaignData
from tuning.paper.compare import (
    PAPER_SETS,
    Stat,
    _percent,
    _signed,
    _significance,
    _theta_of,
    pair_summary,
    paper_table2,
)
from tuning.paper.evalstore import StoredMission


def _bound_note(theta: dict[str, Any]) -> str:
    from mjswarm.atomica.params import DELTA_RANGE, T_RANGE

    notes = []
    for key, (lo, hi), name in (("T", T_RANGE, "T"), ("delta_opt", DELTA_RANGE, "δ_opt")):
        span = hi - lo
        if theta[key] <= lo + 0.01 * span:
            notes.append(f"{name} at the lower bound of the domain")
        elif theta[key] >= hi - 0.01 * span:
            notes.append(f"{name} at the upper bound of the domain")
    return "" if not notes else " (" + ", ".join(notes) + ")"


def table1_findings(sets: dict[str, dict[str, Any]]) -> list[str]:
    """Sentences comparing the θ found with the paper's Table 1."""
    out = []
    for name, paper_name in PAPER_SETS.items():
        if name not in sets:
            continue
        found = parse_param_set(sets[name], name)
        ref = load_param_file(ev.DEFAULT_SETS[paper_name])
        keys: list[int | None] = sorted(ref.per_task) if ref.per_task else [None]
        parts = []
        for key in keys:
            mine, theirs = _theta_of(found, key), _theta_of(ref, key)
            if mine is None or theirs is None:
                continue
            where = "" if key is None else f"task {key}: "
            parts.append(
                f"{where}m {int(mine['m'])} vs {int(theirs['m'])}, T {mine['T']:.2f} vs "
                f"{theirs['T']:.2f} s, δ_opt {mine['delta_opt']:.3f} vs "
                f"{theirs['delta_opt']:.3f} s{_bound_note(mine)}"
            )
        same_m = sum(
            1
            for key in keys
            if (_theta_of(found, key) or {}).get("m") == (_theta_of(ref, key) or {}).get("m")
        )
        out.append(
            f"**Table 1, {name} approach** (here vs the paper): "
            + "; ".join(parts)
            + f". m agrees in {same_m} of {len(keys)}."
        )
    return out


def _share(c: CampaignData) -> str:
    return _percent(c.optimiser_cpu(), c.eval_cpu() + c.optimiser_cpu())


def budget_findings(
    sets: dict[str, dict[str, Any]], missions: Sequence[StoredMission]
) -> list[str]:
    """Why a tuned δ_opt sits at the domain's lower bound, from the evaluation's planner stats."""
    from mjswarm.atomica.params import DELTA_RANGE

    out = []
    for name in PAPER_SETS:
        if name not in sets:
            continue
        found = parse_param_set(sets[name], name)
        thetas = [found.shared] if found.shared else list((found.per_task or {}).values())
        low = [p for p in thetas if p is not None and p.delta_opt <= DELTA_RANGE[0] * 1.01]
        res = [m.result for m in missions if m.set_name == name and m.result is not None]
        replans = sum(r["replans"] for r in res)
        if not low or not replans:
            continue
        starved = sum(r["starvation"] for r in res)
        per = sum(r["accepted_iterations"] for r in res) / replans
        hand = [m.result for m in missions if m.set_name == "hand_tuned" and m.result is not None]
        hand_replans = sum(r["replans"] for r in hand)
        hand_theta = load_param_file(ev.DEFAULT_SETS["hand_tuned"]).shared
        compare = (
            ""
            if not hand_replans or hand_theta is None
            else f" (the hand-tuned δ_opt = {hand_theta.delta_opt:g} s: "
            f"{sum(r['accepted_iterations'] for r in hand) / hand_replans:.2f})"
        )
        out.append(
            f"**Why δ_opt sits at its lower bound** ({name} set, {len(low)} of {len(thetas)} θ): "
            f"over its evaluation missions {_percent(starved, replans)} of the replans were "
            f"starved and a replan accepted {per:.2f} CCP iterations on average{compare}. The "
            "convex–concave iterations converge within what the shortest budget buys on the "
            f"modelled onboard computer (profile `{res[0].get('compute_profile', 'default')}`), "
            "so a longer δ_opt only adds latency: a plan starts δ_opt after its replan. A slower "
            "onboard computer (`--compute-scale`, or a profile of the paper's) is expected to "
            "move the optimum up; not measured here."
        )
    return out


def _paper_diffs(paper: dict[str, dict[int, float]], sizes: Sequence[int]) -> str:
    """The paper's single − average per size, as text."""
    return ", ".join(
        f"{paper['single'][n] - paper['average'][n]:+.2f} s at {n}"
        for n in sizes
        if n in paper["single"] and n in paper["average"]
    )


def _verdict(across: Any | None) -> str:
    """The across-seed sentence of a finding, or why there is no verdict."""
    if across is None or across.n < 2:
        return ("No verdict: one campaign seed (`--replicates K` runs the comparison across "
                "seeds).")  # fmt: skip
    return f"Across campaign seeds: {across.text()}."


def findings(
    campaigns: Sequence[CampaignData],
    sets: dict[str, dict[str, Any]],
    cells: dict[tuple[str, int], Stat],
    comparisons: dict[tuple[str, str], dict[int, Stat]],
    sizes: Sequence[int],
    across: dict[tuple[str, str, str], Any] | None = None,
) -> list[str]:
    """The point-by-point comparison with the paper, as sentences computed from the data.

    The per-size intervals are one campaign's (over its evaluation missions); a verdict is only
    drawn from ``across`` ((a, b, span) → :class:`tuning.paper.replicates.Across`), the
    statistics over campaign seeds, when it holds two seeds or more.
    """
    paper = paper_table2()
    across = across or {}
    pairs = comparisons.get(("single", "average"), {})
    transfer = comparisons.get(("average", "independent"), {})
    out: list[str] = table1_findings(sets)
    small = [s for s in sizes if s <= 4 and s in pairs and pairs[s].mean is not None]
    large = [s for s in sizes if s >= 8 and s in pairs and pairs[s].mean is not None]
    if small:
        text = ", ".join(f"{_signed(pairs[s])} s at {s}" for s in small)
        sig = [s for s in small if _significance(pairs[s]).startswith("yes")]
        one = ("its interval spans 0 at every size" if not sig
               else f"its interval excludes 0 at {', '.join(map(str, sig))} drones")  # fmt: skip
        out.append(
            "**Small swarms (2–4 drones).** The paper: comparable, a slight advantage for the "
            f"average set (single − average {_paper_diffs(paper, small)}). "
            f"Here, in one campaign, single − average is {text} ({one}). "
            + _verdict(across.get(("single", "average", "small")))
        )
    if large:
        text = ", ".join(f"{_signed(pairs[s])} s at {s}" for s in large)
        faster = [s for s in large if _significance(pairs[s]) == "yes: first faster"]
        slower = [s for s in large if _significance(pairs[s]) == "yes: second faster"]
        parts = []
        if faster:
            parts.append(f"single faster at {', '.join(map(str, faster))} drones")
        if slower:
            parts.append(f"average faster at {', '.join(map(str, slower))} drones")
        one = "; ".join(parts) or "its interval spans 0 at every size"
        res = across.get(("single", "average", "large"))
        if res is not None and res.n >= 2:
            claim = {"single faster": "agrees: the single-task set is faster",
                     "average faster": "does not agree: the average set is faster",
                     }.get(res.verdict, "not shown: no difference across seeds")  # fmt: skip
            claim = f" The paper's claim {claim}."
        else:
            claim = ""
        out.append(
            "**Large swarms (8–12 drones).** The paper: the single-task set is consistently faster "
            "and the gap grows with the swarm "
            f"({_paper_diffs(paper, large)}). "
            f"Here, in one campaign, single − average is {text} ({one}). "
            + _verdict(res) + claim
        )
    by = {c.plan.name: c for c in campaigns}
    if "average" in by and "single" in by and by["average"].finished and by["single"].finished:
        a, s = by["average"], by["single"]
        ratio = (s.eval_cpu() + s.optimiser_cpu()) / max(a.eval_cpu() + a.optimiser_cpu(), 1e-9)
        per_eval = (s.eval_cpu() / len(s.finished)) / max(a.eval_cpu() / len(a.finished), 1e-9)
        state = "" if a.complete and s.complete else " (so far; a campaign is not finished)"
        out.append(
            "**Cost.** The paper: the single-task approach needs nearly an order of magnitude more "
            f"computation. Here its campaign CPU is {ratio:.1f}× the average approach's{state}: "
            f"{len(s.finished)} vs {len(a.finished)} missions, {per_eval:.2f}× the CPU per "
            f"mission; the optimiser's share of the campaign CPU is {_share(s)} (single) and "
            f"{_share(a)} (average)."
        )
    if transfer:
        text = ", ".join(f"{_signed(v)} s at {k}" for k, v in sorted(transfer.items()))
        out.append(
            "**Transfer of the multi-task GP** (not in the paper). The same average approach with "
            "one independent GP per task, at the same number of evaluations: MTGP − independent "
            f"is {text}, {pair_summary(transfer, 'the multi-task GP', 'independent GPs')}. "
            + _verdict(across.get(("average", "independent", "all")))
        )
    ours = [(n, cells[("average", n)].mean) for n in sizes if ("average", n) in cells]
    ours = [(n, t) for n, t in ours if t is not None]
    if ours:
        text = ", ".join(f"{t:.2f} vs {paper['average'][n]:.2f} s at {n}" for n, t in ours
                         if n in paper["average"])  # fmt: skip
        out.append(
            "**Absolute mission times** of the average set, here vs the paper: " + text + ". "
            "The vehicles, controllers, limits and solvers differ, and the random chords of the "
            "circle scenarios are not the paper's, so only the comparisons between sets carry over."
        )
    for (a, b), per in comparisons.items():
        if (a, b) in (("single", "average"), ("average", "independent")) or not per:
            continue
        res = across.get((a, b, "all"))
        tail = f" Across campaign seeds (all sizes): {res.text()}." if res and res.n >= 2 else ""
        out.append(f"**{a} vs {b}** (paired, same missions), {pair_summary(per, a, b)}.{tail}")
    for c in campaigns:
        count, _, best = c.cumulative()
        if len(best) and np.isfinite(best[-1]):
            design = best[min(c.n_design, len(best)) - 1]
            out.append(
                f"**Convergence, {c.plan.label}.** Mean over tasks of the best T_m observed: "
                + (f"{design:.2f} s after the initial design, " if np.isfinite(design) else "")
                + f"{best[-1]:.2f} s after {count[-1]} evaluations."
            )
    return out
