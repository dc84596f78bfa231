"""Bit-identity of missions across a speed change: 16 outcomes flown, written or compared.

Missions: base tasks 0–5, circle12 and a 24-drone circle (r 10 m, seed 7), each in modelled
compute mode (the default) and in deterministic mode (6 CCP iterations per replan), with the
scenario's planner. Every mission's ``MissionResult.outcome()`` (the flight without the host
measurements) is written with --write, or compared with --check against a file written by a
previous run (e.g. of the code before a speed change, from its own worktree): a change that only
makes the host faster must leave every outcome identical, bit for bit.

Run: python -P benchmarks/identity.py   (fly them and print each outcome; nothing compared)
     PYTHONPATH=<old tree> python -P benchmarks/identity.py --write before.json
     PYTHONPATH=<new tree> python -P benchmarks/identity.py --check before.json
     [--only task0,circle12] restricts the missions (scenario names as in the file).
     [--workers N] flies them with N planning processes (``simulation.workers``): compared
     with a file written with one, the parallel loop against the serial one.
     PYTHONPATH=<new tree> python -P benchmarks/identity.py --drift [FILE]
     the drift of a numeric change against a stored baseline (default
     benchmarks/identity_baseline.json, written with --write FILE from the tree before the
     change): per mission, whether success flipped, and how far T_m (s) and the minimum
     separation (m) moved; rebaseline with --write benchmarks/identity_baseline.json.
Last line: {"benchmark": "identity", "identical": k, "total": n, "different": [...]}; with
--drift: {"benchmark": "identity", "drift": {...per mission...}, "flips": [...], "total": n,
"max_abs_dT_m": s, "max_abs_dsep": m}.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mjswarm.mission import run_mission
from mjswarm.scenario import Scenario, base_task, circle_scenario, load_scenario
from mjswarm.scenario.schema import SCENARIO_DIR

BASELINE = Path(__file__).resolve().parent / "identity_baseline.json"  # the --drift default
DETERMINISTIC = 6  # CCP iterations per replan in the deterministic missions
CIRCLE24_SEED = 7  # seed of the 24-drone circle


def missions() -> dict[str, Scenario]:
    """The 16 scenarios by name: ``<scenario>/<mode>``, mode "modelled" or "det6"."""
    scenes = [base_task(k) for k in range(6)]
    scenes.append(load_scenario(SCENARIO_DIR / "circle12.yaml"))
    scenes.append(circle_scenario(24, radius=10.0, seed=CIRCLE24_SEED))
    out: dict[str, Scenario] = {}
    for sc in scenes:
        out[f"{sc.name}/modelled"] = sc
        out[f"{sc.name}/det6"] = sc.with_options(deterministic_iterations=DETERMINISTIC)
    return out


def first_difference(a: object, b: object, path: str = "") -> str:
    """Where two JSON values first differ (a dotted path), "" if they are equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k} (missing)"
            where = first_difference(a[k], b[k], f"{path}.{k}")
            if where:
                return where
        return ""
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path} (length {len(a)} vs {len(b)})"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            where = first_difference(x, y, f"{path}[{i}]")
            if where:
                return where
        return ""
    return "" if a == b else f"{path}: {a!r} vs {b!r}"


def drift(before: dict | None, now: dict) -> dict:
    """How one mission's outcome moved from ``before`` (None: not in the baseline) to ``now``.

    Returns success before and now, ``flip`` (success changed or the mission is new), and the
    changes of T_m (s; None unless both succeeded) and of the minimum separation (m; None for
    one drone).
    """
    if before is None:
        return {"success_before": None, "success": now["success"], "flip": True,
                "dT_m": None, "dsep": None}  # fmt: skip
    both = before["success"] and now["success"]
    seps = before["min_separation"], now["min_separation"]  # None: one drone (no pair)
    return {
        "success_before": before["success"],
        "success": now["success"],
        "flip": before["success"] != now["success"],
        "dT_m": now["mission_time"] - before["mission_time"] if both else None,
        "dsep": None if None in seps else seps[1] - seps[0],
    }


def drift_summary(rows: dict[str, dict]) -> dict:
    """The flips and the largest |ΔT_m| and |Δ separation| over the missions' drift rows."""
    dts = [abs(r["dT_m"]) for r in rows.values() if r["dT_m"] is not None]
    dseps = [abs(r["dsep"]) for r in rows.values() if r["dsep"] is not None]
    return {
        "flips": [name for name, r in rows.items() if r["flip"]],
        "total": len(rows),
        "max_abs_dT_m": max(dts, default=0.0),
        "max_abs_dsep": max(dseps, default=0.0),
    }


def main(
    flights: dict[str, Scenario] | None = None,
    benchmark: str = "identity",
    description: str = __doc__,
) -> None:
    """Fly ``flights`` (default: :func:`missions`); write or compare their outcomes."""
    parser = argparse.ArgumentParser(description=description.splitlines()[0])
    mode = parser.add_mutually_exclusive_group()  # neither: fly and print the outcomes only
    mode.add_argument("--write", type=Path, help="write the outcomes to this JSON file")
    mode.add_argument("--check", type=Path, help="compare the outcomes with this JSON file")
    mode.add_argument("--drift", type=Path, nargs="?", const=BASELINE,
                      help=f"success flips, T_m and separation drift against a baseline "
                           f"(default {BASELINE.name})")  # fmt: skip
    parser.add_argument("--only", default="", help="comma-separated scenario names to fly")
    parser.add_argument("--workers", type=int, default=1, help="planning processes per mission")
    args = parser.parse_args()
    only = {s for s in args.only.split(",") if s}
    against = args.check or args.drift
    ref = json.loads(against.read_text()) if against else {}
    rows: dict[str, dict] = {}
    outcomes: dict[str, dict] = {}
    different: list[str] = []
    for name, sc in (missions() if flights is None else flights).items():
        if only and name.split("/")[0] not in only:
            continue
        t0 = time.monotonic()
        # JSON round trip: the comparison sees exactly what the file holds (floats by repr).
        if args.workers != 1:
            sc = sc.with_options(workers=args.workers)
        out = json.loads(json.dumps(run_mission(sc).outcome()))
        outcomes[name] = out
        verdict = ""
        if args.check:
            where = first_difference(ref.get(name), out)
            verdict = "identical" if not where else f"DIFFERENT at {where}"
            if where:
                different.append(name)
        if args.drift:
            rows[name] = row = drift(ref.get(name), out)
            moved = "" if row["dT_m"] is None else f"ΔT_m {row['dT_m']:+.4f} s "
            sep = "" if row["dsep"] is None else f"Δsep {row['dsep']:+.4f} m"
            verdict = ("FLIP " if row["flip"] else "") + moved + sep
        print(
            f"{name:>20} {out['reason'] or 'success':>9} iters {out['ccp_iterations']:>5} "
            f"{time.monotonic() - t0:7.1f} s wall  {verdict}",
            flush=True,
        )
    if args.write:
        args.write.write_text(json.dumps(outcomes, indent=1, sort_keys=True))
    if args.drift:
        print(json.dumps({"benchmark": benchmark, "drift": rows, **drift_summary(rows)}))
        return
    total = len(outcomes)
    identical = total - len(different) if args.check else None
    summary = {"identical": identical, "total": total, "different": different}
    print(json.dumps({"benchmark": benchmark, **summary}))


if __name__ == "__main__":
    main()
