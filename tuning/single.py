"""``python -m tuning.single``: the single-task approach's campaign (tuning.approaches.single)."""

from __future__ import annotations

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from collections.abc import Sequence

from tuning.cli.campaign import campaign_main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; the approach (and torch) is imported once the input is checked."""
    return campaign_main("single", argv)


if __name__ == "__main__":
    stop.exit(main())
