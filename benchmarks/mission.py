"""Cost of whole missions: base task 5 and a 12-drone circle (r = 10 m) at the default θ.

Run: python benchmarks/mission.py [--record]

Prints wall and CPU seconds, replans and CCP iterations per mission (budget mode: each replan may
use δ_opt of thread CPU time), then one JSON line. With --record, the recording's cost is measured
on a pair of identical missions (deterministic planner mode, so that both fly exactly the same):
one with a Rerun recording and one without; the extra wall time and the file size are reported.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from mjswarm.mission import run_mission
from mjswarm.params import DEFAULT_PARAMS
from mjswarm.scenario import Scenario, base_task, circle_scenario

DETERMINISTIC = 6  # CCP iterations per replan in the recording-overhead pair


def fly(sc: Scenario, record: Path | None = None) -> dict:
    """One mission; returns its row of the table."""
    cpu0 = time.process_time()
    res = run_mission(sc, DEFAULT_PARAMS, record_path=record)
    cpu = time.process_time() - cpu0
    return {
        "scenario": sc.name,
        "drones": sc.n_drones,
        "success": res.success,
        "reason": res.reason,
        "mission_time": res.mission_time,
        "wall_s": round(res.wall_time, 3),
        "cpu_s": round(cpu, 3),
        "planner_cpu_s": round(res.cpu_time, 3),
        "replans": res.replans,
        "ccp_iterations": res.ccp_iterations,
        "rejected_plans": res.rejected_plans,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", action="store_true", help="also measure recording overhead")
    args = parser.parse_args()
    scenarios = [base_task(5), circle_scenario(12, radius=10.0, seed=0)]
    rows = []
    print(f"{'scenario':<18} {'N':>3} {'ok':>5} {'T_m[s]':>7} {'wall[s]':>8} {'cpu[s]':>7} "
          f"{'replans':>8} {'CCP it':>7} {'rec. overhead':>14}")  # fmt: skip
    for sc in scenarios:
        row = fly(sc)
        if args.record:
            det = sc.with_options(deterministic_iterations=DETERMINISTIC)
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "bench.rrd"
                plain, rec = fly(det), fly(det, path)
                row["overhead_pair_wall_s"] = [plain["wall_s"], rec["wall_s"]]
                row["record_overhead"] = round(rec["wall_s"] / plain["wall_s"] - 1.0, 4)
                row["file_bytes"] = path.stat().st_size
        rows.append(row)
        tm = "—" if row["mission_time"] is None else f"{row['mission_time']:.2f}"
        over = f"{100 * row['record_overhead']:.1f} %" if "record_overhead" in row else "—"
        print(f"{row['scenario']:<18} {row['drones']:>3} {str(row['success']):>5} {tm:>7} "
              f"{row['wall_s']:>8.2f} {row['cpu_s']:>7.2f} {row['replans']:>8} "
              f"{row['ccp_iterations']:>7} {over:>14}")  # fmt: skip
    print(json.dumps({"benchmark": "mission", "rows": rows}))


if __name__ == "__main__":
    main()
