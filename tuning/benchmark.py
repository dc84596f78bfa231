"""``python -m tuning.benchmark``: approaches and Optuna samplers on a table (tuning.bench)."""

from __future__ import annotations

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from collections.abc import Sequence

from tuning.cli.benchmark import main as benchmark_main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line."""
    return benchmark_main(argv)


if __name__ == "__main__":
    stop.exit(main())
