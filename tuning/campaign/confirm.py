"""Confirmation flights: a campaign's recommendation chosen by flying its shortlist.

A recommendation rule (:func:`tuning.core.acquire.recommend`, random search's best observed) states
a belief about the objective; measured on the paper's campaigns it can be wrong where the data are
thin: the multi-task GP's recommendation was the slowest of three campaigns' on its own objective
(mean T_m over the six base tasks), because the posterior was pessimistic at the θ the other
campaigns found (0.47–0.50 s too slow there) and confident at its own. Confirmation tests the
claim on the objective itself: the rule's θ and the ``k − 1`` evaluated θ that the campaign ranks
next (posterior mean at evaluated θ; observed mean reward without a model) are flown on every task
they are recommended for, each task with one seed shared by all candidates (common random numbers:
differences between candidates are the θ's, not the start jitter's), and the recommendation is the
candidate of best flown mean reward (the rule's on a tie). The rule's θ is always a candidate, so
on the flown objective the confirmed recommendation is never worse than the rule's.

The flights are a study of their own in the campaign's file, ``<study>/confirm@<n>`` (n: the
campaign's evaluations when it was confirmed), so the optimiser's data stay those of its
decisions, a killed confirmation resumes, and a campaign extended later is confirmed again.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.atomica.params import ParamSet
from tuning.campaign.objective import EvalRecord, reward
from tuning.campaign.store import StoredEval, Study, StudyObserver
from tuning.space import decode, encode

SAME_THETA = 1e-9  # encoded θ closer than this (max-norm) are one candidate


@dataclass(frozen=True)
class Candidate:
    """One θ of the shortlist: encoded θ (3,), the model task positions it is flown on, its group.

    ``group`` is None for a shared recommendation (one θ for every task) and the task position
    for a per-task one; ``source`` is ``"rule"`` (the approach's recommendation) or ``"evaluated"``.
    """

    x: np.ndarray
    tasks: tuple[int, ...]
    group: int | None
    source: str


def study_name(study: str, evaluations: int) -> str:
    """Name of the confirmation study of ``study`` after ``evaluations`` evaluations."""
    return f"{study}/confirm@{evaluations}"


def scores(model: Any, data: Any, n_tasks: int) -> tuple[np.ndarray, np.ndarray]:
    """Unique evaluated encoded θ (u, 3) and their scores (u, T), higher is better.

    With a model: posterior means of every task. Without: observed mean reward, NaN on tasks a θ
    was not flown on.
    """
    keys: dict[tuple[float, ...], int] = {}
    for x in data.x:
        keys.setdefault(tuple(float(v) for v in x), len(keys))
    unique = np.array(list(keys), dtype=float).reshape(-1, 3)
    if model is not None:
        return unique, np.asarray(model.predict_mean(unique), dtype=float)
    sums = np.zeros((len(unique), n_tasks))
    counts = np.zeros((len(unique), n_tasks))
    for x, t, y in zip(data.x, data.task, data.y, strict=True):
        k = keys[tuple(float(v) for v in x)]
        sums[k, int(t)] += y
        counts[k, int(t)] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return unique, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def shortlist(
    rule: ParamSet, model: Any, data: Any, tasks: Sequence[int], k: int
) -> list[Candidate]:
    """The rule's θ and up to ``k − 1`` distinct evaluated θ ranked next, per group.

    A shared rule gives one group flown on every task (ranked by the mean score over the tasks;
    θ without a score on some task are not ranked); a per-task rule one group per task.
    """
    unique, table = scores(model, data, len(tasks))
    positions = tuple(range(len(tasks)))
    if rule.shared is not None:
        groups = [(None, positions, encode(rule.shared), table.mean(axis=1))]
    else:
        assert rule.per_task is not None
        groups = [(p, (p,), encode(rule.per_task[tasks[p]]), table[:, p]) for p in positions]
    out: list[Candidate] = []
    for group, flown_on, x_rule, score in groups:
        picked = [np.asarray(x_rule, dtype=float)]
        order = [i for i in np.argsort(-np.nan_to_num(score, nan=-np.inf), kind="stable")
                 if np.isfinite(score[i])]  # fmt: skip
        for i in order:
            if len(picked) >= k:
                break
            if all(np.abs(unique[i] - x).max() > SAME_THETA for x in picked):
                picked.append(unique[i])
        out += [
            Candidate(x, flown_on, group, "rule" if j == 0 else "evaluated")
            for j, x in enumerate(picked)
        ]
    return out


def open_study(
    path: Path,
    study: str,
    approach: str,
    identity: dict[str, Any],
    evaluations: int,
    observers: Sequence[StudyObserver] = (),
) -> Study:
    """The confirmation study of ``study`` after ``evaluations`` (opened, or created empty).

    Its settings are the campaign's (``identity``) plus which study and budget it confirms;
    ``observers`` watch it (:class:`~tuning.campaign.store.StudyObserver`).
    """
    settings = {**identity, "confirms": study, "after": evaluations}
    return Study(path, study_name(study, evaluations), approach, settings, observers)


def flights(candidates: Sequence[Candidate]) -> list[tuple[int, int]]:
    """(candidate index, task position) of every confirmation flight, in index order."""
    return [(c, p) for c, cand in enumerate(candidates) for p in cand.tasks]


def candidates_of(
    evals: Sequence[StoredEval], tasks: Sequence[int], shared: bool
) -> list[Candidate]:
    """The shortlist as stored in a confirmation study (its flights, in index order)."""
    position = {t: p for p, t in enumerate(tasks)}
    out: list[Candidate] = []
    groups: dict[int | None, int] = {}
    for e in evals:
        x = encode(e.spec.planner_params)
        p = position[e.spec.task]
        group = None if shared else p
        last = out[-1] if out else None
        if last is not None and last.group == group and np.abs(last.x - x).max() <= SAME_THETA:
            out[-1] = Candidate(last.x, (*last.tasks, p), group, last.source)
            continue
        source = "rule" if group not in groups else "evaluated"
        groups[group] = groups.get(group, 0) + 1
        out.append(Candidate(x, (p,), group, source))
    return out


@dataclass(frozen=True)
class Flown:
    """A candidate with its flights: mission times (s, NaN if failed) and mean reward."""

    candidate: Candidate
    mission_times: tuple[float, ...]
    mean_reward: float
    chosen: bool


def outcome(
    candidates: Sequence[Candidate],
    records: Sequence[EvalRecord],
    penalty: float | None,
) -> list[Flown]:
    """Every candidate's flights scored (failures at ``penalty``), the best of each group chosen."""
    times: list[list[float]] = [[] for _ in candidates]
    rewards: list[list[float]] = [[] for _ in candidates]
    for (c, _), record in zip(flights(candidates), records, strict=True):
        times[c].append(record.mission_time if record.success else float("nan"))
        rewards[c].append(reward(record, penalty if penalty is not None else 0.0))
    means = [float(np.mean(r)) for r in rewards]
    best: dict[int | None, int] = {}
    for c, cand in enumerate(candidates):
        if cand.group not in best or means[c] > means[best[cand.group]]:
            best[cand.group] = c
    chosen = set(best.values())
    return [
        Flown(cand, tuple(times[c]), means[c], c in chosen) for c, cand in enumerate(candidates)
    ]


def confirmed_set(flown: Sequence[Flown], tasks: Sequence[int]) -> ParamSet:
    """The parameter set of the chosen candidates."""
    chosen = [f.candidate for f in flown if f.chosen]
    if chosen[0].group is None:
        return ParamSet(shared=decode(chosen[0].x))
    return ParamSet(per_task={tasks[c.group]: decode(c.x) for c in chosen if c.group is not None})


def to_dict(flown: Sequence[Flown], tasks: Sequence[int]) -> list[dict[str, Any]]:
    """The confirmation as JSON-ready rows (summary, report)."""
    return [
        {
            "source": f.candidate.source,
            "task": None if f.candidate.group is None else tasks[f.candidate.group],
            "params": decode(f.candidate.x).as_dict(),
            "mission_times": [None if np.isnan(t) else t for t in f.mission_times],
            "mean_reward": f.mean_reward,
            "chosen": f.chosen,
        }
        for f in flown
    ]


def finished(path: Path, study: str) -> bool:
    """Whether ``study`` exists in the SQLite file ``path`` with no evaluation still running.

    Read-only; False for a missing file or study.
    """
    if not path.exists():
        return False
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        stored, running = db.execute(
            "SELECT COUNT(*), COALESCE(SUM(status = 'running'), 0) FROM evaluations "
            "WHERE study = ?",
            (study,),
        ).fetchone()
    except sqlite3.DatabaseError:
        return False
    finally:
        db.close()
    return bool(stored) and not running
