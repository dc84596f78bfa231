"""Entry point of ``python -m mjswarm.export`` (see :mod:`mjswarm.export.cli`)."""

from mjswarm.export.cli import main

raise SystemExit(main())
