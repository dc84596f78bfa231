"""The Optuna mirror of a study: its evaluations as Optuna trials, for optuna-dashboard and plots.

Written from the project's store (:mod:`tuning.campaign.store`), never read back. A store study
``S`` (a campaign, its confirmation ``S/confirm@n``) becomes, in an Optuna storage of its own
(default: beside the study file, ``studies/average.db`` → ``studies/average.optuna.db``):

- ``S``: every evaluation, the base task as a categorical parameter ``task``;
- ``S/task<k>``: the evaluations of base task k alone.

θ has the domain's distributions (``m``: IntDistribution over M_RANGE, ``T`` and ``delta_opt``:
FloatDistribution over T_RANGE and DELTA_RANGE, from :mod:`mjswarm.atomica.params`), the value is
mission time (s, minimised, metric name :data:`METRIC`), and each trial carries the store's
evaluation index (system attribute :data:`KEY`, user attribute ``evaluation``), its round, task,
seed, status, failure reason, CPU and wall time (s, host), the host and the recording path.

Failures: a failed, crashed or hung evaluation is a trial in state FAIL with its ``status`` and
``reason`` as user attributes. A failed mission has no mission time; the penalty the GP sees is a
modelling choice of the campaign (DESIGN §9) and would put a made-up point on the history plot, so
no value is stored: Optuna's history, slice, contour and importance views use COMPLETE trials only,
while the dashboard's table and timeline show the FAIL trials with their reason.

Times: a trial starts when the evaluation started flying (finished − wall time; while it flies,
when it was stored as running) and completes when it was stored. An evaluation still running is a
RUNNING trial; when the store finishes it, the same trial is completed (value, state, attributes).

Idempotent: every sync compares the store with the trials that carry :data:`KEY` and only adds
what is missing or completes what finished, so a campaign killed and resumed (or a mirror rebuilt
with ``python -m tuning.export``) holds every evaluation once. One process writes a mirror.
"""

from __future__ import annotations

import datetime as dt
import logging
import sqlite3
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjswarm.atomica.params import DELTA_RANGE, M_RANGE, T_RANGE

if TYPE_CHECKING:
    from optuna.distributions import BaseDistribution
    from optuna.trial import FrozenTrial, TrialState

    from tuning.campaign.store import StoredEval, Study

LOG = logging.getLogger(__name__)
METRIC = "mission time (s)"  # the value's name on the dashboard
KEY = "mjswarm:evaluation"  # system attribute: the store's evaluation index
SUFFIX = ".optuna.db"  # the mirror's file beside a study file
_RESULT_ATTRS = ("min_separation", "replans", "starvation", "ccp_iterations")  # from the result


def mirror_path(storage: str | Path) -> Path:
    """The mirror file beside the study file ``storage`` (``a.db`` → ``a.optuna.db``)."""
    path = Path(storage)
    return path.with_name(path.stem + SUFFIX)


def mirror_url(path: str | Path) -> str:
    """The SQLAlchemy URL of a mirror file (absolute)."""
    return f"sqlite:///{Path(path).resolve()}"


def task_study(name: str, task: int) -> str:
    """The per-task Optuna study of store study ``name``."""
    return f"{name}/task{task}"


def distributions(tasks: Sequence[int] | None) -> dict[str, BaseDistribution]:
    """θ's distributions (the domain of :mod:`mjswarm.atomica.params`), ``task`` if ``tasks``."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

    out: dict[str, BaseDistribution] = {
        "m": IntDistribution(M_RANGE[0], M_RANGE[1]),
        "T": FloatDistribution(T_RANGE[0], T_RANGE[1]),
        "delta_opt": FloatDistribution(DELTA_RANGE[0], DELTA_RANGE[1]),
    }
    if tasks is not None:
        out["task"] = CategoricalDistribution(tuple(int(t) for t in tasks))
    return out


def _when(epoch: float | None) -> dt.datetime | None:
    """Optuna's naive local datetime of an epoch time (s)."""
    return None if epoch is None else dt.datetime.fromtimestamp(epoch)


def span(e: StoredEval, created: float | None, finished: float | None) -> tuple[Any, Any]:
    """(start, complete) datetimes of evaluation ``e``: flight start and storing, see module."""
    if e.record is None or finished is None:
        return _when(created), None
    return _when(finished - e.record.wall_s), _when(finished)


def state_of(e: StoredEval) -> TrialState:
    """RUNNING while the store has no record, COMPLETE on success, FAIL otherwise."""
    from optuna.trial import TrialState

    if e.record is None:
        return TrialState.RUNNING
    return TrialState.COMPLETE if e.record.success else TrialState.FAIL


def user_attrs(e: StoredEval) -> dict[str, Any]:
    """What the dashboard shows of evaluation ``e`` beside θ and the mission time."""
    attrs: dict[str, Any] = {
        "evaluation": e.spec.index,
        "round": e.round,
        "task": e.spec.task,
        "seed": e.spec.seed,
        "status": e.status,
        "objective": e.spec.objective,
    }
    if e.spec.record_path:
        attrs["recording"] = e.spec.record_path
    if e.record is None:
        return attrs
    attrs.update(cpu_s=round(e.record.cpu_s, 4), wall_s=round(e.record.wall_s, 4))
    if e.record.reason:
        attrs["reason"] = e.record.reason
    result = e.record.result or {}
    if result.get("host"):
        attrs["host"] = result["host"]
    attrs.update({k: result[k] for k in _RESULT_ATTRS if result.get(k) is not None})
    return attrs


def trial_of(e: StoredEval, tasks: Sequence[int] | None, times: tuple[Any, Any]) -> FrozenTrial:
    """The Optuna trial of evaluation ``e`` (``tasks``: the across-task study's, else None)."""
    from optuna.trial import TrialState, create_trial

    params: dict[str, Any] = {
        "m": int(e.spec.params["m"]),
        "T": float(e.spec.params["T"]),
        "delta_opt": float(e.spec.params["delta_opt"]),
    }
    if tasks is not None:
        params["task"] = int(e.spec.task)
    state = state_of(e)
    trial = create_trial(
        state=state,
        value=e.record.mission_time if state == TrialState.COMPLETE else None,
        params=params,
        distributions=distributions(tasks),
        user_attrs=user_attrs(e),
        system_attrs={KEY: e.spec.index},
    )
    trial.datetime_start, trial.datetime_complete = times
    return trial


def _no_fsync_per_commit(connection: Any, _record: Any) -> None:
    """SQLite ``synchronous=NORMAL`` (WAL: durable at checkpoints): the mirror can be rebuilt."""
    connection.execute("PRAGMA synchronous=NORMAL")


class OptunaMirror:
    """An Optuna storage holding the mirror of one or more store studies (see the module).

    Args:
        url: SQLAlchemy URL of the Optuna storage (``sqlite:///path`` for a file).
    """

    def __init__(self, url: str) -> None:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        if url.startswith("sqlite:///"):
            path = Path(url.removeprefix("sqlite:///"))
            path.parent.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(path)  # WAL: readers (the dashboard) never block the writer
            try:
                db.execute("PRAGMA journal_mode=WAL")
            finally:
                db.close()
        self.url = url
        self.storage = optuna.storages.RDBStorage(
            url, engine_kwargs={"connect_args": {"timeout": 30}} if "sqlite" in url else None
        )
        if url.startswith("sqlite"):
            from sqlalchemy import event

            event.listen(self.storage.engine, "connect", _no_fsync_per_commit)
            self.storage.engine.dispose()  # connections made before the listener are dropped
        self._known: dict[str, tuple[int, dict[int, tuple[int, bool]]]] = {}

    def _study(self, name: str) -> tuple[int, dict[int, tuple[int, bool]]]:
        """Optuna study id of ``name`` (created if missing) and its trials by evaluation index."""
        if name in self._known:
            return self._known[name]
        import optuna
        from optuna.study import StudyDirection

        try:
            study_id = self.storage.get_study_id_from_name(name)
        except KeyError:
            study_id = self.storage.create_new_study([StudyDirection.MINIMIZE], name)
            with warnings.catch_warnings():  # set_metric_names is "experimental" since 3.2
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                optuna.load_study(study_name=name, storage=self.storage).set_metric_names([METRIC])
        trials = {}
        for t in self.storage.get_all_trials(study_id, deepcopy=False):
            if KEY in t.system_attrs:
                trials[int(t.system_attrs[KEY])] = (t._trial_id, t.state.is_finished())
        self._known[name] = (study_id, trials)
        return self._known[name]

    def sync(
        self,
        name: str,
        tasks: Sequence[int],
        evals: Sequence[StoredEval],
        times: dict[int, tuple[float | None, float | None]],
    ) -> int:
        """Bring the mirror of store study ``name`` up to ``evals``; returns the trials written.

        Args:
            name: store study name.
            tasks: the study's base tasks (the across-task study's categorical ``task``).
            evals: the study's evaluations in index order.
            times: evaluation index → (stored as running, finished), epoch s.
        """
        written = 0
        targets = [(name, list(tasks))] + [(task_study(name, t), None) for t in tasks]
        for study_name, choices in targets:
            study_id, known = self._study(study_name)
            for e in evals:
                if choices is None and study_name != task_study(name, e.spec.task):
                    continue
                have = known.get(e.spec.index)
                if have is not None and (have[1] or e.record is None):
                    continue  # complete already, or still running on both sides
                trial = trial_of(e, choices, span(e, *times.get(e.spec.index, (None, None))))
                if have is None:
                    trial_id = self.storage.create_new_trial(study_id, template_trial=trial)
                else:
                    trial_id = have[0]
                    self._complete(trial_id, trial)
                known[e.spec.index] = (trial_id, trial.state.is_finished())
                written += 1
        return written

    def sync_study(self, study: Study) -> int:
        """:meth:`sync` from an open store study (its tasks from its settings)."""
        tasks = sorted({int(t) for t in study.settings.get("tasks", [])})
        evals = study.evaluations()
        tasks = tasks or sorted({e.spec.task for e in evals})
        return self.sync(study.name, tasks, evals, study.times())

    def _complete(self, trial_id: int, trial: FrozenTrial) -> None:
        """A RUNNING trial finished: attributes, value, state and the store's times, at once.

        One transaction through the RDB storage's own steps (a reader never sees a COMPLETE
        trial without its attributes, and one commit instead of one per attribute); with
        another Optuna's internals, the public calls (Optuna's clock then stamps completion).
        """
        values = None if trial.value is None else [trial.value]
        try:
            from optuna.storages._rdb import models
            from optuna.storages._rdb.storage import _create_scoped_session

            with _create_scoped_session(self.storage.scoped_session, True) as session:
                for key, value in trial.user_attrs.items():
                    self.storage._set_trial_attr_without_commit(
                        session, models.TrialUserAttributeModel, trial_id, key, value
                    )
                row = models.TrialModel.find_or_raise_by_id(trial_id, session, for_update=True)
                for objective, value in enumerate(values or []):
                    self.storage._set_trial_value_without_commit(session, row, objective, value)
                row.state = trial.state
                row.datetime_start, row.datetime_complete = (
                    trial.datetime_start,
                    trial.datetime_complete,
                )
        except (ImportError, AttributeError) as err:
            LOG.debug("optuna mirror: public calls, Optuna's completion times (%s)", err)
            for key, value in trial.user_attrs.items():
                self.storage.set_trial_user_attr(trial_id, key, value)
            self.storage.set_trial_state_values(trial_id, trial.state, values)

    def close(self) -> None:
        """Release the storage's connections."""
        self.storage.remove_session()
        self.storage.engine.dispose()


class MirrorObserver:
    """A :class:`~tuning.campaign.store.StudyObserver` that keeps an :class:`OptunaMirror` in sync.

    A failure of the mirror never stops a campaign (the store has it all; ``python -m
    tuning.export`` rebuilds it): it is logged once and the next write tries again.

    Args:
        url: the mirror's SQLAlchemy URL.
    """

    source = "study"  # what holds everything when the mirror fails (the log line names it)

    def __init__(self, url: str) -> None:
        self.url = url
        self.mirror: OptunaMirror | None = None
        self._warned = False

    def sync(self, mirror: OptunaMirror, source: Any) -> None:
        """Write what ``source`` holds and ``mirror`` lacks."""
        mirror.sync_study(source)

    def changed(self, source: Any) -> None:
        """Sync the mirror of ``source`` (opened on first use)."""
        try:
            if self.mirror is None:
                self.mirror = OptunaMirror(self.url)
            self.sync(self.mirror, source)
        except Exception as err:  # noqa: BLE001 - the run goes on; the store is the truth
            if not self._warned:
                LOG.warning("optuna mirror %s: not written (%s); the %s has it all", self.url,
                            err, self.source)  # fmt: skip
                self._warned = True

    def close(self) -> None:
        """Release the mirror's storage."""
        if self.mirror is not None:
            self.mirror.close()
            self.mirror = None


def rebuild(storage: str | Path, url: str, names: Sequence[str] | None = None) -> dict[str, int]:
    """Mirror the studies ``names`` (default: all) of study file ``storage`` into ``url``.

    The study file is only read. Trials already mirrored are kept (each evaluation once), so a
    rebuild into an existing mirror adds only what it lacks. Returns study name → trials written.

    Raises:
        ConfigError: ``storage`` is not a study file, or has no study of one of ``names``.
    """
    from tuning.campaign.store import Study, study_names

    names = list(names) if names else study_names(storage)
    studies = [Study.reader(storage, n) for n in names]
    mirror = OptunaMirror(url)
    try:
        return {s.name: mirror.sync_study(s) for s in studies}
    finally:
        mirror.close()
        for s in studies:
            s.close()
