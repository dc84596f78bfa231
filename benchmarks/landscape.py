"""The tuning landscape per onboard computer: the six base tasks over a fixed θ grid.

Run: python benchmarks/landscape.py [--profiles pi4,orin-nano,...] [--scales 1,0.3]
                                    [--backend qp] [--workers 2] [--out rows.jsonl]

Whether the paper's trade-off exists depends on the onboard computer (DESIGN §6.1): on a fast one
every θ succeeds and δ_opt only adds latency; on a slow one a small budget starves the planner
and some θ deadlock. This flies base tasks 0–5 at every θ of a fixed grid (m ∈ {3, 5, 7} ×
T ∈ {0.6, 1.0, 1.5} s × δ_opt ∈ {0.01, 0.04, 0.1, 0.2} s; modelled compute, seed 0) for each
profile and compute scale, and reports per (profile, scale):

- ``failed_missions`` and the θ that fail some task,
- ``budget_benefit_s``: over (m, T), the largest mean T_m at the smallest δ_opt minus the best
  mean T_m over δ_opt (``null`` where at some (m, T) the smallest δ_opt fails a task that a
  larger one flies: the budget then decides success, more than any time); the largest gain among
  the (m, T) where the smallest flies is ``budget_gain_max_s`` either way,
- ``best``: the θ of the lowest mean T_m among θ that succeed on every task, and
  ``best_on_bound``: which of its coordinates lie on the grid's bounds.

Mission outcomes are modelled-compute results: the same on any machine. Prints a table per row
and one JSON line per (profile, scale), the last line a JSON list of all rows.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing
import statistics
import sys
import time
from pathlib import Path

from mjswarm.atomica.compute import shipped_profiles
from mjswarm.atomica.params import DEFAULT_BACKEND, N_BASE_TASKS

GRID_M = (3, 5, 7)
GRID_T = (0.6, 1.0, 1.5)  # s
GRID_DELTA = (0.01, 0.04, 0.1, 0.2)  # s


def thetas() -> list[tuple[int, float, float]]:
    """The fixed grid of θ = (m, T, δ_opt)."""
    return list(itertools.product(GRID_M, GRID_T, GRID_DELTA))


def fly(job: tuple[str, float, str, int, int, float, float]) -> dict:
    """One base-task mission of the grid; its row (a failure is a row, never an exception)."""
    from mjswarm.atomica.params import PlannerParams
    from mjswarm.mission import run_mission
    from mjswarm.scenario import base_task

    profile, scale, backend, task, m, T, delta = job
    sc = base_task(task).with_options(
        compute_profile=profile, compute_scale=scale, planner=backend, seed=0
    )
    res = run_mission(sc, PlannerParams(m, T, delta))
    return {"profile": profile, "scale": scale, "backend": backend, "task": task, "m": m, "T": T,
            "delta_opt": delta,
            "success": res.success, "reason": res.reason, "mission_time": res.mission_time,
            "starvation": res.starvation, "replans": res.replans,
            "wall_s": res.wall_time}  # fmt: skip


def _key(row: dict) -> tuple:
    return (row["profile"], row["scale"], row.get("backend", DEFAULT_BACKEND), row["task"],
            row["m"], row["T"], row["delta_opt"])  # fmt: skip


def summarise(rows: list[dict]) -> dict:
    """The landscape row of one (profile, scale) from its mission rows."""
    by_theta: dict[tuple, list[dict]] = {}
    for r in rows:
        by_theta.setdefault((r["m"], r["T"], r["delta_opt"]), []).append(r)
    ok = {th: all(r["success"] for r in rs) for th, rs in by_theta.items()}
    mean = {
        th: statistics.fmean(r["mission_time"] for r in rs) if ok[th] else None
        for th, rs in by_theta.items()
    }
    smallest = min(GRID_DELTA)
    gain_max, gain_at, decides = 0.0, None, []
    for m, T in itertools.product(GRID_M, GRID_T):
        flown = [mean[(m, T, d)] for d in GRID_DELTA if mean.get((m, T, d)) is not None]
        if not flown:
            continue
        first = mean.get((m, T, smallest))
        if first is None:  # the smallest budget fails where a larger one succeeds
            decides.append({"m": m, "T": T})
        elif first - min(flown) > gain_max:
            gain_max, gain_at = first - min(flown), {"m": m, "T": T}
    good = {th: t for th, t in mean.items() if t is not None}
    best = min(good, key=good.get) if good else None
    on_bound = []
    if best is not None:
        for name, value, grid in zip(("m", "T", "delta_opt"), best, (GRID_M, GRID_T, GRID_DELTA),
                                     strict=True):  # fmt: skip
            if value in (min(grid), max(grid)):
                on_bound.append(name)
    return {
        "profile": rows[0]["profile"],
        "scale": rows[0]["scale"],
        "thetas": len(by_theta),
        "thetas_failing": sorted([list(th) for th, good_ in ok.items() if not good_]),
        "failed_missions": sum(not r["success"] for r in rows),
        "failure_reasons": sorted({r["reason"] for r in rows if not r["success"]}),
        "budget_benefit_s": None if decides else round(gain_max, 3),
        "budget_gain_max_s": round(gain_max, 3),  # among (m, T) where the smallest δ_opt flies
        "budget_gain_at": gain_at,
        "budget_decides_success_at": decides,  # (m, T) where only a larger δ_opt succeeds
        "best": None if best is None else {"m": best[0], "T": best[1], "delta_opt": best[2],
                                           "mean_T_m": round(good[best], 3)},  # fmt: skip
        "best_on_bound": on_bound,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profiles", default=",".join(shipped_profiles()),
                        help="comma-separated profile names or files (default: every shipped)")
    parser.add_argument("--scales", default="1", help="comma-separated compute scales")
    parser.add_argument("--backend", default=DEFAULT_BACKEND, help="planner backend (qp, ipopt)")
    parser.add_argument("--tasks", default=",".join(map(str, range(N_BASE_TASKS))))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="also append every mission row to this JSONL; "
                        "rows already in it are not flown again (a killed run resumes)")
    args = parser.parse_args()
    profiles = [p for p in args.profiles.split(",") if p]
    scales = [float(s) for s in args.scales.split(",") if s]
    tasks = [int(t) for t in args.tasks.split(",") if t]
    jobs = [(p, s, args.backend, t, *th) for p in profiles for s in scales
            for th in thetas() for t in tasks]  # fmt: skip
    t0 = time.monotonic()
    ctx = multiprocessing.get_context("fork")
    rows: list[dict] = []
    if args.out and args.out.exists():
        stored = [json.loads(line) for line in args.out.read_text().splitlines() if line.strip()]
        wanted = set(jobs)  # a job is its row's key: (profile, scale, backend, task, m, T, δ)
        rows = list({_key(r): r for r in stored if _key(r) in wanted}.values())
        have = {_key(r) for r in rows}
        jobs = [j for j in jobs if j not in have]
    with ctx.Pool(args.workers) as pool:
        for k, row in enumerate(pool.imap(fly, jobs), 1):
            rows.append(row)
            if args.out:
                with args.out.open("a") as fh:
                    fh.write(json.dumps(row) + "\n")
            if k % 36 == 0:
                print(f"  {k}/{len(jobs)} missions, {time.monotonic() - t0:.0f} s",
                      file=sys.stderr, flush=True)  # fmt: skip
    out = []
    print(f"{'profile':<12} {'scale':>6} {'failed':>7} {'θ failing':>10} {'budget pays':>12} "
          f"{'best θ (m, T, δ)':>22} {'mean T_m':>9} {'on bound':>12}")  # fmt: skip
    for p, s in itertools.product(profiles, scales):
        summary = summarise([r for r in rows if r["profile"] == p and r["scale"] == s])
        out.append(summary)
        b = summary["best"]
        best = "-" if b is None else f"{b['m']}, {b['T']}, {b['delta_opt']}"
        pays = f"{summary['budget_gain_max_s']:.3f} s"
        if summary["budget_decides_success_at"]:
            pays += f" +{len(summary['budget_decides_success_at'])}✗→✓"
        print(f"{p:<12} {s:>6g} {summary['failed_missions']:>7} "
              f"{len(summary['thetas_failing']):>5}/{summary['thetas']:<4} {pays:>12} {best:>22} "
              f"{'-' if b is None else b['mean_T_m']:>9} "
              f"{','.join(summary['best_on_bound']) or 'none':>12}")  # fmt: skip
    wall = time.monotonic() - t0
    print(f"{len(jobs)} missions flown in {wall:.0f} s wall on {args.workers} workers "
          f"({len(rows) - len(jobs)} rows from --out)")  # fmt: skip
    for row in out:
        print(json.dumps(row))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
