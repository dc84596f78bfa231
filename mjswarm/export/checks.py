"""Checks before anything is written: the firmware's and the vehicle's limits, one line each.

:func:`measure` takes one drone's refit and its float32 pieces and computes the figures the
checks look at (pieces, bytes, shortest piece, top speed and acceleration, refit errors, the
float32 evaluation's error); each check in :data:`CHECKS` turns the figures into one refusal line
that names the drone, or None. Nothing here writes a file or flies anything.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from mjswarm.export.firmware import (
    COMMANDER_PERIOD,
    FLOAT32_BOUND,
    MAX_PIECES,
    MEMORY_BYTES,
    MIN_PIECES,
    PIECE_BYTES,
    REFIT_BOUND,
)
from mjswarm.export.poly import evaluate32, evaluate64
from mjswarm.export.refit import CHECK_DT, Refit
from mjswarm.flight.vehicle import VehicleParams


@dataclass(frozen=True)
class Limits:
    """What an export must satisfy (defaults: the Crazyflie's, the default bound)."""

    speed_max: float  # m/s, the vehicle's envelope (models/cf2.yaml)
    accel_max: float  # m/s², the vehicle's envelope (models/cf2.yaml)
    bound: float = REFIT_BOUND  # m, largest position error of the refit
    max_pieces: int = MAX_PIECES  # pieces per drone
    min_pieces: int = MIN_PIECES  # pieces per drone, at least (crazyflie_py's CSV loader)
    memory_bytes: int = MEMORY_BYTES  # bytes of trajectory memory
    min_duration: float = COMMANDER_PERIOD  # s, shortest piece
    float32_bound: float = FLOAT32_BOUND  # m, float32 Horner against the float64 fit

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, bound: float = REFIT_BOUND) -> Limits:
        """The limits of ``vehicle`` with refit bound ``bound`` m."""
        return cls(vehicle.speed_max, vehicle.accel_max, bound)


@dataclass(frozen=True)
class Figures:
    """One drone's export, measured (serialises with :meth:`to_dict`)."""

    drone: int  # index in the scenario
    pieces: int  # poly4d pieces
    bytes: int  # trajectory memory they take
    duration: float  # s, sum of the piece durations
    shortest: float  # s, shortest piece
    speed: float  # m/s, top speed of the fit
    accel: float  # m/s², top acceleration of the fit
    pos_error: float  # m, largest position error of the refit against the flown reference
    vel_error: float  # m/s, largest velocity error
    acc_error: float  # m/s², largest acceleration error
    float32_error: float  # m, largest ‖float32 Horner − float64 fit‖ of the position

    def to_dict(self) -> dict[str, float | int]:
        """Plain JSON-ready mapping."""
        return asdict(self)


def measure(drone: int, fit: Refit, rows: np.ndarray, dt: float = CHECK_DT) -> Figures:
    """The figures of drone ``drone``: its refit ``fit`` and its float32 pieces ``rows``.

    Speed, acceleration and the float32 error are taken on samples ``dt`` s apart over the
    pieces (their ends included), the float32 side evaluated as the firmware does.
    """
    traj = fit.trajectory
    duration = float(np.sum(rows[:, 0], dtype=np.float64))
    t = np.linspace(0.0, traj.t_end - traj.t_start, max(2, math.ceil(duration / dt) + 1))
    f64 = evaluate64(traj, t, 2)
    f32 = evaluate32(rows, t, 0)
    return Figures(
        drone=int(drone),
        pieces=int(rows.shape[0]),
        bytes=int(rows.shape[0] * PIECE_BYTES),
        duration=duration,
        shortest=float(np.min(rows[:, 0])),
        speed=float(np.max(np.linalg.norm(f64[1], axis=1))),
        accel=float(np.max(np.linalg.norm(f64[2], axis=1))),
        pos_error=fit.pos_error,
        vel_error=fit.vel_error,
        acc_error=fit.acc_error,
        float32_error=float(np.max(np.linalg.norm(f32[0] - f64[0], axis=1))),
    )


def check_memory(f: Figures, lim: Limits) -> str | None:
    """More pieces or bytes than the trajectory memory holds."""
    if f.pieces > lim.max_pieces or f.bytes > lim.memory_bytes:
        return (
            f"drone {f.drone}: {f.pieces} pieces ({f.bytes} bytes) exceed the trajectory memory "
            f"({lim.max_pieces} pieces, {lim.memory_bytes} bytes)"
        )
    return None


def check_pieces(f: Figures, lim: Limits) -> str | None:
    """Fewer pieces than crazyflie_py's CSV loader reads."""
    if f.pieces < lim.min_pieces:
        return (
            f"drone {f.drone}: {f.pieces} piece(s): crazyflie_py cannot load a CSV of fewer than "
            f"{lim.min_pieces}"
        )
    return None


def check_durations(f: Figures, lim: Limits) -> str | None:
    """A piece shorter than one commander period."""
    if f.shortest < lim.min_duration:
        return (
            f"drone {f.drone}: a piece of {f.shortest * 1e3:.1f} ms is shorter than the "
            f"commander period ({lim.min_duration * 1e3:g} ms)"
        )
    return None


def check_speed(f: Figures, lim: Limits) -> str | None:
    """Speed beyond the vehicle's envelope."""
    if not f.speed <= lim.speed_max:
        return (
            f"drone {f.drone}: speed {f.speed:.2f} m/s beyond the vehicle's {lim.speed_max:g} m/s"
        )
    return None


def check_accel(f: Figures, lim: Limits) -> str | None:
    """Acceleration beyond the vehicle's envelope."""
    if not f.accel <= lim.accel_max:
        return (
            f"drone {f.drone}: acceleration {f.accel:.2f} m/s² beyond the vehicle's "
            f"{lim.accel_max:g} m/s²"
        )
    return None


def check_refit(f: Figures, lim: Limits) -> str | None:
    """Refit farther from the flown reference than the bound."""
    if not f.pos_error <= lim.bound:
        return (
            f"drone {f.drone}: refit off the flown reference by {f.pos_error * 1e3:.3f} mm, "
            f"above the bound of {lim.bound * 1e3:g} mm (--bound)"
        )
    return None


def check_float32(f: Figures, lim: Limits) -> str | None:
    """float32 evaluation (as the firmware) off the float64 fit by more than its bound."""
    if not f.float32_error <= lim.float32_bound:
        return (
            f"drone {f.drone}: float32 evaluation off the fit by {f.float32_error * 1e3:.2f} mm, "
            f"above {lim.float32_bound * 1e3:g} mm"
        )
    return None


Check = Callable[[Figures, Limits], "str | None"]
CHECKS: tuple[Check, ...] = (
    check_memory,
    check_pieces,
    check_durations,
    check_speed,
    check_accel,
    check_refit,
    check_float32,
)


def refusals(figures: list[Figures], lim: Limits) -> list[str]:
    """Every refusal line of every drone, in drone then check order (empty: all pass)."""
    return [line for f in figures for check in CHECKS if (line := check(f, lim)) is not None]
