"""The report's figures, drawn from the stored data (matplotlib, Agg; imported when drawing)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tuning.campaign.plot import plot_convergence
from tuning.paper import evaluate as ev
from tuning.paper.campaigns import CampaignData
from tuning.paper.compare import Stat, paper_table2

if TYPE_CHECKING:
    from tuning.paper.reproduce import Reproduction


def _plot_convergence_all(path: Path, campaigns: Sequence[CampaignData]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_n, ax_cpu) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for c in campaigns:
        count, cpu, best = c.cumulative()
        if not np.isfinite(best).any():
            continue
        ax_n.step(count, best, where="post", label=c.plan.label)
        ax_cpu.step(cpu, best, where="post", label=c.plan.label)
    from matplotlib.ticker import NullFormatter

    if campaigns:
        ax_n.axvline(campaigns[0].n_design, color="grey", linestyle=":", label="end of design")
    ax_n.set_xlabel("evaluations")
    ax_cpu.set_xlabel("campaign CPU [s]: missions + optimiser")
    ax_cpu.set_xscale("log")
    ax_cpu.xaxis.set_minor_formatter(NullFormatter())
    ax_n.set_ylabel("task-mean best T_m so far [s]")
    ax_n.legend(fontsize=8)
    for ax in (ax_n, ax_cpu):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_paired(path: Path, pairs: dict[str, dict[int, Stat]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for i, (label, per) in enumerate(pairs.items()):
        sizes = [s for s, v in sorted(per.items()) if v.mean is not None]
        x = np.array(sizes, dtype=float) + 0.1 * (i - (len(pairs) - 1) / 2)
        y = [per[s].mean for s in sizes]
        err = [per[s].ci95 or 0.0 for s in sizes]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=label)
    paper = paper_table2()
    sizes = sorted(paper["single"])
    ax.plot(sizes, [paper["single"][s] - paper["average"][s] for s in sizes], "k--", marker="x",
            label="paper: single − average")  # fmt: skip
    ax.axhline(0.0, color="grey", linewidth=0.8)
    ax.set_xlabel("swarm size [drones]")
    ax.set_ylabel("paired difference of T_m [s] (95 % CI)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _stat_cells(cells: dict[tuple[str, int], Stat], names: Sequence[str]) -> list[ev.Cell]:
    return [
        ev.Cell(name, size, s.flown, s.n, s.mean, s.ci95, None)
        for name in names
        for (n, size), s in sorted(cells.items(), key=lambda kv: kv[0][1])
        if n == name
    ]


def write_figures(
    out: Path,
    repro: Reproduction,
    campaigns: Sequence[CampaignData],
    cells: dict[tuple[str, int], Stat],
    names: Sequence[str],
    comparisons: dict[tuple[str, str], dict[int, Stat]],
) -> None:
    """Every figure of the report in ``out``: convergence (all, per campaign), T_m, paired."""
    _plot_convergence_all(out / "convergence.png", campaigns)
    for c in campaigns:
        if c.finished:
            plot_convergence(c.evals, c.rounds, repro.settings[c.plan.name],
                             out / f"convergence_{c.plan.name}.png", c.plan.label)  # fmt: skip
    if cells:
        ev.write_plot(out / "mission_time.png", _stat_cells(cells, names))
    pairs, transfer = comparisons[("single", "average")], comparisons[("average", "independent")]
    _plot_paired(out / "paired.png", {"single − average": pairs, "MTGP − independent": transfer})
