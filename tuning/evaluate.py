"""``python -m tuning.evaluate``: parameter sets flown on random circles (tuning.paper.evaluate)."""

from __future__ import annotations

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from collections.abc import Sequence

from tuning.cli.evaluate import main as evaluate_main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line (flags: ``--help``)."""
    return evaluate_main(argv)


if __name__ == "__main__":
    stop.exit(main())
