"""A Rerun view of a campaign: the search in θ-space, convergence per task, the recommendation.

Written from the store (a :class:`~tuning.campaign.store.StudyObserver`), never read back, to a
file (``studies/<study>.rrd``) and, with ``--spawn`` / ``--connect``, to a viewer as it runs. On the
``evaluation`` timeline (the store's evaluation index):

- ``search/theta/ok``: each successful evaluation as a point in the encoded θ cube (x = m, y = T,
  z = δ_opt, each mapped linearly from its domain onto [0, 1], :mod:`tuning.space`), coloured by its
  mission time (viridis from the fastest success known when it was logged to the 90th percentile,
  so a few very slow missions do not wash out the rest: dark is fast), labelled with
  its index, task, θ and mission time; ``search/theta/failed``: failures, larger and red, labelled
  with their reason; the blueprint shows every evaluation up to the cursor;
- ``search/domain``: the domain box and its axes' ranges (static);
- ``convergence/task<k>``: best mission time so far on task k (s), ``mission_time/task<k>``: each
  successful evaluation's (s), logged in index order once every lower index has finished;
- ``evaluations``: one line per evaluation, and its mission recording where ``--record-dir`` is;
- ``search/confirm`` and ``search/recommended``: the confirmation flights and the recommendation
  (one point per parameter set, labelled), and ``recommendation``: the parameter file as text.

A resumed campaign rewrites the file from what is stored, so it always holds the whole study.
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjswarm.atomica.params import DELTA_RANGE, M_RANGE, T_RANGE

if TYPE_CHECKING:
    from tuning.campaign.store import StoredEval, Study

APPLICATION_ID = "mjswarm-campaign"
TIMELINE = "evaluation"
RADIUS = 0.012  # encoded units, a point of the search
_RED = (230, 40, 40)
_CONFIRM = (230, 60, 230)
_RECOMMENDED = (255, 255, 255)


def position(params: dict[str, float]) -> np.ndarray:
    """θ → its point in the encoded cube (3,), [0, 1] per axis (m, T, δ_opt)."""
    from tuning.space import SPACE

    return np.asarray(SPACE.encode(int(params["m"]), (params["T"], params["delta_opt"])), float)


def colours(times: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(n, 3) uint8 viridis colours of mission times ``times`` (s) on [lo, hi]."""
    from matplotlib import colormaps

    span = max(hi - lo, 1e-9)
    rgba = colormaps["viridis"](np.clip((np.asarray(times) - lo) / span, 0.0, 1.0))
    return (np.atleast_2d(rgba)[:, :3] * 255).astype(np.uint8)


def _theta_text(p: dict[str, float]) -> str:
    return f"m={int(p['m'])} T={p['T']:.3f} δ={p['delta_opt']:.3f}"


def label(e: StoredEval) -> str:
    """One line on a finished evaluation: index, task, θ, outcome."""
    outcome = (
        f"{e.record.mission_time:.3f} s"
        if e.record.success
        else f"{e.record.status}: {e.record.reason}"
    )
    return f"#{e.spec.index} task {e.spec.task} {_theta_text(e.spec.params)} → {outcome}"


def blueprint(tasks: Sequence[int]) -> Any:
    """The campaign's layout: the search in 3-D beside convergence, mission times and the log."""
    import rerun.blueprint as rrb

    history = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin="search",
                name="θ = (m, T, δ_opt)",
                time_ranges=history,
                eye_controls=rrb.EyeControls3D(  # the unit cube from its (m, T, δ_opt) = 1 corner
                    position=[2.0, 1.7, 1.5], look_target=[0.5, 0.5, 0.45], eye_up=[0, 0, 1]
                ),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="convergence", name="best mission time so far (s)"),
                rrb.TimeSeriesView(origin="mission_time", name="mission time (s)"),
                rrb.TextLogView(origin="evaluations", name="evaluations"),
                rrb.TextDocumentView(origin="recommendation", name="recommendation"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state="following"),  # at the newest evaluation
        collapse_panels=True,
    )


class CampaignRecording:
    """A :class:`~tuning.campaign.store.StudyObserver` writing the campaign's Rerun view.

    Args:
        path: the .rrd file (rewritten), or None (only streamed).
        url: gRPC URL of a viewer to stream to (``--connect``), or None.
        spawn: start a Rerun viewer and stream to it (``--spawn``).
        name: the recording's name in the viewer.
    """

    def __init__(
        self, path: str | Path | None, url: str | None = None, spawn: bool = False, name: str = ""
    ) -> None:
        self.path = None if path is None else Path(path)
        self.url, self.spawn, self.name = url, spawn, name
        self.rec: Any = None
        self._logged: set[int] = set()  # evaluations whose point is logged
        self._prefix = 0  # evaluations 0..prefix−1 are in the convergence series
        self._best: dict[int, float] = {}
        self._confirmed: set[tuple[str, int]] = set()
        self._n_evals = 0

    def _open(self, tasks: Sequence[int]) -> None:
        import rerun as rr

        from mjswarm.review.live import rerun_viewer

        self.rec = rr.RecordingStream(
            APPLICATION_ID, recording_id=str(uuid.uuid4()), send_properties=False
        )
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        sinks: list[Any] = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        url = self.url
        if self.spawn:
            rr.spawn(executable_path=rerun_viewer(), connect=False)
            url = "rerun+http://127.0.0.1:9876/proxy"
        if url is not None:
            sinks.append(rr.GrpcSink(url))
        self.rec.set_sinks(*sinks, default_blueprint=blueprint(tasks))
        self.rec.send_recording_name(self.name or "campaign")
        self._send_domain()

    def _send_domain(self) -> None:
        import rerun as rr

        self.rec.log(
            "search/domain",
            rr.Boxes3D(centers=[[0.5, 0.5, 0.5]], half_sizes=[[0.5, 0.5, 0.5]], colors=[(90,) * 3]),
            static=True,
        )
        ends = [
            ([1.05, 0, 0], f"m {M_RANGE[0]}..{M_RANGE[1]}"),
            ([0, 1.05, 0], f"T {T_RANGE[0]}..{T_RANGE[1]} s"),
            ([0, 0, 1.05], f"δ_opt {DELTA_RANGE[0]}..{DELTA_RANGE[1]} s"),
        ]
        self.rec.log(
            "search/domain/axes",
            rr.Points3D([p for p, _ in ends], labels=[t for _, t in ends], radii=0.004),
            static=True,
        )

    # -- the StudyObserver -------------------------------------------------------------------
    def changed(self, study: Study) -> None:
        """Log what is new in ``study`` (the campaign, or its confirmation ``…/confirm@n``)."""
        tasks = sorted({int(t) for t in study.settings.get("tasks", [])})
        if self.rec is None:
            self._open(tasks)
        evals = study.evaluations()
        if "confirms" in study.settings:
            self._send_confirm(study.name, evals)
            return
        self._n_evals = len(evals)
        new = [e for e in evals if e.record is not None and e.spec.index not in self._logged]
        successes = [e.record.mission_time for e in evals if e.record and e.record.success]
        self._send_points(new, successes)
        self._send_series(evals)

    def _send_points(self, new: Sequence[StoredEval], successes: Sequence[float]) -> None:
        import rerun as rr

        if not new:
            return
        lo, hi = (min(successes), float(np.quantile(successes, 0.9))) if successes else (0, 1)
        for where, group in (
            ("search/theta/ok", [e for e in new if e.record.success]),
            ("search/theta/failed", [e for e in new if not e.record.success]),
        ):
            if not group:
                continue
            ok = where.endswith("ok")
            times = np.array([e.record.mission_time if ok else 0.0 for e in group])
            cols = colours(times, lo, hi) if ok else np.tile(_RED, (len(group), 1))
            self.rec.send_columns(
                where,
                indexes=[rr.TimeColumn(TIMELINE, sequence=[e.spec.index for e in group])],
                columns=rr.Points3D.columns(
                    positions=np.array([position(e.spec.params) for e in group]),
                    colors=cols.astype(np.uint8),
                    radii=np.full(len(group), RADIUS if ok else 2 * RADIUS, np.float32),
                    labels=[label(e) for e in group],
                    show_labels=np.zeros(len(group), bool),  # on hover: hundreds would hide θ
                ).partition([1] * len(group)),
            )
        texts = [
            label(e) + (f" | recording {e.spec.record_path}" if e.spec.record_path else "")
            for e in new
        ]
        levels = ["INFO" if e.record.success else "WARN" for e in new]
        self.rec.send_columns(
            "evaluations",
            indexes=[rr.TimeColumn(TIMELINE, sequence=[e.spec.index for e in new])],
            columns=rr.TextLog.columns(text=texts, level=levels),
        )
        self._logged.update(e.spec.index for e in new)

    def _send_series(self, evals: Sequence[StoredEval]) -> None:
        """Convergence and mission times of the finished prefix of ``evals`` not yet sent."""
        import rerun as rr

        rows: dict[str, tuple[list[int], list[float]]] = {}
        k = self._prefix
        while k < len(evals) and evals[k].record is not None:
            e = evals[k]
            if e.record.success:
                t = e.spec.task
                self._best[t] = min(self._best.get(t, np.inf), e.record.mission_time)
                for key, value in (
                    (f"convergence/task{t}", self._best[t]),
                    (f"mission_time/task{t}", e.record.mission_time),
                ):
                    rows.setdefault(key, ([], []))
                    rows[key][0].append(e.spec.index)
                    rows[key][1].append(value)
            k += 1
        self._prefix = k
        for entity, (index, values) in rows.items():
            self.rec.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, sequence=index)],
                columns=rr.Scalars.columns(scalars=np.asarray(values, float)),
            )

    def _send_confirm(self, name: str, evals: Sequence[StoredEval]) -> None:
        import rerun as rr

        for e in evals:
            if e.record is None or (name, e.spec.index) in self._confirmed:
                continue
            self._confirmed.add((name, e.spec.index))
            self.rec.set_time(TIMELINE, sequence=self._n_evals + e.spec.index)
            text = f"confirmation {label(e)}"
            self.rec.log(
                "search/confirm",
                rr.Points3D(
                    [position(e.spec.params)],
                    colors=[_CONFIRM],
                    radii=RADIUS * 1.5,
                    labels=[text],
                    show_labels=False,
                ),  # fmt: skip
            )
            self.rec.log("evaluations", rr.TextLog(text, level="INFO"))

    def recommend(self, recommended: dict[str, Any]) -> None:
        """Log the recommendation (the parameter file's dict: ``shared`` or ``per_task`` sets)."""
        import rerun as rr
        import yaml

        if self.rec is None:
            return
        sets = _param_sets(recommended)
        self.rec.set_time(TIMELINE, sequence=self._n_evals + len(self._confirmed))
        if sets:
            self.rec.log(
                "search/recommended",
                rr.Points3D(
                    [position(p) for _, p in sets],
                    colors=[_RECOMMENDED] * len(sets),
                    radii=RADIUS * 2.5,
                    labels=[f"recommended {who}: {_theta_text(p)}" for who, p in sets],
                ),
            )
        text = yaml.safe_dump(recommended, sort_keys=False)
        self.rec.log(
            "recommendation", rr.TextDocument(f"```yaml\n{text}```", media_type="text/markdown")
        )

    def close(self) -> None:
        """Flush and close the stream (the file is complete; a viewer keeps what it got)."""
        if self.rec is not None:
            self.rec.flush(timeout_sec=10.0)
            self.rec.disconnect()
            self.rec = None


def _param_sets(recommended: dict[str, Any]) -> list[tuple[str, dict[str, float]]]:
    """(who, θ) of a parameter file's mapping: ``{"params": θ}`` or ``{"per_task": {t: θ}}``."""
    if "params" in recommended:
        return [("all tasks", recommended["params"])]
    return [(f"task {t}", p) for t, p in (recommended.get("per_task") or {}).items()]


def record_study(
    storage: str | Path, name: str, path: str | Path, recommended: dict[str, Any] | None = None
) -> int:
    """Write the campaign view of stored study ``name`` (and its confirmations) to ``path``.

    The study file is only read; ``recommended`` is the parameter file's dict (None: not shown).
    Returns the evaluations recorded.
    """
    from tuning.campaign.store import Study, study_names

    names = [name] + [n for n in study_names(storage) if n.startswith(f"{name}/confirm@")]
    rec = CampaignRecording(path, name=name)
    n = 0
    try:
        for study_name in names:
            study = Study.reader(storage, study_name)
            try:
                rec.changed(study)
                n += len(study.evaluations()) if study_name == name else 0
            finally:
                study.close()
        if recommended is not None:
            rec.recommend(recommended)
    finally:
        rec.close()
    return n
