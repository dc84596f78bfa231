"""The drift mode of benchmarks/identity.py: flips, T_m and separation against a baseline."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _identity():
    spec = importlib.util.spec_from_file_location("identity", ROOT / "benchmarks" / "identity.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _outcome(success: bool, t_m: float | None, sep: float) -> dict:
    return {"success": success, "mission_time": t_m, "min_separation": sep}


def test_drift_names_the_flips_and_the_largest_moves():
    identity = _identity()
    rows = {
        "a": identity.drift(_outcome(True, 10.0, 0.5), _outcome(True, 10.25, 0.45)),
        "b": identity.drift(_outcome(True, 8.0, 0.6), _outcome(False, None, 0.1)),
        "c": identity.drift(None, _outcome(True, 3.0, 0.7)),
        "d": identity.drift(_outcome(True, 5.0, None), _outcome(True, 5.0, None)),  # one drone
    }
    assert rows["a"]["flip"] is False
    assert rows["a"]["dT_m"] == pytest.approx(0.25) and rows["a"]["dsep"] == pytest.approx(-0.05)
    assert rows["b"]["flip"] is True and rows["b"]["dT_m"] is None
    assert rows["c"]["flip"] is True  # not in the baseline: counted, never silently passed
    summary = identity.drift_summary(rows)
    assert rows["d"]["dsep"] is None and rows["d"]["dT_m"] == 0.0
    assert summary["flips"] == ["b", "c"] and summary["total"] == 4
    assert summary["max_abs_dT_m"] == pytest.approx(0.25)
    assert summary["max_abs_dsep"] == pytest.approx(0.5)


def test_the_stored_baseline_holds_every_identity_mission():
    import json

    baseline = json.loads((ROOT / "benchmarks" / "identity_baseline.json").read_text())
    names = set(_identity().missions())
    assert names == set(baseline)
    assert all({"success", "mission_time", "min_separation"} <= set(v) for v in baseline.values())
