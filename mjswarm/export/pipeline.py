"""An export's steps in order: fly the mission, refit, convert, check, fly back, write.

:func:`export_mission` flies the scenario (the planner as in ``python -m mjswarm.play``), keeps
every commit, refits each drone's flown reference into at most 31 C³ pieces (:mod:`.refit`),
converts them to float32 ``poly4d`` rows (:mod:`.poly`), measures and checks them (:mod:`.checks`:
:class:`ExportRefused` lists the refusals, one line per drone and check), and flies the rows back
in MuJoCo (:mod:`.flyback`). :func:`write_export` writes the files (:mod:`.crazyswarm`) and
``export.json``; nothing is written for a refused export.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjswarm.atomica.params import ParamSet, PlannerParams
from mjswarm.curves.trajectory import Trajectory
from mjswarm.errors import ConfigError
from mjswarm.export import crazyswarm
from mjswarm.export.checks import Figures, Limits, measure, refusals
from mjswarm.export.firmware import REFIT_BOUND
from mjswarm.export.flyback import Flyback, fly_back, warnings
from mjswarm.export.poly import poly4d_pieces
from mjswarm.export.reference import CommitLog, active_span
from mjswarm.export.refit import Refit, RefitError, refit
from mjswarm.flight.vehicle import default_vehicle
from mjswarm.mission import run_mission
from mjswarm.mission.result import MissionResult
from mjswarm.scenario import Scenario

SUMMARY_FILE = "export.json"
HOVER_SPAN = 1.0  # s, exported for a drone that never moves (it hovers at its start)


class ExportRefused(ConfigError):
    """The export failed its checks (or the mission failed); ``lines`` says why, one per line."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("; ".join(lines))
        self.lines = list(lines)


@dataclass(frozen=True, eq=False)  # eq=False: holds arrays
class DroneExport:
    """One drone's export: its pieces and how they were measured."""

    figures: Figures
    rows: np.ndarray  # (K, 33) float32 poly4d pieces, Crazyswarm2 CSV rows
    start: np.ndarray  # (3,) m, where its trajectory begins
    refit: Refit  # the float64 fit the rows come from


@dataclass(frozen=True, eq=False)
class Export:
    """A mission exported for Crazyflies, checked and flown back."""

    scenario: Scenario
    mission: MissionResult
    drones: tuple[DroneExport, ...]
    limits: Limits
    flyback: Flyback | None

    def to_dict(self) -> dict:
        """The figures as a JSON-ready mapping (what ``export.json`` holds)."""
        return {
            "scenario": self.scenario.name,
            "mission": {
                "success": self.mission.success,
                "mission_time": self.mission.mission_time,
                "min_separation": self.mission.min_separation,
            },
            "bound": self.limits.bound,
            "drones": [d.figures.to_dict() for d in self.drones],
            "flyback": None if self.flyback is None else self.flyback.to_dict(),
        }


def fly_mission(
    scenario: Scenario, params: ParamSet | PlannerParams | None = None
) -> tuple[MissionResult, list[Trajectory]]:
    """Fly ``scenario`` and return its result and each drone's flown reference (absolute s)."""
    log = CommitLog()
    result = run_mission(scenario, params, on_commit=log)
    return result, log.references()


def export_references(
    references: list[Trajectory], starts: np.ndarray, limits: Limits
) -> tuple[DroneExport, ...]:
    """Refit, convert and check every drone's flown reference from mission time 0.

    Raises:
        ExportRefused: any check refused or a refit failed (all listed).
    """
    drones, failed = [], []
    for i, ref in enumerate(references):
        t0, t1 = active_span(ref, 0.0)
        t1 = max(t1, t0 + HOVER_SPAN)  # a drone that never moves still gets its (hover) pieces
        try:
            fit = refit(ref, t0, t1, limits.bound)
        except RefitError as err:
            failed.append(f"drone {i}: {err}")
            continue
        rows = poly4d_pieces(fit.trajectory)
        drones.append(DroneExport(measure(i, fit, rows), rows, starts[i].copy(), fit))
    lines = failed + refusals([d.figures for d in drones], limits)
    if lines:
        raise ExportRefused(lines)
    return tuple(drones)


def export_mission(
    scenario: Scenario,
    params: ParamSet | PlannerParams | None = None,
    bound: float = REFIT_BOUND,
    flyback: bool = True,
) -> Export:
    """Fly ``scenario``, export its flown references, check them and fly them back.

    Args:
        scenario: the mission.
        params: planner parameters (as ``run_mission``).
        bound: m, largest refit position error accepted.
        flyback: fly the export back in MuJoCo.

    Raises:
        ExportRefused: the mission failed or a check refused.
    """
    mission, refs = fly_mission(scenario, params)
    if not mission.success:
        raise ExportRefused(
            [f"mission {scenario.name} failed ({mission.reason}: {mission.detail}): not exported"]
        )
    limits = Limits.for_vehicle(default_vehicle(), bound)
    starts = np.array([r.initial_position for r in refs])
    drones = export_references(refs, starts, limits)
    back = fly_back(scenario, [d.rows for d in drones], starts) if flyback else None
    return Export(scenario, mission, drones, limits, back)


def write_export(folder: str | Path, export: Export) -> list[Path]:
    """Write the export's files and ``export.json`` into ``folder``; the paths written."""
    folder = Path(folder)
    starts = np.array([d.start for d in export.drones])
    paths = crazyswarm.write_files(
        folder, export.scenario.name, [d.rows for d in export.drones], starts
    )
    summary = folder / SUMMARY_FILE
    summary.write_text(json.dumps(export.to_dict(), indent=1) + "\n")
    return [*paths, summary]


def summary_text(export: Export) -> str:
    """Readable multi-line summary: per drone pieces, bytes, errors; the fly-back's outcome."""
    lim = export.limits
    lines = [
        f"{export.scenario.name}: {len(export.drones)} drone(s), mission time "
        f"{export.mission.mission_time:.2f} s, refit bound {lim.bound * 100:g} cm",
        "drone  pieces  bytes  dur[s]  pos[mm]  vel[m/s]  acc[m/s²]  f32[mm]  vmax  amax",
    ]
    for d in export.drones:
        f = d.figures
        lines.append(
            f"{f.drone:>5}  {f.pieces:>6}  {f.bytes:>5}  {f.duration:>6.2f}  "
            f"{f.pos_error * 1e3:>7.2f}  {f.vel_error:>8.3f}  {f.acc_error:>9.3f}  "
            f"{f.float32_error * 1e3:>7.4f}  {f.speed:>4.2f}  {f.accel:>4.2f}"
        )
    fb = export.flyback
    if fb is None:
        lines.append("fly-back: not flown")
        return "\n".join(lines)
    arrived = sum(a is not None for a in fb.arrivals)
    sep = "n/a (one drone)" if not np.isfinite(fb.min_separation) else f"{fb.min_separation:.3f} m"
    lines.append(
        f"fly-back: min separation {sep} (d_min {fb.d_min:g} m), goals reached "
        f"{arrived}/{len(fb.arrivals)}, worst tracking error {fb.max_tracking_error * 100:.1f} cm"
    )
    lines += warnings(fb)
    return "\n".join(lines)
