"""The SOCP backend: the exact subproblem (Ipopt's) as a cone program; profiles that lack it."""

from __future__ import annotations

import glob
import json
import os
import sqlite3
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_atomica import assert_valid_plan, moving_neighbours

from mjswarm.atomica import plan, socp
from mjswarm.atomica.compute import ComputeProfile, load_profile, resolve_profile
from mjswarm.atomica.params import DEFAULT_BACKEND, FLOOR_Z, PlannerLimits, PlannerParams
from mjswarm.cli.calibrate import Sample, extend
from mjswarm.curves.trajectory import Trajectory
from mjswarm.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
LIM = PlannerLimits()


def _scene(seed: int, m: int, n_nb: int):
    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0, 1.5])
    commit = Trajectory.hover(start, 0.0, 1.0)
    goal = start + np.array([4.0, 1.0, 0.2])
    return commit, goal, moving_neighbours(rng, start, n_nb, 0.0), PlannerParams(m, 1.5, 0.1)


@pytest.mark.parametrize(("m", "n_nb"), [(2, 0), (3, 2), (4, 5), (7, 3)])
def test_one_iteration_reaches_the_exact_optimum_ipopt_reaches(m: int, n_nb: int) -> None:
    """Both solve the same convex program (v/a balls, smooth terminal cost): same optimum."""
    commit, goal, nbs, params = _scene(10 * m + n_nb, m, n_nb)
    exact = plan(commit, 0.0, goal, nbs, params, max_iterations=1, backend="ipopt")
    cone = plan(commit, 0.0, goal, nbs, params, max_iterations=1, backend="socp")
    assert exact.iterations_accepted == cone.iterations_accepted == 1
    assert cone.costs[-1] == pytest.approx(exact.costs[-1], rel=1e-5)
    np.testing.assert_allclose(cone.trajectory.ctrl, exact.trajectory.ctrl, atol=2e-3)
    assert_valid_plan(cone, commit, 0.0, nbs)


def test_the_working_set_gives_the_full_programs_solution(monkeypatch) -> None:
    commit, goal, nbs, params = _scene(5, 4, 6)
    ws = plan(commit, 0.0, goal, nbs, params, max_iterations=1, backend="socp")
    monkeypatch.setattr(socp, "WS_ROUNDS", 0)  # every separation and floor row in one solve
    full = plan(commit, 0.0, goal, nbs, params, max_iterations=1, backend="socp")
    assert ws.iterations_accepted == full.iterations_accepted == 1
    np.testing.assert_allclose(ws.costs, full.costs, rtol=1e-6)  # optima, to the solver's tol
    np.testing.assert_allclose(ws.trajectory.ctrl, full.trajectory.ctrl, atol=1e-4)
    rows = lambda res: sum(w.inner_row_iterations for w in res.work)  # noqa: E731
    assert rows(ws) < rows(full)  # the working set is smaller, not the same program


def test_an_iterate_off_the_qp_polytope_needs_no_other_solver() -> None:
    """A commit that touches the true balls (an Ipopt plan) is solved as a cone program too."""
    params = PlannerParams(4, 1.5, 0.1)
    goal = np.array([8.0, 3.0, 0.0])
    commit = Trajectory.hover(np.zeros(3), 0.0, 1.0)
    first = plan(commit, 0.0, goal, [], params, replace(LIM, rho=200.0), max_iterations=6,
                 backend="ipopt")  # fmt: skip
    commit = commit.splice(first.trajectory, 0.0)
    res = plan(commit, params.h, goal, [], params, max_iterations=3, backend="socp")
    assert res.iterations_accepted >= 1 and {w.backend for w in res.work} == {"socp"}
    assert_valid_plan(res, commit, params.h, [])


def test_an_unsolved_program_is_rejected_not_raised(monkeypatch) -> None:
    monkeypatch.setattr(socp, "SOLVED", set())  # every Clarabel status counts as unsolved
    commit, goal, nbs, params = _scene(2, 3, 2)
    res = plan(commit, 0.0, goal, nbs, params, max_iterations=3, backend="socp")
    assert res.status == "rejected" and res.iterations_accepted == 0
    np.testing.assert_array_equal(res.costs, [res.costs[0]])


# --------------------------------------------------------------------------- profiles
def _profile_without_socp(tmp_path: Path) -> Path:
    raw = resolve_profile(None).to_dict()
    raw.pop("socp")
    path = tmp_path / "before-socp.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_a_profile_calibrated_before_the_backend_loads_and_refuses_only_its_plans(tmp_path):
    old = load_profile(_profile_without_socp(tmp_path))
    assert "socp" not in old.coefficients
    commit, goal, nbs, params = _scene(1, 3, 1)
    plan(commit, 0.0, goal, nbs, params, max_iterations=1, backend="qp", profile=old)
    with pytest.raises(ConfigError, match="no socp coefficients"):
        plan(commit, 0.0, goal, nbs, params, max_iterations=1, backend="socp", profile=old)
    measured = plan(commit, 0.0, goal, nbs, params, backend="socp", compute="measured",
                    profile=old)  # fmt: skip
    assert measured.iterations_run >= 1  # measured charges need no coefficients


def test_play_on_such_a_profile_with_the_socp_planner_is_one_line_and_exit_2(tmp_path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mjswarm.play", "task0", "--planner", "socp", "--no-record",
         "--compute-profile", str(_profile_without_socp(tmp_path))],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "no socp coefficients" in out.stderr


def test_every_committed_study_keeps_its_profile_identity() -> None:
    """A backend's section added to a profile changes no stored study's identity (resume)."""
    files = {Path(p).stem: p for p in glob.glob(str(ROOT / "docs/**/*.yaml"), recursive=True)}
    stored = []
    for path in glob.glob(str(ROOT / "docs/**/*.db"), recursive=True):
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master")}
            if "meta" in tables:
                rows = dict(db.execute("SELECT key, value FROM meta").fetchall())
                if "compute_profile" in rows:  # an evaluation's (a benchmark's names its table)
                    stored.append(json.loads(rows["compute_profile"]))
            if "studies" in tables:
                for (settings,) in db.execute("SELECT settings FROM studies"):
                    stored.append(json.loads(settings)["compute_profile"])
    assert len(stored) >= 10, "the committed studies are missing"
    for profile in stored:
        current = resolve_profile(files.get(profile["name"], profile["name"]))
        assert current.to_dict(DEFAULT_BACKEND) == profile
    assert "socp" in resolve_profile(None).coefficients  # while the profiles gained a section


def test_extending_a_calibration_adds_the_backend_in_its_time_units() -> None:
    base = resolve_profile(None)
    base = ComputeProfile("base", "m", "d", {b: base.coefficients[b] for b in ("ipopt", "qp")})
    today = ComputeProfile(  # this machine runs twice as slow today, every backend alike
        "today", "m", "d", {b: {k: 2 * v for k, v in c.items()} for b, c in
                            resolve_profile(None).coefficients.items()},  # fmt: skip
    )
    data = [Sample("qp", "qp", 4, 2, {"iteration": 1, "interval": 8, "solve": 2,
                                       "row_work": 1e5, "var_work": 7e4}, 1e-3)]  # fmt: skip
    out = extend(base, today, data)
    assert out.coefficients["ipopt"] == base.coefficients["ipopt"]  # kept, not refitted
    assert out.coefficients["qp"] == base.coefficients["qp"]
    for key, value in resolve_profile(None).coefficients["socp"].items():
        assert out.coefficients["socp"][key] == pytest.approx(value)  # halved back: base's units


def test_a_drone_starting_at_d_min_from_a_neighbour_still_gets_a_plan() -> None:
    """Rows of the fixed initial points sit at d_min, short of the solve's margin: the program
    is kept feasible at its current iterate (as the QP's), so the drone plans away, not stalls."""
    params = PlannerParams(4, 1.5, 0.1)
    own = Trajectory.hover(np.array([0.0, 0.0, 1.5]), 0.0, 1.0)
    neighbour = Trajectory.hover(np.array([LIM.d_min, 0.0, 1.5]), 0.0, 1.0)  # touching
    goal = np.array([-3.0, 1.0, 1.5])
    res = plan(own, 0.0, goal, [neighbour], params, max_iterations=3, backend="socp")
    assert res.iterations_accepted >= 1 and res.status != "rejected", res.status
    assert_valid_plan(res, own, 0.0, [neighbour])


def test_plans_keep_above_the_floor_where_the_way_down_is_shorter() -> None:
    """A goal below the floor: the plan ends at FLOOR_Z, every control point above it."""
    params = PlannerParams(4, 1.5, 0.1)
    own = Trajectory.hover(np.array([0.0, 0.0, 0.6]), 0.0, 1.0)
    res = plan(own, 0.0, np.array([1.0, 0.0, -2.0]), [], params, max_iterations=10,
               backend="socp")  # fmt: skip
    assert res.iterations_accepted >= 1
    assert res.trajectory.ctrl[..., 2].min() >= FLOOR_Z - 1e-6
    assert res.trajectory.final_position[2] == pytest.approx(FLOOR_Z, abs=1e-3)
    qp_plan = plan(own, 0.0, np.array([1.0, 0.0, -2.0]), [], params, max_iterations=10)
    assert qp_plan.trajectory.ctrl[..., 2].min() < 0  # the QP, without a floor, goes through it


def test_the_cached_objective_pattern_gives_the_dense_constructions_matrix():
    shape = socp.SOCPShape(3, ())
    dense = shape.p_snap
    for weight in (1.0, 0.37, 2.5e3, 1e-310, 0.0, np.inf, np.nan):
        with np.errstate(invalid="ignore"):  # inf·0: the dense construction's own NaNs
            want = socp.sparse.csc_matrix(np.triu(np.pad(weight * dense, ((0, 1), (0, 1)))))
            got = shape.objective_matrix(weight)
        assert got.shape == want.shape
        for part in ("data", "indices", "indptr"):
            assert getattr(got, part).tobytes() == getattr(want, part).tobytes(), (weight, part)
