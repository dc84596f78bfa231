"""Tuning benchmark: optimiser seconds per iteration at 108/500/2100 observations, evaluations/hour.

Usage: python benchmarks/tuning.py [--quick] [--missions N]
The optimiser part uses the synthetic six-task family (the GP cost does not depend on the
objective); evaluations per hour fly real missions (needs mjswarm.mission) on 1 and 2 workers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

# `python benchmarks/tuning.py` puts this folder first on sys.path, where this file would shadow the
# `tuning` package it measures.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

import numpy as np

from tuning.approaches.average import AverageApproach
from tuning.approaches.single import SingleTaskApproach
from tuning.campaign.executor import LocalExecutor
from tuning.campaign.loop import Data, Settings, build_model
from tuning.campaign.objective import EvalSpec
from tuning.space import random_params
from tuning.synthetic import observations


def data(n: int, seed: int = 0) -> Data:
    return Data(*observations(n, seed=seed), None)


def optimiser_seconds(approach, n: int) -> float:
    """Wall seconds of one decision (warm-started refit + acquisition) at n observations."""
    settings = Settings(approach=approach.name, objective="synthetic")
    d = data(n)
    model, _ = build_model(d, settings, 1, None)  # cold fit gives the warm-start state
    state = model.state_bytes()
    t0 = time.perf_counter()
    model, _ = build_model(d, settings, 2, state)
    approach.propose(model, d, settings, 2, approach.batch_size(settings), [])
    return time.perf_counter() - t0


def evals_per_hour(workers: int, n: int) -> float | None:
    try:
        import mjswarm.mission  # noqa: F401
    except ImportError:
        return None
    rng = np.random.default_rng(0)
    specs = [
        EvalSpec(
            index=i,
            params=random_params(rng).as_dict(),
            task=i % 6,
            seed=i,
            objective="mission",
            wall_limit=600.0,
        )
        for i in range(n)
    ]
    ex = LocalExecutor(workers)
    try:
        ex.run(specs[:workers])  # warm up workers (imports, planner caches)
        t0 = time.perf_counter()
        ex.run(specs)
        return 3600.0 * n / (time.perf_counter() - t0)
    finally:
        ex.close()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true", help="skip 2,100 observations")
    p.add_argument("--missions", type=int, default=8, help="missions per worker count")
    args = p.parse_args()
    sizes = [108, 500] if args.quick else [108, 500, 2100]
    rows = []
    for approach in (AverageApproach(), SingleTaskApproach()):
        for n in sizes:
            s = optimiser_seconds(approach, n)
            print(f"{approach.name:8s} n={n:5d}: {s:8.2f} s per iteration")
            rows.append(
                {
                    "approach": approach.name,
                    "observations": n,
                    "optimiser_s_per_iteration": round(s, 3),
                }
            )
    eph = {str(w): evals_per_hour(w, args.missions) for w in (1, 2)}
    print(f"evaluations per hour: {eph}")
    print(json.dumps({"benchmark": "tuning", "rows": rows, "evaluations_per_hour": eph}))


if __name__ == "__main__":
    main()
