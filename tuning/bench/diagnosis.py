"""Why an approach trails, from the stored runs: the report's diagnosis and ablation sections.

The diagnosis asks of each shared approach where its recommendation lands (its m against the
optimum's, the regret the recommendation adds to the best θ it flew) and of the initial design
which m it can reach at all; the ablation sets each method of the average approach
(:class:`tuning.campaign.settings.Method`) beside the paper's and the default on the same seeds.
Everything is computed from the runs (:class:`tuning.bench.runs.RunResult`) and from the design
rule itself (:func:`tuning.space.initial_design`), so the section is rewritten with the report.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from tuning.bench.runs import ABLATION, APPROACHES, RunResult
from tuning.paper.replicates import Across, Spread
from tuning.space import M_VALUES, initial_design

Groups = dict[tuple[str, int], list[RunResult]]
DESIGN_SEEDS = range(20)  # campaign seeds over which the design's reach of m is counted
SINGLE_ABLATED = ("single-paper", "single-design")  # the single-task approach's other methods
ABLATED = (*(f"average-{m.replace('+', '-')}" for m in ABLATION), *SINGLE_ABLATED)


def paired(a: Sequence[RunResult], b: Sequence[RunResult], what: str) -> Across:
    """A − b per seed of the final regret ``what`` (inference or oracle), common seeds only."""
    va = {r.seed: r.inference if what == "inference" else r.oracle[-1] for r in a}
    vb = {r.seed: r.inference if what == "inference" else r.oracle[-1] for r in b}
    return Across("a", "b", {s: va[s] - vb[s] for s in sorted(va.keys() & vb.keys())
                             if math.isfinite(va[s] - vb[s])})  # fmt: skip


def _diff(across: Across) -> str:
    """``+0.05 s [−0.01, +0.11], p 0.12, ahead at 6/20`` (a − b; negative: a better)."""
    if across.n < 2:
        return "—"
    lo, hi = across.mean - across.half_width, across.mean + across.half_width
    p = across.wilcoxon_p
    wins = sum(d < 0 for d in across.diffs.values())
    return (f"{across.mean:+.3f} [{lo:+.3f}, {hi:+.3f}], p {p:.3f}, ahead at {wins}/{across.n}"
            if math.isfinite(p) else f"{across.mean:+.3f} (all seeds equal)")  # fmt: skip


def design_lines(n_tasks: int, per_task: Sequence[int]) -> list[str]:
    """The share of initial-design points at each m under both m rules, per design size."""
    lines = [
        "| design per task | m rule | " + " | ".join(f"m = {m}" for m in M_VALUES) + " |",
        "|" + " --- |" * (2 + len(M_VALUES)),
    ]
    for size in per_task:
        for rule in ("cycle", "strata"):
            counts = np.zeros(len(M_VALUES))
            for seed in DESIGN_SEEDS:
                for params, _ in initial_design(list(range(n_tasks)), size, seed, rule):
                    counts[M_VALUES.index(params.m)] += 1
            share = counts / counts.sum()
            lines.append(f"| {size} | {rule} | " + " | ".join(f"{s:.0%}" for s in share) + " |")
    return lines


def recommendation_lines(groups: Groups, optimum_m: int) -> list[str]:
    """Per shared approach and budget: the recommended m, and what the recommendation loses."""
    lines = [
        f"| approach | budget | recommended m (mean ± SE) | at m = {optimum_m} | "
        "inference − oracle (s) |",
        "|" + " --- |" * 5,
    ]
    for (a, b), rs in groups.items():
        if APPROACHES[a][0] != "shared":
            continue
        ms = np.array([r.recommended["params"]["m"] for r in rs
                       if "m" in r.recommended.get("params", {})], dtype=float)  # fmt: skip
        loss = Spread(tuple(r.inference - r.oracle[-1] for r in rs if math.isfinite(r.oracle[-1])))
        where = (f"{Spread(tuple(ms)).mean:.1f} ± {Spread(tuple(ms)).se:.1f} | "
                 f"{np.mean(ms == optimum_m):.0%}" if len(ms) else "— | —")  # fmt: skip
        lines.append(f"| {a} | {b} | {where} | {loss.text()} |")
    return lines


def ablation_lines(groups: Groups) -> list[str]:
    """Each method of an MTBO approach against the paper's and the default, on the same seeds."""
    lines = []
    families = (("average", [a for a in ABLATED if a.startswith("average-")]),
                ("single", list(SINGLE_ABLATED)))  # fmt: skip
    for (default, others), b in ((f, b) for f in families for b in sorted({b for _, b in groups})):
        names = [a for a in (default, *others) if (a, b) in groups]
        if len(names) < 2:
            continue
        lines += [
            f"**{default}, budget {b}** (final inference regret; differences a − b per seed "
            "with the 95 % interval over seeds, Wilcoxon p; negative: a better)",
            "",
            "| method | seeds | inference regret (s) | oracle regret (s) | − the paper's | "
            "− the default |",
            "|" + " --- |" * 6,
        ]
        for a in names:
            rs = groups[(a, b)]
            inference = Spread(tuple(r.inference for r in rs))
            oracle = Spread(tuple(r.oracle[-1] for r in rs if math.isfinite(r.oracle[-1])))
            paper = groups.get((f"{default}-paper", b))
            ours = groups.get((default, b))
            vs_paper = (_diff(paired(rs, paper, "inference"))
                        if paper and a != f"{default}-paper" else "—")  # fmt: skip
            vs_default = _diff(paired(rs, ours, "inference")) if ours and a != default else "—"
            lines.append(f"| {a} | {len(rs)} | {inference.text()} | {oracle.text()} | "
                         f"{vs_paper} | {vs_default} |")  # fmt: skip
        lines.append("")
    return lines


def verdict_lines(groups: Groups) -> list[str]:
    """The default approach of each family against every peer at each budget."""
    lines = []
    for family, default in (("shared", "average"), ("per-task", "single")):
        for b in sorted({b for _, b in groups}):
            if (default, b) not in groups:
                continue
            peers = [a for (a, bb) in groups if bb == b and a != default and a not in ABLATED
                     and APPROACHES[a][0] == family]  # fmt: skip
            if not peers:
                continue
            lines += [f"**{default} (the default) against its peers, budget {b}**", ""]
            for peer in peers:
                across = paired(groups[(default, b)], groups[(peer, b)], "inference")
                lines.append(f"- − {peer}: {_diff(across)}")
            lines.append("")
    return lines
