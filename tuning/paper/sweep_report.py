"""The compute sweep's report (``<out>.md``) and figure (``<out>/sweep.png``), from stored data.

Per onboard speed (:mod:`tuning.paper.sweep`), from that speed's study and evaluation databases:

- the tuned θ of each campaign: one θ for the average-type campaigns and random search; for the
  single-task campaign the mean over the base tasks (min–max in the figure, every task in a
  details section);
- single − average on the larger half of the evaluation's swarm sizes (8–12 drones at reduced and
  paper scale), paired over the same (size, scenario, trial), mean ± 95 % Student-t half-width
  (:func:`tuning.paper.report.paired_over`): one campaign's interval, with K ≥ 2 campaign seeds
  per speed the across-seed interval and verdict (:mod:`tuning.paper.replicates`);
- multi-task − independent: the average set of the multi-task GP against the one of independent
  GPs, paired the same way over every size;
- the success rate of the paper's Table 1 sets and the hand-tuned set over all their missions,
  and the mean T_m of the sets on the larger swarms (figure).

Nothing here is measured on the host, so rerunning on a finished sweep rewrites the same file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.compute import load_profile, resolve_profile
from mjswarm.atomica.params import parse_param_set
from mjswarm.errors import ConfigError
from tuning.paper import compare, plans, replicates
from tuning.paper import report as rp
from tuning.paper import reproduce as rr
from tuning.paper import sweep as sw
from tuning.paper.campaigns import CampaignData, load_campaigns
from tuning.paper.evalstore import StoredMission, read_meta
from tuning.paper.plans import large_sizes

THETA_KEYS = (("m", "m", "{:.0f}"), ("T", "T [s]", "{:.3f}"), ("delta_opt", "δ_opt [s]", "{:.3f}"))
FIXED = ("paper_average", "paper_single", "hand_tuned")  # sets whose success rate is tabled


@dataclass(frozen=True)
class Theta:
    """A campaign's tuned θ at one speed: the mean over its tasks, min and max, per task."""

    mean: dict[str, float]
    low: dict[str, float]
    high: dict[str, float]
    per_task: dict[int, dict[str, float]] | None  # single-task sets only


def theta_of(raw: dict[str, Any], name: str) -> Theta:
    """The θ of a stored set (its parameter-file dict)."""
    ps = parse_param_set(raw, name)
    per = None if ps.shared is not None else {t: p.as_dict() for t, p in ps.per_task.items()}
    thetas = [ps.shared.as_dict()] if per is None else list(per.values())
    pick = {k: [float(t[k]) for t in thetas] for k, _, _ in THETA_KEYS}
    return Theta({k: float(np.mean(v)) for k, v in pick.items()},
                 {k: min(v) for k, v in pick.items()}, {k: max(v) for k, v in pick.items()},
                 per)  # fmt: skip


@dataclass(frozen=True)
class SpeedData:
    """One speed of the sweep as stored."""

    speed: float
    complete: bool
    campaigns: list[CampaignData]
    thetas: dict[str, Theta]  # campaign name → θ (finished campaigns only)
    single_average: compare.Stat  # on the large sizes
    transfer: compare.Stat  # average − independent over every size
    success: dict[str, tuple[int, int]]  # set → (successful, flown)
    large_time: dict[str, compare.Stat]  # set → T_m on the large sizes
    single_average_seeds: replicates.Across  # across campaign seeds, on the large sizes
    transfer_seeds: replicates.Across  # across campaign seeds, over every size


def load_speed(repro: rr.Reproduction, speed: float) -> SpeedData:
    """What the report shows of one speed, from its databases."""
    campaigns = load_campaigns(repro, repro.seeds[0])
    missions: list[StoredMission] = repro.evaluation.missions()
    sets = repro.evaluation.sets()
    sizes = repro.scale.sizes
    large = large_sizes(sizes)
    keys = [p.key for p in plans.CAMPAIGNS]
    seeds = [s for s in repro.seeds
             if all(plans.seed_name(k, s) in sets for k in keys)]  # fmt: skip
    success = {}
    for name in FIXED:
        mine = [m for m in missions if m.set_name == name]
        success[name] = (sum(m.success for m in mine), len(mine))
    large_time = {}
    for name in sets:
        mine = [m for m in missions if m.set_name == name and m.size in large]
        large_time[name] = compare.stat([m.mission_time for m in mine if m.success], len(mine))
    return SpeedData(
        speed=speed,
        complete=sw.is_complete(repro),
        campaigns=campaigns,
        thetas={c.plan.name: theta_of(sets[c.plan.name], c.plan.name)
                for c in campaigns if c.plan.name in sets},  # fmt: skip
        single_average=compare.paired_over(missions, "single", "average", large),
        transfer=compare.paired_over(missions, "average", "independent", sizes),
        success=success,
        large_time=large_time,
        single_average_seeds=replicates.across(missions, "single", "average", seeds, keys, large),
        transfer_seeds=replicates.across(missions, "average", "independent", seeds, keys, sizes),
    )


def _rate(done: tuple[int, int]) -> str:
    ok, flown = done
    return f"{compare._percent(ok, flown)} ({ok}/{flown})" if flown else "not flown"


def _rows_theta(data: Sequence[SpeedData]) -> list[str]:
    lines = ["| speed | campaign | " + " | ".join(h for _, h, _ in THETA_KEYS) + " |",
             "|---:|---|---:|---:|---:|"]  # fmt: skip
    for d in data:
        for c in d.campaigns:
            th = d.thetas.get(c.plan.name)
            if th is None:
                cols = ["not finished", "", ""]
            else:  # a mean over tasks of m is not an integer
                cols = [f.format(th.mean[k]) for k, _, f in THETA_KEYS]
                cols[0] = f"{th.mean['m']:.1f}" if th.per_task else cols[0]
            label = c.plan.label + (" (mean over tasks)" if th and th.per_task else "")
            lines.append(f"| {sw.label(d.speed)} | {label} | " + " | ".join(cols) + " |")
    return lines


def span_text(large: Sequence[int]) -> str:
    """``8–12`` (or ``4`` for one size)."""
    return f"{min(large)}–{max(large)}" if len(large) > 1 else f"{large[0]}"


def _rows_per_task(data: Sequence[SpeedData]) -> list[str]:
    lines = ["| speed | task | " + " | ".join(h for _, h, _ in THETA_KEYS) + " |",
             "|---:|---:|---:|---:|---:|"]  # fmt: skip
    for d in data:
        th = d.thetas.get("single")
        for task, theta in sorted((th.per_task or {}).items()) if th else []:
            cols = [f.format(float(theta[k])) for k, _, f in THETA_KEYS]
            lines.append(f"| {sw.label(d.speed)} | {task} | " + " | ".join(cols) + " |")
    return lines


def _pair_cells(s: compare.Stat, seeds: replicates.Across, a: str, b: str) -> list[str]:
    return [compare._signed(s), f"{s.n}/{s.flown}", compare.one_campaign(s, a, b),
            _across_cell(seeds)]  # fmt: skip


def _across_cell(res: replicates.Across) -> str:
    """Across seeds: mean ± 95 % half-width over K seeds and the verdict (none with one seed)."""
    if res.n < 2:
        return "one seed: no verdict" if res.n else "—"
    tail = f", detectable ≥ {res.detectable:.2f}" if res.verdict == "no difference shown" else ""
    return f"{res.mean:+.2f} ± {res.half_width:.2f} (K = {res.n}): **{res.verdict}**{tail}"


def _rows_comparisons(data: Sequence[SpeedData], large: Sequence[int], labels: dict[str, str]
                      ) -> list[str]:  # fmt: skip
    cols = [f"single − average, {span_text(large)} drones [s]", "pairs", "seed 0's campaign",
            "across campaign seeds [s]", "multi-task − independent [s]", "pairs",
            "seed 0's campaign", "across campaign seeds [s]",
            *[f"success: {labels[n]}" for n in FIXED]]  # fmt: skip
    lines = ["| speed | " + " | ".join(cols) + " |",
             "|---:|" + "---:|---:|---|---|" * 2 + "---:|" * 3]  # fmt: skip
    for d in data:
        row = [sw.label(d.speed),
               *_pair_cells(d.single_average, d.single_average_seeds, "single", "average"),
               *_pair_cells(d.transfer, d.transfer_seeds, "multi-task", "independent"),
               *[_rate(d.success[n]) for n in FIXED]]  # fmt: skip
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _legend(ax: Any, size: int) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=size)


def plot_sweep(path: Path, data: Sequence[SpeedData], labels: dict[str, str], span: str) -> None:
    """The figure: tuned m, T, δ_opt, paired differences, success rates, large-swarm T_m."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5), sharex=True)
    speeds = np.array([d.speed for d in data])
    names = [c.plan.name for c in data[0].campaigns] if data else []
    for ax, (key, head, _) in zip(axes[0], THETA_KEYS, strict=True):
        for name in names:
            got = [(d.speed, d.thetas[name]) for d in data if name in d.thetas]
            if not got:
                continue
            x = np.array([s for s, _ in got])
            y = np.array([t.mean[key] for _, t in got])
            err = np.array([[y_ - t.low[key] for y_, (_, t) in zip(y, got, strict=True)],
                            [t.high[key] - y_ for y_, (_, t) in zip(y, got, strict=True)]])
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=labels.get(name, name))
        ax.set_ylabel(f"tuned {head}")
        ax.set_title("single-task: mean over tasks, bars min–max" if key == "m" else "",
                     fontsize=9)  # fmt: skip
    _legend(axes[0][0], 8)
    ax = axes[1][0]
    for i, (label, get) in enumerate(((f"single − average, {span} drones", "single_average"),
                                      ("multi-task − independent", "transfer"))):  # fmt: skip
        got = [(d.speed, getattr(d, get)) for d in data if getattr(d, get).mean is not None]
        x = np.array([s for s, _ in got]) * (1 + 0.03 * (i - 0.5))
        ax.errorbar(x, [s.mean for _, s in got], yerr=[s.ci95 or 0.0 for _, s in got],
                    marker="o", capsize=3, label=label)  # fmt: skip
    ax.axhline(0.0, color="grey", linewidth=0.8)
    ax.set_ylabel("paired difference of T_m [s] (95 % CI)")
    _legend(ax, 8)
    ax = axes[1][1]
    for name in FIXED:
        got = [(d.speed, d.success[name]) for d in data if d.success[name][1]]
        ax.plot([s for s, _ in got], [100 * ok / n for _, (ok, n) in got], marker="o",
                label=labels[name])  # fmt: skip
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(0, 105)
    _legend(ax, 8)
    ax = axes[1][2]
    for name in [*names, *FIXED]:
        got = [(d.speed, d.large_time[name]) for d in data
               if name in d.large_time and d.large_time[name].mean is not None]  # fmt: skip
        if got:
            ax.errorbar([s for s, _ in got], [s.mean for _, s in got],
                        yerr=[s.ci95 or 0.0 for _, s in got], marker="o", capsize=3,
                        label=labels.get(name, name))  # fmt: skip
    ax.set_ylabel(f"mean T_m, {span} drones [s] (95 % CI)")
    _legend(ax, 7)
    for ax in axes.flat:
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
        if len(speeds):
            ax.set_xticks(speeds, [sw.label(s) for s in speeds])
            ax.minorticks_off()
            ax.set_xlim(speeds.min() / 1.3, speeds.max() * 1.3)
    for ax in axes[1]:
        ax.set_xlabel("onboard speed (× the calibration machine)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_sweep_report(
    out: Path,
    speeds: Sequence[float],
    scale: str,
    confirm: int | None = None,
    seeds: tuple[int, ...] = plans.DEFAULT_SEEDS,
) -> Path:
    """Write ``<out>.md`` and ``<out>/sweep.png`` from the stored databases; the report path.

    ``confirm``: the sweep's ``--confirm`` (None: the scale's), which completeness depends on.
    ``seeds``: the campaign seeds of every speed.
    """
    data = []
    for speed in speeds:
        repro = sw.open_speed(out, speed, scale, confirm, seeds)
        try:
            data.append(load_speed(repro, speed))
        finally:
            repro.evaluation.close()
    sizes = plans.SCALES[scale].sizes
    large = large_sizes(sizes)
    span = span_text(large)
    labels = rp.set_labels(data[0].campaigns)
    plot_sweep(out / "sweep.png", data, labels, span)
    base = resolve_profile(sw.COEFFICIENTS_OF)
    done = sum(d.complete for d in data)
    speeds_text = ",".join(sw.label(s) for s in speeds)
    lines = [
        f"# Compute sweep: the reproduction at {len(speeds)} onboard speeds ({scale} scale)",
        "",
        f"Written by `python -m tuning.reproduce --sweep --out {rp._rel(out)} --scale {scale} "
        f"--speeds {speeds_text}` from the stored databases only ([{out.name}/]({out.name}/): "
        "one folder per speed, each a whole reproduction with its own report); rerunning the "
        "command continues the runs and rewrites this file.",
        "",
        "**Status: complete.**" if done == len(data) else
        f"**Status: partial** — {done} of {len(data)} speeds complete; the tables hold what is "
        "stored so far.",  # fmt: skip
        "",
        "Onboard speed: how many times faster than the calibration machine "
        f"({base.machine}) the modelled onboard computer is; the coefficients are the shared "
        f"calibration of the shipped profiles (calibrated {base.calibrated}), one profile per "
        f"speed in [{out.name}/profiles/]({out.name}/profiles/). For scale: Raspberry Pi 4 0.52, "
        "Jetson Orin Nano 0.64 (the default), Raspberry Pi 5 0.96, NUC 1.73, desktop 3 "
        "(`models/compute/`). Missions in the modelled compute mode: the same on any machine "
        "of the same CPU class.",
        "",
        "Per-speed reports: " + ", ".join(
            f"[{sw.label(s)}]({out.name}/{sw.speed_dir(out, s).name}.md)" for s in speeds) + ".",
        "",
        f"![compute sweep]({out.name}/sweep.png)",
        "",
        "## Tuned θ against onboard speed",
        "",
        "Each campaign's recommendation at campaign seed 0 as stored in its speed's evaluation "
        "(average-type campaigns and random search: one θ for every drone; single-task: the mean "
        "over the six base tasks, every task below); every seed's θ, mean ± SE over seeds, is in "
        "the speed's own report.",
        "",
        *_rows_theta(data),
        "",
        "## Comparisons against onboard speed",
        "",
        f"Paired differences of T_m on the same (size, scenario, trial), both successful, mean ± "
        f"95 % t half-width (pairs both succeeded / flown; negative: the first is faster): "
        f"single − average over {span} drones, multi-task − independent (the average approach's "
        f"sets) over every size ({', '.join(map(str, sizes))}), seed 0's campaign: one campaign's "
        "interval over its missions, no verdict. Across campaign seeds: the mean of the per-seed "
        "differences ± its 95 % t half-width over the K seeds of the speed and the verdict it "
        "supports (for \"no difference shown\", the difference K seeds detect with 80 % power). "
        "Success rate over every size of the paper's Table 1 sets and the hand-tuned set "
        "(successful / flown).",
        "",
        *_rows_comparisons(data, large, labels),
        "",
        "<details><summary>Single-task θ per base task and speed</summary>",
        "",
        *_rows_per_task(data),
        "",
        "</details>",
    ]
    path = plans.report_path(out)
    path.write_text("\n".join(lines) + "\n")
    return path


def stored_sweep(folder: Path) -> tuple[tuple[float, ...], str] | None:
    """The speeds and scale of the sweep stored in ``folder`` (None if it holds none).

    Speeds are those whose profile and evaluation database are stored; the scale is the one whose
    evaluation grid (sizes, scenarios, trials) the databases hold.
    """
    speeds = []
    for path in sorted((folder / "profiles").glob("speed-*.yaml")):
        try:
            speed = load_profile(path).speedup
        except ConfigError:
            continue
        if plans.evaluation_path(sw.speed_dir(folder, speed)).is_file():
            speeds.append(speed)
    if len(speeds) < sw.MIN_SPEEDS:
        return None
    meta = read_meta(plans.evaluation_path(sw.speed_dir(folder, speeds[0]))) or {}
    grid = (meta.get("sizes"), meta.get("scenarios"), meta.get("trials"))
    for name, scale in plans.SCALES.items():
        if grid == (list(scale.sizes), scale.scenarios, scale.trials):
            return tuple(sorted(speeds)), name
    return None


def section(report_out: Path) -> list[str]:
    """The sweep beside a reproduction's report: its figure and tables (none without a sweep).

    The sweep is the one in the folder ``sweep`` beside ``report_out`` (``docs/results`` →
    ``docs/sweep``, the sweep's default ``--out``), read from its databases.
    """
    folder = report_out.parent / sw.DEFAULT_OUT.name
    found = stored_sweep(folder)
    if found is None:
        return []
    speeds, scale = found
    data, counts = [], []  # a speed is complete when every set of its evaluation is flown
    for speed in speeds:
        seeds = plans.stored_seeds(sw.speed_dir(folder, speed))
        repro = sw.open_speed(folder, speed, scale, seeds=seeds)
        try:
            data.append(load_speed(repro, speed))
            sets = {*plans.FIXED_SETS, *(plan.name for plan in repro.plans)}
            flown = sum(m.set_name in sets for m in repro.evaluation.missions())
            counts.append((flown, sw.expected_missions(repro)))
        finally:
            repro.evaluation.close()
    large = large_sizes(plans.SCALES[scale].sizes)
    done = sum(flown == expected for flown, expected in counts)
    status = "complete" if done == len(data) else f"partial, {done} of {len(data)} speeds complete"
    return [
        "## The compute sweep",
        "",
        f"The whole pipeline at {scale} scale on {len(data)} onboard speeds from "
        f"{sw.label(speeds[0])}× to {sw.label(speeds[-1])}× the calibration machine "
        f"({status}; [{folder.name}.md]({folder.name}.md) has every table, "
        f"`python -m tuning.reproduce --sweep --out {rp._rel(folder)}` runs it). Figure and "
        "tables read from its databases.",
        "",
        f"![compute sweep]({folder.name}/sweep.png)",
        "",
        *_rows_comparisons(data, large, rp.set_labels(data[0].campaigns)),
        "",
        *_rows_theta(data),
    ]
