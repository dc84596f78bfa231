"""``python -m tuning.export STUDY.db``: rebuild a study file's Optuna mirror (tuning.watch)."""

from __future__ import annotations

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from collections.abc import Sequence

from tuning.cli.export import main as _main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line (:mod:`tuning.cli.export`)."""
    return _main(argv)


if __name__ == "__main__":
    stop.exit(main())
