"""A campaign's convergence plot (PNG): best mission time so far per task, by evaluation and CPU."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tuning.campaign.settings import Settings
from tuning.campaign.store import StoredEval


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
