"""The Optuna mirror of an evaluation (the paper's Table 2 missions, :mod:`tuning.paper.evalstore`).

Written from the evaluation's store, never read back, into the same kind of Optuna storage as a
campaign's mirror (:class:`~tuning.watch.mirror.OptunaMirror`): one Optuna study per parameter
set, ``evaluation/<set>``, with the set's θ (its parameter file) as the study's user attribute
``params``. A mission is a trial with parameters ``size`` (drones, categorical over the
evaluation's sizes), ``scenario`` and ``trial`` (indices), its mission time (s) as the value, and
seed, scenario seed, status, reason, CPU and wall time (s) and host as user attributes; a failed
mission is a FAIL trial without a value, as in a campaign's mirror. The store writes a mission only
once it has finished, so there are no RUNNING trials. Each trial carries its mission's key
``set/size/scenario/trial`` (system attribute :data:`KEY`): syncing adds only what is missing.
"""

from __future__ import annotations

import datetime as dt
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from tuning.watch.mirror import METRIC, MirrorObserver, OptunaMirror

if TYPE_CHECKING:
    from optuna.distributions import BaseDistribution
    from optuna.trial import FrozenTrial

    from tuning.paper.evalstore import EvaluationStore, StoredMission

KEY = "mjswarm:mission"  # system attribute: set/size/scenario/trial
PREFIX = "evaluation/"  # Optuna study of set S: evaluation/S


def mission_key(m: StoredMission) -> str:
    """``set/size/scenario/trial`` of a stored mission."""
    return f"{m.set_name}/{m.size}/{m.scenario}/{m.trial}"


def distributions(meta: dict[str, Any]) -> dict[str, BaseDistribution]:
    """size, scenario and trial of the evaluation's settings ``meta`` (its ``meta`` table)."""
    from optuna.distributions import CategoricalDistribution, IntDistribution

    return {
        "size": CategoricalDistribution(tuple(int(s) for s in meta["sizes"])),
        "scenario": IntDistribution(0, max(int(meta["scenarios"]) - 1, 0)),
        "trial": IntDistribution(0, max(int(meta["trials"]) - 1, 0)),
    }


def trial_of(m: StoredMission, dists: dict[str, BaseDistribution]) -> FrozenTrial:
    """The Optuna trial of mission ``m``."""
    from optuna.trial import TrialState, create_trial

    attrs: dict[str, Any] = {
        "seed": m.seed,
        "scenario_seed": m.scenario_seed,
        "status": m.status,
        "cpu_s": round(m.cpu_s, 4),
        "wall_s": round(m.wall_s, 4),
    }
    if m.reason:
        attrs["reason"] = m.reason
    if (m.result or {}).get("host"):
        attrs["host"] = m.result["host"]
    ok = m.success and m.mission_time is not None
    trial = create_trial(
        state=TrialState.COMPLETE if ok else TrialState.FAIL,
        value=m.mission_time if ok else None,
        params={"size": m.size, "scenario": m.scenario, "trial": m.trial},
        distributions=dists,
        user_attrs=attrs,
        system_attrs={KEY: mission_key(m)},
    )
    end = m.finished or 0.0
    trial.datetime_start = dt.datetime.fromtimestamp(end - m.wall_s)
    trial.datetime_complete = dt.datetime.fromtimestamp(end)
    return trial


def sync_evaluation(
    mirror: OptunaMirror,
    meta: dict[str, Any],
    sets: dict[str, dict[str, Any]],
    missions: Sequence[StoredMission],
    known: dict[str, tuple[int, set[str]]] | None = None,
) -> int:
    """Bring the mirror of an evaluation up to ``missions``; returns the trials written.

    ``known`` (set → Optuna study id and mirrored keys) is kept between calls by the caller.
    """
    import optuna
    from optuna.study import StudyDirection

    known = {} if known is None else known
    storage, dists, written = mirror.storage, distributions(meta), 0
    for name, params in sets.items():
        if name in known:
            continue
        study_name = PREFIX + name
        try:
            study_id = storage.get_study_id_from_name(study_name)
        except KeyError:
            study_id = storage.create_new_study([StudyDirection.MINIMIZE], study_name)
            storage.set_study_user_attr(study_id, "params", params)
            with warnings.catch_warnings():  # set_metric_names is "experimental" since 3.2
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                study = optuna.load_study(study_name=study_name, storage=storage)
                study.set_metric_names([METRIC])
        keys = {
            str(t.system_attrs[KEY])
            for t in storage.get_all_trials(study_id, deepcopy=False)
            if KEY in t.system_attrs
        }
        known[name] = (study_id, keys)
    for m in missions:
        if m.set_name not in known or mission_key(m) in known[m.set_name][1]:
            continue
        study_id, keys = known[m.set_name]
        storage.create_new_trial(study_id, template_trial=trial_of(m, dists))
        keys.add(mission_key(m))
        written += 1
    return written


class EvaluationMirrorObserver(MirrorObserver):
    """Keeps the mirror of an :class:`~tuning.paper.evalstore.EvaluationStore` in sync.

    Told after every stored mission (and once when the store opens); a failure is logged once
    and never stops the evaluation (``python -m tuning.export`` rebuilds the mirror).

    Args:
        url: the mirror's SQLAlchemy URL.
    """

    source = "store"

    def __init__(self, url: str) -> None:
        super().__init__(url)
        self._known: dict[str, tuple[int, set[str]]] = {}

    def sync(self, mirror: OptunaMirror, source: EvaluationStore) -> None:
        """Write the store's sets and missions the mirror lacks."""
        sync_evaluation(mirror, source.meta(), source.sets(), source.missions(), self._known)


def rebuild_evaluation(path: Any, url: str) -> int:
    """Mirror the evaluation database ``path`` into ``url`` (read only); the trials written."""
    from tuning.paper.evalstore import EvaluationStore

    store = EvaluationStore.reader(path)
    mirror = OptunaMirror(url)
    try:
        return sync_evaluation(mirror, store.meta(), store.sets(), store.missions())
    finally:
        mirror.close()
        store.db.close()
