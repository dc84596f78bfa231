"""Entry point of ``python -m mjswarm.scenario`` (see :mod:`mjswarm.scenario.commands`)."""

from mjswarm.scenario.commands import main

raise SystemExit(main())
