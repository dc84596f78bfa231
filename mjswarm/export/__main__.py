"""Entry point of ``python -m mjswarm.export`` (see :mod:`mjswarm.export.cli`)."""

from mjswarm import stop

stop.handle_from_start()  # a signal during the imports below stops in one line too

from mjswarm.export.cli import main  # noqa: E402 - after the handlers

stop.exit(main())
