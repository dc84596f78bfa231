"""Campaign benchmark: decision seconds per size and real campaigns against pure mission throughput.

Usage: python benchmarks/campaign.py [--evaluations N] [--workers W] [--sizes 108,500,2100]
       [--approaches average,single,random] [--baseline-ref REF] [--no-baseline] [--quick]

1. Decision cost (synthetic six-task data, the same GP as campaigns): one decision of each approach
   at each size, warm-started from a fit on the data minus the last round, as a campaign makes it:
   "conditioned" (the refit test passes) and "refit" (forced warm-started refit), with the default
   dense fit and with the autograd fit of older studies (``--fit-method``), in the same run.
2. Real campaigns (``--objective``, default real missions) of N evaluations on W workers per
   approach: optimiser CPU share of campaign CPU (optimiser / (optimiser + evaluations)), campaign
   evaluations per hour of the command's wall time and of its loop alone (first evaluation's start
   to last one's end, from the store), and pure mission throughput: the very same evaluations flown
   again on the same executor with no optimiser.

The baseline is older code (git ``--baseline-ref``, exported with ``git archive`` into a temporary
folder, warmed by one mission so that its compiled kernels are cached, and run in subprocesses in
the same run): its decision at each size (``--baseline-sizes``; its own benchmarks/tuning.py
measure) and the same campaigns. To measure the feed of rounds against the round-by-round loop,
pass a commit of that loop (``--baseline-ref REF --baseline-sizes ""``). Prints figures and ends
with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
REPO = _HERE.parent

import torch

from tuning.approaches.average import AverageApproach
from tuning.approaches.random import RandomApproach
from tuning.approaches.single import SingleTaskApproach
from tuning.campaign.executor import LocalExecutor
from tuning.campaign.loop import Data, Settings, build_model, decide
from tuning.campaign.store import StoredEval
from tuning.synthetic import observations

BASELINE_REF = "91e0843"  # default baseline: the campaign code before decisions were made cheap
APPROACH = {"average": AverageApproach, "single": SingleTaskApproach, "random": RandomApproach}


def data(n: int, seed: int = 0) -> Data:
    """Synthetic six-task data of n observations (design first, then uniform θ)."""
    return Data(*observations(n, seed=seed), None)


def _evals(d: Data) -> list[StoredEval]:
    """The synthetic data as stored evaluations, as a campaign's decision reads them."""
    from mjswarm.atomica.params import PlannerParams  # noqa: F401 - decode validates
    from tuning.campaign.objective import EvalRecord, EvalSpec
    from tuning.space import decode

    out = []
    for i, (x, t, y) in enumerate(zip(d.x, d.task, d.y, strict=True)):
        spec = EvalSpec(i, decode(x).as_dict(), int(t), i, "synthetic")
        rec = EvalRecord(i, "ok", None, {"success": True, "mission_time": -float(y)})
        out.append(StoredEval(spec, 0 if i < 108 else 1, "ok", rec, float(y)))
    return out


DECISIONS = (  # label, refit_z (1e-9: a forced refit), fit method
    ("conditioned", 1e9, "dense"),
    ("refit", 1e-9, "dense"),
    ("refit_autograd", 1e-9, "autograd"),  # the fit of studies stored before --fit-method
)


def decision_seconds(name: str, n: int) -> dict[str, float]:
    """Wall seconds of one decision at n observations: conditioned, and with a forced refit.

    The refit is timed with the default (dense) fit and with the autograd fit, in the same run.
    """
    approach = APPROACH[name]()
    out = {}
    for label, refit_z, method in DECISIONS:
        settings = Settings(
            approach=name, objective="synthetic", batch=2, refit_z=refit_z, fit_method=method
        )
        full = data(n)
        size = approach.batch_size(settings)
        evals = _evals(full)
        if approach.uses_model:  # warm start: a fit without the last round (10 steps past 1,000)
            prev = Data(full.x[:-size], full.task[:-size], full.y[:-size], None)
            cold = Settings(
                approach=name, objective="synthetic", fit_maxiter=50 if n <= 1000 else 10
            )
            state = build_model(prev, cold, 1, None)[0].state_bytes()
        else:
            state = None
        t0 = time.perf_counter()
        decide(approach, settings, evals, [], 2, size, state, n - size)
        out[label] = time.perf_counter() - t0
    return out


_OLD_DECISION = """
import json, sys, time, torch
torch.set_num_threads(1)
sys.path.insert(0, "benchmarks")
import importlib.util
spec = importlib.util.spec_from_file_location("old_bench", "benchmarks/tuning.py")
mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
try:  # the approaches' modules, wherever the baseline's layout keeps them
    from tuning.approaches.average import AverageApproach
    from tuning.approaches.single import SingleTaskApproach
except ImportError:
    from tuning.average import AverageApproach
    from tuning.single import SingleTaskApproach
out = {}
for ap in (AverageApproach(), SingleTaskApproach()):
    for n in json.loads(sys.argv[1]):
        out[f"{ap.name}/{n}"] = mod.optimiser_seconds(ap, n)
print(json.dumps(out))
"""


def export_baseline(ref: str, into: Path) -> Path:
    """``git archive`` of ``ref`` (tuning, mjswarm, models, scenarios, benchmarks) into a folder."""
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", ref, "tuning", "mjswarm", "models", "scenarios",
         "benchmarks"],
        check=True, capture_output=True,
    ).stdout  # fmt: skip
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


_WARM = (
    "from mjswarm.mission import run_mission\n"
    "from mjswarm.scenario import base_task\n"
    "run_mission(base_task(3))\n"
)  # one mission of several drones: it compiles every kernel a campaign's missions use


def warm_baseline(root: Path) -> None:
    """Fly one mission from the exported tree, so that its numba kernels are compiled and cached.

    An export is a fresh folder: without this, every campaign worker of the baseline compiles its
    kernels cold (seconds each) inside its first evaluations, which slows the old code's
    evaluations and so flatters its worker utilisation.
    """
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [sys.executable, "-c", _WARM]
    subprocess.run(cmd, cwd=root, env=env, capture_output=True, check=True)


def baseline_decisions(root: Path, sizes: list[int]) -> dict[str, float]:
    """Old code's seconds per decision (its own benchmarks/tuning.py measure) per approach/size."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    res = subprocess.run(
        [sys.executable, "-c", _OLD_DECISION, json.dumps(sizes)],
        cwd=root, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(res.stdout.strip().splitlines()[-1])


def why(err: BaseException) -> str:
    """One line saying why a baseline step failed (a subprocess's last line of stderr)."""
    if isinstance(err, subprocess.CalledProcessError) and err.stderr:
        text = err.stderr.decode() if isinstance(err.stderr, bytes) else err.stderr
        lines = text.strip().splitlines()
        return lines[-1] if lines else str(err)
    return str(err).strip().splitlines()[-1] if str(err).strip() else type(err).__name__


def measure_baseline(ref: str, tmp: Path, sizes: list[int]) -> tuple[Path | None, dict]:
    """The baseline tree and its decision seconds, or (None, {}) after one line saying why."""
    try:
        root = export_baseline(ref, tmp / "baseline")
        warm_baseline(root)
        return root, baseline_decisions(root, sizes)
    except (subprocess.CalledProcessError, OSError, ValueError) as err:
        print(f"baseline {ref}: not measured ({why(err)}); the figures below are without it",
              flush=True)  # fmt: skip
        return None, {}


def _campaign_flags(name: str, evaluations: int, init: int, workers: int, objective: str) -> list:
    per = 6 if name == "single" else 1
    iterations = max(0, (evaluations - 6 * init) // per)
    return [
        "--init-per-task", str(init), "--iterations", str(iterations), "--workers", str(workers),
        "--executor", "local", "--objective", objective, "--quiet", "--json", "--confirm", "0",
    ]  # fmt: skip (confirmation flights are no campaign evaluations: they would count as wall)


def run_campaign(
    root: Path, name: str, flags: list[str], storage: Path, study: str
) -> tuple[dict, float]:
    """Run ``python -m tuning.<name>`` from ``root``; returns its JSON summary and wall seconds.

    ``root`` goes first on the path, before the caller's PYTHONPATH (where a ``module:function``
    objective may live).
    """
    path = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "PYTHONPATH": path}
    cmd = [sys.executable, "-m", f"tuning.{name}", "--study", study, "--storage", str(storage),
           "--out", str(storage.with_suffix(".yaml")), *flags]  # fmt: skip
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"{name} campaign failed: {res.stderr.strip()[-400:]}")
    return json.loads(res.stdout.strip().splitlines()[-1]), wall


def pure_throughput(storage: Path, study: str, workers: int) -> tuple[float, float]:
    """Evaluations per hour of the study's own evaluations flown again with no optimiser, and the
    workers' utilisation (their evaluations' wall time / (workers × elapsed))."""
    import sqlite3

    from tuning.campaign.objective import EvalSpec

    with sqlite3.connect(storage) as con:
        rows = con.execute(
            "SELECT idx, m, T, delta_opt, task, seed, objective FROM evaluations WHERE study = ? "
            "ORDER BY idx",
            (study,),
        ).fetchall()
    specs = [
        EvalSpec(i, {"m": int(m), "T": t_h, "delta_opt": d}, task, seed, obj)
        for i, m, t_h, d, task, seed, obj in rows
    ]
    ex = LocalExecutor(workers)
    try:
        ex.run(specs[:workers])  # start the workers (imports) outside the timing, as a campaign
        t0 = time.perf_counter()
        records = ex.run(specs)
        elapsed = time.perf_counter() - t0
        busy = sum(r.wall_s for r in records)
        return 3600.0 * len(specs) / elapsed, busy / (workers * elapsed)
    finally:
        ex.close()


def loop_throughput(storage: Path, study: str, workers: int) -> tuple[float, float]:
    """Evaluations per hour between the first evaluation's start and the last one's end, and the
    workers' utilisation over that span (their evaluations' wall time / (workers × span)).

    From the stored times (start = finished − wall): the campaign loop alone, without the process
    start, imports, the final model and the outputs, which the whole command's wall also holds.
    Utilisation is what a worker waiting for a decision lowers; a machine that runs slower for a
    while (this VM's speed drifts up to 2× over minutes) lowers throughput but not utilisation.
    """
    import sqlite3

    with sqlite3.connect(storage) as con:
        n, first, last, busy = con.execute(
            "SELECT COUNT(*), MIN(finished - wall_s), MAX(finished), SUM(wall_s) FROM evaluations "
            "WHERE study = ?",
            (study,),
        ).fetchone()
    return 3600.0 * n / (last - first), busy / (workers * (last - first))


def campaign_row(
    root: Path, label: str, name: str, flags: list[str], tmp: Path, workers: int
) -> dict:
    """One campaign and the pure throughput of its evaluations."""
    storage = tmp / f"{label.replace('/', '_')}.db"
    summary, wall = run_campaign(root, name, flags, storage, "bench")
    pure, pure_use = pure_throughput(storage, "bench", workers)
    loop, loop_use = loop_throughput(storage, "bench", workers)
    opt, ev = summary["optimiser_cpu_s"], summary["eval_cpu_s"]
    row = {
        "approach": label,
        "evaluations": summary["evaluations"],
        "optimiser_share": round(opt / (opt + ev), 4),
        "campaign_evals_per_hour": round(3600.0 * summary["evaluations"] / wall, 1),
        "loop_evals_per_hour": round(loop, 1),
        "pure_evals_per_hour": round(pure, 1),
        "loop_utilisation": round(loop_use, 4),
        "pure_utilisation": round(pure_use, 4),
        "optimiser_cpu_s": round(opt, 2),
        "eval_cpu_s": round(ev, 2),
        "wall_s": round(wall, 1),
    }
    print(
        f"{label:22s} {row['evaluations']:4d} evals: "
        f"optimiser {100 * row['optimiser_share']:5.1f} %"
        f" of CPU ({opt:.1f} s vs {ev:.1f} s), {row['campaign_evals_per_hour']:7.0f} evals/h vs"
        f" pure {row['pure_evals_per_hour']:7.0f} "
        f"({100 * row['campaign_evals_per_hour'] / row['pure_evals_per_hour']:.0f} %); loop alone "
        f"{row['loop_evals_per_hour']:7.0f} evals/h "
        f"({100 * row['loop_evals_per_hour'] / row['pure_evals_per_hour']:.0f} % of pure); "
        f"worker utilisation loop {100 * loop_use:.1f} % vs pure {100 * pure_use:.1f} % "
        f"({100 * loop_use / pure_use:.0f} %)",
        flush=True,
    )
    return row


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--evaluations", type=int, default=108, help="evaluations per campaign")
    p.add_argument("--init-per-task", type=int, default=4)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--objective", default="mission")
    p.add_argument("--sizes", default="108,500,2100")
    p.add_argument("--baseline-sizes", default="108,500", help="old decisions (2,100: minutes)")
    p.add_argument("--approaches", default="average,single,random")
    p.add_argument("--baseline-ref", default=BASELINE_REF)
    p.add_argument("--no-baseline", action="store_true")
    p.add_argument("--no-campaigns", action="store_true")
    p.add_argument("--independent", action="store_true", help="also --model independent")
    args = p.parse_args()
    torch.set_num_threads(1)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    decision: dict[str, dict[str, float]] = {}
    for n in sizes:
        for name in ("average", "single"):
            s = decision_seconds(name, n)
            decision[f"{name}/{n}"] = s
            print(
                f"decision {name:8s} n={n:5d}: {s['conditioned']:6.3f} s conditioned, "
                f"{s['refit']:6.3f} s with a dense refit (fit {s['refit'] - s['conditioned']:.2f}"
                f" s), {s['refit_autograd']:6.3f} s with an autograd refit (fit "
                f"{s['refit_autograd'] - s['conditioned']:.2f} s)",
                flush=True,
            )
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        old_root = None
        baseline: dict[str, float] = {}
        if not args.no_baseline:
            bsizes = [int(s) for s in args.baseline_sizes.split(",") if s]
            old_root, baseline = measure_baseline(args.baseline_ref, tmp, bsizes)
            for key, s in baseline.items():
                print(f"baseline decision {key}: {s:.3f} s", flush=True)
        rows = []
        if not args.no_campaigns:
            for name in args.approaches.split(","):
                flags = _campaign_flags(
                    name, args.evaluations, args.init_per_task, args.workers, args.objective
                )
                rows.append(campaign_row(REPO, name, name, flags, tmp, args.workers))
                if args.independent and name != "random":
                    rows.append(
                        campaign_row(
                            REPO, f"{name}/independent", name, [*flags, "--model", "independent"],
                            tmp, args.workers,
                        )
                    )  # fmt: skip
                if old_root is not None:
                    try:
                        rows.append(campaign_row(old_root, f"{name}/baseline", name, flags, tmp,
                                                 args.workers))  # fmt: skip
                    except RuntimeError as err:
                        print(f"baseline {args.baseline_ref}: no {name} campaign ({why(err)})",
                              flush=True)  # fmt: skip
    decision_s = {
        str(n): round(max(decision[f"{a}/{n}"]["conditioned"] for a in ("average", "single")), 3)
        for n in sizes
    }
    print(
        json.dumps(
            {
                "benchmark": "campaign",
                "rows": rows,
                "decision_s": decision_s,
                "decision_detail": {k: {kk: round(v, 3) for kk, v in d.items()}
                                    for k, d in decision.items()},
                "baseline_decision_s": {k: round(v, 3) for k, v in baseline.items()},
                "baseline_ref": None if old_root is None else args.baseline_ref,
            }
        )
    )  # fmt: skip


if __name__ == "__main__":
    main()
