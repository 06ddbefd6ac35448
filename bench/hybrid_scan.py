"""The plant integration of the sampled loop (issue 22, item 3): runs
`crates/avservo-bench/examples/hybrid_plant_scan.rs` and writes the marked section `hybrid_scan` of
bench/results.md.

    nice -n 10 .venv/bin/python bench/hybrid_scan.py [--rounds 3] [--ratio-rounds 15] [--callgrind] [--no-write]

(1) The scan: the bench's sampled loop (avservo_bench::hybrid_config: preset default, 1 kHz controller,
60 Hz camera, noise 0.3 px, quantization 0.1 px, 100 s) and the same without quantization, the arm between
events integrated by the adaptive pair (the default) or one fixed explicit step per segment, against dopri5
at rtol = atol = 1e-12 between events. The accuracy asked: |y_c error| at the exposures <= REQUIRED px (a
frame's 0.1 px quantization then flips with probability about 2 err / 0.1 < 2e-6 per frame, below 0.012 flips
in the 6,001 frames of a 100 s run; the pixel noise is 0.3 px). The winner is the case with the fewest RHS
per tick that meets it. (2) The 100 s sampled run (default plant integration, and RK4 at 1 ms) against the
continuous run through `simulate()`, in rotating rounds: thread CPU and wall, medians and paired ratios.
(3) With --callgrind: instructions of one run of each (valgrind --tool=callgrind).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from sections import replace_section  # noqa: E402

EXE = ROOT / "target/release/examples/hybrid_plant_scan"
REQUIRED = 1e-7   # px, max |y_c - y_c_ref| at the exposures
TARGET = 1.5      # issue 22: sampled 100 s run at most this many times the continuous one
LABEL = {"adaptive": "adaptive pair (default: tsit5, rtol = atol = 1e-8)", "euler": "Euler", "midpoint": "explicit midpoint",
         "kutta3": "Kutta 3rd order", "rk4": "classic RK4", "rk4_no_reuse": "classic RK4, libm at every stage",
         "dp5": "Dormand-Prince 5th order, no error estimate"}


def lines(args: list[str]) -> list[dict]:
    out = subprocess.run([str(EXE), *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return [json.loads(s) for s in out.strip().splitlines()]


def scan_table(rows: list[dict]) -> tuple[str, dict]:
    head = ("| loop | plant integration | step [ms] | RHS per tick | max \\|q err\\| [rad] | max \\|qdot err\\| [rad/s] | "
            "max \\|e_c err\\| [px] | max \\|y_c err\\| at frames [px] | frames quantized differently | CPU [ms] |")
    out = [head, "|" + "---|" * 10]
    for r in rows:
        step = "adaptive" if r["h_max"] == 0 else f"{r['h_max'] * 1e3:g}"
        flips = f"{r['frames_differ']} of {r['frames']}" if r["config"] == "quantized" else "(no quantization)"
        out.append(f"| {r['config']} | {LABEL[r['case']]} | {step} | {r['rhs_per_tick']:.2f} | {r['err_q']:.1e} | "
                   f"{r['err_qdot']:.1e} | {r['err_e_c']:.1e} | {r['err_y_c_frames']:.1e} | {flips} | {r['cpu_ms']:.1f} |")
    ok = [r for r in rows if r["config"] == "quantized" and r["err_y_c_frames"] <= REQUIRED
          and r["frames_differ"] == 0]
    best = min(ok, key=lambda r: r["rhs_per_tick"]) if ok else None
    return "\n".join(out), (best or {})


def ratio_table(rows: list[dict]) -> tuple[str, dict]:
    cases = ("continuous", "adaptive", "rk4")
    by = {c: [r for r in rows if r["case"] == c] for c in cases}
    med = {c: (statistics.median(r["cpu_s"] for r in by[c]), statistics.median(r["wall_s"] for r in by[c])) for c in cases}
    paired = {}
    for c in ("adaptive", "rk4"):
        rr = [h["cpu_s"] / k["cpu_s"] for h, k in zip(by[c], by["continuous"])]
        paired[c] = (statistics.median(rr), min(rr), max(rr))
    out = ["| run (100 s) | RHS | thread CPU [ms], median | wall [ms], median | / continuous, CPU | / continuous, wall | "
           "paired CPU ratio, median [min - max] |", "|---|---|---|---|---|---|---|"]
    for c in cases:
        cpu, wall = med[c]
        rc, rw = cpu / med["continuous"][0], wall / med["continuous"][1]
        pr = "" if c == "continuous" else f"{paired[c][0]:.2f}x [{paired[c][1]:.2f} - {paired[c][2]:.2f}]"
        name = {"continuous": "continuous loop (preset default)", "adaptive": "sampled, default plant integration",
                "rk4": "sampled, `sampling.plant_rk4_step = 1e-3`"}[c]
        out.append(f"| {name} | {by[c][0]['n_rhs']:,} | {cpu * 1e3:.1f} | {wall * 1e3:.1f} | {rc:.2f}x | {rw:.2f}x | {pr} |")
    ratios = {c: (med[c][0] / med["continuous"][0], med[c][1] / med["continuous"][1]) for c in ("adaptive", "rk4")}
    return "\n".join(out), ratios


def callgrind() -> dict[str, int]:
    got = {}
    for m in ("continuous", "adaptive", "rk4"):
        p = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file=/tmp/hybrid_scan_cg.{m}", str(EXE), "one", m],
                           cwd=ROOT, check=True, capture_output=True, text=True)
        got[m] = int(re.search(r"I\s+refs:\s+([\d,]+)", p.stderr).group(1).replace(",", ""))
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ratio-rounds", type=int, default=15)
    ap.add_argument("--callgrind", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args()
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "avservo-bench", "--example", "hybrid_plant_scan"], cwd=ROOT,
                   check=True)
    git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    load0, t0 = os.getloadavg(), time.perf_counter()
    scan = lines([str(a.rounds), "100"])
    ratio = lines(["ratio", str(a.ratio_rounds), "100"])
    cg = callgrind() if a.callgrind else {}
    wall, load1 = time.perf_counter() - t0, os.getloadavg()
    t_scan, best = scan_table(scan)
    t_ratio, ratios = ratio_table(ratio)
    text = [f"### Plant integration of the sampled loop (`bench/hybrid_scan.py`, git {git}, {wall:.0f} s, load average "
            f"{load0[0]:.1f} before, {load1[0]:.1f} after, on 2 cores)", "",
            "The bench's sampled loop, 100 s (`avservo_bench::hybrid_config`); errors against the same loop with dopri5 at "
            f"rtol = atol = 1e-12 between events ({scan[0]['ref_n_rhs']:,} RHS); CPU: median thread CPU of `simulate` over "
            f"{a.rounds} rotating rounds. Required: max |y_c err| at the exposures <= {REQUIRED:g} px and no frame "
            "quantized differently (docs/choices.md, \"Plant integration of the sampled loop\").", "", t_scan, ""]
    if best:
        text.append(f"Fewest RHS per tick that meet it: {LABEL[best['case']]} with steps of {best['h_max'] * 1e3:g} ms, "
                    f"{best['rhs_per_tick']:.2f} RHS per tick (max |y_c err| {best['err_y_c_frames']:.1e} px).")
    else:
        text.append("No fixed step scanned meets the requirement.")
    text += ["", f"The 100 s sampled run against the continuous one through `simulate()`, {a.ratio_rounds} rotating rounds "
             "(`hybrid_plant_scan ratio`):", "", t_ratio, ""]
    for c, name in (("adaptive", "default plant integration"), ("rk4", "RK4 at 1 ms")):
        met = "met" if max(ratios[c]) <= TARGET else "missed"
        text.append(f"- {name}: {ratios[c][0]:.2f}x CPU, {ratios[c][1]:.2f}x wall against the {TARGET}x target: {met}.")
    if cg:
        text += ["", "Instructions (callgrind, one 100 s run each, `hybrid_plant_scan one MODE`): "
                 f"continuous {cg['continuous'] / 1e6:.1f} M, sampled default {cg['adaptive'] / 1e6:.1f} M "
                 f"({cg['adaptive'] / cg['continuous']:.2f}x), sampled RK4 {cg['rk4'] / 1e6:.1f} M "
                 f"({cg['rk4'] / cg['continuous']:.2f}x)."]
    body = "\n".join(text)
    print(body)
    if not a.no_write:
        replace_section(ROOT / "bench" / "results.md", "hybrid_scan", body)


if __name__ == "__main__":
    main()
