"""What a mission's outcome holds: the result of one flight and of each drone in it.

:class:`MissionResult` is what :func:`mjswarm.mission.run_mission` returns and what campaigns and
evaluations store (as :meth:`MissionResult.to_dict`); :func:`outcome_of` strips what the host
machine measured, so that two flights compare by what happened in them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

# MissionResult fields of the host machine (its measurements, the CPU, libraries and code that
# flew it), not the flight.
HOST_FIELDS = ("wall_time", "cpu_time", "host", "libraries", "code")


@dataclass(frozen=True)
class DroneStats:
    """Per-drone outcome and planner statistics."""

    task: int  # base task the drone was assigned to
    params: dict[str, float]  # θ flown (m, T s, delta_opt s)
    arrival_time: float | None  # s, None if it never arrived
    replans: int  # replans started
    rejected_plans: int  # plans discarded by the commit check
    ccp_iterations: int  # CCP iterations run
    accepted_iterations: int  # CCP iterations accepted
    starvation: int  # replans that accepted no iteration
    resyncs: int  # tracking-error alarms (> TRACKING_ALARM); the commit is kept, see _tracking
    detours: int  # standoffs left by a detour to another altitude layer (see _standoffs)
    compute_time: float  # s, planner compute charged by the compute model
    cpu_time: float  # s, planner thread CPU time measured on the host (not part of the outcome)


@dataclass(frozen=True)
class MissionResult:
    """Outcome of one mission; serialises to JSON with :meth:`to_dict`."""

    scenario: str
    n_drones: int
    seed: int
    planner: str  # ATOMICA subproblem solver flown (ipopt | qp)
    compute: str  # compute model of the budget (modelled | measured)
    compute_profile: str  # compute profile that charged the iterations (its name)
    success: bool
    reason: str | None  # collision | crash | deadlock | timeout | wall_limit | error | fault
    detail: str  # one line on what happened
    mission_time: float | None  # s, arrival of the last drone (None unless success)
    arrival_times: tuple[float | None, ...]  # s per drone
    min_separation: float  # m, smallest centre distance flown (inf for one drone)
    sim_time: float  # s, sim time at the end
    wall_time: float  # s of wall clock (host measurement)
    compute_time: float  # s, planner compute charged for all drones (compute model)
    cpu_time: float  # s, planner thread CPU time of all drones (host measurement)
    replans: int
    rejected_plans: int
    ccp_iterations: int
    accepted_iterations: int
    starvation: int
    resyncs: int
    detours: int  # standoffs left by a detour to another altitude layer
    invariant_violations: int  # commit pairs found closer than d_min (checked if asked)
    drones: tuple[DroneStats, ...] = field(default=())
    environment: dict[str, Any] | None = None  # the scenario's environment block; None: none
    host: str = ""  # the CPU that flew it, "<model> (<SIMD level>)" (mjswarm.host)
    libraries: dict[str, str] | None = None  # versions deciding its bits (host.library_versions)
    code: str = ""  # the code that flew it: git commit or release (mjswarm.host.code_version)
    # The faults flown and what came of them (mjswarm.mission.faults.FaultFlight.outcome); None:
    # none, and then absent from to_dict (a result without faults has no "faults" key).
    faults: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (inf separation becomes None; no ``faults`` key if None)."""
        out = asdict(self)
        if self.faults is None:
            del out["faults"]
        if not math.isfinite(self.min_separation):
            out["min_separation"] = None
        out["arrival_times"] = list(self.arrival_times)
        out["drones"] = [asdict(d) for d in self.drones]
        return out

    def outcome(self) -> dict[str, Any]:
        """:meth:`to_dict` without the host fields (HOST_FIELDS): what the flight was.

        In modelled compute mode this is a function of (scenario, θ, seed) alone: identical in
        any process and executor on the same CPU class with the same library versions.
        """
        return outcome_of(self.to_dict())


def outcome_of(result: dict[str, Any]) -> dict[str, Any]:
    """A MissionResult dict (new or stored, which may predate a host field) without host fields."""
    out = {k: v for k, v in result.items() if k not in HOST_FIELDS}
    out["drones"] = [{k: v for k, v in d.items() if k != "cpu_time"} for d in out["drones"]]
    return out


TOTALS = (
    "compute_time", "cpu_time", "replans", "rejected_plans", "ccp_iterations",
    "accepted_iterations", "starvation", "resyncs", "detours",
)  # fmt: skip  # MissionResult fields that are sums over its drones' DroneStats


def totals(drones: Sequence[DroneStats]) -> dict[str, Any]:
    """The swarm's sums of the per-drone counters and times (in drone order)."""
    return {name: sum(getattr(d, name) for d in drones) for name in TOTALS}
