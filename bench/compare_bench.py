"""Benchmarks of the controllers of `avservo compare` (issue 7), kept in bench/results.md as the
marked section `compare_bench`.

    .venv/bin/python bench/compare_bench.py            # about 1 min on 2 cores
    .venv/bin/python bench/compare_bench.py --no-write # print only

1. One 20 s run on the sampled loop (1 kHz controller, 60 Hz camera, 0.5 px noise, output every
   10 ms) per controller kind, the core's own wall time (`Result.stats["wall_time_s"]`, no Python), repeated
   in rounds that alternate the order; median and range. Target: at most 10 ms each.
2. Runs per second per core for a compare-like batch: every controller x 4 noise levels x 20 seeds
   of 20 s, through `simulate_many` on 1 and on 2 workers.

The machine is shared: the other processes' load is measured from /proc/stat and printed.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

from sweep_bench import Load

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("paper", "kelly", "ibvs", "broyden", "adaptive_jacobian")
TARGET_MS = 10.0


def config(kind: str, noise: float = 0.5, seed: int = 0):
    import avservo

    return avservo.preset("default", {
        "sampling": {"mode": "sampled", "seed": seed}, "controller": {"kind": kind},
        "vision": {"noise_std": noise}, "solver": {"duration": 20.0, "output_dt": 0.01}})


def single_runs(rounds: int) -> list[str]:
    import avservo

    cfgs = {k: config(k) for k in KINDS}
    walls: dict[str, list[float]] = {k: [] for k in KINDS}
    for r in range(rounds):
        order = KINDS if r % 2 == 0 else KINDS[::-1]
        for k in order:
            res = avservo.simulate(cfgs[k])
            walls[k].append(res.stats["wall_time_s"] * 1e3)
    out = ["### One 20 s run per controller (core wall time)", "",
           f"{rounds} rounds, order alternating; 1 kHz controller, 60 Hz camera, 0.5 px noise, rows every 10 ms.", "",
           "| controller | median [ms] | range [ms] | vs paper | target <= 10 ms |", "|---|---|---|---|---|"]
    p = statistics.median(walls["paper"])
    for k in KINDS:
        m = statistics.median(walls[k])
        out.append(f"| {k} | {m:.2f} | {min(walls[k]):.2f}-{max(walls[k]):.2f} | {m / p:.2f}x | "
                   f"{'met' if m <= TARGET_MS else 'missed'} |")
    return out + [""]


def batch(seeds: int) -> list[str]:
    import avservo

    cfgs = [config(k, n, s) for k in KINDS for n in (0.0, 0.5, 1.0, 2.0) for s in range(seeds)]
    out = ["### A compare-like batch through `simulate_many`", "",
           f"{len(cfgs)} runs of 20 s (5 controllers x 4 noise levels x {seeds} seeds).", "",
           "| workers | wall [s] | runs/s | runs/s per core |", "|---|---|---|---|"]
    for w in (1, 2):
        t0 = time.perf_counter()
        res = avservo.simulate_many(cfgs, workers=w)
        wall = time.perf_counter() - t0
        assert len(res) == len(cfgs)
        out.append(f"| {w} | {wall:.2f} | {len(cfgs) / wall:.0f} | {len(cfgs) / wall / w:.0f} |")
    return out + [""]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.md"))
    ap.add_argument("--no-write", action="store_true", help="print the section, leave results.md alone")
    args = ap.parse_args()
    import avservo

    t0, load = time.perf_counter(), Load()
    body = single_runs(args.rounds) + batch(args.seeds)
    cmd = "`.venv/bin/python bench/compare_bench.py" + ("" if len(sys.argv) == 1 else " " + " ".join(sys.argv[1:])) + "`"
    head = ["## Controllers of `avservo compare` (bench/compare_bench.py)", "",
            f"Command: {cmd} ({time.perf_counter() - t0:.0f} s). avservo {avservo.__version__}, Python "
            f"{platform.python_version()}, {os.cpu_count()} logical cores; other processes used {load.cores():.2f} "
            "cores on average over the benchmark (0 = quiet machine).", ""]
    text = "\n".join(head + body)
    print(text)
    if not args.no_write:
        from sections import replace_section
        replace_section(Path(args.out), "compare_bench", text)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
