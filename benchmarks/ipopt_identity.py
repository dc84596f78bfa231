"""Bit-identity of the Ipopt backend: 14 missions flown with `planner: ipopt`, compared to a file.

Missions: base tasks 0–5 and circle12, each in modelled compute mode and in deterministic mode
(6 CCP iterations per replan). Every mission's ``MissionResult.outcome()`` (the flight without the
host measurements) is written with --write, or compared with --check against a file written by a
previous run (e.g. of the code before a speed change): a speed change of the backend must leave
every outcome identical, bit for bit.

Run: python benchmarks/ipopt_identity.py                      (fly them, print the outcomes)
     python benchmarks/ipopt_identity.py --write before.json   (on the old code)
     python benchmarks/ipopt_identity.py --check before.json   (on the new code)
     [--only task0,circle12] restricts the missions (names as in the file).
Last line: {"benchmark": "ipopt_identity", "identical": k, "total": n, "different": [...]}.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from mjswarm.scenario import base_task, load_scenario
from mjswarm.scenario.schema import SCENARIO_DIR

DETERMINISTIC = 6  # CCP iterations per replan in the deterministic missions


def identity_main(*args: object) -> None:
    """benchmarks/identity.py's harness, loaded by path (``python -P`` leaves this folder off
    sys.path, and putting it on would shadow the ``tuning`` package with benchmarks/tuning.py)."""
    here = Path(__file__).with_name("identity.py")
    spec = importlib.util.spec_from_file_location("identity", here)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(*args)


def missions() -> dict[str, object]:
    """The 14 scenarios by name: ``<scenario>/<mode>``, mode "modelled" or "det6"."""
    scenes = [base_task(k) for k in range(6)] + [load_scenario(SCENARIO_DIR / "circle12.yaml")]
    out: dict[str, object] = {}
    for sc in scenes:
        out[f"{sc.name}/modelled"] = sc.with_options(planner="ipopt")
        out[f"{sc.name}/det6"] = sc.with_options(
            planner="ipopt", deterministic_iterations=DETERMINISTIC
        )
    return out


if __name__ == "__main__":
    identity_main(missions(), "ipopt_identity", __doc__)
