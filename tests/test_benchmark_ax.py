"""Ax as a peer of the table benchmark (``ax``, ``ax-single``) on the synthetic table.

The runs need the optional extra ``ax`` and skip without it; the refusal without it is tested
where it is missing.
"""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys

import pytest
from test_benchmark import ENV, synthetic_table

from tuning.bench.runs import APPROACHES, RunSpec, inference_regret, run
from tuning.tabular.objective import table_of
from tuning.tabular.truth import Truth

HAS_AX = importlib.util.find_spec("ax") is not None


def _ax(table, approach, seed, budget):
    from tuning.bench.axruns import run_ax

    truth = Truth(table_of(table))
    per_task = APPROACHES[approach][0] == "per-task"
    evals, _, recommended, _, decision = run_ax(approach, seed, budget, per_task, truth)
    return evals, recommended, truth, decision


@pytest.mark.slow
@pytest.mark.parametrize(("approach", "budget"), [("ax", 18), ("ax-single", 18)])
def test_an_ax_run_recommends_a_grid_point_of_finite_regret_and_repeats_per_seed(
    tmp_path, approach, budget
):
    pytest.importorskip("ax")
    synthetic_table(tmp_path / "syn.db")
    evals, recommended, truth, decision = _ax(tmp_path / "syn.db", approach, 3, budget)
    again, recommended_again, _, _ = _ax(tmp_path / "syn.db", approach, 3, budget)
    assert evals == again and recommended == recommended_again
    assert len(evals) == budget and decision > 0
    grid = truth.table.grid
    assert all(grid.nearest(p) == p for p, _ in evals)  # every looked-up θ is a grid point
    family = APPROACHES[approach][0]
    regret = inference_regret(truth, family, recommended)
    assert math.isfinite(regret) and regret >= 0
    sets = recommended["per_task"].values() if family == "per-task" else [recommended["params"]]
    for theta in sets:
        assert theta["T"] in grid.t_values and theta["delta_opt"] in grid.delta_values
    other, _, _, _ = _ax(tmp_path / "syn.db", approach, 4, 2 * len(truth.table.tasks))
    assert other != evals[: len(other)]  # another seed, other Sobol points


def test_an_ax_run_is_scored_like_every_other_run(tmp_path):
    pytest.importorskip("ax")
    synthetic_table(tmp_path / "syn.db")
    result = run(RunSpec("ax-single", 0, 12, str(tmp_path / "syn.db"), 2), tmp_path / "studies")
    assert result.family == "per-task" and result.evaluations == 12
    assert len(result.oracle_per_task) == len(result.cpu_s) == 12
    assert math.isfinite(result.inference) and result.decision_cpu_s > 0


@pytest.mark.skipif(HAS_AX, reason="Ax is installed: the refusal is for an environment without it")
def test_asking_for_ax_without_the_extra_is_one_line_naming_it_and_exit_2(tmp_path):
    synthetic_table(tmp_path / "syn.db")
    cmd = [sys.executable, "-m", "tuning.benchmark", "--table", "syn.db", "--out", "bm",
           "--init-per-task", "2", "--approaches", "random,ax"]  # fmt: skip
    res = subprocess.run(cmd, env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "mjswarm[ax]" in res.stderr, res.stderr
    assert not (tmp_path / "bm").exists()
