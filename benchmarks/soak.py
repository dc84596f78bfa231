"""Soak: hundreds of missions from hard scenario families the tests do not use, at default θ.

Run: python benchmarks/soak.py [--missions N] [--limit ipopt=N] [--workers W] [--measured N]
                               [--profile NAME|FILE] [--backends qp,socp] [--cases antipodal24]
     python benchmarks/soak.py --summarise soak.jsonl   (the table of a partial or finished run)

Families (mjswarm/scenario/encounters.py): random circles (2–24 drones, r 3–15 m), antipodal circles
(every path through the centre), random 3-D boxes (altitudes 0.5–3 m), swaps, rotations and
vertical encounters; and named single encounters (``encounters.CASES``: the 24-drone antipodal
swap on which Ipopt crashed), once per backend. Every mission flies with every backend (or those
of ``--backends``) in modelled compute mode on the
compute profile ``--profile`` (default: the shipped default onboard computer), plus a subset in
measured mode (this machine's CPU time), on the tuning executors. Prints per family,
backend and compute mode: missions, success, deadlocks, collisions, worst min separation and
mean T_m / straight-line time at v_max; ends with one JSON line.

Targets (issue): 0 collisions; deadlocks <= 1 % per family for the default backend; min
separation >= d_min − 5 cm.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

# `python benchmarks/soak.py` puts this folder first on sys.path, where benchmarks/tuning.py would
# shadow the tuning package: drop it.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

from mjswarm.atomica import BACKENDS
from mjswarm.atomica.compute import DEFAULT_PROFILE, resolve_profile
from mjswarm.atomica.params import PlannerLimits
from mjswarm.scenario.encounters import CASES, FAMILIES
from tuning.campaign.executor import make_executor
from tuning.campaign.objective import EvalSpec

SEED0 = 1000  # soak seeds start here (tests use seeds below)


def jobs(
    families: list[str], per_family: dict[str, int], measured: int, profile: str
) -> list[dict]:
    """Modelled jobs for every family, seed and backend; the first ``measured`` seeds measured.

    Measured jobs come first (they are the subset), then seed by seed across families.
    """
    out = []
    for backend, count in per_family.items():
        for k in range(min(measured, count)):
            for fam in families:
                out.append({"family": fam, "seed": SEED0 + k, "backend": backend,
                            "compute": "measured", "wall_limit": 1800.0,
                            "compute_profile": profile})  # fmt: skip
    for k in range(max(per_family.values())):
        for backend, count in per_family.items():
            if k < count:
                for fam in families:
                    out.append({"family": fam, "seed": SEED0 + k, "backend": backend,
                                "compute": "modelled", "wall_limit": 1800.0,
                                "compute_profile": profile})  # fmt: skip
    return out


def summarise(lines: list[dict]) -> list[dict]:
    """Print the table of mission rows by family, backend and compute mode; return its rows."""
    groups: dict[tuple, list] = defaultdict(list)
    for row in lines:
        groups[(row["family"], row["backend"], row["compute"])].append(row)
    rows = []
    print(f"{'family':<10} {'backend':<6} {'compute':<9} {'n':>4} {'succ':>5} {'dead':>5} "
          f"{'coll':>5} {'other':>5} {'min sep':>8} {'T/T0':>6}")  # fmt: skip
    for (fam, backend, compute), rs in sorted(groups.items()):
        seps = [r["min_separation"] for r in rs if r["min_separation"] is not None]
        ratios = [r["mission_time"] / r["straight_time"] for r in rs if r["success"]]
        n_ok = sum(r["success"] for r in rs)
        dead = sum(r["reason"] == "deadlock" for r in rs)
        coll = sum(r["reason"] == "collision" for r in rs)
        row = {
            "family": fam,
            "backend": backend,
            "compute": compute,
            "missions": len(rs),
            "success": n_ok,
            "deadlocks": dead,
            "collisions": coll,
            "min_separation": min(seps) if seps else None,
            "time_ratio": sum(ratios) / len(ratios) if ratios else None,
        }
        rows.append(row)
        sep = "-" if row["min_separation"] is None else f"{row['min_separation']:.3f}"
        ratio = "-" if row["time_ratio"] is None else f"{row['time_ratio']:.2f}"
        print(f"{fam:<10} {backend:<6} {compute:<9} {len(rs):>4} {n_ok:>5} {dead:>5} {coll:>5} "
              f"{len(rs) - n_ok - dead - coll:>5} {sep:>8} {ratio:>6}")  # fmt: skip
    others = [r for r in lines if not r["success"] and r["reason"] not in ("deadlock", "collision")]
    for r in others:
        print(f"  other failure: {r['scenario']} {r['backend']} {r['compute']}: {r['reason']}")
    return rows


def row_of(job: dict, rec) -> dict:
    """One mission's row from its job and evaluation record."""
    res = rec.result or {}
    return {
        **job,
        "status": rec.status,
        "success": rec.success,
        "reason": res.get("reason") if rec.result else rec.reason,
        "min_separation": res.get("min_separation"),
        "mission_time": res.get("mission_time"),
        "straight_time": res.get("straight_time"),
        "drones": res.get("n_drones"),
        "scenario": res.get("scenario"),
        "detours": res.get("detours"),
        "wall_s": rec.wall_s,
        "profile": res.get("compute_profile"),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=300, help="modelled missions per backend")
    p.add_argument("--limit", action="append", default=[], metavar="BACKEND=N",
                   help="fewer modelled missions for one backend (e.g. ipopt=60)")  # fmt: skip
    p.add_argument("--measured", type=int, default=2, help="measured-mode seeds per family")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--executor", default="local", choices=("inprocess", "local", "ray"))
    p.add_argument("--families", default=",".join(FAMILIES))
    p.add_argument("--backends", default=",".join(BACKENDS), help="planner backends, a,b,...")
    p.add_argument("--cases", default=",".join(CASES),
                   help="named encounters flown once per backend (seed 0), a,b,...")  # fmt: skip
    p.add_argument("--profile", default=DEFAULT_PROFILE, help="compute profile (modelled missions)")
    p.add_argument("--out", default="soak.jsonl", help="mission rows, appended as they finish")
    p.add_argument("--summarise", metavar="JSONL", help="only print the table of a rows file")
    args = p.parse_args()
    if args.summarise:
        with open(args.summarise) as fh:
            rows = summarise([json.loads(line) for line in fh if line.strip()])
        print(json.dumps({"benchmark": "soak", "rows": rows}))
        return
    families = args.families.split(",")
    backends = [b for b in args.backends.split(",") if b]
    cases = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(backends) - set(BACKENDS)) + sorted(set(cases) - set(CASES))
    if unknown:
        p.error(f"unknown backend(s) or case(s) {unknown}")
    per = {b: max(1, math.ceil(args.missions / len(families))) for b in backends}
    for item in args.limit:
        name, _, count = item.partition("=")
        per[name] = max(1, math.ceil(int(count) / len(families)))
    resolve_profile(args.profile)  # a bad name or file stops here, before anything flies
    todo = jobs(families, per, args.measured, args.profile)
    todo += [{"family": case, "seed": 0, "backend": b, "compute": "modelled",
              "wall_limit": 1800.0, "compute_profile": args.profile}
             for case in cases for b in per]  # fmt: skip
    specs = [
        EvalSpec(i, {"m": 4, "T": 1.5, "delta_opt": 0.1}, 0, j["seed"],
                 objective="mjswarm.mission.soak:fly", payload=j)
        for i, j in enumerate(todo)
    ]  # fmt: skip
    t0 = time.monotonic()
    lines: list[dict] = []
    out = open(args.out, "a")  # noqa: SIM115 - appended to as missions finish

    def done(rec) -> None:
        row = row_of(todo[rec.index], rec)
        lines.append(row)
        out.write(json.dumps(row) + "\n")
        out.flush()
        if len(lines) % 10 == 0 or len(lines) == len(specs):
            el = time.monotonic() - t0
            print(f"  {len(lines)}/{len(specs)} missions, {el:.0f} s", file=sys.stderr, flush=True)

    ex = make_executor(args.executor, args.workers)
    try:
        ex.run(specs, done)
    finally:
        ex.close()
        out.close()
    rows = summarise(lines)
    print(f"d_min {PlannerLimits().d_min} m; {len(specs)} missions in "
          f"{time.monotonic() - t0:.0f} s wall")  # fmt: skip
    print(json.dumps({"benchmark": "soak", "rows": rows}))


if __name__ == "__main__":
    main()
