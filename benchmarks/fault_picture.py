"""The docs' picture of a rotor fault in a 12-drone circle, drawn from the mission's .rrd file.

Run: python benchmarks/fault_picture.py [--rrd recordings/circle12-rotor-fault.rrd]
                                        [--png docs/fault-rotor-circle12.png]

Flies ``scenarios/circle12.yaml`` with drone 0's rotor 2 dead (k = 0) at 2.0 s, writes the Rerun
recording, then reads it back (``rerun.dataframe``-free: ``RrdReader`` chunks) and draws the
flown paths seen from above and the altitudes over time, the faulty drone in red from the moment
of its fault (the time of its mark in the recording). Prints the outcome and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from rerun.chunk import RrdReader

from mjswarm.mission import run_mission
from mjswarm.review.record import drone_entity
from mjswarm.scenario import load_scenario
from mjswarm.scenario.faults import parse_faults
from mjswarm.scenario.schema import SCENARIO_DIR

FAULT = {"drone": 0, "kind": "rotor", "at": 2.0, "rotor": 2, "k": 0.0}


def temporal(path: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(sim_time s, values) of every temporal row of ``entity``'s ``component``, by time."""
    times, values = [], []
    for chunk in RrdReader(path).stream().filter(content=entity, is_static=False).to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path != entity or component not in batch.schema.names:
            continue
        times.append(batch.column("sim_time").cast("int64").to_numpy() * 1e-9)
        values += batch.column(component).to_pylist()
    if not times:
        return np.zeros(0), []
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    return t[order], [values[j] for j in order]


def draw(rrd: Path, png: Path, n: int) -> dict:
    """Draw the picture from ``rrd`` (n drones); the fault's drone, time and where it ended."""
    marks = {}
    for i in range(n):
        t, labels = temporal(rrd, f"/world/drones/{drone_entity(i)}/fault", "Ellipsoids3D:labels")
        if len(t):
            marks[i] = (float(t[0]), str(labels[0][0]))
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.2))
    end = None
    for i in range(n):
        t, rows = temporal(rrd, f"/world/drones/{drone_entity(i)}", "Transform3D:translation")
        pos = np.array([r[0] for r in rows])
        if i in marks:
            t_f = marks[i][0]
            before, after = t <= t_f, t >= t_f
            top.plot(pos[before, 0], pos[before, 1], color="0.55", lw=1)
            top.plot(pos[after, 0], pos[after, 1], color="red", lw=2.2, label=marks[i][1])
            top.plot(*pos[-1, :2], "x", color="red", ms=12, mew=3)
            side.plot(t, pos[:, 2], color="red", lw=2.2, label=f"{drone_entity(i)} ({marks[i][1]})")
            side.axvline(t_f, color="red", ls=":", lw=1)
            end = pos[-1].tolist()
        else:
            top.plot(pos[:, 0], pos[:, 1], color="tab:blue", lw=1, alpha=0.8)
            side.plot(t, pos[:, 2], color="tab:blue", lw=1, alpha=0.6)
    top.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="flown paths, seen from above")
    side.set(xlabel="sim time (s)", ylabel="altitude (m)", title="altitude (healthy drones blue)")
    top.legend(loc="upper right")
    side.legend(loc="center right")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return {"marks": marks, "faulty_end": end}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rrd", type=Path, default=Path("recordings/circle12-rotor-fault.rrd"))
    p.add_argument("--png", type=Path, default=Path("docs/fault-rotor-circle12.png"))
    args = p.parse_args()
    sc = load_scenario(SCENARIO_DIR / "circle12.yaml")
    sc = sc.with_faults(parse_faults([FAULT], "fault_picture", sc.n_drones))
    res = run_mission(sc, record_path=args.rrd)
    drawn = draw(args.rrd, args.png, sc.n_drones)
    f = res.faults or {}
    print(f"{res.scenario}: success {res.success}, {res.detail}", file=sys.stderr)
    print(json.dumps({"benchmark": "fault_picture", "rrd": str(args.rrd), "png": str(args.png),
                      "success": res.success, "mission_time": res.mission_time,
                      "fault": f.get("flown"), "faulty_contacts": f.get("faulty_contacts"),
                      "healthy_min_separation": f.get("healthy_min_separation"),
                      "faulty_end": drawn["faulty_end"]}))  # fmt: skip


if __name__ == "__main__":
    main()
