"""The compute sweep: the whole reproduction at several onboard speeds, resumable.

``python -m tuning.reproduce --sweep --out docs/sweep [--scale reduced] [--speeds 0.1,0.25,...]``
runs, for each onboard speed s (the speedup of the modelled onboard computer over the calibration
machine):

1. the profile ``<out>/profiles/speed-<s>.yaml``: the shared calibration's coefficients (those of
   the shipped default profile, ``calibration: dev-vm``) with ``speedup: s``, named ``speed-<s>``;
   written once and kept (a stored profile of another speed is refused);
2. a full :class:`~tuning.paper.reproduce.Reproduction` at ``--scale`` (default reduced) in
   ``<out>/speed-<s>/`` with that profile: the four campaigns and the evaluation, each stage
   resumable from its SQLite file, and its own report ``<out>/speed-<s>.md``;
3. the sweep report ``<out>.md`` and its figure ``<out>/sweep.png``
   (:mod:`tuning.paper.sweep_report`), written from the stored databases only, after every speed.

The speeds run one after the other, slowest first, each to completion, so that an interrupted
sweep holds finished reproductions at the speeds it got to; rerunning the same command continues
where it stopped. A speed whose reproduction is complete is not run again (only its report is
rewritten), so the rerun of a finished sweep changes no database. ``--report-only`` flies nothing.

Default speeds (:data:`DEFAULT_SPEEDS`): 0.1, 0.25, 0.64, 1.73 and 3, a 30× span roughly evenly
spaced on a log axis. 0.64 (Jetson Orin Nano, the default profile), 1.73 (NUC) and 3 (desktop) are
shipped profiles' ratios, so three points of the sweep stand for real companion computers; 0.1 and
0.25 go below the slowest shipped profile (Pi 4, 0.52) to where the compute budget is expected to
bind on the larger swarms (at 2–4 drones the CCP still converges within it at 0.5), to see whether
the tuned δ_opt and T move up there. The Pi 4 (0.52, within 1.25× of the Orin Nano point) and
the Pi 5 (0.96, between 0.64 and 1.73) are left out: each would cost a whole reproduction for
little new on the log axis (``--speeds`` adds them). A sweep is modelled-mode only: the speed is
what the profile models.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from mjswarm.atomica.compute import (
    DEFAULT_PROFILE,
    ComputeProfile,
    load_profile,
    resolve_profile,
    write_profile,
)
from mjswarm.errors import ConfigError
from mjswarm.outputs import check_outputs
from tuning.campaign.settings import compute_profile_spec
from tuning.paper import plans
from tuning.paper import reproduce as rr

DEFAULT_SPEEDS: tuple[float, ...] = (0.1, 0.25, 0.64, 1.73, 3.0)
DEFAULT_OUT = Path("docs/sweep")
DEFAULT_SCALE = "reduced"
MIN_SPEEDS = 2  # a sweep compares speeds
COEFFICIENTS_OF = DEFAULT_PROFILE  # the shipped profile whose (shared) calibration the sweep uses


def label(speed: float) -> str:
    """The speed as it names files: ``0.1``, ``0.64``, ``3``."""
    return f"{speed:g}"


def speed_dir(out: Path, speed: float) -> Path:
    """The reproduction folder of ``speed`` (its report is ``<out>/speed-<s>.md``)."""
    return out / f"speed-{label(speed)}"


def profile_path(out: Path, speed: float) -> Path:
    """The profile file of ``speed``."""
    return out / "profiles" / f"speed-{label(speed)}.yaml"


def parse_speeds(text: str) -> tuple[float, ...]:
    """``--speeds``: comma-separated speedups > 0, distinct, at least :data:`MIN_SPEEDS`; sorted.

    Each is rounded to the digits its file name shows (``%g``), so name and profile agree.

    Raises:
        ConfigError: naming the first bad item.
    """
    items = [t.strip() for t in text.split(",")]
    if not any(items):
        raise ConfigError("--speeds: expected speedups such as 0.1,1,3; got nothing")
    speeds: dict[str, float] = {}
    for item in items:
        try:
            value = float(item)
        except ValueError:
            raise ConfigError(f"--speeds: {item!r} is not a number") from None
        if not math.isfinite(value) or value <= 0:
            raise ConfigError(f"--speeds: {item!r}: expected a finite speedup > 0")
        value = float(label(value))
        if label(value) in speeds:
            raise ConfigError(f"--speeds: {item!r} is given twice (as {label(value)})")
        speeds[label(value)] = value
    if len(speeds) < MIN_SPEEDS:
        raise ConfigError(f"--speeds: expected at least {MIN_SPEEDS} speeds, got {len(speeds)}")
    return tuple(sorted(speeds.values()))


def speed_profile(speed: float) -> ComputeProfile:
    """The calibration's coefficients with ``speedup = speed``, named ``speed-<s>``."""
    base = resolve_profile(COEFFICIENTS_OF)
    return dataclasses.replace(
        base,
        name=f"speed-{label(speed)}",
        speedup=speed,
        stands_for=f"an onboard computer {label(speed)}× the calibration machine (compute sweep)",
        source=f"the calibration of the shipped profile {base.name!r} with its speed ratio "
        f"replaced by {label(speed)}",
    )


def ensure_profile(out: Path, speed: float) -> Path:
    """Write the profile of ``speed`` unless stored; a stored one must be of that speed.

    Raises:
        ConfigError: a stored profile file of another name or speed, or one that does not parse.
    """
    path = profile_path(out, speed)
    want = speed_profile(speed)
    if path.exists():
        stored = load_profile(path)
        if (stored.name, stored.speedup) != (want.name, want.speedup):
            raise ConfigError(f"{path}: profile {stored.name!r} at speedup {stored.speedup:g}, "
                              f"expected {want.name!r} at {want.speedup:g}")  # fmt: skip
        return path
    check_outputs(files=[("profile", path)], dirs=[("--out", path.parent)])
    path.parent.mkdir(parents=True, exist_ok=True)
    write_profile(path, want, "Written by python -m tuning.reproduce --sweep: the compute "
                   "sweep's onboard computer at this speed (kept once written).")  # fmt: skip
    return path


def open_speed(
    out: Path,
    speed: float,
    scale_name: str,
    confirm: int | None = None,
    seeds: tuple[int, ...] = plans.DEFAULT_SEEDS,
) -> rr.Reproduction:
    """The reproduction of ``speed`` (its profile written if new, stored files checked; no flight).

    The profile is passed as a file (made absolute for the workers); studies and the evaluation
    store it by content, the missions by name, so no path is stored.
    """
    spec = compute_profile_spec(str(ensure_profile(out, speed)))
    return rr.Reproduction(speed_dir(out, speed), plans.SCALES[scale_name], "modelled", spec,
                           confirm, seeds)  # fmt: skip


def expected_missions(repro: rr.Reproduction) -> int:
    """Evaluation missions of a complete reproduction (every set on the whole grid)."""
    s = repro.scale
    return len(s.sizes) * s.scenarios * s.trials * (len(plans.FIXED_SETS) + len(repro.plans))


def is_complete(repro: rr.Reproduction) -> bool:
    """Every campaign of ``repro`` finished and confirmed, and every evaluation mission flown."""
    return repro.is_complete()
