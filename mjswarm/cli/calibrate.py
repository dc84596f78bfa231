"""``python -m mjswarm.calibrate``: measure this computer and write a compute profile.

"Tune for the computer that will fly": the modelled budget (``mjswarm.atomica.compute``) charges
each CCP iteration from what its solver did; this command measures what that work costs here. It
plans encounters for both backends over m = 2…7 and 0…11 neighbours (neighbours on crossing courses
around the planning drone, each with a moving commit of its own), records every CCP iteration's
work features and thread CPU time, and fits the profile's non-negative coefficients by least
squares on relative error, refines them on log ratios and centres them so that the median ratio
modelled/measured is 1 (measured times have a long tail on a busy machine; the median is the
robust centre).

Examples::

    python -m mjswarm.calibrate --out models/compute/mine.yaml
    python -m mjswarm.calibrate --extend models/compute/mine.yaml --out mine-socp.yaml
    python -m mjswarm.play scenarios/task4.yaml --compute-profile models/compute/mine.yaml

Exit status: 0 on success, 2 on bad input, 3 if the profile could not be written (it is printed).
"""

from __future__ import annotations

import datetime
import math
import platform
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares, nnls

from mjswarm import atomica
from mjswarm.atomica.compute import (
    FEATURES,
    ComputeProfile,
    resolve_profile,
    work_features,
    write_profile,
)
from mjswarm.atomica.params import M_RANGE, PlannerLimits, PlannerParams
from mjswarm.cli.parsing import OneLineParser, bad_input, write_failed
from mjswarm.curves.trajectory import Trajectory
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from mjswarm.stop import stoppable

PROG = "python -m mjswarm.calibrate"
NEIGHBOURS = tuple(range(12))  # neighbour counts planned against
ITERATIONS = 4  # CCP iterations per calibration plan
HORIZON = 1.5  # s, T of the calibration plans
LIMITS = PlannerLimits()


@dataclass(frozen=True)
class Sample:
    """One CCP iteration: its backend, problem size, work features and measured cost."""

    backend: str  # the solver that ran it
    asked: str  # the backend the plan asked for
    m: int
    neighbours: int
    features: dict[str, float]
    measured: float  # s, thread CPU time


def encounter(
    m: int, n_neighbours: int, rng: np.random.Generator
) -> tuple[Trajectory, np.ndarray, list[Trajectory], PlannerParams]:
    """A planning problem: a hovering drone bound 6 m away among neighbours on crossing courses.

    Each neighbour starts on a ring of 1.2–3 m around the planning drone and heads through the
    neighbourhood; its commit is a plan of its own (two CCP iterations, alone), so the planning
    drone sees moving obstacles on other knot grids, as in a mission.
    """
    params = PlannerParams(m, HORIZON, 0.1)
    start = np.array([0.0, 0.0, 1.5])
    heading = rng.uniform(0.0, 2.0 * math.pi)
    goal = start + 6.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
    neighbours = []
    for _ in range(n_neighbours):
        for _attempt in range(100):
            ang, rad = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(1.2, 3.0)
            offset = [rad * math.cos(ang), rad * math.sin(ang), rng.uniform(-0.5, 0.5)]
            pos = start + np.array(offset)
            if all(np.linalg.norm(pos - nb.initial_position) > 0.5 for nb in neighbours):
                break
        target = 2.0 * start - pos + rng.normal(0.0, 1.0, 3) * np.array([1.0, 1.0, 0.2])
        own = PlannerParams(int(rng.integers(M_RANGE[0], M_RANGE[1] + 1)), HORIZON, 0.1)
        hover = Trajectory.hover(pos, -own.h * rng.integers(0, own.m), HORIZON)
        first = atomica.plan(hover, 0.0, target, [], own, LIMITS, max_iterations=2)
        neighbours.append(hover.splice(first.trajectory, 0.0))
    return Trajectory.hover(start, 0.0, HORIZON), goal, neighbours, params


def samples(
    backends: Sequence[str],
    ms: Sequence[int],
    neighbour_counts: Sequence[int],
    repeats: int,
    seed: int,
) -> Iterator[Sample]:
    """Plan every (backend, m, neighbours) ``repeats`` times; yield each CCP iteration."""
    rng = np.random.default_rng(seed)
    for m in ms:
        for k in neighbour_counts:
            for _ in range(repeats):
                commit, goal, nbs, params = encounter(m, k, rng)
                for backend in backends:
                    # Compile outside the measurement (the onboard computer has it precompiled).
                    atomica.plan(commit, 0.0, goal, nbs, params, LIMITS, max_iterations=1,
                                 backend=backend, compute="measured")  # fmt: skip
                    res = atomica.plan(
                        commit,
                        0.0,
                        goal,
                        nbs,
                        params,
                        LIMITS,
                        max_iterations=ITERATIONS,
                        backend=backend,
                        compute="measured",
                    )
                    for work, dt in zip(res.work, res.iteration_times, strict=True):
                        yield Sample(work.backend, backend, m, k, work_features(work), dt)


def _log_ratios(coef: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """log(modelled / measured) of every sample for coefficients ``coef``."""
    return np.log(np.maximum(x @ coef, 1e-12) / t)


def fit(data: Sequence[Sample]) -> dict[str, dict[str, float]]:
    """Non-negative coefficients per backend minimising the relative error of the charges."""
    out: dict[str, dict[str, float]] = {}
    for backend, feats in FEATURES.items():
        rows = [s for s in data if s.backend == backend and s.measured > 0]
        if not rows:
            raise ConfigError(f"calibration: no {backend} iteration was measured")
        x = np.array([[s.features[k] for k in feats] for s in rows])
        t = np.array([s.measured for s in rows])
        coef, _ = nnls(x / t[:, None], np.ones(len(rows)))
        # Refine on log ratios (robust to the long tail of a busy machine's timings), then centre
        # them: median modelled/measured 1.
        fit_log = least_squares(
            _log_ratios,
            np.maximum(coef, 1e-12),
            bounds=(0.0, np.inf),
            args=(x, t),
        )
        coef = fit_log.x
        coef /= float(np.median(x @ coef / t))
        out[backend] = {k: float(c) for k, c in zip(feats, coef, strict=True)}
    return out


def ratios(profile: ComputeProfile, data: Sequence[Sample]) -> dict[tuple[str, int, str], float]:
    """Median modelled/measured ratio per (backend, m, neighbour bucket)."""
    groups: dict[tuple[str, int, str], list[float]] = {}
    for s in data:
        coef = profile.coefficients[s.backend]  # at the calibration machine's speed
        modelled = sum(coef[k] * v for k, v in s.features.items())
        bucket = "0" if s.neighbours == 0 else ("1-5" if s.neighbours <= 5 else "6-11")
        groups.setdefault((s.backend, s.m, bucket), []).append(modelled / s.measured)
    return {k: float(np.median(v)) for k, v in sorted(groups.items())}


def calibrate(
    ms: Sequence[int] = tuple(range(M_RANGE[0], M_RANGE[1] + 1)),
    neighbour_counts: Sequence[int] = NEIGHBOURS,
    repeats: int = 2,
    seed: int = 0,
    name: str = "calibrated",
    speedup: float = 1.0,
) -> tuple[ComputeProfile, list[Sample]]:
    """Measure this computer; the fitted profile and the samples it was fitted on."""
    data = list(samples(tuple(atomica.BACKENDS), ms, neighbour_counts, repeats, seed))
    machine = f"{platform.node() or 'unknown'} ({platform.machine()}, {platform.processor()})"
    today = datetime.date.today().isoformat()
    return ComputeProfile(name, machine.strip(), today, fit(data), speedup), data


def extend(
    base: ComputeProfile, measured: ComputeProfile, data: Sequence[Sample]
) -> ComputeProfile:
    """``base`` with the backends it lacks added from ``measured``, in ``base``'s time units.

    The machine's speed on the day of ``base``'s calibration is not today's (and a shared
    machine drifts), so the added coefficients are scaled by the median ratio of ``base``'s
    charges to ``measured``'s over the iterations of the backends both have, measured in the
    same run: the added backend then costs, relative to the others, what it costs here today.
    """
    shared = [s for s in data if s.backend in base.coefficients]
    if not shared:
        raise ConfigError("calibration: no iteration of a backend the base has was measured")
    ratio = float(  # in calibration-machine units: the speedups are not part of it
        np.median([
            base.charge_of(s.backend, s.features) * base.speedup
            / (measured.charge_of(s.backend, s.features) * measured.speedup)
            for s in shared
        ])  # fmt: skip
    )
    coefficients = dict(base.coefficients)
    for backend, coef in measured.coefficients.items():
        if backend not in coefficients:
            coefficients[backend] = {k: v * ratio for k, v in coef.items()}
    return replace(base, coefficients=coefficients)


def build_parser() -> OneLineParser:
    """The calibrate command's flags."""
    p = OneLineParser(prog=PROG, description="Measure this computer; write a compute profile.")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="profile to write")
    p.add_argument("--repeats", type=int, default=2, help="plans per size and backend")
    p.add_argument("--seed", type=int, default=0, help="seed of the calibration encounters")
    p.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        help="the onboard computer is this many times faster than this one",
    )
    p.add_argument("--quick", action="store_true", help="m = 2, 3 and 0, 2 neighbours only")
    p.add_argument(
        "--extend",
        metavar="PROFILE",
        help="keep this profile's coefficients; add the backends it lacks, in its time units",
    )
    return p


@stoppable(PROG, resumable=False)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status."""
    args = build_parser().parse_args(argv)
    if args.repeats < 1:
        return bad_input(PROG, f"--repeats: expected an integer >= 1, got {args.repeats}")
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        return bad_input(PROG, f"--speedup: expected a number > 0, got {args.speedup}")
    out: Path = args.out
    try:
        base = None if args.extend is None else resolve_profile(args.extend)
        check_outputs(files=[("--out", out)], inputs=[args.extend])
    except ConfigError as err:
        return bad_input(PROG, str(err))
    ms = (2, 3) if args.quick else tuple(range(M_RANGE[0], M_RANGE[1] + 1))
    counts = (0, 2) if args.quick else NEIGHBOURS
    t0 = time.monotonic()
    profile, data = calibrate(ms, counts, args.repeats, args.seed, out.stem, args.speedup)
    comment = (
        f"Compute profile written by {PROG} on {profile.calibrated} from {len(data)} CCP\n"
        f"iterations (m = {ms[0]}..{ms[-1]}, {counts[0]}..{counts[-1]} neighbours, every backend)."
    )
    if base is not None:
        added = sorted(set(profile.coefficients) - set(base.coefficients))
        profile = extend(base, profile, data)
        comment += (
            f"\n{args.extend} with {', '.join(added) or 'no backend'} added on "
            f"{datetime.date.today().isoformat()}, in its time units."
        )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_profile(out, profile, comment)
    except OSError as err:
        print(yaml.safe_dump(profile.to_dict(), sort_keys=False))
        return write_failed(PROG, "compute profile", out, err, "printed above")
    worst = max(abs(math.log(r)) for r in ratios(profile, data).values())
    print(
        f"{out}: {len(data)} iterations in {time.monotonic() - t0:.0f} s; "
        f"median modelled/measured per size within ×{math.exp(worst):.2f}"
    )
    return 0
