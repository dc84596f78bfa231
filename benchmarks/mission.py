"""Cost of whole missions: base task 5 and circles of 12, 24 and 48 drones at the default θ.

Circles: seed 7, radius 10 m, widened to 0.4 m per drone past 25 drones so that they fit
(48 drones: 19.2 m).

Run: python -P benchmarks/mission.py [--baseline TREE] [--sizes 12,24,48] [--record]
         [--workers 1,2] [--repeat 3] [--planner socp]

Missions are flown in a child process (one at a time) with two host measurements added around
it: physics (``Swarm.step``: controller and one ``mj_step``) and solver calls (every CasADi
``Function`` call: DAQP, Ipopt; and Clarabel's set-up and solve). Per mission it prints
wall/sim (wall seconds per simulated second; < 1 is faster than real time) and the host-cost
ratio = mission wall time / (physics + solver time): what the mission loop, the planner's glue
and the monitors cost on top of the two parts that cannot be avoided. With --baseline TREE (a
checkout of the old code, e.g. a git worktree), the same missions are flown on it too in the
same run, and both rows are printed side by side. The last line is one JSON object.

With --workers 1,2 (``simulation.workers``: processes planning the replans due at one instant),
each mission of the new code is flown once per worker count; the rows with more than one worker
give wall/sim, the speed-up over one worker and whether the outcome is bit-identical to it (the
solver calls of worker processes are not timed, so they have no host cost). --repeat R flies each
mission R times per worker count, alternating (1, 2, 1, 2, ...) in one process, and shows the
median: the machine's speed drifts by up to 2x over minutes here.

With --planner NAME the new code flies that planner backend (the baseline flies its default).

With --record, the recording's cost is measured on a pair of identical missions (deterministic
planner mode): one with a Rerun recording and one without; the extra wall time is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

CIRCLE_SEED = 7  # seed of the circle scenarios


def circle_radius(n: int) -> float:
    """Radius (m) of the n-drone benchmark circle: 10 m, or 0.4 m per drone if that is more."""
    return max(10.0, 0.4 * n)


DETERMINISTIC = 6  # CCP iterations per replan in the recording-overhead pair


def _timed(owner: object, name: str, acc: list[float]) -> None:
    """Wrap ``owner.name`` so that its calls add their wall seconds to ``acc[0]``."""
    inner = getattr(owner, name)

    def wrapper(*args: object, **kwargs: object) -> object:
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            acc[0] += time.perf_counter() - t0

    setattr(owner, name, wrapper)


def _time_clarabel(acc: list[float]) -> None:
    """Time Clarabel's set-up and solve inside the socp backend (where the code has it)."""
    try:
        import clarabel  # noqa: PLC0415

        from mjswarm.atomica import socp  # noqa: PLC0415
    except ImportError:
        return
    real = clarabel.DefaultSolver

    class Timed:
        def __init__(self, *args: object) -> None:
            t0 = time.perf_counter()
            self._solver = real(*args)
            acc[0] += time.perf_counter() - t0

        def solve(self) -> object:
            t0 = time.perf_counter()
            try:
                return self._solver.solve()
            finally:
                acc[0] += time.perf_counter() - t0

    shim = types.SimpleNamespace(**{k: getattr(clarabel, k) for k in dir(clarabel)})
    shim.DefaultSolver = Timed
    socp.clarabel = shim


def child(
    names: list[str], record: bool, workers: list[int], repeat: int, planner: str | None
) -> None:
    """Fly the missions in this process; one JSON line per flight on stdout.

    Each mission is flown ``repeat`` times with every worker count in turn (1, 2, 1, 2, ...), so
    that a drift of the machine's speed falls on every worker count alike.
    """
    import casadi  # noqa: PLC0415 - only the child measures

    try:  # the layout by concept; a baseline tree may be older
        from mjswarm.atomica.params import DEFAULT_PARAMS  # noqa: PLC0415
        from mjswarm.flight import sim  # noqa: PLC0415
    except ImportError:
        from mjswarm.params import DEFAULT_PARAMS  # noqa: PLC0415

        from mjswarm import sim  # noqa: PLC0415
    from mjswarm.mission import run_mission  # noqa: PLC0415
    from mjswarm.scenario import base_task, circle_scenario  # noqa: PLC0415

    def options(sc, w: int):  # the workers option, where the code has it (a baseline may not)
        sc = sc if planner is None else sc.with_options(planner=planner)
        return sc if w == 1 else sc.with_options(workers=w)

    physics, solver = [0.0], [0.0]
    _timed(sim.Swarm, "step", physics)
    _timed(casadi.Function, "__call__", solver)
    _time_clarabel(solver)
    for w in workers:  # warm-up: numba, solver shapes, the pool's processes
        run_mission(options(base_task(2), w), DEFAULT_PARAMS)
    for name in names:
        n = 0 if name == "task5" else int(name.removeprefix("circle"))
        base = base_task(5) if n == 0 else circle_scenario(n, circle_radius(n), CIRCLE_SEED)
        for k in range(repeat):
            for w in workers:
                sc = options(base, w)
                physics[0] = solver[0] = 0.0
                cpu0 = time.process_time()
                res = run_mission(sc, DEFAULT_PARAMS)
                row = {
                    "scenario": name,
                    "drones": sc.n_drones,
                    "success": res.success,
                    "reason": res.reason,
                    "mission_time": res.mission_time,
                    "sim_s": res.sim_time,
                    "wall_s": res.wall_time,
                    "cpu_s": time.process_time() - cpu0,
                    "physics_s": physics[0],
                    "solver_s": solver[0],
                    "replans": res.replans,
                    "ccp_iterations": res.ccp_iterations,
                    "workers": w,
                    "round": k,
                    "outcome": res.outcome(),
                }
                row["wall_per_sim"] = row["wall_s"] / row["sim_s"]
                row["host_cost"] = row["wall_s"] / (row["physics_s"] + row["solver_s"])
                if record and k == 0 and w == 1:
                    det = sc.with_options(deterministic_iterations=DETERMINISTIC)
                    with tempfile.TemporaryDirectory() as tmp:
                        plain = run_mission(det, DEFAULT_PARAMS).wall_time
                        path = Path(tmp) / "b.rrd"
                        rec = run_mission(det, DEFAULT_PARAMS, record_path=path).wall_time
                    row["record_overhead"] = rec / plain - 1.0
                print(json.dumps(row), flush=True)


def fly(
    tree: Path,
    names: list[str],
    record: bool,
    workers: list[int],
    repeat: int,
    planner: str | None = None,
) -> list[dict]:
    """Run the child with ``tree`` first on the import path; its rows (one per flight)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-P", __file__, "--child", "--sizes", ",".join(names)]
    cmd += ["--record"] if record else []
    cmd += ["--workers", ",".join(map(str, workers)), "--repeat", str(repeat)]
    cmd += ["--planner", planner] if planner else []
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"child on {tree} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


def median_rows(rows: list[dict]) -> dict[str, dict]:
    """Per scenario, the row of median wall time over its flights (the upper median)."""
    by_name: dict[str, list[dict]] = {}
    for r in rows:
        by_name.setdefault(r["scenario"], []).append(r)
    return {
        name: sorted(flights, key=lambda r: r["wall_s"])[len(flights) // 2]
        for name, flights in by_name.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="a tree of the old code to fly as well")
    parser.add_argument("--sizes", default="12,24,48", help="circle sizes (drones)")
    parser.add_argument("--no-task5", action="store_true", help="skip base task 5")
    parser.add_argument("--record", action="store_true", help="also measure recording overhead")
    parser.add_argument("--workers", default="1", help="planning workers to fly the new code with")
    parser.add_argument("--repeat", type=int, default=1, help="flights per mission, worker count")
    parser.add_argument("--planner", help="planner backend of the new code (default: its default)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    workers = [int(w) for w in args.workers.split(",") if w]
    repeat = max(1, args.repeat)
    if args.child:
        child([s for s in args.sizes.split(",") if s], args.record, workers, repeat, args.planner)
        return
    names = ([] if args.no_task5 else ["task5"]) + [
        f"circle{int(s)}" for s in args.sizes.split(",") if s
    ]
    here = Path(__file__).resolve().parents[1]
    flights: dict[str, list[dict]] = {}
    if args.baseline is not None:
        flights["before"] = fly(args.baseline.resolve(), names, args.record, [1], repeat)
    counts = [1] + [w for w in workers if w > 1]
    new = fly(here, names, args.record, counts, repeat, args.planner)
    for w in counts:
        flights["after" if w == 1 else f"{w} wkrs"] = [r for r in new if r["workers"] == w]
    runs = {label: median_rows(rows) for label, rows in flights.items()}
    for label, rows in flights.items():  # the recording's cost: measured once, one worker
        for r in rows:
            if "record_overhead" in r:
                runs[label][r["scenario"]]["record_overhead"] = r["record_overhead"]
    print(f"{'scenario':<10} {'code':<7} {'N':>3} {'ok':>5} {'T_m[s]':>7} {'sim[s]':>7} "
          f"{'wall[s]':>8} {'phys[s]':>8} {'solv[s]':>8} {'wall/sim':>9} {'host cost':>10}"
          + ("  rec. overhead" if args.record else ""))  # fmt: skip
    one = runs["after"]
    for name in names:
        for label, rows in runs.items():
            r = rows[name]
            tm = "—" if r["mission_time"] is None else f"{r['mission_time']:.2f}"
            rec = ""
            if args.record and r.get("record_overhead") is not None:
                rec = f"  {100 * r['record_overhead']:12.1f} %"
            if r["workers"] == 1:
                last = f"{r['physics_s']:>8.2f} {r['solver_s']:>8.2f} {r['wall_per_sim']:>9.2f} "
                last += f"{r['host_cost']:>9.2f}x"
            else:  # solver calls of the worker processes are not timed: no host cost
                last = f"{'—':>8} {'—':>8} {r['wall_per_sim']:>9.2f} {'—':>10}"
                last += f"  {one[name]['wall_s'] / r['wall_s']:.2f}x faster than 1 worker, "
                last += "outcome " + ("identical" if r["outcome"] == one[name]["outcome"]
                                      else "DIFFERENT")  # fmt: skip
            print(f"{name:<10} {label:<7} {r['drones']:>3} {str(r['success']):>5} {tm:>7} "
                  f"{r['sim_s']:>7.2f} {r['wall_s']:>8.2f} {last}" + rec)  # fmt: skip
    reference = {name: r["outcome"] for name, r in one.items()}
    for rows in runs.values():
        for r in rows.values():  # the outcome against the new code's, flown by one worker
            r["same_outcome_as_new_1_worker"] = r.pop("outcome") == reference[r["scenario"]]
    print(json.dumps({"benchmark": "mission", "circle_seed": CIRCLE_SEED, "repeat": repeat,
                      "runs": runs}))  # fmt: skip


if __name__ == "__main__":
    main()
