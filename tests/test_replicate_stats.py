"""Across-seed statistics on synthetic evaluation stores: a known difference is found, none is
not claimed, and one campaign's interval never makes a verdict."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tuning.paper import compare
from tuning.paper import replicates as rp
from tuning.paper import replicates_report as rp_report
from tuning.paper.evalstore import EvaluationStore, StoredMission
from tuning.paper.plans import seed_name

SIZES = (2, 4, 6, 8, 10, 12)
SCENARIOS = 3
CAMPAIGNS = ("average", "single")
LARGE = (8, 10, 12)


def build_store(path, shifts: dict[int, float], noise: float = 0.02, fail_every: int = 0,
                seed: int = 0) -> list[StoredMission]:  # fmt: skip
    """An evaluation store of average and single at seeds ``shifts``: single's T_m on every
    mission is average's + ``shifts[seed]`` + noise (s); each seed's campaign also moves both
    sets by a common offset, which the pairing must cancel."""
    rng = np.random.default_rng(seed)
    store = EvaluationStore(path, {"synthetic": True})
    base = {(n, k): 8.0 + 0.4 * n + rng.normal(0, 0.5) for n in SIZES for k in range(SCENARIOS)}
    count = 0
    for s, shift in shifts.items():
        offset = rng.normal(0, 0.3)  # the campaign's own draw, common to both of its sets
        for key, delta in (("average", 0.0), ("single", shift)):
            name = seed_name(key, s)
            store.add_set(name, {"params": {"m": 4, "T": 1.5 + 0.01 * s, "delta_opt": 0.1}})
            for (n, k), t in base.items():
                count += 1
                failed = fail_every > 0 and count % fail_every == 0
                store.add_mission(StoredMission(
                    name, n, k, 0, 1000 + k, 2000 + k, "failed" if failed else "ok",
                    "collision" if failed else None,
                    None if failed else t + offset + delta + rng.normal(0, noise),
                    None, 1.0, 1.0, 0.0))  # fmt: skip
    missions = store.missions()
    store.close()
    return missions


def test_a_known_difference_across_seeds_is_found(tmp_path):
    shifts = {s: -0.3 + d for s, d in enumerate([0.05, -0.04, 0.02, -0.06, 0.03, 0.0, -0.01,
                                                 0.04, -0.02, 0.01])}  # fmt: skip
    missions = build_store(tmp_path / "e.db", shifts)
    result = rp.across(missions, "single", "average", sorted(shifts), CAMPAIGNS, LARGE)
    assert result.n == 10
    assert result.mean == pytest.approx(-0.3, abs=0.03)
    assert result.mean + result.half_width < 0
    assert result.verdict == "single faster"
    assert result.win_rate == 1.0
    assert result.wilcoxon_p < 0.01
    assert "**single faster**" in result.text()


def test_no_difference_is_not_claimed_even_where_each_campaign_claims_one(tmp_path):
    """The per-seed differences of the held-out check: each seed's own interval excludes 0, in
    both directions; across the seeds there is no verdict, and the detectable difference says
    what the seeds could have shown."""
    shifts = {0: 0.10, 1: -0.07, 2: -0.22, 3: 0.04}
    missions = build_store(tmp_path / "e.db", shifts, noise=0.01)
    for s in shifts:  # one campaign: its own interval over missions "shows" a difference
        one = compare.paired_over(missions, seed_name("single", s), seed_name("average", s),
                                  set(LARGE))  # fmt: skip
        assert abs(one.mean) > one.ci95
    result = rp.across(missions, "single", "average", sorted(shifts), CAMPAIGNS, LARGE)
    assert result.verdict == "no difference shown"
    assert result.mean == pytest.approx(np.mean(list(shifts.values())), abs=0.02)
    assert result.win_rate == 0.5
    sd = np.std(list(shifts.values()), ddof=1)
    assert result.sd == pytest.approx(sd, rel=0.1)
    assert result.detectable > abs(result.mean)
    assert result.detectable == pytest.approx(
        (3.182446 + 0.978472) * result.sd / 2, rel=1e-4
    )  # t_.975,3 + t_.80,3
    assert "detectable ≥" in result.text()


def test_one_seed_makes_no_verdict_however_clear_its_campaign(tmp_path):
    missions = build_store(tmp_path / "e.db", {0: -1.0}, noise=0.001)
    result = rp.across(missions, "single", "average", [0], CAMPAIGNS, LARGE)
    assert result.n == 1 and result.mean == pytest.approx(-1.0, abs=0.01)
    assert result.verdict == "one seed: no verdict"
    assert math.isnan(result.half_width) and math.isnan(result.detectable)


def test_the_per_seed_difference_pairs_missions_and_skips_failures(tmp_path):
    shifts = {0: 0.2, 1: -0.1, 2: 0.3}
    missions = build_store(tmp_path / "e.db", shifts, fail_every=7)
    result = rp.across(missions, "single", "average", sorted(shifts), CAMPAIGNS, SIZES)
    by = {(m.set_name, m.size, m.scenario): m for m in missions}
    for s, diff in result.diffs.items():
        pairs = [by[(seed_name("single", s), n, k)].mission_time
                 - by[(seed_name("average", s), n, k)].mission_time
                 for n in SIZES for k in range(SCENARIOS)
                 if by[(seed_name("single", s), n, k)].success
                 and by[(seed_name("average", s), n, k)].success]  # fmt: skip
        assert len(pairs) < len(SIZES) * SCENARIOS  # some failed, and were left out
        assert diff == pytest.approx(np.mean(pairs))


def test_spread_over_seeds(tmp_path):
    shifts = {0: 0.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0}
    missions = build_store(tmp_path / "e.db", shifts, fail_every=5)
    sets = rp.by_set(missions)
    spread = rp.approach_spread(sets, "average", sorted(shifts), CAMPAIGNS, LARGE)
    per_seed = [np.mean([m.mission_time for m in sets[seed_name("average", s)]
                         if m.size in LARGE and m.success]) for s in shifts]  # fmt: skip
    assert spread.values == pytest.approx(per_seed)
    assert spread.se == pytest.approx(np.std(per_seed, ddof=1) / math.sqrt(5))
    assert spread.range == (min(per_seed), max(per_seed))
    q1, q3 = spread.quartiles
    assert min(per_seed) <= q1 <= spread.median <= q3 <= max(per_seed)
    success = rp.success_spread(sets, "average", sorted(shifts), CAMPAIGNS, SIZES)
    assert 0.7 < success.mean < 0.9  # one mission in five failed
    fixed = rp.approach_spread(sets, "hand_tuned", sorted(shifts), CAMPAIGNS, LARGE)
    assert fixed.n == 0 and fixed.text() == "—"


def test_where_a_value_falls_among_the_seeds():
    spread = rp.Spread((1.0, 2.0, 3.0, 4.0))
    assert "inside" in rp.rank_in(2.5, spread) and "percentile 50" in rp.rank_in(2.5, spread)
    assert "outside" in rp.rank_in(5.0, spread)


def test_the_convergence_band_over_seeds():
    traces = [np.array([np.nan, 3.0, 2.0, 1.0]), np.array([np.nan, np.nan, 4.0, 3.0, 2.0])]
    count, mean, se = rp.trace_band(traces)
    assert list(count) == [1, 2, 3, 4]  # up to the shortest trace
    assert np.isnan(mean[0]) and mean[1] == 3.0 and np.isnan(se[1])  # one seed defined
    assert mean[2] == 3.0 and se[2] == pytest.approx(1.0)  # sd √2 over √2 seeds


def synthetic_reproduction(tmp_path, seeds, shift_of):
    """A smoke-scale reproduction at ``seeds`` whose evaluation store holds synthetic missions:
    each approach's T_m is a common base + ``shift_of(approach, seed)`` (s); nothing is flown."""
    from tuning.paper import plans
    from tuning.paper.reproduce import Reproduction

    repro = Reproduction(tmp_path / "out", plans.SCALES["smoke"], seeds=seeds)
    rng = np.random.default_rng(3)
    base = {(n, k): 6.0 + n + rng.normal(0, 0.3) for n in repro.scale.sizes for k in range(2)}
    for s in seeds:
        for key in rp_report.KEYS:
            name = seed_name(key, s)
            repro.evaluation.add_set(
                name, {"params": {"m": 4, "T": 1.5, "delta_opt": 0.1 + s / 100}}
            )
            for (n, k), t in base.items():
                time = t + shift_of(key, s)
                repro.evaluation.add_mission(
                    StoredMission(name, n, k, 0, 1, 1, "ok", None, time, None, 1.0, 1.0, 0.0)
                )
    return repro


def test_the_report_section_claims_only_what_the_seeds_show(tmp_path):
    noise = {0: 0.1, 1: -0.12, 2: 0.05, 3: -0.04, 4: 0.02}

    def shift_of(key, seed):
        return {"single": -0.5 + noise[seed] / 5, "random": noise[seed]}.get(key, 0.0)

    repro = synthetic_reproduction(tmp_path, (0, 1, 2, 3, 4), shift_of)
    missions = repro.evaluation.missions()
    text = "\n".join(rp_report.section(repro, missions))
    assert "## Across campaign seeds (5 seeds: 0–4)" in text
    assert "Seeds with every approach's recommendation flown: 5 of 5" in text
    single = next(
        line for line in text.splitlines() if line.startswith("- **single − average, all")
    )
    assert "**single faster**" in single and "over 5 seeds" in single
    rand = next(line for line in text.splitlines() if line.startswith("- **average − random, all"))
    assert "**no difference shown**" in rand and "detectable ≥" in rand
    assert (tmp_path / "out" / rp_report.FIGURE).is_file()

    across = rp_report.comparisons_across(missions, rp_report.seeds_in(missions), repro.scale.sizes)
    assert across[("single", "average", "small")].verdict == "single faster"


def test_findings_draw_no_verdict_from_one_campaign(tmp_path):
    """A huge one-campaign difference: the findings label it one campaign's and claim nothing."""
    from tuning.paper import findings as fd

    repro = synthetic_reproduction(tmp_path, (0,), lambda key, seed: -2.0 if key == "single" else 0)
    missions = repro.evaluation.missions()
    comparisons = {(a, b): compare.paired(missions, a, b) for a, b in compare.COMPARISONS}
    cells = compare.table2(missions)
    lines = fd.findings([], {}, cells, comparisons, (2, 4, 8))
    small = next(line for line in lines if line.startswith("**Small swarms"))
    assert "in one campaign" in small and "No verdict: one campaign seed" in small
    assert "agrees" not in small and "significant" not in small
