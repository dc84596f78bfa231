"""``python -m mjswarm.export``: fly a mission, export it for Crazyflies, check it, fly it back.

Examples::

    python -m mjswarm.export task5
    python -m mjswarm.export scenarios/circle12.yaml --out exports/circle12 --bound 0.01
    python -m mjswarm.export task3 --params tuning/defaults/paper_single.yaml --json

Writes into ``--out`` (default ``exports/<scenario name>``): ``cf<i>.csv`` per drone
(Crazyswarm2), ``crazyflies.yaml``, ``fly.py`` (upload and start with crazyflie_py) and
``export.json`` (the figures).

Exit status: 0 exported and the fly-back kept d_min − 5 cm and reached every goal; 1 exported,
but the fly-back did not (a warning says what: do not fly it as it is); 2 bad input, a failed
mission or a refused check (one line each, naming the drone; nothing written); 3 the files could
not be written.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from mjswarm.atomica.params import ParamSet, load_param_file
from mjswarm.cli.parsing import EXIT_BAD_INPUT, OneLineParser, bad_input, write_failed
from mjswarm.errors import ConfigError
from mjswarm.export.firmware import REFIT_BOUND
from mjswarm.outputs import check_outputs, publish_folder
from mjswarm.scenario import load_scenario
from mjswarm.stop import Stopped, stoppable

PROG = "python -m mjswarm.export"
EXPORTS_DIR = Path("exports")  # default output folder, relative to the working directory
EXIT_UNSAFE = 1  # exported, but the fly-back warns


def build_parser() -> OneLineParser:
    """The export command's flags."""
    p = OneLineParser(
        prog=PROG,
        description="Fly a mission in MuJoCo and export each drone's flown reference for "
        "Crazyflies (Crazyswarm2 CSV, crazyflies.yaml, an upload script), checked and flown back.",
    )
    p.add_argument("scenario", type=Path, help="scenario YAML file, or a bundled name (task3)")
    p.add_argument("--params", type=Path, metavar="FILE", help="parameter file (one θ or per task)")
    p.add_argument("--seed", type=int, help="seed (start jitter)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (exports/<scenario>)")
    p.add_argument(
        "--bound",
        type=float,
        default=REFIT_BOUND,
        metavar="M",
        help=f"largest position error of the refit, m (default {REFIT_BOUND:g})",
    )
    p.add_argument("--no-flyback", action="store_true", help="do not fly the export back")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    return p


def _unmake(out: Path, existed: bool) -> None:
    """Remove ``out`` if the output check made it and nothing was written: leave nothing behind."""
    if not existed and out.is_dir() and not any(out.iterdir()):
        out.rmdir()


@stoppable(PROG, resumable=False)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        if args.seed is not None:
            if args.seed < 0:
                raise ConfigError(f"--seed: expected an integer >= 0, got {args.seed}")
            sc = sc.with_options(seed=args.seed)
        if not (math.isfinite(args.bound) and args.bound > 0):
            raise ConfigError(f"--bound: expected a distance > 0 m, got {args.bound}")
        params: ParamSet | None = load_param_file(args.params) if args.params else None
        out = EXPORTS_DIR / sc.name if args.out is None else args.out
        existed = out.is_dir()
        check_outputs(dirs=[("--out", out)], inputs=[args.scenario, args.params])
    except ConfigError as err:
        return bad_input(PROG, str(err))
    from mjswarm.export.pipeline import ExportRefused, export_mission, summary_text, write_export

    try:
        export = export_mission(sc, params, args.bound, flyback=not args.no_flyback)
    except ExportRefused as err:
        for line in err.lines:
            print(f"{PROG}: refused: {line}", file=sys.stderr)
        _unmake(out, existed)
        return EXIT_BAD_INPUT
    except Stopped:  # Ctrl-C or SIGTERM during the refit or the fly-back
        _unmake(out, existed)
        raise
    staging = Path(tempfile.mkdtemp(prefix="mjswarm-export-"))
    try:
        write_export(staging, export)
        publish_folder(staging, out)
    except OSError as err:
        return write_failed(PROG, "the export", err.filename or out, err)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    fb = export.flyback
    unsafe = fb is not None and (fb.below_margin or not fb.all_arrived)
    if args.json:
        print(json.dumps({**export.to_dict(), "folder": str(out)}))
    else:
        print(summary_text(export))
        print(f"written to {out}/ (fly it: python {out / 'fly.py'} with crazyswarm2 running)")
    return EXIT_UNSAFE if unsafe else 0


if __name__ == "__main__":
    sys.exit(main())
