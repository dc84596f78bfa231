"""The files of an export: Crazyswarm2 CSVs, crazyflies.yaml and an upload-and-fly script.

- ``cf<i>.csv``: drone i's pieces in Crazyswarm2's format, a header row then one row per piece,
  ``Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7``; each value is the float32 the vehicle
  stores, written with 9 significant digits so that reading it back gives the same float32.
- ``crazyflies.yaml``: the swarm for crazyswarm2 (fileversion 3), each robot with a placeholder
  URI and its initial position on the floor under its start.
- ``fly.py``: uploads each CSV with crazyflie_py, takes off, goes to the starts and starts every
  trajectory at once in absolute coordinates (``relative=False``), then lands.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mjswarm.export.firmware import PIECE_FLOATS, PP_SIZE

AXES = ("x", "y", "z", "yaw")
CSV_HEADER = "Duration," + ",".join(f"{a}^{j}" for a in AXES for j in range(PP_SIZE))
CSV_FORMAT = "%.9g"  # 9 significant digits: a float32 survives text exactly
ROBOT_TYPE = "cf21"  # the robot type crazyflies.yaml declares for every drone
URI_TEMPLATE = "radio://0/80/2M/E7E7E7E7{:02X}"  # placeholder: set each vehicle's own
SCRIPT_NAME = "fly.py"
SWARM_FILE = "crazyflies.yaml"


def robot_name(drone: int) -> str:
    """Crazyswarm2 name of drone ``drone`` (also its CSV's stem)."""
    return f"cf{drone}"


def write_csv(path: str | Path, rows: np.ndarray) -> None:
    """Write float32 pieces ``rows`` (K, PIECE_FLOATS) as a Crazyswarm2 trajectory CSV."""
    r = np.asarray(rows, dtype=np.float32)
    if r.ndim != 2 or r.shape[1] != PIECE_FLOATS:
        raise ValueError(f"rows: expected shape (K, {PIECE_FLOATS}), got {r.shape}")
    np.savetxt(path, r.astype(np.float64), fmt=CSV_FORMAT, delimiter=",", header=CSV_HEADER,
               comments="")  # fmt: skip


def read_csv(path: str | Path) -> np.ndarray:
    """Pieces (K, PIECE_FLOATS) float32 read as crazyflie_py's uav_trajectory.py reads them."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).astype(np.float32)


def swarm_yaml(starts: np.ndarray) -> str:
    """crazyflies.yaml (fileversion 3) for drones starting above ``starts`` (N, 3) m."""
    lines = ["# Written by python -m mjswarm.export: set each robot's uri to its vehicle's.",
             "fileversion: 3", "", "robots:"]  # fmt: skip
    for i, p in enumerate(np.asarray(starts, dtype=float)):
        lines += [
            f"  {robot_name(i)}:",
            "    enabled: true",
            f"    uri: {URI_TEMPLATE.format(i)}",
            f"    initial_position: [{p[0]:.4f}, {p[1]:.4f}, 0.0]  # on the floor under its start",
            f"    type: {ROBOT_TYPE}",
        ]
    lines += [
        "",
        "robot_types:",
        f"  {ROBOT_TYPE}:",
        "    motion_capture:",
        "      tracking: librigidbodytracker",
        "      marker: default_single_marker",
        "      dynamics: default",
        "    big_quad: false",
        "    battery:",
        "      voltage_warning: 3.8",
        "      voltage_critical: 3.7",
        "",
        "all:",
        "  firmware_params:",
        "    commander:",
        "      enHighLevel: 1",
        "    stabilizer:",
        "      estimator: 2  # Kalman",
        "      controller: 2  # Mellinger (feeds the trajectory's acceleration and jerk forward)",
    ]
    return "\n".join(lines) + "\n"


SCRIPT = '''\
#!/usr/bin/env python
"""Fly the mission {scenario!r} exported by mjswarm on Crazyflies (crazyswarm2, crazyflie_py).

Start the crazyswarm2 server with the crazyflies.yaml next to this file, then run it. Each
drone takes off, goes to its start, and all start their trajectories at once in absolute
coordinates; they end at their goals and land there.
"""

from pathlib import Path

from crazyflie_py import Crazyswarm
from crazyflie_py.uav_trajectory import Trajectory

HERE = Path(__file__).resolve().parent
STARTS = {starts}  # m, where each trajectory begins
TAKEOFF_TIME = 3.0  # s
GOTO_TIME = 3.0  # s
SETTLE_TIME = 2.0  # s, after the longest trajectory ends


def main():
    swarm = Crazyswarm()
    time_helper = swarm.timeHelper
    allcfs = swarm.allcfs
    duration = 0.0
    for name in STARTS:
        traj = Trajectory()
        traj.loadcsv(HERE / f"{{name}}.csv")
        allcfs.crazyfliesByName[name].uploadTrajectory(0, 0, traj)
        duration = max(duration, traj.duration)
    for name, start in STARTS.items():
        allcfs.crazyfliesByName[name].takeoff(targetHeight=start[2], duration=TAKEOFF_TIME)
    time_helper.sleep(TAKEOFF_TIME + 0.5)
    for name, start in STARTS.items():
        allcfs.crazyfliesByName[name].goTo(start, 0.0, GOTO_TIME)
    time_helper.sleep(GOTO_TIME + 0.5)
    allcfs.startTrajectory(0, timescale=1.0, relative=False)
    time_helper.sleep(duration + SETTLE_TIME)
    allcfs.land(targetHeight=0.06, duration=TAKEOFF_TIME)
    time_helper.sleep(TAKEOFF_TIME + 0.5)


if __name__ == "__main__":
    main()
'''


def fly_script(scenario: str, starts: np.ndarray) -> str:
    """The upload-and-fly script for trajectories that begin at ``starts`` (N, 3) m."""
    pts = {robot_name(i): [round(float(v), 6) for v in p] for i, p in enumerate(starts)}
    return SCRIPT.format(scenario=scenario, starts=pts)


def write_files(
    folder: str | Path, scenario: str, rows: Sequence[np.ndarray], starts: np.ndarray
) -> list[Path]:
    """Write every file of an export of ``rows`` (per drone) into ``folder``; the paths written."""
    folder = Path(folder)
    written = []
    for i, r in enumerate(rows):
        path = folder / f"{robot_name(i)}.csv"
        write_csv(path, r)
        written.append(path)
    texts = {SWARM_FILE: swarm_yaml(starts), SCRIPT_NAME: fly_script(scenario, starts)}
    for name, text in texts.items():
        path = folder / name
        path.write_text(text)
        written.append(path)
    return written
