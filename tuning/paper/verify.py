"""``tuning.reproduce --verify N``: re-fly stored missions and measure how far this CPU drifts.

A modelled-compute mission is bit-identical on one CPU class; on another (AVX-512 or not) the
last bits of MuJoCo's, numpy's and the solvers' arithmetic differ and the closed loop can drift.
This re-flies ``N`` missions stored in a reproduction folder — spread over the evaluation's
parameter sets and swarm sizes and the campaigns' base tasks — exactly as they were flown (the
stored θ, task, seeds, compute mode and the stored compute profile *by content*) and reports
identical outcomes, success flips, the mission-time drift distribution, the fields that
differ, and whether the CPU, the library versions or the code differ between the flight that
stored a mission and the one that re-flew it: what moved the bits.

Everything is read from the SQLite files read-only; nothing stored is changed.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import statistics
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.compute import parse_profile, write_profile
from mjswarm.atomica.params import parse_param_set
from mjswarm.errors import ConfigError
from mjswarm.host import code_version, cpu_description
from mjswarm.mission.result import outcome_of
from tuning.campaign.objective import EvalRecord, EvalSpec
from tuning.paper.evalstore import EvaluationStore

SELECTION_SEED = 0  # order in which groups of stored missions are visited (fixed: reproducible)


@dataclass(frozen=True)
class Stored:
    """One stored mission: where it came from, how to fly it again, and its stored result."""

    source: str  # "evaluation" or a campaign's name
    group: str  # "<set> n=<size>" or "<campaign> task <t>"
    spec: EvalSpec
    result: dict[str, Any]


def _read(path: Path, query: str, args: tuple = ()) -> list[tuple]:
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        return db.execute(query, args).fetchall()
    except sqlite3.DatabaseError as err:
        raise ConfigError(f"{path}: not a reproduction database ({err})") from None
    finally:
        db.close()


def _profile_file(profile: dict[str, Any], folder: Path, where: str) -> str:
    """The stored profile (by content) as a file to fly with; its name is kept."""
    parsed = parse_profile(profile, where, str(profile.get("name", "stored")))
    digest = hashlib.sha256(json.dumps(profile, sort_keys=True).encode()).hexdigest()[:12]
    path = folder / f"{parsed.name}-{digest}.yaml"
    if not path.exists():
        write_profile(path, parsed)
    return str(path)


def evaluation_missions(path: Path, folder: Path) -> list[Stored]:
    """The evaluation's stored missions (status ok or failed) as re-flyable specs."""
    from tuning.paper.evaluate import MissionJob, _spec

    meta = {k: json.loads(v) for k, v in _read(path, "SELECT key, value FROM meta")}
    profile = _profile_file(meta["compute_profile"], folder, f"{path} meta")
    sets = {n: parse_param_set(EvaluationStore.normalised(json.loads(p)), f"{path} set {n}")
            for n, p in _read(path, "SELECT name, params FROM sets")}  # fmt: skip
    rows = _read(path, "SELECT set_name, size, scenario, trial, scenario_seed, seed, result "
                       "FROM missions WHERE status IN ('ok', 'failed') AND result IS NOT NULL "
                       "ORDER BY set_name, size, scenario, trial")  # fmt: skip
    out = []
    for name, size, scenario, trial, scenario_seed, seed, result in rows:
        job = MissionJob(name, sets[name], size, scenario, trial, scenario_seed, seed,
                         planner=meta["planner"], wall_limit=meta["wall_limit"],
                         compute=meta["compute"], compute_profile=profile)  # fmt: skip
        out.append(Stored("evaluation", f"{name} n={size}", _spec(0, job), json.loads(result)))
    return out


def campaign_missions(path: Path, folder: Path) -> list[Stored]:
    """A campaign study's stored mission evaluations (ok or failed) as re-flyable specs."""
    studies = _read(path, "SELECT name, settings FROM studies")
    out = []
    for name, raw in studies:
        settings = json.loads(raw)
        if not str(settings.get("objective", "mission")).startswith("mission"):
            continue
        profile = _profile_file(settings["compute_profile"], folder, f"{path} study {name}")
        query = ("SELECT idx, m, T, delta_opt, task, seed, objective, wall_limit, result "
                 "FROM evaluations WHERE study = ? AND status IN ('ok', 'failed') "
                 "AND result IS NOT NULL ORDER BY idx")  # fmt: skip
        rows = _read(path, query, (name,))
        for idx, m, T, delta, task, seed, objective, wall_limit, result in rows:
            spec = EvalSpec(idx, {"m": m, "T": T, "delta_opt": delta}, task, seed,
                            objective=objective, wall_limit=wall_limit,
                            environment=settings.get("environment"),
                            faults=bool(settings.get("faults", False)),
                            compute=settings.get("compute", "modelled"),
                            compute_profile=profile)  # fmt: skip
            out.append(Stored(name, f"{name} task {task}", spec, json.loads(result)))
    return out


def select(missions: list[Stored], n: int) -> list[Stored]:
    """``n`` missions spread over groups: one from each group in turn, in a fixed random order.

    Groups ((set, size) of the evaluation, (campaign, task) of the campaigns) and the missions
    within each are visited in an order drawn once from SELECTION_SEED, so that the initial
    design and late iterations are both represented, and the same folder gives the same pick.
    """
    rng = np.random.default_rng(SELECTION_SEED)
    groups: dict[str, list[Stored]] = {}
    for m in missions:
        groups.setdefault(m.group, []).append(m)
    names = list(groups)
    queues = [[groups[names[g]][i] for i in rng.permutation(len(groups[names[g]]))]
              for g in rng.permutation(len(names))]  # fmt: skip
    chosen: list[Stored] = []
    depth = 0
    while len(chosen) < min(n, len(missions)):
        chosen += [q[depth] for q in queues if depth < len(q)][: n - len(chosen)]
        depth += 1
    return chosen


def differing_fields(a: dict[str, Any], b: dict[str, Any]) -> set[str]:
    """Outcome fields in which two flights differ (per-drone fields as ``drones.<field>``)."""
    out = {k for k in a.keys() & b.keys() if k != "drones" and a[k] != b[k]}
    for da, db in zip(a.get("drones", []), b.get("drones", []), strict=False):
        out |= {f"drones.{k}" for k in da.keys() & db.keys() if da[k] != db[k]}
    if len(a.get("drones", [])) != len(b.get("drones", [])):
        out.add("drones")
    return out


def provenance(stored: dict[str, Any], reflown: dict[str, Any]) -> dict[str, str]:
    """Per host field (CPU, libraries, code): ``same``, ``differs`` or ``not recorded``."""
    out = {}
    for label, key in (("cpu", "host"), ("libraries", "libraries"), ("code", "code")):
        if not stored.get(key):
            out[label] = "not recorded"
        else:
            out[label] = "same" if stored[key] == reflown.get(key) else "differs"
    return out


def library_changes(stored: dict[str, Any], reflown: dict[str, Any]) -> set[str]:
    """``name stored→now`` for every library whose recorded version differs."""
    a, b = stored.get("libraries") or {}, reflown.get("libraries") or {}
    return {f"{k} {a[k]}→{b.get(k, 'absent')}" for k in a if a[k] != b.get(k, "absent")}


def compare(stored: list[Stored], new: list[EvalRecord]) -> dict[str, Any]:
    """What re-flying stored missions changed, and what differs between the two flights' hosts.

    Identical outcomes, success flips, mission-time drift, the outcome fields that differ, and
    per host field (CPU, libraries, code) in how many missions it is the same or differs.
    """
    identical = flips = crashed = 0
    drift: list[float] = []
    fields: dict[str, int] = {}
    hosts: dict[str, dict[str, int]] = {"cpu": {}, "libraries": {}, "code": {}}
    changes: set[str] = set()
    for s, rec in zip(stored, new, strict=True):
        if rec.result is None:
            crashed += 1
            continue
        a, b = outcome_of(s.result), outcome_of(rec.result)
        moved = differing_fields(a, b)
        identical += not moved
        for name in moved:
            fields[name] = fields.get(name, 0) + 1
        for label, state in provenance(s.result, rec.result).items():
            hosts[label][state] = hosts[label].get(state, 0) + 1
        changes |= library_changes(s.result, rec.result)
        flips += bool(a["success"]) != bool(b["success"])
        if a.get("mission_time") is not None and b.get("mission_time") is not None:
            drift.append(abs(float(b["mission_time"]) - float(a["mission_time"])))
    stored_cpus = sorted({str(s.result.get("host") or "not recorded") for s in stored})
    return {
        "missions": len(stored),
        "identical": identical,
        "success_flips": flips,
        "crashed": crashed,
        "drift_s": {
            "compared": len(drift),
            "nonzero": sum(d > 0 for d in drift),
            "median": statistics.median(drift) if drift else None,
            "p90": float(np.quantile(drift, 0.9)) if drift else None,
            "max": max(drift, default=None),
        },
        "fields_differing": dict(sorted(fields.items(), key=lambda kv: (-kv[1], kv[0]))),
        "host_differences": hosts,
        "library_changes": sorted(changes),
        "stored_code": sorted({str(s.result.get("code") or "not recorded") for s in stored}),
        "reflown_code": code_version(),
        "stored_on": stored_cpus,
        "reflown_on": cpu_description(),
        "by_source": {src: sum(s.source == src for s in stored)
                      for src in sorted({s.source for s in stored})},  # fmt: skip
    }


def verify(
    evaluation: Path,
    studies: list[Path],
    n: int,
    run: Callable[[list[EvalSpec]], list[EvalRecord]],
) -> dict:
    """Re-fly with ``run`` ``n`` missions stored in the ``evaluation`` and ``studies`` files.

    Missing files are passed over; ConfigError if none of them holds a mission.
    """
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        missions: list[Stored] = []
        if evaluation.is_file():
            missions += evaluation_missions(evaluation, folder)
        for path in studies:
            if path.is_file():
                missions += campaign_missions(path, folder)
        if not missions:
            raise ConfigError(f"{evaluation.parent}: no stored missions to verify")
        chosen = select(missions, n)
        specs = [replace(s.spec, index=i, record_path=None) for i, s in enumerate(chosen)]
        records = sorted(run(specs), key=lambda r: r.index)
    return compare(chosen, records)


def print_summary(summary: dict[str, Any], write: Callable[[str], Any]) -> None:
    """The verification as lines of text, then one JSON line."""
    d = summary["drift_s"]
    write(f"re-flew {summary['missions']} stored missions ({summary['by_source']})")
    write(f"identical outcomes: {summary['identical']}/{summary['missions']}; success flips: "
          f"{summary['success_flips']}; crashed: {summary['crashed']}")  # fmt: skip
    if d["compared"]:
        write(f"mission-time drift over {d['compared']} missions that succeeded both times: "
              f"{d['nonzero']} differ; median {d['median']:.3f} s, 90th percentile "
              f"{d['p90']:.3f} s, max {d['max']:.3f} s")  # fmt: skip
    fields = summary["fields_differing"]
    write("fields that differ: " + (", ".join(f"{k} ({n})" for k, n in fields.items()) or "none"))
    hosts = summary["host_differences"]
    write("stored flight against this one: " + "; ".join(
        f"{label} " + ", ".join(f"{state} in {n}" for state, n in sorted(states.items()))
        for label, states in hosts.items() if states))  # fmt: skip
    if summary["library_changes"]:
        write(f"library versions changed: {', '.join(summary['library_changes'])}")
    write(f"code stored: {', '.join(summary['stored_code'])}; now: {summary['reflown_code']}")
    write(f"stored on: {'; '.join(summary['stored_on'])}")
    write(f"re-flown on: {summary['reflown_on']}")
    write(json.dumps({"verify": summary}))
