"""The numbers an export is held to: the Crazyflie's trajectory memory, commander and the checks.

One place for them (the refit, the checks, the files and the fly-back import them from here).
Sources: crazyflie-firmware ``pptraj.h`` (``poly4d``: x, y, z, yaw, each ``PP_SIZE`` = 8 float32
coefficients, plus a float32 duration), its trajectory memory (4096 bytes) and the high-level
commander's rate (100 Hz); crazyswarm2's ``uav_trajectory.py`` (a one-piece CSV does not load).
"""

from __future__ import annotations

from mjswarm.curves.trajectory import DEGREE

PP_SIZE = DEGREE + 1  # coefficients of one degree-7 polynomial
PIECE_FLOATS = 4 * PP_SIZE + 1  # float32 x, y, z, yaw coefficients and the duration: 33
PIECE_BYTES = 4 * PIECE_FLOATS  # bytes of one poly4d piece: 132
MEMORY_BYTES = 4096  # bytes of the Crazyflie's trajectory memory
MAX_PIECES = MEMORY_BYTES // PIECE_BYTES  # pieces that fit: 31
MIN_PIECES = 2  # crazyflie_py's uav_trajectory.py cannot load a one-piece CSV
COMMANDER_PERIOD = 0.01  # s, the high-level commander evaluates its trajectory at 100 Hz
REFIT_BOUND = 0.02  # m, default bound on the refit's position error (the --bound flag)
FLOAT32_BOUND = 0.001  # m, float32 Horner evaluation against the float64 fit, at most
SEPARATION_MARGIN = 0.05  # m, the fly-back warns below d_min minus this
