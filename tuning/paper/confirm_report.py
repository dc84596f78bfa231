"""The report's section on recommendations flown on their own objective (confirmation flights).

Flights of :mod:`tuning.campaign.confirm`.
For each campaign: its rule's θ and the shortlist flown on the base tasks it was tuned on, the
candidate chosen, and the best θ the campaign itself flew on every base task; then the campaigns'
confirmed θ side by side on the same missions (one seed per task shared by every campaign), and,
where a rule's set was flown in the evaluation before the confirmation replaced it, the two sets
paired on the evaluation missions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from tuning.campaign import confirm
from tuning.campaign.loop import study_penalty
from tuning.paper.evalstore import StoredMission
from tuning.paper.plans import rule_set_name, study_path

if TYPE_CHECKING:
    from tuning.paper.campaigns import CampaignData
    from tuning.paper.reproduce import Reproduction


def shared(c: CampaignData, repro: Reproduction) -> bool:
    """Whether campaign ``c`` recommends one θ for every task."""
    return c.plan.approach != "single" and repro.settings[c.plan.name].recommend == "average"


def flown(c: CampaignData, repro: Reproduction) -> list[confirm.Flown] | None:
    """The finished confirmation of campaign ``c``'s whole budget (None: none stored)."""
    settings = repro.settings[c.plan.name]
    path = study_path(repro.out, c.plan.name)
    if not c.complete or not confirm.finished(path, confirm.study_name(c.plan.name, c.total)):
        return None
    db = confirm.open_study(path, c.plan.name, c.plan.approach, settings.identity(), c.total)
    try:
        evals = db.evaluations()
    finally:
        db.close()
    candidates = confirm.candidates_of(evals, settings.tasks, shared(c, repro))
    penalty = study_penalty(c.evals, settings)
    return confirm.outcome(candidates, [e.record for e in evals], penalty)


def best_on_all(c: CampaignData, n_tasks: int) -> tuple[dict[str, Any], float, int] | None:
    """θ of best mean T_m among the θ the campaign flew (and succeeded) on every base task.

    Returns (θ, mean T_m (s), how many such θ), or None when no θ was flown on all of them.
    """
    times: dict[tuple[int, float, float], dict[int, float]] = {}
    for e in c.finished:
        p = e.spec.params
        key = (int(p["m"]), float(p["T"]), float(p["delta_opt"]))
        t = e.record.mission_time if e.record.success else math.inf
        times.setdefault(key, {})[e.spec.task] = t
    full = {k: float(np.mean(list(v.values()))) for k, v in times.items() if len(v) == n_tasks}
    if not full:
        return None
    key = min(full, key=lambda k: full[k])
    return {"m": key[0], "T": key[1], "delta_opt": key[2]}, full[key], len(full)


def _theta(p: dict[str, Any]) -> str:
    return f"m {int(p['m'])}, T {p['T']:.3f}, δ {p['delta_opt']:.3f}"


def _mean_time(f: confirm.Flown) -> str:
    ok = [t for t in f.mission_times if not math.isnan(t)]
    failed = len(f.mission_times) - len(ok)
    text = f"{np.mean(ok):.3f}" if ok else "—"
    return text + (f" ({failed} failed)" if failed else "")


def section(
    repro: Reproduction,
    campaigns: Sequence[CampaignData],
    missions: Sequence[StoredMission],
    paired: Any,
) -> list[str]:
    """The section's lines; ``paired(missions, a, b)`` → per-size paired statistics."""
    lines = [
        "## Recommendations flown on their own objective",
        "",
        "A recommendation rule states what the model believes; at the end of each campaign the "
        f"rule's θ and the {repro.first('average').confirmations - 1} evaluated θ the campaign "
        "ranks next (posterior mean; random search: observed mean) were flown on the base tasks "
        "they are for, every candidate on the same mission seed per task, and the "
        "recommendation is the candidate of best flown mean reward "
        "(`tuning.campaign.confirm`). Mean T_m over those flights:",
        "",
        "| campaign | task | candidate | θ | mean T_m (s) | chosen |",
        "|---|---|---|---|---|---|",
    ]
    results: dict[str, list[confirm.Flown]] = {}
    for c in campaigns:
        f = flown(c, repro)
        if f is None:
            lines.append(f"| {c.plan.label} | | not confirmed yet | | | |")
            continue
        results[c.plan.name] = f
        for one, row in zip(f, confirm.to_dict(f, repro.settings[c.plan.name].tasks), strict=True):
            task = "all" if row["task"] is None else str(row["task"])
            lines.append(
                f"| {c.plan.label} | {task} | {row['source']} | {_theta(row['params'])} | "
                f"{_mean_time(one)} | {'**yes**' if row['chosen'] else ''} |"
            )
    lines += ["", *_findings(repro, campaigns, results)]
    for c in campaigns:
        rule = rule_set_name(c.plan.name)
        per = paired(missions, c.plan.name, rule)
        if not per:
            continue
        cells = ", ".join(
            f"{size}: {s.mean:+.3f} ± {s.ci95:.3f} s ({s.n}/{s.flown})"
            for size, s in per.items()
            if s.mean is not None and s.ci95 is not None
        )
        lines.append(
            f"- On the evaluation missions, {c.plan.label}'s confirmed set − its rule's set "
            f"(`{rule}`, flown before the confirmation replaced it), paired per size: {cells}."
        )
    return lines


def _findings(
    repro: Reproduction,
    campaigns: Sequence[CampaignData],
    results: dict[str, list[confirm.Flown]],
) -> list[str]:
    out = []
    for c in campaigns:
        tasks = repro.settings[c.plan.name].tasks
        best = best_on_all(c, len(tasks))
        f = results.get(c.plan.name)
        text = f"- {c.plan.label}: "
        if f is not None:
            kept = sum(x.chosen and x.candidate.source == "rule" for x in f)
            groups = sum(x.chosen for x in f)
            text += f"the rule's θ was confirmed in {kept} of {groups} group(s); "
        if best is None:
            text += "no θ was flown on every base task during the campaign."
        else:
            theta, mean, count = best
            text += (
                f"of the {count} θ it flew on every base task, the best, {_theta(theta)}, "
                f"averaged {mean:.3f} s there (each task at its own campaign seed)."
            )
        out.append(text)
    shared_chosen = {
        name: next(x for x in f if x.chosen)
        for name, f in results.items()
        if f[0].candidate.group is None
    }
    if len(shared_chosen) > 1:
        label = {c.plan.name: c.plan.label for c in campaigns}
        order = sorted(shared_chosen, key=lambda n: -shared_chosen[n].mean_reward)
        rules = {n: next(x for x in results[n] if x.candidate.source == "rule") for n in order}
        out.append(
            "- The shared recommendations on the same missions (mean T_m over the base tasks, "
            "confirmed; the rule's own in brackets): "
            + "; ".join(
                f"{label[n]} {_mean_time(shared_chosen[n])} ({_mean_time(rules[n])})" for n in order
            )
            + "."
        )
    return out
