"""Cost and consequence of the disturbances: sim speed with effects on vs off, and mission outcomes.

Part 1: 12 drones on a ring, each following a 1 m/s circle reference (so drag and the wake
pattern change every step), no planning. Times ``Swarm.step`` undisturbed (the baseline, in the
same run) and with each effect of ``scenarios/environments/`` and with all of them at once; best
of several repeats, interleaved so that machine load hits all alike. Ratio = µs per step with the
effect / µs per step without.

Part 2: parameter sets (default: the hand-tuned one; ``--params NAME=FILE ...`` for others, e.g.
tuned sets) on the 12-drone circle (``scenarios/circle12.yaml``) under each environment file:
success, mission time T_m, minimum separation, rejected plans. Planner in
deterministic mode (a fixed number of CCP iterations per replan, no clock), so that the table shows
the disturbances, not this machine's load; ``--budget`` flies the CPU-time budget instead.

Prints two tables, then one JSON line. Usage::

    python benchmarks/environment.py [--steps 2000] [--repeats 5] [--seeds 1] [--budget]
        [--params hand=tuning/defaults/hand_tuned.yaml avg=tuning/defaults/paper_average.yaml]
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # small matrices: threads only add overhead

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from mjswarm.atomica.params import load_param_file  # noqa: E402
from mjswarm.flight.control import Reference  # noqa: E402
from mjswarm.flight.disturbances import Disturbances  # noqa: E402
from mjswarm.flight.sim import Swarm  # noqa: E402
from mjswarm.mission import run_mission  # noqa: E402
from mjswarm.scenario import SCENARIO_DIR, load_scenario  # noqa: E402
from mjswarm.scenario.environment import EnvironmentOptions, load_environment  # noqa: E402

ENV_DIR = SCENARIO_DIR / "environments"
EFFECTS = ("downwash", "wind", "drag", "ground_effect", "sensing", "all")
HAND_TUNED = SCENARIO_DIR.parent / "tuning" / "defaults" / "hand_tuned.yaml"
N_DRONES = 12
DETERMINISTIC = 6  # CCP iterations per replan in deterministic mode


def ring(n: int) -> np.ndarray:
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([3 * np.cos(angles), 3 * np.sin(angles), np.full(n, 1.0)])


def references(n: int, steps: int, dt: float) -> list[Reference]:
    """Circle references at 1 m/s around each drone's start (radius 0.5 m)."""
    centre = ring(n)
    out = []
    omega = 2.0  # rad/s: 1 m/s on a 0.5 m circle
    for k in range(steps):
        a = omega * k * dt + np.linspace(0, 2 * np.pi, n, endpoint=False)
        c, s = np.cos(a)[:, None], np.sin(a)[:, None]
        e1, e2 = np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])
        pos = centre + 0.5 * (c * e1 + s * e2) - 0.5 * e1
        vel = 0.5 * omega * (-s * e1 + c * e2)
        acc = -0.5 * omega**2 * (c * e1 + s * e2)
        jerk = 0.5 * omega**3 * (s * e1 - c * e2)
        snap = 0.5 * omega**4 * (c * e1 + s * e2)
        out.append(Reference(pos, vel, acc, jerk, snap, np.zeros(n)))
    return out


def time_steps(env: EnvironmentOptions | None, refs: list[Reference]) -> tuple[float, Swarm]:
    """Seconds per ``Swarm.step`` over ``refs`` (after a warm-up that also compiles kernels)."""
    starts = ring(N_DRONES)
    probe = Swarm(starts)
    environment = None if env is None else Disturbances(env, N_DRONES, probe.vehicle, probe.dt, 0)
    swarm = Swarm(starts, disturbances=environment)
    for ref in refs[:100]:
        swarm.step(ref)
    t0 = time.perf_counter()
    for ref in refs:
        swarm.step(ref)
    return (time.perf_counter() - t0) / len(refs), swarm


def speed_table(steps: int, repeats: int) -> list[dict]:
    dt = 0.002
    refs = references(N_DRONES, steps, dt)
    cases: dict[str, EnvironmentOptions | None] = {"off": None}
    cases.update({e: load_environment(ENV_DIR / f"{e}.yaml") for e in EFFECTS})
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(repeats):  # interleaved: load spikes hit every case alike
        for name, env in cases.items():
            per_step, swarm = time_steps(env, refs)
            assert not swarm.warnings() and swarm.data.ncon == 0, name
            best[name] = min(best[name], per_step)
    rows = []
    print(f"{'effects (12 drones)':<20} {'us/step':>9} {'rtf':>7} {'ratio to off':>13}")
    for name, per_step in best.items():
        row = {
            "effects": name,
            "us_per_step": round(per_step * 1e6, 1),
            "rtf": round(dt / per_step, 1),
            "ratio": round(per_step / best["off"], 3),
        }
        rows.append(row)
        print(f"{name:<20} {row['us_per_step']:>9} {row['rtf']:>7} {row['ratio']:>13}")
    return rows


def mission_table(seeds: int, budget: bool, sets: dict[str, str]) -> list[dict]:
    base = load_scenario(SCENARIO_DIR / "circle12.yaml")
    if not budget:
        base = base.with_options(deterministic_iterations=DETERMINISTIC)
    rows = []
    print(f"\n{'set':<8} {'environment':<15} {'seed':>4} {'ok':>5} {'T_m[s]':>7} "
          f"{'min sep[m]':>10} {'rejected':>8} {'reason':<10}")  # fmt: skip
    for set_name, path in sets.items():
        rows += _set_rows(base, set_name, load_param_file(path), seeds)
    return rows


def _set_rows(base: Any, set_name: str, params: Any, seeds: int) -> list[dict]:
    rows = []
    for name in ("none", *EFFECTS):
        env = EnvironmentOptions() if name == "none" else load_environment(ENV_DIR / f"{name}.yaml")
        for seed in range(seeds):
            res = run_mission(base.with_environment(env), params, seed)
            row = {
                "set": set_name,
                "environment": name,
                "seed": seed,
                "success": res.success,
                "reason": res.reason,
                "mission_time": res.mission_time,
                "min_separation": round(res.min_separation, 4),
                "rejected_plans": res.rejected_plans,
                "wall_s": round(res.wall_time, 2),
            }
            rows.append(row)
            tm = "—" if res.mission_time is None else f"{res.mission_time:.2f}"
            reason = res.reason or ""
            print(f"{set_name:<8} {name:<15} {seed:>4} {str(res.success):>5} {tm:>7} "
                  f"{row['min_separation']:>10} {res.rejected_plans:>8} {reason:<10}")  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats; the best is kept")
    parser.add_argument("--seeds", type=int, default=1, help="mission seeds per environment")
    parser.add_argument("--budget", action="store_true", help="CPU-time budget planner mode")
    parser.add_argument("--params", nargs="+", metavar="NAME=FILE", help="parameter sets")
    args = parser.parse_args()
    pairs = [p.split("=", 1) for p in args.params] if args.params else [["hand", HAND_TUNED]]
    speed = speed_table(args.steps, args.repeats)
    missions = mission_table(args.seeds, args.budget, {n: str(f) for n, f in pairs})
    mode = "budget" if args.budget else f"deterministic {DETERMINISTIC}"
    print(json.dumps({"benchmark": "environment", "drones": N_DRONES, "speed": speed,
                      "planner_mode": mode, "missions": missions}))  # fmt: skip


if __name__ == "__main__":
    main()
