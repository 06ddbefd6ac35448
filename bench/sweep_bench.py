"""Benchmarks of `avservo sweep` (issue 9), appended to bench/results.md as their own section.

    .venv/bin/python bench/sweep_bench.py                 # about 4 min on 2 cores
    .venv/bin/python bench/sweep_bench.py --runs 2000 --rounds 1 --map-side 40 --no-write   # a quick look

1. Throughput: N runs of 20 s (the default preset, output every 0.1 s, initial.a_hat_ratio spread over
   [0.85, 0.95]) three ways, rounds alternating the order:
   - `simulate_many(configs, workers=2)`: the configs built beforehand, one call, timed alone (the reference);
   - `avservo sweep SPEC --dask local --workers 2`: the whole command in a subprocess, with its own
     execution-phase rate (first chunk submitted to last part written, from summary.json) and its end-to-end
     time (imports, validation of every point, cluster start and stop, merge, summary);
   - `avservo sweep SPEC` in-process (2 threads), the same two numbers.
   The per-run overhead is the difference of wall time per run against simulate_many, and that times the two
   cores (CPU time per run).
2. Maps: 2-D sweeps of side x side points of 20 s runs (in-process, 2 threads), end to end: initial
   arm-parameter error x gamma, and camera rotation x scale (the robustness maps of the report).

The machine's other load is measured from /proc/stat (busy CPU seconds of the machine minus this process tree's)
and printed with every section: the machine is shared, so ratios within a round are what counts.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cpu_busy_s() -> float:
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0.0
    return (sum(f[:3]) + sum(f[5:8])) / os.sysconf("SC_CLK_TCK")


def own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class Load:
    """CPU cores used by other processes on average since construction (children counted once reaped)."""

    def __init__(self):
        self.t, self.busy, self.own = time.perf_counter(), cpu_busy_s(), own_cpu_s()

    def cores(self) -> float:
        wall = time.perf_counter() - self.t
        return max(0.0, (cpu_busy_s() - self.busy) - (own_cpu_s() - self.own)) / max(wall, 1e-9)


THROUGHPUT_SPEC = """\
[base]
preset = "default"
set = {{ "solver.duration" = 20.0, "solver.output_dt" = 0.1 }}

[[axis]]
field = "initial.a_hat_ratio"
linspace = [0.85, 0.95, {n}]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px"]
"""

MAP_AHAT = """\
[base]
preset = "default"
set = {{ "solver.duration" = 20.0, "solver.output_dt" = 0.1, "solver.max_steps" = 30000 }}

[[axis]]
field = "initial.a_hat_ratio"
linspace = [0.25, 1.75, {n}]

[[axis]]
name = "gamma"
field = ["control.gamma_1", "control.gamma_2"]
logspace = [1e-7, 1e-4, {n}]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau"]
window = 5.0
"""

MAP_PHI = """\
[base]
preset = "default"
set = {{ "solver.duration" = 20.0, "solver.output_dt" = 0.1, "solver.max_steps" = 30000 }}

[[axis]]
field = "camera.phi"
linspace = [{lo}, {hi}, {n}]

[[axis]]
name = "alpha"
field = ["camera.alpha_1", "camera.alpha_2"]
logspace = [18181.75, 290908.0, {n}]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau"]
window = 5.0
"""


def children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def sweep_cmd(spec: Path, out: Path, *extra: str) -> dict:
    """Run `avservo sweep` in a subprocess; its summary.json plus the end-to-end wall and CPU time (the CPU
    time of the command and of every process it started and reaped: Dask's nannies and workers included)."""
    if out.exists():
        shutil.rmtree(out)
    c0 = children_cpu_s()
    t0 = time.perf_counter()
    p = subprocess.run([str(ROOT / ".venv/bin/avservo"), "sweep", str(spec), "--out", str(out), "--no-figures",
                        *extra], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"avservo sweep failed ({p.returncode}): {p.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    s["end_to_end_s"] = wall
    s["cpu_s"] = children_cpu_s() - c0
    return s


def baseline(n: int, workers: int = 2, batch: int = 0) -> tuple[float, float]:
    """(runs/s, CPU s per run) of simulate_many on the same configs (built beforehand): one call, or calls of
    ``batch`` runs (results dropped between calls)."""
    import numpy as np

    import avservo
    base = avservo.preset("default", {"solver": {"duration": 20.0, "output_dt": 0.1}})
    cfgs = [avservo.with_overrides(base, {"initial": {"a_hat_ratio": float(r)}}) for r in np.linspace(0.85, 0.95, n)]
    bad = 0
    c0 = time.process_time()
    t0 = time.perf_counter()
    for k in range(0, n, batch or n):
        res = avservo.simulate_many(cfgs[k:k + (batch or n)], workers=workers)
        bad += sum(1 for r in res if isinstance(r, BaseException))
        del res
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    if bad:
        raise SystemExit(f"baseline: {bad} runs failed")
    return n / wall, cpu / n


def med(xs):
    return statistics.median(xs) if xs else float("nan")


def fmt_range(xs, f="{:.0f}"):
    return f"{f.format(med(xs))} [{f.format(min(xs))} – {f.format(max(xs))}] (n={len(xs)})"


def throughput(n: int, rounds: int, tmp: Path) -> list[str]:
    spec = tmp / "throughput.toml"
    spec.write_text(THROUGHPUT_SPEC.format(n=n))
    small = max(200, n // 5)
    spec_small = tmp / "throughput_small.toml"
    spec_small.write_text(THROUGHPUT_SPEC.format(n=small))
    R: dict[str, list] = {k: [] for k in ("base", "base_cpu", "batch", "batch_cpu", "dask_exec", "dask_e2e",
                                         "dask_cpu", "dask_small_cpu", "dask_s", "inp_exec", "inp_e2e", "inp_cpu",
                                         "inp_small_cpu", "r_exec", "r_batch", "r_e2e", "r_inp")}
    load = Load()
    got: dict = {}
    for k in range(rounds):
        order = ["base", "batch", "dask", "dask_small", "inproc", "inproc_small"]
        if k % 2:
            order.reverse()
        for what in order:
            if what == "base":
                got[what] = baseline(n)
            elif what == "batch":
                got[what] = baseline(n, batch=500)
            elif what == "dask":
                got[what] = sweep_cmd(spec, tmp / "dask", "--dask", "local", "--workers", "2")
            elif what == "dask_small":
                got[what] = sweep_cmd(spec_small, tmp / "dask_small", "--dask", "local", "--workers", "2")
            elif what == "inproc":
                got[what] = sweep_cmd(spec, tmp / "inproc", "--workers", "2")
            else:
                got[what] = sweep_cmd(spec_small, tmp / "inproc_small", "--workers", "2")
            print(f"  round {k + 1}: {what} done", file=sys.stderr)
        b, bc = got["base"]
        bb, bbc = got["batch"]
        d, i = got["dask"], got["inproc"]
        assert d["by_status"].get("ok") == n and i["by_status"].get("ok") == n
        R["base"].append(b)
        R["base_cpu"].append(bc)
        R["batch"].append(bb)
        R["batch_cpu"].append(bbc)
        R["dask_exec"].append(d["session"]["runs_per_s"])
        R["dask_e2e"].append(n / d["end_to_end_s"])
        R["dask_s"].append(d["end_to_end_s"])
        R["dask_cpu"].append(d["cpu_s"])
        R["dask_small_cpu"].append(got["dask_small"]["cpu_s"])
        R["inp_exec"].append(i["session"]["runs_per_s"])
        R["inp_e2e"].append(n / i["end_to_end_s"])
        R["inp_cpu"].append(i["cpu_s"])
        R["inp_small_cpu"].append(got["inproc_small"]["cpu_s"])
        R["r_exec"].append(d["session"]["runs_per_s"] / b)
        R["r_batch"].append(d["session"]["runs_per_s"] / bb)
        R["r_e2e"].append((n / d["end_to_end_s"]) / b)
        R["r_inp"].append(i["session"]["runs_per_s"] / b)
    other = load.cores()
    # CPU(N) = fixed + per_run * N from the two sizes (load-independent, unlike wall time)
    dk = [(a - c) / (n - small) for a, c in zip(R["dask_cpu"], R["dask_small_cpu"])]
    dk0 = [a - x * n for a, x in zip(R["dask_cpu"], dk)]
    ip = [(a - c) / (n - small) for a, c in zip(R["inp_cpu"], R["inp_small_cpu"])]
    ip0 = [a - x * n for a, x in zip(R["inp_cpu"], ip)]
    base_cpu_us = med(R["base_cpu"]) * 1e6
    rb, rd = med(R["base"]), med(R["dask_exec"])
    over_wall = (1.0 / rd - 1.0 / rb) * 1e6
    ch = got["dask"]["session"]
    us = "{:.0f}"
    lines = [
        f"### Throughput: {n} runs of 20 s, 2 workers",
        "",
        "Configs: preset `default`, `solver.duration = 20`, output every 0.1 s, `initial.a_hat_ratio` over "
        f"[0.85, 0.95]; metrics rms_e_c_last, peak_e_c, peak_tau, settle_1px. {rounds} round(s), the order reversed "
        "every other round. Execution: first chunk submitted to last part written (summary.json); end to end: the "
        "whole command (Python start, validation of every point, cluster start and stop, merge, summary).",
        "",
        "| path | runs / s, execution | runs / s, end to end | CPU per run [µs] | ratio to simulate_many, one call "
        "(execution) |",
        "|---|---|---|---|---|",
        f"| `simulate_many(configs, workers=2)`, one call of {n} | {fmt_range(R['base'])} | – | "
        f"{fmt_range([x * 1e6 for x in R['base_cpu']])} | 1 |",
        f"| `simulate_many`, calls of 500 | {fmt_range(R['batch'])} | – | "
        f"{fmt_range([x * 1e6 for x in R['batch_cpu']])} | {fmt_range([a / b for a, b in zip(R['batch'], R['base'])], '{:.3f}')} |",
        f"| `avservo sweep --dask local --workers 2` | {fmt_range(R['dask_exec'])} | {fmt_range(R['dask_e2e'])} | "
        f"{fmt_range([x * 1e6 for x in dk])} + {med(dk0):.1f} s fixed | {fmt_range(R['r_exec'], '{:.3f}')} |",
        f"| `avservo sweep` in-process, 2 threads | {fmt_range(R['inp_exec'])} | {fmt_range(R['inp_e2e'])} | "
        f"{fmt_range([x * 1e6 for x in ip])} + {med(ip0):.1f} s fixed | {fmt_range(R['r_inp'], '{:.3f}')} |",
        "",
        f"Target (issue 9): the Dask path at least 90 % of simulate_many's runs per second. Execution phase: "
        f"{med(R['r_exec']):.1%} of one simulate_many call (median of rounds; "
        f"{'met' if med(R['r_exec']) >= 0.9 else 'NOT met'}) and {med(R['r_batch']):.1%} of simulate_many in calls of "
        f"500 (its best: one call of {n} holds every Result in memory); end to end, {med(R['r_e2e']):.1%} "
        f"({med(R['dask_s']):.1f} s for the command).",
        f"Per-run overhead of the Dask path: {med(dk) * 1e6 - base_cpu_us:+.0f} µs of CPU per run against one "
        f"simulate_many call ({med(dk) * 1e6:.0f} against {base_cpu_us:.0f} µs; from the CPU time of the whole "
        f"command at {n} and {small} runs, so independent of the machine's load), plus {med(dk0):.1f} CPU s fixed "
        f"(Python start, imports and the LocalCluster's start and stop); in wall time {over_wall:+.0f} µs per run in "
        f"the execution phase. The per-run part pays for a config build, the metrics, the chunk's share of a Dask "
        f"task and its Parquet part; the last round used {ch['chunks']} chunks of {ch['chunk_sizes'][0]}-"
        f"{ch['chunk_sizes'][1]} runs. Other processes used {other:.2f} CPU cores on average during this section.",
        "",
    ]
    return lines


def maps(side: int, tmp: Path) -> list[str]:
    rows = []
    load = Load()
    specs = {"initial arm-parameter error x gamma (a_hat_ratio 0.25-1.75 x gamma 1e-7-1e-4)": MAP_AHAT.format(n=side),
             "camera rotation x scale (phi over (-pi/2, pi/2) x alpha 0.25-4 x)": MAP_PHI.format(
                 n=side, lo=-math.pi / 2 + math.pi / (2 * side), hi=math.pi / 2 - math.pi / (2 * side))}
    for k, (label, text) in enumerate(specs.items()):
        spec = tmp / f"map{k}.toml"
        spec.write_text(text)
        s = sweep_cmd(spec, tmp / f"map{k}", "--workers", "2")
        st = s["by_status"]
        idle = s["cpu_s"] / 2.0
        rows.append(f"| {label} | {side * side} | {s['end_to_end_s']:.1f} s | {s['cpu_s']:.1f} s ({idle:.1f} s) | "
                    f"{s['session']['runs_per_s']:.0f} | {st.get('ok', 0)} ok, {st.get('diverged', 0)} stopped early | "
                    f"{'met' if s['end_to_end_s'] <= 60 else 'NOT met'} (wall), "
                    f"{'met' if idle <= 60 else 'NOT met'} (CPU / 2) |")
        print(f"  map {k + 1} done", file=sys.stderr)
    other = load.cores()
    return [f"### Maps: {side} x {side} points of 20 s runs, in-process (2 threads)", "",
            "Step budget 30000 steps per run (as the report's maps), metrics rms_e_c_last, peak_e_c, peak_tau.", "",
            "| map | points | end to end (wall) | CPU time (/ 2 cores) | runs / s | runs | target <= 60 s |",
            "|---|---|---|---|---|---|---|", *rows, "",
            "CPU / 2 is the wall time on two otherwise idle cores (the sweep keeps both busy); the wall time "
            f"depends on the other load: other processes used {other:.2f} CPU cores on average during this section.",
            ""]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--map-side", type=int, default=100)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.md"))
    ap.add_argument("--no-write", action="store_true", help="print the section, leave results.md alone")
    args = ap.parse_args()
    t0 = time.perf_counter()
    load = Load()
    with tempfile.TemporaryDirectory(prefix="sweep_bench.") as d:
        tmp = Path(d)
        body = throughput(args.runs, args.rounds, tmp) + maps(args.map_side, tmp)
    import avservo
    cmd = "`.venv/bin/python bench/sweep_bench.py" + ("" if len(sys.argv) == 1 else " " + " ".join(sys.argv[1:])) + "`"
    head = ["", "## Sweeps: `avservo sweep` (bench/sweep_bench.py)", "",
            f"Command: {cmd} ({time.perf_counter() - t0:.0f} s). avservo {avservo.__version__}, Python "
            f"{platform.python_version()}, {os.cpu_count()} logical cores; other processes used {load.cores():.2f} "
            "cores on average over the whole benchmark (0 = quiet machine).", ""]
    text = "\n".join(head[1:] + body)
    print(text)
    if not args.no_write:
        from sections import replace_section
        p = Path(args.out)
        replace_section(p, "sweep_bench", text)
        print(f"wrote {p}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
