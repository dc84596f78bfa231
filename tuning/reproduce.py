"""``python -m tuning.reproduce``: the paper end to end (:mod:`tuning.paper.reproduce`)."""

from __future__ import annotations

import sys

from tuning.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
