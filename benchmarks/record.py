"""Cost of recording: TraceBuffer appends and write_recording, synthetic 12-drone 15 s mission.

Run: python benchmarks/record.py [--drones 12] [--duration 15] [--rate 100] [--repeats 3]

Prints the append cost per sample, the wall time of `write_recording` (best of --repeats), the file
size and `rerun rrd verify`'s verdict, then one JSON line. The real-mission overhead (mission wall
time with recording on vs off) belongs to the mission benchmark.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import rerun_cli

from mjswarm.review.record import write_recording
from mjswarm.review.trace import TraceBuffer, synthetic_trace


def append_cost_us(n_drones: int, samples: int = 20_000) -> float:
    """Mean wall time of one TraceBuffer.append (µs), growth included (initial capacity 1024)."""
    rng = np.random.default_rng(0)
    starts = rng.standard_normal((n_drones, 3))
    buf = TraceBuffer("bench", starts, starts + 1.0, np.zeros(n_drones, int), [], 0.4, 0.1)
    p3, p4 = rng.standard_normal((n_drones, 3)), rng.standard_normal((n_drones, 4))
    t0 = time.perf_counter()
    for k in range(samples):
        buf.append(0.01 * k, 5 * k, p3, p4, p3, p4, p3, 0.5)
    return (time.perf_counter() - t0) / samples * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, default=12)
    parser.add_argument("--duration", type=float, default=15.0, help="s of sim time")
    parser.add_argument("--rate", type=float, default=100.0, help="Hz recording rate")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    trace = synthetic_trace(n_drones=args.drones, duration=args.duration, rate_hz=args.rate)
    result = {"success": True, "min_separation": float(np.min(trace.min_separation))}
    append_us = append_cost_us(args.drones)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            write_recording(path, trace, result)
            times.append(time.perf_counter() - t0)
        size = path.stat().st_size
        rerun_bin = str(Path(rerun_cli.__file__).parent / "rerun")
        verify = subprocess.run([rerun_bin, "rrd", "verify", str(path)], capture_output=True)
    write_s = min(times)
    print(f"trace: {args.drones} drones, {args.duration:g} s at {args.rate:g} Hz")
    print(f"  samples {trace.n_samples}, plans {len(trace.plans)}, events {len(trace.events)}")
    print(f"TraceBuffer.append: {append_us:.2f} µs per sample")
    print(f"write_recording: {write_s:.3f} s (best of {args.repeats}: {times})")
    print(f"file size: {size / 1e6:.2f} MB ({size / trace.n_samples / 1e3:.1f} kB per sample)")
    print(f"rerun rrd verify: {'ok' if verify.returncode == 0 else 'FAILED'}")
    print(
        json.dumps(
            {
                "benchmark": "record",
                "drones": args.drones,
                "duration_s": args.duration,
                "rate_hz": args.rate,
                "samples": trace.n_samples,
                "plans": len(trace.plans),
                "events": len(trace.events),
                "append_us": round(append_us, 3),
                "write_s": round(write_s, 4),
                "file_bytes": size,
                "verify_ok": verify.returncode == 0,
            }
        )
    )


if __name__ == "__main__":
    main()
