"""``python -m tuning.table``: build, export and show tabulated objectives (tuning.tabular)."""

from __future__ import annotations

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from collections.abc import Sequence

from tuning.cli.table import main as table_main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line."""
    return table_main(argv)


if __name__ == "__main__":
    stop.exit(main())
