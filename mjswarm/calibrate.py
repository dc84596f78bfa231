"""Entry point of ``python -m mjswarm.calibrate`` (see :mod:`mjswarm.cli.calibrate`)."""

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from mjswarm.cli.calibrate import main  # noqa: E402 - after the handlers

if __name__ == "__main__":
    stop.exit(main())
