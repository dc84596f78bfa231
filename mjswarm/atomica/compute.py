"""The compute model: what one CCP iteration costs the onboard computer (DESIGN §5.7, §6.1).

A mission charges every CCP iteration against the planner's budget δ_opt·compute_scale:

- ``modelled`` (default): the charge is computed from what the solver did (a
  :class:`~mjswarm.atomica.backend.SolverWork` record: solver calls, inner iterations, rows,
  intervals) with the coefficients of a compute profile. No clock is read, so a mission is a
  function of (scenario, θ, seed) alone: bit-identical in any process, executor or machine with
  the same library versions.
- ``measured``: the charge is the iteration's thread CPU time (physics in the loop; depends on
  the machine and its load).

A profile (``models/compute/<name>.yaml``) holds, per backend, seconds per unit of each work
feature, the machine and the date it was calibrated on, and ``speedup``: how many times faster
than the calibration machine the profiled onboard computer is. The shipped profiles stand for
classes of companion computers; they share one calibration (``models/compute/calibration/``,
named by their ``calibration:`` field) and differ by a speed ratio whose published source each
file names. ``python -m mjswarm.calibrate`` measures a computer and writes a profile with its
own coefficients.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjswarm.errors import ConfigError, read_yaml
from mjswarm.resources import data_dir

if TYPE_CHECKING:
    from mjswarm.atomica.backend import SolverWork

PROFILES_DIR = data_dir("models", "compute")  # the bundled profiles (mjswarm.resources)
CALIBRATIONS_DIR = PROFILES_DIR / "calibration"  # coefficient files the shipped profiles share
# The onboard computer missions fly on unless told otherwise: the class on which all three
# parameters of θ matter, shown by benchmarks/landscape.py (docs/compute.md).
DEFAULT_PROFILE = "orin-nano"


class ComputeMode(StrEnum):
    """How a CCP iteration is charged against the budget."""

    MODELLED = "modelled"
    MEASURED = "measured"



def _interior_point(solver: str) -> dict[str, tuple[str | None, str]]:
    """The work features of an interior-point solver's CCP iteration (Ipopt, Clarabel)."""
    return {
        "iteration": (None, "s per CCP iteration"),
        "interval": ("intervals", "s per neighbour interval"),
        "solve": ("solves", f"s per {solver} call"),
        "inner": ("inner_iterations", f"s per {solver} iteration"),
        "inner_row": ("inner_row_iterations", f"s per {solver} iteration and constraint row"),
        "inner_var": ("inner_var_iterations", f"s per {solver} iteration and variable"),
    }


# Work features of one CCP iteration, per backend: coefficient name -> (SolverWork attribute, unit
# of the coefficient). "iteration" is 1 per CCP iteration (linearise, verify, bookkeeping).
FEATURES: dict[str, dict[str, tuple[str | None, str]]] = {
    "ipopt": _interior_point("Ipopt"),
    "qp": {
        "iteration": (None, "s per CCP iteration"),
        "interval": ("intervals", "s per neighbour interval"),
        "solve": ("solves", "s per DAQP call (working-set round)"),
        "row_work": ("qp_row_work", "s per row × variable² of a DAQP call"),
        "var_work": ("qp_var_work", "s per variable³ of a DAQP call"),
    },
    "socp": _interior_point("Clarabel"),
}
# Sections every profile has; the others are optional (a profile calibrated before a backend
# existed lacks it, and plans with that backend refuse to fly on it: ComputeProfile.check).
REQUIRED_SECTIONS: tuple[str, ...] = ("ipopt", "qp")
# The sections a plan with each backend can be charged from (a QP plan has Ipopt iterations
# for iterates off its polytope).
CHARGED: dict[str, tuple[str, ...]] = {
    "ipopt": ("ipopt",),
    "qp": ("ipopt", "qp"),
    "socp": ("socp",),
}


def work_features(work: SolverWork) -> dict[str, float]:
    """The work record as the feature values (FEATURES) of its backend."""
    return {
        key: 1.0 if attr is None else float(getattr(work, attr))
        for key, (attr, _) in FEATURES[work.backend].items()
    }


@dataclass(frozen=True)
class ComputeProfile:
    """Coefficients of the cost of a CCP iteration on one computer.

    Attributes:
        name: the profile's name (its file stem).
        machine: what it was calibrated on.
        calibrated: the date of the calibration (ISO).
        coefficients: backend -> feature -> s per unit (see FEATURES) on the calibration
            machine, all finite and >= 0.
        speedup: how many times faster than the calibration machine the profiled computer is
            (charges are the calibrated costs divided by it).
    """

    name: str
    machine: str
    calibrated: str
    coefficients: dict[str, dict[str, float]]
    speedup: float = 1.0
    stands_for: str = ""  # the class of onboard computer the profile models ("" for a calibration)
    source: str = ""  # where its speed ratio comes from (published benchmark figures)

    def charge(self, work: SolverWork) -> float:
        """S of compute charged for one CCP iteration that did ``work``."""
        return self.charge_of(work.backend, work_features(work))

    def charge_of(self, backend: str, features: dict[str, float]) -> float:
        """S charged for an iteration of ``backend`` with these work features (FEATURES)."""
        coef = self.coefficients[backend]
        return sum(coef[k] * v for k, v in features.items()) / self.speedup

    def minimum(self, backend: str, intervals: int) -> float:
        """s, a lower bound of any CCP iteration's charge (one solver call of no work).

        For the QP backend the bound covers its Ipopt iterations too (iterates off the polytope).
        """
        least = min(
            self.coefficients[b]["iteration"]
            + self.coefficients[b]["interval"] * intervals
            + self.coefficients[b]["solve"]
            for b in CHARGED[backend]
        )
        return least / self.speedup

    def charges(self, backend: str) -> bool:
        """True if this profile has the coefficients of every iteration of ``backend``."""
        return all(b in self.coefficients for b in CHARGED[backend])

    def check(self, backend: str, compute: str = ComputeMode.MODELLED) -> None:
        """Raise ConfigError if plans with ``backend`` cannot be charged on this profile.

        Only modelled charges need the coefficients: measured mode charges CPU time.
        """
        missing = [b for b in CHARGED[backend] if b not in self.coefficients]
        if missing and compute == ComputeMode.MODELLED:
            raise ConfigError(
                f"compute profile {self.name!r} has no {'/'.join(missing)} coefficients (it "
                f"was calibrated before that backend existed); add them with "
                f"python -m mjswarm.calibrate --extend PROFILE --out NEW"
            )

    def to_dict(self, *planners: str) -> dict[str, Any]:
        """What the profile is by content (stored with studies and evaluations, compared on resume).

        With ``planners``, only the coefficients their plans can be charged from (CHARGED): a
        section added for another backend changes no charge of a stored study, so it resumes.
        The description (``stands_for``, ``source``) is left out: rewording it changes no charge.
        """
        keep = {b for p in planners for b in CHARGED[p]} if planners else set(self.coefficients)
        return {
            "name": self.name,
            "machine": self.machine,
            "calibrated": self.calibrated,
            "speedup": self.speedup,
            **{b: dict(c) for b, c in self.coefficients.items() if b in keep},
        }


def _with_calibration(raw: dict, where: str) -> dict:
    """``raw`` with the machine, date and coefficients of the calibration it names filled in."""
    ref = raw["calibration"]
    if not isinstance(ref, str) or not ref.strip() or "/" in ref or "\\" in ref:
        raise ConfigError(f"{where}: calibration: expected a name in calibration/, got {ref!r}")
    path = CALIBRATIONS_DIR / f"{ref}.yaml"
    if not path.is_file():
        have = sorted(p.stem for p in CALIBRATIONS_DIR.glob("*.yaml"))
        raise ConfigError(f"{where}: calibration: no calibration {ref!r} (have {have})")
    base = read_yaml(path, "calibration")
    if not isinstance(base, dict):
        raise ConfigError(f"{path}: expected a mapping with machine, calibrated, ipopt, qp")
    clash = sorted(set(raw) & ({"machine", "calibrated"} | set(FEATURES)))
    if clash:
        raise ConfigError(f"{where}: {clash} come from the calibration {ref!r}; remove them")
    merged = {k: v for k, v in raw.items() if k != "calibration"}
    merged.update({k: base[k] for k in ("machine", "calibrated", *FEATURES) if k in base})
    return merged


def parse_profile(raw: Any, where: str, name: str) -> ComputeProfile:
    """Validate a profile mapping (parsed YAML); every problem raises ConfigError naming it.

    A profile either carries its coefficients (what ``python -m mjswarm.calibrate`` writes) or
    names a shared calibration (``calibration: NAME``: ``models/compute/calibration/NAME.yaml``) and
    adds its speed ratio to it.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping with machine, calibrated, ipopt, qp")
    allowed = {"name", "machine", "calibrated", "speedup", "stands_for", "source", "calibration",
               *FEATURES}  # fmt: skip
    unknown = sorted(map(str, set(raw) - allowed))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; expected {sorted(allowed)}")
    if "calibration" in raw:
        raw = _with_calibration(raw, where)
    for key in ("stands_for", "source"):
        if not isinstance(raw.get(key, ""), str):
            raise ConfigError(f"{where}: {key}: expected a text, got {raw.get(key)!r}")
    for key in ("machine", "calibrated"):
        if not isinstance(raw.get(key), str | int) or isinstance(raw.get(key), bool):
            raise ConfigError(f"{where}: {key}: expected a text, got {raw.get(key)!r}")
    coefficients: dict[str, dict[str, float]] = {}
    for backend, feats in FEATURES.items():
        section = raw.get(backend)
        if section is None and backend not in REQUIRED_SECTIONS:
            continue
        if not isinstance(section, dict):
            raise ConfigError(f"{where}: {backend}: expected a mapping of coefficients")
        extra = sorted(map(str, set(section) - set(feats)))
        if extra:
            raise ConfigError(f"{where}: {backend}: unknown coefficient(s) {extra}")
        coefficients[backend] = {}
        for key, (_, unit) in feats.items():
            if key not in section:
                raise ConfigError(f"{where}: {backend}.{key}: missing coefficient ({unit})")
            value = section[key]
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not ok or not math.isfinite(value) or value < 0:
                raise ConfigError(
                    f"{where}: {backend}.{key}: expected a finite number >= 0 ({unit}), "
                    f"got {value!r}"
                )
            coefficients[backend][key] = float(value)
        if not any(coefficients[backend].values()):
            raise ConfigError(f"{where}: {backend}: every coefficient is 0 (nothing is charged)")
    speedup = raw.get("speedup", 1.0)
    ok = isinstance(speedup, int | float) and not isinstance(speedup, bool)
    if not ok or not math.isfinite(speedup) or speedup <= 0:
        raise ConfigError(f"{where}: speedup: expected a finite number > 0, got {speedup!r}")
    return ComputeProfile(
        str(raw.get("name", name)),
        str(raw["machine"]),
        str(raw["calibrated"]),
        coefficients,
        float(speedup),
        " ".join(str(raw.get("stands_for", "")).split()),
        " ".join(str(raw.get("source", "")).split()),
    )


def load_profile(path: str | Path) -> ComputeProfile:
    """Read and validate a profile file; problems raise ConfigError naming the file."""
    path = Path(path)
    return parse_profile(read_yaml(path, "compute profile"), str(path), path.stem)


@lru_cache(maxsize=8)
def _load_cached(path: str) -> ComputeProfile:
    return load_profile(path)


def shipped_profiles() -> list[str]:
    """Names of the shipped onboard-computer profiles (models/compute/*.yaml), sorted."""
    return sorted(p.stem for p in PROFILES_DIR.glob("*.yaml"))


def resolve_profile(spec: str | Path | None) -> ComputeProfile:
    """The profile named by ``spec``.

    None or ``"default"`` → the shipped default (DEFAULT_PROFILE); a bare name → the shipped
    profile of that name (models/compute/NAME.yaml); anything else → a file path.
    """
    if spec is None or str(spec) == "default":
        spec = DEFAULT_PROFILE
    text = str(spec)
    if "/" not in text and "\\" not in text and not text.endswith((".yaml", ".yml")):
        path = PROFILES_DIR / f"{text}.yaml"
        if not path.is_file():
            have = shipped_profiles()
            raise ConfigError(f"compute profile {text!r}: no such shipped profile (have {have})")
        return _load_cached(str(path))
    return _load_cached(str(Path(text).resolve()))


def write_profile(path: str | Path, profile: ComputeProfile, comment: str = "") -> None:
    """Write ``profile`` as YAML, one coefficient per line with its unit."""
    path = Path(path)
    lines = [f"# {c}" for c in comment.splitlines()]
    lines += [
        f"name: {profile.name!r}",
        f"machine: {profile.machine!r}",
        f"calibrated: {profile.calibrated!r}",
        f"speedup: {profile.speedup:g}  # onboard computer / calibration machine, speed ratio",
    ]
    lines += [f"{k}: {v!r}" for k, v in (("stands_for", profile.stands_for),
                                          ("source", profile.source)) if v]  # fmt: skip
    for backend, feats in FEATURES.items():
        if backend not in profile.coefficients:
            continue
        lines.append(f"{backend}:")
        for key, (_, unit) in feats.items():
            lines.append(f"  {key}: {profile.coefficients[backend][key]:.6e}  # {unit}")
    path.write_text("\n".join(lines) + "\n")
