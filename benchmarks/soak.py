"""Soak: hundreds of missions from hard scenario families the tests do not use, at default θ.

Run: python benchmarks/soak.py [--missions N] [--workers W] [--measured N] [--families a,b]

Families (mjswarm/encounters.py): random circles (2–24 drones, r 3–15 m), antipodal circles
(every path through the centre), random 3-D boxes (altitudes 0.5–3 m), swaps, rotations and
vertical encounters. Every mission flies with both backends in modelled compute mode, plus a
subset in measured mode (this machine's CPU time), on the tuning executors. Prints per family,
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

from mjswarm.atomica import BACKENDS
from mjswarm.encounters import FAMILIES
from mjswarm.params import PlannerLimits
from tuning.executor import make_executor
from tuning.objective import EvalSpec

SEED0 = 1000  # soak seeds start here (tests use seeds below)


def jobs(families: list[str], per_family: int, measured: int) -> list[dict]:
    """Modelled jobs for every family, seed and backend; the first ``measured`` seeds measured."""
    out = []
    for fam in families:
        for k in range(per_family):
            for backend in BACKENDS:
                base = {"family": fam, "seed": SEED0 + k, "backend": backend, "wall_limit": 900.0}
                out.append({**base, "compute": "modelled"})
                if k < measured:
                    out.append({**base, "compute": "measured"})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=300, help="modelled missions per backend")
    p.add_argument("--measured", type=int, default=2, help="measured-mode seeds per family")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--executor", default="local", choices=("inprocess", "local", "ray"))
    p.add_argument("--families", default=",".join(FAMILIES))
    p.add_argument("--out", help="write every mission's row as JSON lines here")
    args = p.parse_args()
    families = args.families.split(",")
    per_family = max(1, math.ceil(args.missions / len(families)))
    todo = jobs(families, per_family, args.measured)
    specs = [
        EvalSpec(i, {"m": 4, "T": 1.5, "delta_opt": 0.1}, 0, j["seed"],
                 objective="mjswarm.encounters:fly", payload=j)
        for i, j in enumerate(todo)
    ]  # fmt: skip
    t0 = time.monotonic()
    done = [0]

    def progress(rec) -> None:
        done[0] += 1
        if done[0] % 20 == 0 or done[0] == len(specs):
            el = time.monotonic() - t0
            print(f"  {done[0]}/{len(specs)} missions, {el:.0f} s", file=sys.stderr, flush=True)

    ex = make_executor(args.executor, args.workers)
    try:
        records = ex.run(specs, progress)
    finally:
        ex.close()
    d_min = PlannerLimits().d_min
    groups: dict[tuple, list] = defaultdict(list)
    lines = []
    for job, rec in zip(todo, records, strict=True):
        res = rec.result or {}
        row = {
            **job,
            "status": rec.status,
            "success": rec.success,
            "reason": res.get("reason") if rec.result else rec.reason,
            "min_separation": res.get("min_separation"),
            "mission_time": res.get("mission_time"),
            "straight_time": res.get("straight_time"),
            "drones": res.get("n_drones"),
            "scenario": res.get("scenario"),
        }
        lines.append(row)
        groups[(job["family"], job["backend"], job["compute"])].append(row)
    if args.out:
        with open(args.out, "w") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in lines)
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
    print(f"d_min {d_min} m; {len(specs)} missions in {time.monotonic() - t0:.0f} s wall")
    print(json.dumps({"benchmark": "soak", "rows": rows}))


if __name__ == "__main__":
    main()
