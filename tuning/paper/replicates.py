"""Statistics across campaign seeds: what a comparison of approaches may claim.

One campaign is one draw: its evaluation missions say how well *its* θ is known, not whether one
approach beats another. Here every campaign seed is one observation. Per approach and seed the
value is the evaluation's mean T_m of that seed's recommendation over the chosen sizes
(successful missions); per pair of approaches and seed it is the mean paired difference on the
same missions (both successful), as :func:`tuning.paper.compare.paired_over` computes it. Across
seeds:

- :class:`Spread`: mean ± standard error, median, quartiles and range of the per-seed values;
- :class:`Across`: the per-seed differences, their mean with a 95 % Student-t interval over seeds,
  the Wilcoxon signed-rank p over seeds, the win rate (share of seeds where a is faster) and the
  smallest difference the seeds could have detected, ``(t_.975 + t_.80) · sd / √K`` (two-sided
  5 % test, 80 % power, the measured seed-to-seed sd).

A verdict ("a faster", "b faster", "no difference shown") comes from the across-seed t interval
only: it needs at least two seeds. Everything reads stored missions; nothing flies.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from tuning.paper.compare import paired_over
from tuning.paper.evalstore import StoredMission
from tuning.paper.plans import seed_name

LEVEL = 0.95  # two-sided confidence of the across-seed interval
POWER = 0.80  # power of the minimal detectable difference


@dataclass(frozen=True)
class Spread:
    """Distribution over seeds of one per-seed value (s)."""

    values: tuple[float, ...]  # one per seed that has the value, in seed order

    @property
    def n(self) -> int:
        """Seeds with a value."""
        return len(self.values)

    @property
    def mean(self) -> float:
        """Mean over seeds (nan without values)."""
        return float(np.mean(self.values)) if self.values else math.nan

    @property
    def se(self) -> float:
        """Standard error of the mean over seeds (nan with fewer than two)."""
        if self.n < 2:
            return math.nan
        return float(np.std(self.values, ddof=1)) / math.sqrt(self.n)

    @property
    def median(self) -> float:
        """Median over seeds (nan without values)."""
        return float(np.median(self.values)) if self.values else math.nan

    @property
    def quartiles(self) -> tuple[float, float]:
        """First and third quartile over seeds."""
        if not self.values:
            return math.nan, math.nan
        q1, q3 = np.percentile(self.values, [25, 75])
        return float(q1), float(q3)

    @property
    def range(self) -> tuple[float, float]:
        """Smallest and largest per-seed value."""
        if not self.values:
            return math.nan, math.nan
        return float(min(self.values)), float(max(self.values))

    def text(self) -> str:
        """``mean ± SE (median, IQR q1–q3, range lo–hi)`` as the report prints it."""
        if not self.values:
            return "—"
        if self.n < 2:
            return f"{self.mean:.2f}"
        head = f"{self.mean:.2f} ± {self.se:.2f}"
        (q1, q3), (lo, hi) = self.quartiles, self.range
        return f"{head} (median {self.median:.2f}, IQR {q1:.2f}–{q3:.2f}, {lo:.2f}–{hi:.2f})"


@dataclass(frozen=True)
class Across:
    """a − b across seeds: one paired mean difference per seed (s), and what they support."""

    a: str
    b: str
    diffs: dict[int, float]  # seed → mean paired T_m(a) − T_m(b) on that seed's missions

    @property
    def n(self) -> int:
        """Seeds with a difference."""
        return len(self.diffs)

    @property
    def mean(self) -> float:
        """Mean difference over seeds (nan without seeds)."""
        return float(np.mean(list(self.diffs.values()))) if self.diffs else math.nan

    @property
    def sd(self) -> float:
        """Seed-to-seed standard deviation of the difference (nan with fewer than two)."""
        return float(np.std(list(self.diffs.values()), ddof=1)) if self.n >= 2 else math.nan

    @property
    def half_width(self) -> float:
        """95 % Student-t half-width over seeds (nan with fewer than two)."""
        if self.n < 2:
            return math.nan
        return float(stats.t.ppf(0.5 + LEVEL / 2, self.n - 1)) * self.sd / math.sqrt(self.n)

    @property
    def wilcoxon_p(self) -> float:
        """Two-sided Wilcoxon signed-rank p over seeds (nan with fewer than two, or all zero)."""
        values = np.array(list(self.diffs.values()))
        if self.n < 2 or not np.any(values):
            return math.nan
        return float(stats.wilcoxon(values).pvalue)

    @property
    def win_rate(self) -> float:
        """Share of seeds at which a was faster (difference < 0)."""
        if not self.diffs:
            return math.nan
        return sum(d < 0 for d in self.diffs.values()) / self.n

    @property
    def detectable(self) -> float:
        """s, the smallest |difference| the seeds detect (5 % two-sided t test, 80 % power).

        From the measured seed-to-seed sd; nan with fewer than two seeds.
        """
        if self.n < 2:
            return math.nan
        df = self.n - 1
        factor = stats.t.ppf(0.5 + LEVEL / 2, df) + stats.t.ppf(POWER, df)
        return float(factor) * self.sd / math.sqrt(self.n)

    @property
    def verdict(self) -> str:
        """From the across-seed 95 % interval only: which is faster, or that none is shown.

        ``"<a> faster"``, ``"<b> faster"``, ``"no difference shown"``, or with one seed ``"one
        seed: no verdict"``.
        """
        if self.n < 2:
            return "one seed: no verdict"
        if self.mean + self.half_width < 0:
            return f"{self.a} faster"
        if self.mean - self.half_width > 0:
            return f"{self.b} faster"
        return "no difference shown"

    def text(self) -> str:
        """One line: the difference with its interval, the tests and the verdict."""
        if not self.diffs:
            return "—"
        if self.n < 2:
            return f"{self.mean:+.2f} s (one seed: no verdict)"
        p = "—" if math.isnan(self.wilcoxon_p) else f"{self.wilcoxon_p:.2g}"
        tail = (f"; detectable ≥ {self.detectable:.2f} s"
                if self.verdict == "no difference shown" else "")  # fmt: skip
        return (f"{self.mean:+.2f} ± {self.half_width:.2f} s over {self.n} seeds, "
                f"Wilcoxon p = {p}, {self.a} faster at {self.win_rate:.0%} of seeds: "
                f"**{self.verdict}**{tail}")  # fmt: skip


def set_at(name: str, seed: int, campaigns: Collection[str]) -> str:
    """The evaluation set of ``name`` at ``seed``: a campaign's seed name, a fixed set as is."""
    return seed_name(name, seed) if name in campaigns else name


def by_set(missions: Sequence[StoredMission]) -> dict[str, list[StoredMission]]:
    """The stored missions grouped by set."""
    out: dict[str, list[StoredMission]] = {}
    for m in missions:
        out.setdefault(m.set_name, []).append(m)
    return out


def approach_spread(
    sets: Mapping[str, Sequence[StoredMission]], name: str, seeds: Sequence[int],
    campaigns: Collection[str], sizes: Collection[int],
) -> Spread:  # fmt: skip
    """Over seeds, the mean T_m of ``name``'s set on ``sizes`` (successful missions)."""
    values = []
    for seed in seeds:
        times = [m.mission_time for m in sets.get(set_at(name, seed, campaigns), ())
                 if m.size in sizes and m.success]  # fmt: skip
        if times:
            values.append(float(np.mean(times)))
    return Spread(tuple(values))


def success_spread(
    sets: Mapping[str, Sequence[StoredMission]], name: str, seeds: Sequence[int],
    campaigns: Collection[str], sizes: Collection[int],
) -> Spread:  # fmt: skip
    """Over seeds, the share of ``name``'s missions on ``sizes`` that succeeded."""
    values = []
    for seed in seeds:
        flown = [m for m in sets.get(set_at(name, seed, campaigns), ()) if m.size in sizes]
        if flown:
            values.append(sum(m.success for m in flown) / len(flown))
    return Spread(tuple(values))


def across(
    missions: Sequence[StoredMission], a: str, b: str, seeds: Sequence[int],
    campaigns: Collection[str], sizes: Collection[int],
) -> Across:  # fmt: skip
    """a − b per seed (paired on the same missions, both successful) and across seeds."""  # noqa: D403
    diffs = {}
    for seed in seeds:
        s = paired_over(missions, set_at(a, seed, campaigns), set_at(b, seed, campaigns), sizes)
        if s.mean is not None:
            diffs[seed] = s.mean
    return Across(a, b, diffs)


def rank_in(value: float, spread: Spread) -> str:
    """Where ``value`` falls among the per-seed values: its percentile and the range."""
    if not spread.values or math.isnan(value):
        return "—"
    pct = stats.percentileofscore(spread.values, value, kind="mean")
    lo, hi = spread.range
    where = "inside" if lo <= value <= hi else "outside"
    return f"percentile {pct:.0f} of {spread.n} seeds ({where} their range {lo:.2f}–{hi:.2f} s)"


def trace_band(traces: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean ± SE over seeds of equal-index traces (best-so-far against evaluations).

    Each trace is one seed's best-so-far per evaluation (nan before it is defined). Returns
    (evaluation count, mean, SE) up to the shortest trace; SE is nan where fewer than two seeds
    are defined.
    """
    if not traces:
        return np.array([]), np.array([]), np.array([])
    length = min(len(t) for t in traces)
    stack = np.vstack([np.asarray(t[:length], dtype=float) for t in traces])
    defined = np.isfinite(stack)
    count = defined.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, np.nansum(stack, axis=0) / np.maximum(count, 1), np.nan)
        dev = np.where(defined, stack - mean, 0.0)
        sd = np.sqrt((dev**2).sum(axis=0) / np.maximum(count - 1, 1))
        se = np.where(count >= 2, sd / np.sqrt(np.maximum(count, 1)), np.nan)
    return np.arange(1, length + 1), mean, se
