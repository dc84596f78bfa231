"""Entry point of ``python -m mjswarm.play`` (see :mod:`mjswarm.cli.play`)."""

from mjswarm import stop

if __name__ == "__main__":
    stop.handle_from_start()  # a signal during the imports below stops in one line too

from mjswarm.cli.play import main  # noqa: E402 - after the handlers

if __name__ == "__main__":
    stop.exit(main())
