"""The comparisons the report makes: statistics of stored missions, paired differences, the paper.

The statistics are the ones :mod:`tuning.paper.evaluate` uses: mean mission time over successful
missions ± the 95 % Student-t half-width. A *paired* difference compares two sets on the same
scenario and mission seed (both successful), so scenario-to-scenario spread cancels. The paper's
own values come from ``tuning/defaults/paper_*.yaml``.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

from mjswarm.atomica.params import ParamSet
from mjswarm.errors import read_yaml
from tuning.paper import evaluate as ev
from tuning.paper.evalstore import StoredMission

PAPER_TABLE2 = ev.DEFAULTS_DIR / "paper_table2.yaml"  # the paper's Table 2 mission times


PAPER_SETS = {"average": "paper_average", "single": "paper_single"}  # campaign → paper set


def paper_table2() -> dict[str, dict[int, float]]:
    """The paper's Table 2: approach (average, single) → swarm size → mean T_m (s)."""
    raw = read_yaml(PAPER_TABLE2, "paper table")["mission_time"]
    return {k: {int(n): float(t) for n, t in v.items()} for k, v in raw.items()}


@dataclass(frozen=True)
class Stat:
    """Mean ± 95 % t half-width of successful mission times, and success counts."""

    n: int  # values (successful missions, or pairs)
    flown: int  # missions flown (or pairs attempted)
    mean: float | None
    ci95: float | None

    def text(self, with_success: bool = True) -> str:
        """``mean ± ci (succ/flown)`` as the tables print it."""
        if self.mean is None:
            value = "—"
        elif self.ci95 is None:
            value = f"{self.mean:.2f}"
        else:
            value = f"{self.mean:.2f} ± {self.ci95:.2f}"
        return f"{value} ({self.n}/{self.flown})" if with_success else value


def stat(values: Sequence[float], flown: int) -> Stat:
    """:class:`Stat` of ``values`` out of ``flown``."""
    if not values:
        return Stat(0, flown, None, None)
    mean, ci = ev.t_interval(values)
    return Stat(len(values), flown, mean, ci)


def table2(missions: Sequence[StoredMission]) -> dict[tuple[str, int], Stat]:
    """(set, size) → statistics of its missions."""
    groups: dict[tuple[str, int], list[StoredMission]] = {}
    for m in missions:
        groups.setdefault((m.set_name, m.size), []).append(m)
    return {
        key: stat([m.mission_time for m in rows if m.success], len(rows))
        for key, rows in groups.items()
    }


def paired(missions: Sequence[StoredMission], a: str, b: str) -> dict[int, Stat]:
    """Per size, statistics of T_m(a) − T_m(b) over (scenario, trial) where both flew.

    ``n`` counts the pairs in which both succeeded (the differences), ``flown`` the pairs flown.
    """
    out: dict[int, Stat] = {}
    for size in sorted({m.size for m in missions if m.set_name == a}):
        s = paired_over(missions, a, b, {size})
        if s.flown:
            out[size] = s
    return out


def paired_over(missions: Sequence[StoredMission], a: str, b: str, sizes: Collection[int]) -> Stat:
    """Statistics of T_m(a) − T_m(b) pooled over ``sizes``, paired per (size, scenario, trial).

    ``n`` counts the pairs in which both succeeded (the differences), ``flown`` the pairs flown.
    """
    by_key = {m.key: m for m in missions}
    diffs, flown = [], 0
    for m in missions:
        if m.set_name != a or m.size not in sizes:
            continue
        other = by_key.get((b, m.size, m.scenario, m.trial))
        if other is None:
            continue
        flown += 1
        if m.success and other.success:
            diffs.append(m.mission_time - other.mission_time)
    return stat(diffs, flown)


def _theta_of(param_set: ParamSet | None, task: int | None) -> dict[str, Any] | None:
    """θ of ``task`` (None: the shared θ) in ``param_set`` as a dict, or None."""
    if param_set is None:
        return None
    if param_set.shared is not None:
        return param_set.shared.as_dict()
    if task is None or param_set.per_task is None or task not in param_set.per_task:
        return None
    return param_set.per_task[task].as_dict()


def _signed(s: Stat) -> str:
    if s.mean is None:
        return "—"
    return f"{s.mean:+.2f}" + ("" if s.ci95 is None else f" ± {s.ci95:.2f}")


def _significance(s: Stat, first: str = "first", second: str = "second") -> str:
    """Which of a − b is faster when the 95 % interval excludes 0 ("no" if it does not)."""
    if s.mean is None or s.ci95 is None:
        return "—"
    if s.mean + s.ci95 < 0:
        return f"yes: {first} faster"
    if s.mean - s.ci95 > 0:
        return f"yes: {second} faster"
    return "no"


def one_campaign(s: Stat, first: str = "first", second: str = "second") -> str:
    """What one campaign's interval over missions says, labelled as one campaign's (no verdict)."""
    sig = _significance(s, first, second)
    if sig == "—":
        return sig
    if sig == "no":
        return "interval spans 0"
    return f"{sig.removeprefix('yes: ')} in this campaign"


def _percent(part: float, whole: float) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "—"


COMPARISONS: tuple[tuple[str, str], ...] = (  # paired (a, b): T_m(a) − T_m(b), same missions
    ("single", "average"),
    ("average", "independent"),
    ("average", "random"),
    ("single", "hand_tuned"),
    ("average", "paper_average"),
    ("single", "paper_single"),
)


def pair_summary(per: dict[int, Stat], a: str, b: str) -> str:
    """Where one campaign's 95 % interval of a − b over missions excludes 0 (no verdict)."""
    faster = [n for n, v in sorted(per.items()) if _significance(v) == "yes: first faster"]
    slower = [n for n, v in sorted(per.items()) if _significance(v) == "yes: second faster"]
    tied = [n for n in sorted(per) if n not in faster and n not in slower]
    parts = []
    if faster:
        parts.append(f"{a} faster at {', '.join(map(str, faster))} drones")
    if slower:
        parts.append(f"{b} faster at {', '.join(map(str, slower))} drones")
    if tied:
        parts.append(f"the interval spans 0 at {', '.join(map(str, tied))}")
    return "in this campaign's missions: " + "; ".join(parts)
