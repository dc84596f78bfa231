"""Compute model: profiles, charges, the budget rule, machine-independent missions (§6.1)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjswarm import atomica
from mjswarm.atomica.backend import SolverWork
from mjswarm.atomica.compute import (
    DEFAULT_PROFILE,
    FEATURES,
    load_profile,
    resolve_profile,
    shipped_profiles,
    write_profile,
)
from mjswarm.atomica.params import PlannerParams
from mjswarm.curves.trajectory import Trajectory
from mjswarm.errors import ConfigError
from mjswarm.host import cpu_flags
from mjswarm.mission import run_mission
from mjswarm.scenario import base_task

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
PROFILE = resolve_profile(None)


def test_default_profile_names_its_machine_and_has_every_coefficient() -> None:
    assert PROFILE.name == DEFAULT_PROFILE and PROFILE.machine and PROFILE.calibrated
    assert resolve_profile("default") == PROFILE  # the old name still means "the default"
    for backend, feats in FEATURES.items():
        assert set(PROFILE.coefficients[backend]) == set(feats)
        assert all(v >= 0 for v in PROFILE.coefficients[backend].values())


@pytest.mark.parametrize("name", shipped_profiles())
def test_every_shipped_profile_says_what_it_stands_for_and_where_its_ratio_comes_from(name):
    profile = resolve_profile(name)
    assert profile.name == name and profile.stands_for and profile.source
    assert 0 < profile.speedup < 100
    assert profile.coefficients == PROFILE.coefficients  # one shared calibration
    guide = (ROOT / "docs" / "compute.md").read_text()
    assert f"`{name}`" in guide, f"docs/compute.md's profiles table lacks {name}"


def test_shipped_profiles_span_a_range_of_onboard_speeds() -> None:
    speeds = sorted(resolve_profile(n).speedup for n in shipped_profiles())
    assert len(speeds) >= 4 and speeds[-1] / speeds[0] >= 5  # Pi 4 … desktop: 5.8×


def test_a_profile_that_names_a_missing_calibration_is_a_config_error(tmp_path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("name: p\ncalibration: nowhere\nspeedup: 1\n")
    with pytest.raises(ConfigError, match="calibration"):
        load_profile(path)
    path.write_text("name: p\ncalibration: dev-vm\nspeedup: 1\nmachine: x\n")
    with pytest.raises(ConfigError, match="come from the calibration"):
        load_profile(path)


def test_charge_is_linear_in_the_work_and_divided_by_the_speedup() -> None:
    w1 = SolverWork("ipopt", intervals=3, solves=1, inner_iterations=5, inner_row_iterations=500)
    w2 = dataclasses.replace(w1, solves=2, inner_iterations=10, inner_row_iterations=1000,
                             intervals=6)  # fmt: skip
    base = dataclasses.replace(PROFILE, speedup=1.0)
    assert base.charge(w2) == pytest.approx(2 * base.charge(w1))
    fast = dataclasses.replace(PROFILE, speedup=4.0)
    assert fast.charge(w1) == pytest.approx(base.charge(w1) / 4.0)
    assert 0 < base.minimum("ipopt", 3) <= base.charge(w1)


def test_profile_round_trips_through_its_file(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    write_profile(path, PROFILE, "a comment")
    back = load_profile(path)
    for backend, coef in PROFILE.coefficients.items():
        assert back.coefficients[backend] == pytest.approx(coef, rel=1e-6)
    assert back.speedup == PROFILE.speedup and back.machine == PROFILE.machine


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d["ipopt"].pop("inner_row"), "ipopt.inner_row: missing"),
        (lambda d: d["qp"].__setitem__("solve", -1e-3), "qp.solve: expected a finite number >= 0"),
        (lambda d: d["qp"].__setitem__("solve", float("nan")), "qp.solve"),
        (lambda d: d["qp"].__setitem__("solve", "fast"), "qp.solve"),
        (lambda d: d.__setitem__("speedup", 0), "speedup"),
        (lambda d: d.__setitem__("colour", "red"), "unknown field"),
        (lambda d: d["ipopt"].__setitem__("magic", 1.0), "unknown coefficient"),
        (lambda d: d.pop("qp"), "qp: expected a mapping"),
    ],
)
def test_malformed_profile_is_a_config_error_naming_the_field(tmp_path, edit, needle) -> None:
    raw = PROFILE.to_dict()
    edit(raw)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=needle):
        load_profile(path)


@pytest.mark.parametrize(
    "content", ["just text\n", "[1, 2]\n", "ipopt: {\n", "", "machine: x\ncalibrated: y\n"]
)
def test_malformed_profile_on_the_command_line_is_one_line_and_exit_2(tmp_path, content) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(content)
    out = subprocess.run(
        [sys.executable, "-m", "mjswarm.play", str(ROOT / "scenarios/task0.yaml"),
         "--compute-profile", str(bad), "--no-record"],
        capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    assert "bad.yaml" in out.stderr


def test_unknown_profile_name_and_mode_are_bad_input(tmp_path) -> None:
    for flags in (["--compute-profile", "no-such-profile"], ["--compute", "guessed"]):
        out = subprocess.run(
            [sys.executable, "-m", "mjswarm.play", str(ROOT / "scenarios/task0.yaml"),
             *flags, "--no-record"],
            capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=120,
        )  # fmt: skip
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr


# --------------------------------------------------------------------------- the budget rule
def _problem():
    commit = Trajectory.hover(np.array([0.0, 0.0, 1.5]), 0.0, 1.0)
    return commit, np.array([4.0, 1.0, 1.5])


@pytest.mark.parametrize("backend", atomica.BACKENDS)
def test_modelled_charges_fit_the_budget_and_a_discarded_iteration_is_not_kept(backend) -> None:
    commit, goal = _problem()
    params = PlannerParams(4, 1.5, 0.02)
    res = atomica.plan(commit, 0.0, goal, [], params, backend=backend)
    charges = np.array(res.iteration_charges)
    assert len(charges) == res.iterations_run and np.all(charges > 0)
    kept = charges[: res.iterations_accepted].sum()
    assert kept <= params.delta_opt + 1e-12
    if res.status == "budget":  # the last iteration ended past the budget: discarded
        assert charges.sum() > params.delta_opt
        assert res.iterations_run == res.iterations_accepted + 1
    assert res.compute_time == pytest.approx(charges.sum())


@pytest.mark.parametrize("backend", atomica.BACKENDS)
def test_modelled_plans_are_identical_and_read_no_clock(backend, monkeypatch) -> None:
    commit, goal = _problem()
    params = PlannerParams(5, 1.2, 0.05)
    a = atomica.plan(commit, 0.0, goal, [], params, backend=backend)
    import mjswarm.atomica.ccp as ccp

    # A clock that jumps by a second per reading would starve any measured budget.
    ticks = iter(range(10**6))
    monkeypatch.setattr(ccp.time, "thread_time", lambda: float(next(ticks)))
    b = atomica.plan(commit, 0.0, goal, [], params, backend=backend)
    np.testing.assert_array_equal(a.trajectory.ctrl, b.trajectory.ctrl)
    assert a.iteration_charges == b.iteration_charges and a.status == b.status


def test_measured_mode_tries_an_iteration_every_replan_after_a_slow_one(monkeypatch) -> None:
    """A slow solve is discarded, and never locks the drone out of later replans."""
    import mjswarm.atomica.ccp as ccp

    commit, goal = _problem()
    params = PlannerParams(4, 1.5, 0.1)
    real = ccp.time.thread_time
    slow = {"on": True, "t": 0.0}

    def clock() -> float:  # while "on", every reading advances 1 s: each iteration is too slow
        if slow["on"]:
            slow["t"] += 1.0
            return slow["t"]
        return real()

    monkeypatch.setattr(ccp.time, "thread_time", clock)
    starved = atomica.plan(commit, 0.0, goal, [], params, compute="measured")
    assert starved.status == "no_iteration_fits" and starved.iterations_run == 1
    slow["on"] = False
    later = atomica.plan(commit, 0.0, goal, [], params, compute="measured")
    assert later.iterations_accepted >= 1


@pytest.mark.parametrize("backend", atomica.BACKENDS)
def test_an_iteration_that_fits_is_never_refused(backend) -> None:
    """A budget equal to an iteration's charge runs and keeps it; the refusal floor is a bound."""
    commit, goal = _problem()
    params = PlannerParams(4, 1.5, 0.1)
    ample = atomica.plan(commit, 0.0, goal, [], params, backend=backend, compute_scale=50.0)
    assert ample.iterations_accepted >= 1
    first = ample.iteration_charges[0]
    floor = PROFILE.minimum(backend, 0)
    assert 0 < floor <= min(ample.iteration_charges)
    exact = atomica.plan(commit, 0.0, goal, [], params, backend=backend,
                         compute_scale=first / params.delta_opt * (1 + 1e-12))  # fmt: skip
    assert exact.iterations_accepted == 1 and exact.iteration_charges[0] == first
    short = atomica.plan(commit, 0.0, goal, [], params, backend=backend,
                         compute_scale=first / params.delta_opt * (1 - 1e-9))  # fmt: skip
    assert short.iterations_accepted == 0 and short.status == "no_iteration_fits"


def test_a_lone_drone_whose_computer_cannot_finish_an_iteration_fails() -> None:
    """No accepted iteration, no motion: the failure the tuner learns from (DESIGN §6.1)."""
    params = PlannerParams(7, 2.0, 0.01)
    floor = PROFILE.minimum("qp", 0)
    scale = 0.5 * floor / params.delta_opt  # the budget is half the cheapest iteration
    res = run_mission(base_task(0).with_options(compute_scale=scale), params)
    assert not res.success and res.reason == "deadlock"
    assert res.accepted_iterations == 0 and res.starvation == res.replans > 0


def test_compute_scale_scales_the_modelled_budget() -> None:
    commit, goal = _problem()
    params = PlannerParams(6, 1.5, 0.01)
    tight = atomica.plan(commit, 0.0, goal, [], params, compute_scale=0.01)
    ample = atomica.plan(commit, 0.0, goal, [], params, compute_scale=20.0)
    assert tight.status == "no_iteration_fits" and tight.iterations_run == 0
    assert ample.iterations_accepted > 1


# --------------------------------------------------------------------------- CPU-dependent layers
def _blas_kernel(env: dict[str, str], module: str = "mjswarm") -> str:
    code = (f"import {module}, numpy, threadpoolctl\nfrom mjswarm.host import blas_kernel\n"
            "n = {i['num_threads'] for i in threadpoolctl.threadpool_info()"
            " if i['internal_api'] == 'openblas'}\nassert n == {1}, n\nprint(blas_kernel())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120, check=True)  # fmt: skip
    return out.stdout.strip()


@pytest.mark.skipif(not {"avx2", "fma"} <= cpu_flags(),
                    reason="the pin applies to x86-64 CPUs with AVX2 and FMA")  # fmt: skip
@pytest.mark.parametrize("module", ["mjswarm", "tuning"])
def test_openblas_kernels_are_pinned_before_numpy_loads_and_a_users_choice_is_kept(module):
    pins = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS")
    clean = {k: v for k, v in ENV.items() if k not in pins}
    assert _blas_kernel(clean, module) == "Haswell"
    # A value set by the user or the machine wins (the pin only fills an unset variable).
    assert _blas_kernel({**clean, "OPENBLAS_CORETYPE": "Sandybridge"}, module) == "Sandybridge"


# --------------------------------------------------------------------------- missions
def test_mission_records_its_compute_mode_and_profile() -> None:
    res = run_mission(base_task(0), PlannerParams(3, 1.0, 0.05))
    assert res.compute == "modelled" and res.compute_profile == DEFAULT_PROFILE
    assert res.compute_time > 0 and res.success
    assert res.host.endswith(")") and "OpenBLAS" in res.host  # "<model> (<SIMD>, OpenBLAS <k>)"
    assert not {"wall_time", "cpu_time", "host"} & set(res.outcome())


def _play_json(tmp_path: Path, *flags: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "mjswarm.play", str(ROOT / "scenarios/task4.yaml"),
         "--json", "--no-record", *flags],
        capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=600, check=True,
    )  # fmt: skip
    return json.loads(out.stdout)


def _outcome(d: dict) -> dict:
    d = dict(d)
    for key in ("wall_time", "cpu_time", "recording"):
        d.pop(key, None)
    d["drones"] = [{k: v for k, v in x.items() if k != "cpu_time"} for x in d["drones"]]
    return d


@pytest.mark.slow
def test_modelled_missions_are_identical_across_processes_and_under_load(tmp_path) -> None:
    first = _play_json(tmp_path)
    busy = subprocess.Popen(
        [sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() - t < 300: pass"]
    )
    try:
        loaded = _play_json(tmp_path, "--compute-scale", "1.0")
        here = run_mission(base_task(4)).to_dict()
    finally:
        busy.kill()
    assert first["compute"] == "modelled"
    assert _outcome(first) == _outcome(loaded)
    assert _outcome(first) == _outcome(here)


@pytest.mark.parametrize("module", ["tuning.average", "tuning.single", "tuning.evaluate"])
def test_tuning_clis_refuse_a_bad_compute_profile_in_one_line(tmp_path, module) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("machine: x\n")
    study = ["--study", "s", "--storage", str(tmp_path / "s.db")]
    flags = [] if module == "tuning.evaluate" else study
    out = subprocess.run(
        [sys.executable, "-m", module, *flags, "--compute-profile", str(bad)],
        capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "compute-profile" in out.stderr
    assert not (tmp_path / "s.db").exists() and not (tmp_path / "evaluation").exists()
