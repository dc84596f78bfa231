"""Entry point of ``python -m mjswarm.vehicle`` (see :mod:`mjswarm.cli.vehicle`)."""

from mjswarm.cli.vehicle import main

if __name__ == "__main__":
    raise SystemExit(main())
