"""``python -m tuning.reproduce``: the paper end to end (:mod:`tuning.paper.reproduce`)."""

from __future__ import annotations

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too


from tuning.cli.reproduce import main

if __name__ == "__main__":
    stop.exit(main())
