"""What fixes a result's bits is recorded with it, and --verify says which of it moved.

Every mission records the CPU class, the versions of the libraries that decide its bits (numpy
with its SIMD baseline, MuJoCo, CasADi, Clarabel, numba, torch, ...) and the code version; none of
them is part of the outcome. ``tuning.reproduce --verify`` names the outcome fields that differ
and whether the CPU, the libraries or the code differ between the stored and the re-flown flight.
"""

from __future__ import annotations

import copy
import subprocess
from importlib.metadata import version
from pathlib import Path

import pytest

from mjswarm.host import LIBRARIES, code_version, library_versions
from mjswarm.mission import run_mission
from mjswarm.mission.result import HOST_FIELDS, outcome_of
from mjswarm.scenario import load_scenario
from tuning.campaign.objective import EvalRecord, EvalSpec
from tuning.paper.verify import Stored, compare, print_summary

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def flown() -> dict:
    return run_mission(load_scenario("task0")).to_dict()


def test_a_mission_records_its_libraries_and_code_outside_its_outcome(flown):
    libs = flown["libraries"]
    assert set(LIBRARIES) <= set(libs) and libs["numpy"] == version("numpy")
    assert libs["mujoco"] == version("mujoco") and libs["numpy-baseline"]
    assert flown["code"] == code_version() and flown["code"]
    assert {"host", "libraries", "code"} <= set(HOST_FIELDS)
    assert not {"host", "libraries", "code"} & set(outcome_of(flown))


def test_the_code_version_is_the_commit_of_a_checkout():
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    assert code_version().removesuffix("+dirty") == head


def test_a_library_that_is_not_installed_is_named_absent(monkeypatch):
    import mjswarm.host as host

    host._library_versions.cache_clear()
    monkeypatch.setattr(host, "LIBRARIES", (*LIBRARIES, "no-such-distribution"))
    try:
        assert host.library_versions()["no-such-distribution"] == "absent"
    finally:
        monkeypatch.undo()
        host._library_versions.cache_clear()
    assert "no-such-distribution" not in library_versions()


def _stored(result: dict) -> Stored:
    spec = EvalSpec(0, {"m": 4, "T": 1.5, "delta_opt": 0.1}, 0, 0)
    return Stored("evaluation", "hand n=1", spec, result)


def _record(result: dict) -> EvalRecord:
    return EvalRecord(0, "ok", None, result)


def test_verify_names_the_fields_and_the_host_parts_that_moved(flown):
    stored = copy.deepcopy(flown)
    stored["min_separation"] = 0.5  # a moved last bit
    stored["drones"][0]["ccp_iterations"] += 1
    stored["host"] = "another CPU (AVX2+FMA, OpenBLAS Haswell)"
    stored["libraries"] = {**flown["libraries"], "numpy": "1.26.4"}
    summary = compare([_stored(stored), _stored(copy.deepcopy(flown))],
                      [_record(flown), _record(flown)])  # fmt: skip
    assert summary["identical"] == 1 and summary["success_flips"] == 0
    assert summary["fields_differing"] == {"drones.ccp_iterations": 1, "min_separation": 1}
    assert summary["host_differences"] == {"cpu": {"differs": 1, "same": 1},
                                           "libraries": {"differs": 1, "same": 1},
                                           "code": {"same": 2}}  # fmt: skip
    assert summary["library_changes"] == [f"numpy 1.26.4→{version('numpy')}"]
    lines: list[str] = []
    print_summary(summary, lines.append)
    text = "\n".join(lines)
    assert "fields that differ: drones.ccp_iterations (1), min_separation (1)" in text
    assert "libraries differs in 1, same in 1" in text and "numpy 1.26.4→" in text


def test_verify_of_a_mission_stored_before_the_host_fields_says_not_recorded(flown):
    old = {k: v for k, v in flown.items() if k not in ("host", "libraries", "code")}
    summary = compare([_stored(old)], [_record(flown)])
    assert summary["identical"] == 1 and summary["fields_differing"] == {}
    assert summary["host_differences"] == {"cpu": {"not recorded": 1},
                                           "libraries": {"not recorded": 1},
                                           "code": {"not recorded": 1}}  # fmt: skip
    assert summary["stored_code"] == ["not recorded"]


def test_the_constraints_file_pins_every_recorded_library():
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, pinned = line.partition("==")
            pins[name.strip().lower().replace("_", "-")] = pinned.strip()
    assert set(LIBRARIES) <= set(pins), set(LIBRARIES) - set(pins)
    assert all(pins[name] == library_versions()[name].split("+")[0] for name in LIBRARIES)
