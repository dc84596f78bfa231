"""Entry point of ``python -m mjswarm.export`` (see :mod:`mjswarm.cli.export`)."""

from mjswarm import stop

stop.handle_from_start()  # a signal during the imports below stops in one line too

from mjswarm.cli.export import main  # noqa: E402 - after the handlers

stop.exit(main())
