"""Why a multi-task GP's recommendation can be worse than θ its campaign evaluated, and what helps.

On six-task functions the project did not design (:mod:`tuning.testfunctions`), at several noise
levels, one average-approach campaign per function (the real decisions, in memory); at its end:

- ``rule``: the recommendation rule (:func:`tuning.core.acquire.recommend`);
- ``posterior``: the evaluated θ of best posterior mean (what the rule falls back to);
- ``confirmed<k>``: the rule's θ and the next-ranked evaluated θ flown once per task with the same
  noise level and the best flown mean taken (:mod:`tuning.campaign.confirm`);
- ``oracle``: the evaluated θ of best *true* mean (the best any choice among evaluated θ can do).

It prints the true regret (s) of each, how often each beats the rule, and the model's error at
the rule's θ (posterior mean − truth, s: positive = optimistic), then one JSON line.

    python benchmarks/recommendation.py [--functions 8] [--noise 0,0.1,0.3] [--confirm 4,8]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]  # benchmarks/tuning.py

import numpy as np  # noqa: E402

from tuning.approaches.average import AverageApproach  # noqa: E402
from tuning.campaign import confirm  # noqa: E402
from tuning.campaign.loop import Settings  # noqa: E402
from tuning.space import encode  # noqa: E402
from tuning.testfunctions import N_TASKS, regret_average, suite, tune_final  # noqa: E402


def choices(fn, tuned, noise: float, ks: list[int], seed: int) -> dict[str, np.ndarray]:
    """Encoded θ (3,) of each choice rule at the end of one campaign."""
    rule = encode(tuned.recommended.shared)
    unique, table = confirm.scores(tuned.model, tuned.data, N_TASKS)
    posterior = unique[int(np.argmax(table.mean(axis=1)))]
    truth = np.array([np.mean([fn.scored(x, t)[0] for t in range(N_TASKS)]) for x in unique])
    oracle = unique[int(np.argmin(truth))]
    rng = np.random.default_rng([seed, 31337])
    noise_t = noise * rng.standard_normal(N_TASKS)  # common random numbers: one draw per task
    out = {"rule": rule, "posterior": posterior}
    for k in ks:
        shortlist = confirm.shortlist(tuned.recommended, tuned.model, tuned.data, range(N_TASKS), k)
        flown = [np.mean([fn.scored(c.x, t)[0] + noise_t[t] for t in range(N_TASKS)])
                 for c in shortlist]  # fmt: skip
        out[f"confirmed{k}"] = shortlist[int(np.argmin(flown))].x
    return {**out, "oracle": oracle}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--functions", type=int, default=8, help="test functions (mixed families)")
    p.add_argument("--noise", default="0,0.1,0.3", help="noise levels, s (comma-separated)")
    p.add_argument("--init-per-task", type=int, default=4)
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--confirm", default="4,8", help="candidates flown (comma-separated)")
    args = p.parse_args()
    noises = [float(v) for v in args.noise.split(",")]
    n = args.functions
    functions = suite(n_mtgp=n - 2 * (n // 3), n_branin=n // 3, n_hartmann=n // 3)
    settings = Settings(approach="average", init_per_task=args.init_per_task, batch=1,
                        fit_maxiter=30, polish=2)  # fmt: skip
    rows = []
    for noise in noises:
        regrets: dict[str, list[float]] = {}
        errors = []
        for i, fn in enumerate(functions):
            tuned = tune_final(fn, AverageApproach(), settings, args.iterations, noise)
            picks = choices(fn, tuned, noise, [int(k) for k in args.confirm.split(",")], i)
            for name, x in picks.items():
                regrets.setdefault(name, []).append(regret_average(fn, x))
            rule = picks["rule"]
            predicted = -float(np.mean(tuned.model.predict_mean(rule[None])[0]))
            truth = float(np.mean([fn.scored(rule, t)[0] for t in range(N_TASKS)]))
            errors.append(truth - predicted)
        rule = np.array(regrets["rule"])
        row = {
            "noise_s": noise,
            "functions": len(functions),
            "model_error_at_rule_s": float(np.mean(errors)),
            "abs_model_error_at_rule_s": float(np.mean(np.abs(errors))),
        }
        print(f"noise {noise:g} s, {len(functions)} functions "
              f"(model at the rule's θ: mean error {row['model_error_at_rule_s']:+.3f} s, "
              f"|error| {row['abs_model_error_at_rule_s']:.3f} s; + = optimistic)")  # fmt: skip
        for name, values in regrets.items():
            v = np.array(values)
            better, worse = int(np.sum(v < rule - 1e-9)), int(np.sum(v > rule + 1e-9))
            row[name] = {"median_regret_s": float(np.median(v)), "mean_regret_s": float(v.mean()),
                         "better_than_rule": better, "worse_than_rule": worse}  # fmt: skip
            print(
                f"  {name:10s} regret median {np.median(v):.3f} s, mean {v.mean():.3f} s; "
                f"better than the rule on {better}, worse on {worse}"
            )
        rows.append(row)
    print(json.dumps({"benchmark": "recommendation", "rows": rows}))


if __name__ == "__main__":
    main()
