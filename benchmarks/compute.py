"""Compute model against measurement: modelled / measured cost per CCP iteration on this machine.

Run: python benchmarks/compute.py [--profile FILE] [--repeats N]

Calibrates a profile on this machine (seed 0, as ``python -m mjswarm.calibrate`` does) unless
``--profile`` is given, then plans held-out encounters (seed 1: other neighbours, other courses)
with every backend the profile has and compares every CCP iteration's modelled charge with its
measured thread CPU time. Prints the median ratio per backend, m and neighbour count; ends with
one JSON line.
Target (DESIGN §6.1): every median within ±25 % on the calibration machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from mjswarm import atomica
from mjswarm.atomica.compute import load_profile
from mjswarm.cli import calibrate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--profile", help="profile to check (default: calibrate one now)")
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args()
    if args.profile:
        profile = load_profile(args.profile)
    else:
        profile, _ = calibrate.calibrate(repeats=args.repeats, seed=0)
    # The profile's speedup scales charges to the onboard computer; compare on this machine.
    profile = dataclasses.replace(profile, speedup=1.0)
    backends = tuple(b for b in atomica.BACKENDS if profile.charges(b))  # all it can charge
    held_out = list(
        calibrate.samples(backends, range(2, 8), calibrate.NEIGHBOURS, args.repeats, 1)
    )
    table = calibrate.ratios(profile, held_out)
    print(f"{'backend':<7} {'m':>2} {'nbrs':>5} {'median modelled/measured':>26}")
    rows = []
    for (backend, m, bucket), r in table.items():
        flag = "" if 0.75 <= r <= 1.25 else "  (outside ±25 %)"
        print(f"{backend:<7} {m:>2} {bucket:>5} {r:>26.2f}{flag}")
        rows.append({"backend": backend, "m": m, "neighbours": bucket, "median_ratio": r})
    within = sum(0.75 <= r["median_ratio"] <= 1.25 for r in rows)
    print(f"{within}/{len(rows)} sizes within ±25 %; {len(held_out)} held-out iterations")
    print(json.dumps({"benchmark": "compute", "profile": profile.name, "rows": rows}))


if __name__ == "__main__":
    main()
