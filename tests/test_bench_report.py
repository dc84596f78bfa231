"""The benchmark report from stored runs on synthetic tables: figure, text, landscape, MuJoCo."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

from tuning.bench import report
from tuning.bench.landscape import anova, landscape
from tuning.bench.runs import APPROACHES, RunResult
from tuning.tabular.data import FORMAT, VERSION, load, write
from tuning.tabular.grid import Grid
from tuning.tabular.truth import Truth

REPO = Path(__file__).resolve().parent.parent
TASKS = (0, 1)
SHARED = ("average", "random", "tpe")
PER_TASK = ("single", "tpe-single")
INFO = {"command": "python -m tuning.benchmark", "results": "bm/benchmark.db", "wall_s": 1.0,
        "table": "t.db"}  # fmt: skip


def table(path: Path, score: Callable[[int, float, float], float], fail=lambda i, j, k: False):
    """A 6 × 3 × 3 table of ``score(m, T, δ_opt)`` (s, + task) with ``fail(i, j, k)`` failing."""
    grid = Grid.even(3, 3)
    rows = []
    for task in TASKS:
        for i, j, k in grid.points():
            th = grid.params(i, j, k)
            ok = not fail(i, j, k)
            rows.append(
                {"task": task, "i_m": i, "i_t": j, "i_d": k, "m": th.m, "T": th.T,
                 "delta_opt": th.delta_opt, "seed": 0, "status": "ok" if ok else "failed",
                 "success": int(ok), "reason": None if ok else "deadlock",
                 "mission_time": score(th.m, th.T, th.delta_opt) + task if ok else None,
                 "cpu_s": 0.5, "wall_s": 1.0, "compute_s": 0.1, "code_version": "synthetic"}
            )  # fmt: skip
    meta = {"format": FORMAT, "version": VERSION, "grid": grid.to_dict(), "tasks": list(TASKS),
            "profile_name": "orin-nano", "planner": "qp"}  # fmt: skip
    write(path, meta, rows)
    return Truth(load(path))


def interior(m: int, t: float, d: float) -> float:
    """A bowl with its minimum at m = 4, T = 1.15 s, δ_opt = 0.105 s (interior)."""
    return 5.0 + (m - 4) ** 2 + (t - 1.15) ** 2 + 100 * (d - 0.105) ** 2


def on_bound(m: int, t: float, d: float) -> float:
    """Falls with m: the minimum at m = 7, T = 1.15 s, δ_opt = 0.105 s."""
    return 5.0 - m + (t - 1.15) ** 2 + 100 * (d - 0.105) ** 2


def runs(approaches: Sequence[str], seeds: int = 4, budgets: Sequence[int] = (20, 40)):
    """Stored-run stand-ins: decreasing oracle traces, growing CPU, a scattered inference."""
    rng = np.random.default_rng(0)
    out = []
    for a in approaches:
        family = APPROACHES[a][0]
        for b in budgets:
            for s in range(seeds):
                trace = sorted(rng.uniform(0.0, 0.5, b), reverse=True)
                per_task = [np.nan, *trace[1:]]
                out.append(RunResult(
                    key=f"{a}/s{s}/b{b}", approach=a, family=family, seed=s, budget=b,
                    evaluations=b, oracle_shared=trace, oracle_per_task=per_task,
                    cpu_s=list(np.cumsum(rng.uniform(0.1, 1.0, b))),
                    inference=float(rng.uniform(0, 0.2)), recommended={}, mission_cpu_s=1.0,
                    decision_cpu_s=1.0, wall_s=1.0,
                ))  # fmt: skip
    return out


def _write(tmp_path: Path, truth: Truth, rs: list[RunResult], replicates: Path | None = None):
    md, png = tmp_path / "bm.md", tmp_path / "bm" / "regret.png"
    png.parent.mkdir(exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no matplotlib (or numpy) warning while writing
        report.write(md, png, rs, truth, INFO, replicates)
    return md.read_text(), png


def _rows_of_panels(png: Path) -> int:
    from matplotlib.image import imread

    height, width = imread(png).shape[:2]
    return round(height / width * 12 / 4.3)  # the figure is 12 in wide, 4.3 in per row


def test_shared_runs_only_draw_no_per_task_panels_and_no_warnings(tmp_path):
    truth = table(tmp_path / "t.db", interior)
    text, png = _write(tmp_path, truth, runs(SHARED))
    assert _rows_of_panels(png) == 1
    assert "| average | shared | 40 | 4 |" in text and "single" not in text.split("## Final")[1]


def test_both_families_draw_both_rows_and_the_report_sections(tmp_path):
    truth = table(tmp_path / "t.db", interior)
    text, png = _write(tmp_path, truth, runs(SHARED + PER_TASK, seeds=3))
    assert _rows_of_panels(png) == 2
    for needle in ("**shared, budget 20**", "**per-task, budget 40**", "average vs tpe, oracle",
                   "single vs tpe-single, inference", "median over all seeds",
                   "- fewer than 20: average at 20 (3 seeds", "## The landscape of the table",
                   "The optimum's cell and its grid neighbours"):  # fmt: skip
        assert needle in text


def test_the_seed_rule_is_reported_per_run(tmp_path):
    truth = table(tmp_path / "t.db", interior)
    text, _ = _write(tmp_path, truth, runs(("average",), seeds=20, budgets=(20,)))
    assert "- ≥ 20 seeds: average at 20 (20 seeds; decisions 1 s CPU per run: ≥ 20 met)." in text
    assert "- fewer than 20: none." in text


@pytest.mark.parametrize(("score", "bound"), [(interior, None), (on_bound, "m = 7")])
def test_the_bound_sentence_appears_exactly_when_the_optimum_is_on_a_bound(tmp_path, score, bound):
    truth = table(tmp_path / "t.db", score)
    text, _ = _write(tmp_path, truth, runs(("average",), seeds=2, budgets=(20,)))
    tail = "a tuner that stays away from the bound is measurably wrong, not unlucky"
    if bound is None:
        assert tail not in text and "is interior to the domain on every axis" in text
    else:
        assert f"the optimum sits on the bound {bound}: {tail}" in text
        assert text.count(tail) == 1


def test_anova_recovers_a_known_interaction():
    m, t, d = np.meshgrid(np.arange(6.0), np.arange(4.0), np.arange(3.0), indexing="ij")
    mc, tc = m - m.mean(), t - t.mean()
    shares = anova(2.0 * mc + 1.0 * d + 3.0 * mc * tc)
    total = (2.0 * mc + d + 3.0 * mc * tc).var()
    assert shares["m×T"] == pytest.approx(9.0 * (mc * tc).var() / total)
    assert shares["m"] == pytest.approx(4.0 * mc.var() / total)
    assert shares["T"] == pytest.approx(0.0, abs=1e-12)
    assert shares["m×δ_opt"] == pytest.approx(0.0, abs=1e-12)
    assert shares["rest"] == pytest.approx(0.0, abs=1e-9)


def test_the_neighbours_table_lists_the_optimum_and_its_neighbours(tmp_path):
    truth = table(tmp_path / "t.db", interior, fail=lambda i, j, k: (i, j, k) == (2, 2, 1))
    land = landscape(truth)
    cells = {(n.axis, n.step): n for n in land.neighbours}
    assert set(cells) == {("", 0), ("m", -1), ("m", 1), ("T", -1), ("T", 1), ("δ_opt", -1),
                          ("δ_opt", 1)}  # fmt: skip
    best = cells[("", 0)]
    assert (best.params.m, best.params.T, best.params.delta_opt) == (4, 1.15, 0.105)
    assert best.gap == 0 and all(n.gap > 0 for n in land.neighbours if n.axis)
    assert cells[("T", 1)].failing == TASKS and cells[("m", 1)].failing == ()
    assert cells[("m", -1)].params.m == 3 and cells[("δ_opt", 1)].params.delta_opt == 0.2
    assert not land.on_bound and land.best_delta_interior


def test_the_neighbours_of_an_optimum_on_the_bound_stop_at_the_grid(tmp_path):
    land = landscape(table(tmp_path / "t.db", on_bound))
    steps = {(n.axis, n.step) for n in land.neighbours}
    assert ("m", 1) not in steps and ("m", -1) in steps and land.on_bound == ("m = 7",)


def test_the_replicates_section_reads_the_stored_reproduction(tmp_path):
    replicates = REPO / "docs" / "replicates"
    if not (replicates / "evaluation.db").is_file():
        pytest.skip("no replicated reproduction stored")
    truth = table(tmp_path / "t.db", interior)
    rs = runs(("average", "average-paper", "random"), budgets=(53,))
    text, _ = _write(tmp_path, truth, rs, replicates)
    section = text.split("## Beside the MuJoCo replicates")[1]
    # the reproduction's campaigns flew the paper's method: its runs on the table are compared
    assert "the average approach's are `average-paper`" in section
    assert "53 evaluations (the reduced scale: 3 per task × 6 tasks + 35)" in section
    assert "- MuJoCo, recommendation on the circles, all sizes: " in section
    assert "- Table, inference regret at 53: " in section and "over 4 seeds" in section
    assert "reproduce the MuJoCo verdict" in section


def test_the_verdict_sentence_says_whether_the_table_reproduces_mujoco():
    from tuning.bench.mujoco import verdict_sentence
    from tuning.paper.replicates import Across

    random_faster = Across("average", "random", {s: 0.2 + 0.01 * s for s in range(6)})
    none = Across("average", "random", {s: (-1) ** s * 0.1 for s in range(6)})
    same = verdict_sentence(random_faster, random_faster, random_faster)
    assert same.startswith("The table reproduces the MuJoCo verdict (**random faster**).")
    assert "agree" in same
    differs = verdict_sentence(random_faster, none, random_faster)
    assert "does not reproduce" in differs and "does not explain the difference" in differs
    scoring = verdict_sentence(random_faster, none, none)
    assert "accounts for the difference" in scoring
    assert "no paired" in verdict_sentence(random_faster, Across("average", "random", {}), none)


def test_the_ablation_pairs_each_method_with_the_papers_and_the_default_on_the_same_seeds(tmp_path):
    truth = table(tmp_path / "t.db", on_bound)
    rs = runs(("average", "average-paper", "average-design", "random"), seeds=5, budgets=(20,))
    for r in rs:  # each run recommends one θ; the paper's at m = 4, the others at m = 7
        r.recommended["params"] = {"m": 4 if r.approach == "average-paper" else 7, "T": 1.15,
                                   "delta_opt": 0.105}  # fmt: skip
    text, _ = _write(tmp_path, truth, rs)
    ablation = text.split("## Ablation")[1].split("## ")[0]
    by = {r.approach: {x.seed: x.inference for x in rs if x.approach == r.approach} for r in rs}
    gap = np.mean([by["average-design"][s] - by["average-paper"][s] for s in range(5)])
    row = next(line for line in ablation.splitlines() if line.startswith("| average-design |"))
    assert f"{gap:+.3f} [" in row  # the paired difference over the five common seeds
    assert "average-design" not in text.split("## Paired across seeds")[1].split("## ")[0]
    where = text.split("## Diagnosis")[1].split("## ")[0]
    assert "| average-paper | 20 | 4.0 ± 0.0 | 0% |" in where  # none of its five at m = 7
    # the design's m: the paper's cycle never reaches m ≥ 5 with 3 points per task
    cycle = next(line for line in where.splitlines() if line.startswith("| 3 | cycle |"))
    assert cycle.endswith("| 0% | 0% | 0% |")
    verdicts = text.split("## The defaults against their peers")[1].split("## ")[0]
    assert "- − random:" in verdicts and "- − average-paper" not in verdicts
