"""Entry point of ``python -m mjswarm.scenario`` (see :mod:`mjswarm.cli.scenario`)."""

from mjswarm.cli.scenario import main

raise SystemExit(main())
