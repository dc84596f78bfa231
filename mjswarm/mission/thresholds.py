"""The mission's thresholds and periods: arrival, deadlock, stall and detour, tracking, crash."""

ARRIVAL_RADIUS = 0.1  # m, distance to goal that counts as arrived
ARRIVAL_SPEED = 0.1  # m/s, speed below which an arrival counts
DEADLOCK_WINDOW = 5.0  # s, a window with no progress by any drone still en route is a deadlock
DEADLOCK_PROGRESS = 0.05  # m, progress that counts (decrease of the best distance to goal)
PROGRESS_PERIOD = 0.25  # s, how often the progress history is sampled
STALL_WINDOW = 2.0  # s, a drone en route that gained < STALL_PROGRESS in it takes a detour
STALL_PROGRESS = 0.1  # m, progress that ends a stall (decrease of the best distance to goal)
DETOUR_LAYERS = (0.6, -0.6, 0.0)  # m, altitude offset of a detour goal, by drone index mod 3
DETOUR_END = 1.0  # m, horizontal distance to the goal below which a detour ends (or half its start)
ALTITUDE_BAND = (0.5, 3.0)  # m, detour goals stay at these altitudes
TRACKING_ALARM = 0.3  # m, tracking error counted as a resync event
MAX_TILT_COS = 0.0  # cos of the tilt beyond which the drone has crashed (90°)
REFERENCE_BLOCK = 250  # physics steps of reference sampled at once per drone (0.5 s)
PLAN_POINTS = 24  # samples of each plan kept for the recording
WALL_CHECK_STEPS = 250  # physics steps between wall-clock checks
