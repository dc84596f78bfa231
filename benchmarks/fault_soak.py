"""Fault soak: the soak's scenario families, each mission with one random fault, against no fault.

Run: python benchmarks/fault_soak.py [--missions 300] [--out fault_soak.jsonl] [--families a,b]
     python benchmarks/fault_soak.py --summarise fault_soak.jsonl [--markdown]

Every mission of benchmarks/soak.py's families (mjswarm/scenario/encounters.py; seeds from 1000,
the soak's) is flown twice in this process, one after the other, on the QP planner in modelled
compute mode on the default compute profile: once with one fault drawn by ``random_fault`` from the
mission's seed and family (fault seed = mission seed × 6 + the family's index; the kind cycles
rotor, silent, frozen, sensor over the missions, so that every kind gets a quarter of them; drone,
time and the kind's fields are random), and once without it. Rows are
appended to ``--out`` as missions finish; a run that stops resumes from that file (the missions
it holds are not flown again), so it can be run in chunks (``--missions`` counts the whole run).

Prints per fault kind: missions, healthy drones at their goals, missions in which every healthy
drone arrived (success), collisions among healthy drones, missions with a contact with the faulty
drone, deadlocks, other failures, the worst separation among healthy drones and from the faulty
one, and the extra mission time of the healthy drones (their last arrival with the fault minus
the last arrival of the same drones without it, over the missions where both succeeded: mean,
median, max, the share of missions where it is > 0) and the mean delay of a healthy drone's own
arrival; ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

# `python benchmarks/fault_soak.py` puts this folder first on sys.path, where benchmarks/tuning.py
# would shadow the tuning package: drop it.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

from mjswarm.atomica.compute import DEFAULT_PROFILE
from mjswarm.mission import run_mission
from mjswarm.scenario.encounters import FAMILIES, draw, straight_time
from mjswarm.scenario.faults import FaultKind, random_fault

SEED0 = 1000  # the soak's seeds (benchmarks/soak.py)
KINDS = [k.value for k in FaultKind]  # rotor, silent, frozen, sensor
PLANNER = "qp"
WALL_LIMIT = 1800.0  # s per mission
OUTCOMES = ("arrived", "fell", "held", "flying", "not struck")  # the faulty drone's, by the end


def jobs(families: list[str], missions: int) -> list[dict]:
    """Seed by seed across families; the fault kind cycles over the jobs."""
    per = max(1, math.ceil(missions / len(families)))
    out = []
    for k in range(per):
        for fam in families:
            kind = KINDS[len(out) % len(KINDS)]
            fault_seed = (SEED0 + k) * len(FAMILIES) + sorted(FAMILIES).index(fam)
            out.append({"family": fam, "seed": SEED0 + k, "kind": kind, "fault_seed": fault_seed})
    return out[:missions]


def fly(job: dict) -> dict:
    """One row: the mission with its fault, and without."""
    sc = draw(job["family"], job["seed"]).with_options(
        planner=PLANNER, compute="modelled", compute_profile=DEFAULT_PROFILE
    )
    fault = random_fault(sc.starts, sc.goals, sc.limits.v_max, job["fault_seed"], job["kind"])
    t0 = time.monotonic()
    res = run_mission(sc.with_faults([fault]), wall_limit=WALL_LIMIT)
    t1 = time.monotonic()
    base = run_mission(sc, wall_limit=WALL_LIMIT)
    f = res.faults or {}
    flown = f.get("flown", [{}])[0]
    return {
        **job,
        "scenario": sc.name,
        "drones": sc.n_drones,
        "straight_time": straight_time(sc),
        "fault": fault.to_dict(),
        "struck": flown.get("struck"),
        "fault_outcome": flown.get("outcome"),
        "success": res.success,
        "reason": res.reason,
        "detail": res.detail[:200],
        "healthy": len(f.get("healthy", [])),
        "healthy_ids": f.get("healthy", []),
        "arrivals": list(res.arrival_times),
        "base_arrivals": list(base.arrival_times),
        "healthy_arrived": f.get("healthy_arrived"),
        "healthy_time": f.get("healthy_time"),
        "healthy_min_separation": f.get("healthy_min_separation"),
        "faulty_min_separation": f.get("faulty_min_separation"),
        "faulty_contacts": f.get("faulty_contacts"),
        "base_success": base.success,
        "base_reason": base.reason,
        "base_time": base.mission_time,
        "wall_s": t1 - t0,
        "base_wall_s": time.monotonic() - t1,
    }


def _worst(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return min(values) if values else None


def summarise(rows: list[dict]) -> list[dict]:
    """One row per fault kind (and one for all) of the mission rows."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups[r["kind"]].append(r)
        groups["all"].append(r)
    out = []
    for kind in [*KINDS, "all"]:
        rs = groups.get(kind, [])
        if not rs:
            continue
        both = [r for r in rs if r["success"] and r["base_success"] and r["healthy_time"]]
        extra = [r["healthy_time"] - max(r["base_arrivals"][i] for i in r["healthy_ids"])
                 for r in both]  # fmt: skip
        delays = [r["arrivals"][i] - r["base_arrivals"][i] for r in both for i in r["healthy_ids"]]
        coll = sum(r["reason"] == "collision" for r in rs)
        dead = sum(r["reason"] == "deadlock" for r in rs)
        out.append({
            "kind": kind,
            "missions": len(rs),
            "struck": sum(bool(r["struck"]) for r in rs),
            "healthy_at_goal": sum(r["healthy_arrived"] or 0 for r in rs),
            "healthy": sum(r["healthy"] for r in rs),
            "success": sum(r["success"] for r in rs),
            "healthy_collisions": coll,
            "faulty_contact_missions": sum((r["faulty_contacts"] or 0) > 0 for r in rs),
            "faulty_contacts": sum(r["faulty_contacts"] or 0 for r in rs),
            "deadlocks": dead,
            "other_failures": sum(not r["success"] for r in rs) - coll - dead,
            "outcomes": {o: sum(r["fault_outcome"] == o for r in rs) for o in OUTCOMES},
            "base_failures": sum(not r["base_success"] for r in rs),
            "healthy_min_separation": _worst([r["healthy_min_separation"] for r in rs]),
            "faulty_min_separation": _worst([r["faulty_min_separation"] for r in rs]),
            "extra_time_mean": statistics.fmean(extra) if extra else None,
            "extra_time_median": statistics.median(extra) if extra else None,
            "extra_time_max": max(extra) if extra else None,
            "delayed_share": sum(x > 1e-9 for x in extra) / len(extra) if extra else None,
            "drone_delay_mean": statistics.fmean(delays) if delays else None,
        })  # fmt: skip
    return out


def _f(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def table(summary: list[dict], markdown: bool = False) -> str:
    """The summary as a fixed-width or Markdown table."""
    head = ["fault", "missions", "healthy at goal", "success", "healthy-healthy coll.",
            "missions with faulty contact", "deadlocks", "other fail.",
            "faulty drone arrived/fell/held/flying", "min sep healthy (m)",
            "min sep to faulty (m)", "extra time mean / median / max (s)", "later",
            "delay per healthy drone (s)"]  # fmt: skip
    lines = []
    for s in summary:
        share = s["healthy_at_goal"] / s["healthy"] if s["healthy"] else math.nan
        lines.append([
            s["kind"], str(s["missions"]), f"{s['healthy_at_goal']}/{s['healthy']} ({share:.1%})",
            f"{s['success']}/{s['missions']}", str(s["healthy_collisions"]),
            str(s["faulty_contact_missions"]), str(s["deadlocks"]), str(s["other_failures"]),
            "/".join(str(s["outcomes"][o]) for o in OUTCOMES[:4]),
            _f(s["healthy_min_separation"], ".3f"),
            _f(s["faulty_min_separation"], ".3f"),
            f"{_f(s['extra_time_mean'], '+.2f')} / {_f(s['extra_time_median'], '+.2f')} / "
            f"{_f(s['extra_time_max'], '+.2f')}",
            _f(s["delayed_share"], ".0%"), _f(s["drone_delay_mean"], "+.3f"),
        ])  # fmt: skip
    if markdown:
        rows = [head, ["---"] * len(head), *lines]
        return "\n".join("| " + " | ".join(r) + " |" for r in rows)
    widths = [max(len(r[c]) for r in [head, *lines]) for c in range(len(head))]
    return "\n".join("  ".join(x.rjust(w) for x, w in zip(r, widths, strict=True))
                     for r in [head, *lines])  # fmt: skip


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=300, help="missions of the whole run")
    p.add_argument("--families", default=",".join(FAMILIES), help="families flown, a,b,...")
    p.add_argument("--out", type=Path, default=Path("fault_soak.jsonl"), help="rows (appended)")
    p.add_argument("--summarise", type=Path, metavar="JSONL", help="only the table of a rows file")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    args = p.parse_args()
    if args.summarise:
        rows = _read(args.summarise)
        summary = summarise(rows)
        print(table(summary, args.markdown))
        print(json.dumps({"benchmark": "fault_soak", "missions": len(rows), "kinds": summary}))
        return
    families = [f for f in args.families.split(",") if f]
    unknown = sorted(set(families) - set(FAMILIES))
    if unknown:
        p.error(f"unknown families {unknown}; expected some of {sorted(FAMILIES)}")
    rows = _read(args.out)
    done = {(r["family"], r["seed"]) for r in rows}
    todo = [j for j in jobs(families, args.missions) if (j["family"], j["seed"]) not in done]
    print(f"{len(rows)} missions in {args.out}, {len(todo)} to fly", file=sys.stderr)
    t0 = time.monotonic()
    with args.out.open("a") as out:
        for n, job in enumerate(todo, 1):
            row = fly(job)
            rows.append(row)
            out.write(json.dumps(row) + "\n")
            out.flush()
            if n % 10 == 0 or n == len(todo):
                el = time.monotonic() - t0
                print(f"  {n}/{len(todo)} missions, {el:.0f} s", file=sys.stderr, flush=True)
    summary = summarise(rows)
    print(table(summary, args.markdown))
    wall = sum(r["wall_s"] + r["base_wall_s"] for r in rows)
    print(f"{len(rows)} missions (each also flown without its fault); {wall:.0f} s of mission wall "
          f"clock in all, {time.monotonic() - t0:.0f} s in this run")  # fmt: skip
    print(json.dumps({"benchmark": "fault_soak", "missions": len(rows), "kinds": summary}))


if __name__ == "__main__":
    main()
