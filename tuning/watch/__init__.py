"""Watching a campaign: an Optuna mirror for optuna-dashboard and a Rerun campaign recording.

Both are written from the project's study store (:mod:`tuning.campaign.store`), which stays the
source of truth: they are :class:`~tuning.campaign.store.StudyObserver` s told after every write,
and are never read back (DESIGN §9, "Watching"; the guide is docs/watching.md).
"""
