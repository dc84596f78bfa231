"""``python -m mjswarm.vehicle``: regenerate models/cf2.xml from models/cf2.yaml, or check it."""

from __future__ import annotations

from mjswarm.cli.parsing import OneLineParser, bad_input
from mjswarm.errors import ConfigError
from mjswarm.flight.vehicle import (
    DEFAULT_MJCF_FILE,
    DEFAULT_VEHICLE_FILE,
    load_vehicle,
    vehicle_mjcf,
)


def main(argv: list[str] | None = None) -> int:
    """CLI: ``--write`` regenerates models/cf2.xml, ``--check`` verifies it is up to date."""
    prog = "python -m mjswarm.vehicle"
    parser = OneLineParser(prog=prog, description=__doc__)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", action="store_true", help="regenerate models/cf2.xml")
    group.add_argument("--check", action="store_true", help="exit 1 if models/cf2.xml is stale")
    args = parser.parse_args(argv)
    try:
        text = vehicle_mjcf(load_vehicle(DEFAULT_VEHICLE_FILE))
    except ConfigError as err:
        return bad_input(prog, str(err))
    if args.write:
        DEFAULT_MJCF_FILE.write_text(text)
        print(f"wrote {DEFAULT_MJCF_FILE}")
        return 0
    current = DEFAULT_MJCF_FILE.read_text() if DEFAULT_MJCF_FILE.exists() else ""
    if current != text:
        print(f"{DEFAULT_MJCF_FILE} is stale; run python -m mjswarm.vehicle --write")
        return 1
    return 0
