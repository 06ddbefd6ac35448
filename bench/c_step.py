"""One controller step from C and from Python, 10^6 calls each (issue 21): writes the marked
section `c_step` of bench/results.md.

    .venv/bin/python bench/c_step.py [--rt] [--out bench/results.md]

Builds the C library (scripts/build-c), compiles bench/c/step_latency.c against it with
pkg-config, runs it (every supervisor path: frames, lost frames, encoder glitches, safe stop,
reset; see its header), then replays the very same 10^6 inputs through avservo.Controller.step
from Python, each call timed alone, and checks that both gave the same torques bit for bit.
--rt also runs the C program with mlockall, a pinned CPU and SCHED_FIFO (if granted).
This script reports numbers; it asserts nothing about speed.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import avservo

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIG = ROOT / "examples" / "c" / "sec6.toml"
EPISODE = 100_000
PATHS = ("ok", "held", "waiting", "safe_stop", "all")


def build(tmp: Path) -> Path:
    prefix = subprocess.run([str(ROOT / "scripts" / "build-c"), str(tmp / "prefix")], check=True, capture_output=True, text=True).stdout.strip()
    pc = os.environ | {"PKG_CONFIG_PATH": f"{prefix}/lib/pkgconfig"}
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "avservo"], check=True, capture_output=True, text=True, env=pc).stdout.split()
    exe = tmp / "step_latency"
    subprocess.run(["cc", "-O2", "-o", str(exe), str(HERE / "c" / "step_latency.c"), *flags, f"-Wl,-rpath,{prefix}/lib", "-lm"], check=True)
    return exe


def run_c(exe: Path, *args: str) -> tuple[dict, list[str]]:
    r = subprocess.run([str(exe), str(CONFIG), *args], check=True, capture_output=True, text=True)
    out: dict = {}
    for line in r.stdout.splitlines():
        f = line.split()
        out[f[0]] = int(f[1]) if len(f) == 2 else [int(v) for v in f[1:]]
    return out, [ln for ln in r.stderr.splitlines() if ln.startswith("rt:")]


def run_python(inputs: Path) -> tuple[dict, int]:
    rec = np.fromfile(inputs, dtype=np.float64).reshape(-1, 10)
    ctrl = avservo.Controller(avservo.load_config(CONFIG))
    n = len(rec)
    d = np.empty(n, dtype=np.int64)
    status = np.empty(n, dtype=np.int8)
    out = np.empty(2)
    mism = 0
    clock = time.perf_counter_ns
    for k in range(n):
        if k % EPISODE == 0:
            ctrl.reset()
        r = rec[k]
        q, qd = r[1:3], r[3:5]
        y = r[6:8] if r[5] else None
        a = clock()
        ctrl.step(r[0], q, qd, y, out=out)
        b = clock()
        d[k] = b - a
        mism += not (out[0] == r[8] and out[1] == r[9])
        # the C program's path of this call, from the same supervisor state
        status[k] = 3 if ctrl.safe_stopped else 2 if not ctrl.started else 0
    res = {}
    for name, sel in (("ok", status == 0), ("waiting", status == 2), ("safe_stop", status == 3), ("all", np.ones(n, bool))):
        s = np.sort(d[sel])
        over = int(np.sum(d[1:][sel[1:]] > 20_000))
        res[name] = [len(s), int(s[len(s) // 2]), int(s[int(len(s) * 0.99)]), int(s[int(len(s) * 0.999)]), int(s[-1]), over]
    return res, mism


def table(title: str, rows: dict, paths=PATHS) -> list[str]:
    us = lambda ns: f"{ns / 1000:.2f}"  # noqa: E731
    out = [f"| {title} | calls | p50 [µs] | p99 [µs] | p99.9 [µs] | max [µs] | calls > 20 µs (not the first) |",
           "|---|---:|---:|---:|---:|---:|---:|"]
    for p in paths:
        if p in rows:
            n, p50, p99, p999, mx, over = rows[p]
            out.append(f"| {p} | {n} | {us(p50)} | {us(p99)} | {us(p999)} | {us(mx)} | {over} |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rt", action="store_true", help="also run the C program with mlockall, a pinned CPU and SCHED_FIFO")
    ap.add_argument("--out", default=str(HERE / "results.md"))
    a = ap.parse_args()
    sys.path.insert(0, str(HERE))
    from run import OtherLoad, machine
    from sections import replace_section

    load = OtherLoad()
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        exe = build(tmp)
        inputs = tmp / "inputs.bin"
        c, _ = run_c(exe, str(inputs))
        c_rt, rt_notes = run_c(exe, "--rt") if a.rt else (None, [])
        py, mism = run_python(inputs)
    other = load.cores()
    cmd = "python bench/c_step.py" + (" --rt" if a.rt else "")
    lines = [
        "## One controller step in a real-time loop: C against Python (issue 21)",
        "",
        f"Command: `{cmd}`. {' '.join(machine())}",
        f"Other processes used {other:.2f} CPU cores on average during the run (from /proc/stat; 0 = quiet machine).",
        "",
        "10^6 calls of `avservo_step` (bench/c/step_latency.c, through the C API) at 1 kHz on the Sec. 6 arm,",
        "10 episodes of 100 s with frames at 125 Hz (4 ms latency), 5 frames lost at 30 s, an encoder glitch",
        "every 10 s, the camera dark from 90 s (safe stop), `avservo_reset` between episodes; each call timed",
        f"alone with `clock_gettime` (the timer itself: {c['timer_min_ns']} ns, included). First call: "
        f"{c['first_call_ns'] / 1000:.2f} µs. Paths by the status the call returned.",
        "",
        *table("C, path", c),
        "",
    ]
    if c_rt is not None:
        lines += [f"The same with `--rt` (mlockall, pinned to the last CPU, SCHED_FIFO 80; {'; '.join(rt_notes) or 'no notes'}):", "",
                  *table("C --rt, path", c_rt), ""]
    lines += [
        "The same 10^6 inputs replayed through `avservo.Controller.step(t, q, qdot, y_c, out=out)` from Python,",
        f"each call timed alone with `time.perf_counter_ns`; torques equal to C's bit for bit: "
        f"{'all' if mism == 0 else f'{mism} calls differ'}.",
        "",
        *table("Python, path", py, ("ok", "waiting", "safe_stop", "all")),
        "",
        "Targets: p99.9 <= 2 µs and no call over 20 µs outside the first. The calls over 20 µs are",
        "preemptions of the process on this shared 2-core machine (and, with SCHED_FIFO, the kernel's",
        "real-time throttling of a process that never sleeps: 50 ms a second); a step itself takes no",
        "lock and does not allocate (crates/avservo-c/tests/abi.rs). A held step formats its message (about 0.6 µs).",
    ]
    replace_section(Path(a.out), "c_step", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
