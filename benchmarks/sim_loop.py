"""Physics + control loop speed (no planning): real-time factor and µs per 2 ms step.

For N = 1, 6, 12, 24 drones hovering on a ring, times ``Swarm.step`` (one vectorised SE(3)
controller call + one ``mujoco.mj_step``) and a baseline that runs the same controller law once
per drone in a Python loop (the numpy law, ``compiled=False``, as a per-drone simulator would
run it; the table also shows that loop calling the compiled kernel per drone). The table splits
a step into its controller and physics parts (timed call by call in the same loop). Prints a
table, then one JSON line. Usage::

    python benchmarks/sim_loop.py [--steps 1500]
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # small matrices: threads only add overhead

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjswarm.flight.control import HAVE_NUMBA, Reference, SE3Controller  # noqa: E402
from mjswarm.flight.sim import Swarm  # noqa: E402


def ring(n):
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = max(1.0, 0.5 * n / np.pi)
    return np.column_stack([r * np.cos(angles), r * np.sin(angles), np.full(n, 1.0)])


def time_vectorised(n, steps, repeats):
    starts = ring(n)
    swarm = Swarm(starts)
    ref = Reference.hover(starts + [0.05, -0.05, 0.1])
    for _ in range(200):
        swarm.step(ref)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            swarm.step(ref)
        best = min(best, (time.perf_counter() - t0) / steps)
    assert not swarm.warnings() and swarm.data.ncon == 0
    return best, swarm.dt


def time_split(n, steps, repeats):
    """Best per-step controller and mj_step times, s, timed call by call in one loop."""
    starts = ring(n)
    swarm = Swarm(starts)
    ref = Reference.hover(starts + [0.05, -0.05, 0.1])
    model, data, ctrl = swarm.model, swarm.data, swarm.controller
    pos, vel, quat, omega = swarm._pos, swarm._vel, swarm._quat, swarm._omega
    clock = time.perf_counter
    best_c = best_p = float("inf")
    for _ in range(repeats):
        tc = tp = 0.0
        for _ in range(steps):
            t0 = clock()
            f = ctrl(pos, vel, quat, omega, ref)
            t1 = clock()
            np.matmul(f, swarm._alloc_t, out=swarm._ctrl)
            t2 = clock()
            mujoco.mj_step(model, data)
            tp += clock() - t2
            tc += t1 - t0
        best_c, best_p = min(best_c, tc / steps), min(best_p, tp / steps)
    assert not swarm.warnings() and data.ncon == 0
    return best_c, best_p


def time_per_drone(n, steps, repeats, compiled=False):
    starts = ring(n)
    swarm = Swarm(starts)
    model, data = swarm.model, swarm.data
    targets = starts + [0.05, -0.05, 0.1]
    refs = [Reference.hover(targets[i : i + 1]) for i in range(n)]
    ctrls = [SE3Controller(1, swarm.vehicle, compiled=compiled) for _ in range(n)]
    qpos, qvel = data.qpos.reshape(n, 7), data.qvel.reshape(n, 6)
    ctrl = data.ctrl.reshape(n, 4)  # per drone [T, Mx, My, Mz] (the scene's wrench actuators)
    alloc_t = np.ascontiguousarray(swarm.vehicle.allocation.T)

    def tick():
        for i in range(n):
            s = slice(i, i + 1)
            f = ctrls[i](qpos[s, 0:3], qvel[s, 0:3], qpos[s, 3:7], qvel[s, 3:6], refs[i])
            np.matmul(f, alloc_t, out=ctrl[s])
        mujoco.mj_step(model, data)

    for _ in range(200):
        tick()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            tick()
        best = min(best, (time.perf_counter() - t0) / steps)
    assert not swarm.warnings() and data.ncon == 0
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1500, help="timed steps per repeat")
    parser.add_argument("--repeats", type=int, default=3, help="repeats; the best is kept")
    args = parser.parse_args()
    rows = []
    print(
        f"{'drones':>6} {'us/step':>9} {'rtf':>7} {'ctrl us':>8} {'mj_step us':>11} "
        f"{'baseline us/step':>17} {'baseline rtf':>13} {'per-drone compiled us':>22}"
    )
    for n in (1, 6, 12, 24):
        per_step, dt = time_vectorised(n, args.steps, args.repeats)
        ctrl_s, phys_s = time_split(n, args.steps, args.repeats)
        base = time_per_drone(n, max(args.steps // 3, 100), args.repeats)
        base_jit = time_per_drone(n, max(args.steps // 3, 100), args.repeats, HAVE_NUMBA)
        row = {
            "drones": n,
            "rtf": round(dt / per_step, 2),
            "us_per_step": round(per_step * 1e6, 1),
            "baseline_rtf": round(dt / base, 2),
        }
        rows.append(row)
        print(
            f"{n:>6} {row['us_per_step']:>9} {row['rtf']:>7} {ctrl_s * 1e6:>8.1f} "
            f"{phys_s * 1e6:>11.1f} {base * 1e6:>17.1f} "
            f"{row['baseline_rtf']:>13} {base_jit * 1e6:>22.1f}"
        )
    print(json.dumps({"benchmark": "sim_loop", "rows": rows}))


if __name__ == "__main__":
    main()
