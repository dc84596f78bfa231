"""The watchers a command attaches to its studies: which, where, and closing them at the end.

:class:`Watch` is what the command line asked for (checked before torch is imported, see
:func:`tuning.cli.common.watch_from_args`); :func:`observers` makes the
:class:`~tuning.campaign.store.StudyObserver` s of one study file from it.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuning.watch.mirror import mirror_path, mirror_url


def has_optuna() -> bool:
    """True when optuna is importable (the ``dashboard`` extra), without importing it."""
    return importlib.util.find_spec("optuna") is not None


@dataclass(frozen=True)
class Watch:
    """How a command's studies are watched.

    Args:
        optuna: the mirror's SQLAlchemy URL; ``""``: the file beside each study file
            (:func:`~tuning.watch.mirror.mirror_path`); None: no mirror.
        record: the campaign's .rrd file; ``""``: ``<study>.rrd`` beside the study file; None: none.
        url: gRPC URL of a Rerun viewer to stream the campaign view to (``--connect``).
        spawn: start a Rerun viewer for the campaign view (``--spawn``).
    """

    optuna: str | None = ""
    record: str | None = None
    url: str | None = None
    spawn: bool = False

    def mirror_url(self, storage: str | Path) -> str | None:
        """The mirror URL of study file ``storage`` (None: no mirror)."""
        if self.optuna is None:
            return None
        return self.optuna or mirror_url(mirror_path(storage))

    def recording(self, storage: str | Path, study: str) -> Path | None:
        """The .rrd file of study ``study`` in ``storage`` (None: not recorded to a file)."""
        if self.record is None:
            return None
        return Path(self.record) if self.record else Path(storage).parent / f"{study}.rrd"

    @property
    def records(self) -> bool:
        """True when a campaign view is written or streamed."""
        return self.record is not None or self.url is not None or self.spawn


OFF = Watch(optuna=None)  # nothing watched
DEFAULT = Watch()  # the Optuna mirror beside the study, when optuna is installed


def observers(watch: Watch, storage: str | Path, study: str) -> list[Any]:
    """The observers of study ``study`` in file ``storage`` (and its confirmation studies)."""
    from tuning.watch.mirror import MirrorObserver

    out: list[Any] = []
    url = watch.mirror_url(storage)
    if url is not None and has_optuna():
        out.append(MirrorObserver(url))
    if watch.records:
        from tuning.watch.rerun_view import CampaignRecording

        path = watch.recording(storage, study)
        out.append(CampaignRecording(path, watch.url, watch.spawn, name=study))
    return out


def evaluation_observers(watch: Watch, path: str | Path) -> list[Any]:
    """The observers of the evaluation database ``path`` (its Optuna mirror, if any)."""
    from tuning.watch.evaluation import EvaluationMirrorObserver

    url = watch.mirror_url(path)
    return [EvaluationMirrorObserver(url)] if url is not None and has_optuna() else []


def finish(watchers: Sequence[Any], summary: dict[str, Any] | None = None) -> None:
    """Show the campaign's recommendation (``summary`` of :meth:`Campaign.summary`) and close."""
    for w in watchers:
        if summary is not None and hasattr(w, "recommend"):
            w.recommend(summary["recommended"])
        w.close()
