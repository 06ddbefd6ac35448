"""What recording costs, and what reading a Controller costs (issue 22, items 4 and 3): the marked section
`record_bench` of bench/results.md.

    nice -n 10 .venv/bin/python bench/record_bench.py              # about 1 min
    nice -n 10 .venv/bin/python bench/record_bench.py --no-write   # print only

1. Recording: preset `default` (tsit5), 100 s, output every 0.01 s (10,001 rows) at a loose tolerance
   (rtol = atol = 1e-6 and 1e-4), through `avservo.simulate`: every signal (the default), `signals=["e_c"]`
   (one signal the loop's evaluation gives), `signals=["q", "a_hat"]` (read from the state alone) and, for
   the floor, the same run with two output rows (`solver.t_eval = [0, 100]`). Rounds rotate the order;
   median process CPU time of the whole call and the core's own wall time per run (stats["wall_time_s"]).
2. Reading a Controller after each step (the paper law, 1 kHz, 2,000 ticks of a sampled run's inputs):
   `ctrl.state` (a dict of arrays), `ctrl.read_state()` (the same dict of views refreshed in place),
   `ctrl.state_into(out)`, `ctrl.events`, `ctrl.n_events`; per call, timed in batches of 2,000 calls
   (`time.perf_counter_ns`, the empty loop subtracted), median over rounds.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import avservo

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from sections import replace_section  # noqa: E402


def cpu() -> float:
    return time.process_time()


def recording(rounds: int) -> tuple[list[str], dict]:
    lines: list[str] = []
    out: dict = {}
    variants = [("every signal (default)", None, False), ('signals=["e_c"]', ["e_c"], False),
                ('signals=["q", "a_hat"]', ["q", "a_hat"], False), ("two output rows (floor)", None, True)]
    lines += ["| tol | recording | rows | CPU time, median [min - max] | core wall time, median | CPU / every signal | RHS |",
              "|---|---|---|---|---|---|---|"]
    for tol in (1e-6, 1e-4):
        base = avservo.preset("default", {"solver.duration": 100.0, "solver.output_dt": 0.01,
                                          "solver.rtol": tol, "solver.atol": tol})
        floor = base.model_copy(update={"solver": base.solver.model_copy(update={"t_eval": [0.0, 100.0]})})
        cpus: dict[str, list[float]] = {v[0]: [] for v in variants}
        core: dict[str, list[float]] = {v[0]: [] for v in variants}
        info: dict[str, tuple[int, int]] = {}
        avservo.simulate(base)  # warm-up
        for r in range(rounds):
            for k in range(len(variants)):
                name, sig, two = variants[(k + r) % len(variants)]
                c0 = cpu()
                res = avservo.simulate(floor if two else base, signals=sig)
                cpus[name].append(cpu() - c0)
                core[name].append(float(res.stats["wall_time_s"]))
                info[name] = (len(res.t), int(res.stats["n_rhs"]))
        ref = statistics.median(cpus[variants[0][0]])
        for name, _, _ in variants:
            m = statistics.median(cpus[name])
            out[(tol, name)] = m / ref
            lines.append(f"| {tol:g} | {name} | {info[name][0]} | {m * 1e3:.2f} ms [{min(cpus[name]) * 1e3:.2f} - "
                         f"{max(cpus[name]) * 1e3:.2f}] | {statistics.median(core[name]) * 1e3:.2f} ms | {m / ref:.2f}x | "
                         f"{info[name][1]} |")
    return lines, out


def reads(rounds: int) -> tuple[list[str], dict]:
    cfg = avservo.preset("default", {"solver.duration": 2.0, "solver.output_dt": 0.001, "sampling.mode": "sampled"})
    res = avservo.simulate(cfg)
    q = [np.ascontiguousarray(x) for x in res.q]
    qd = [np.ascontiguousarray(x) for x in res.qdot]
    n = len(q)
    ctrl = avservo.Controller(cfg)
    y = np.array(res.y_c[0])
    for k in range(n):
        ctrl.step(float(res.t[k]), q[k], qd[k], y if k % 16 == 0 else None)
    out_buf = np.empty(22)
    calls = {
        "ctrl.state (dict of arrays)": lambda: ctrl.state,
        "ctrl.read_state() (views refreshed in place)": ctrl.read_state,
        "ctrl.state_into(out)": lambda: ctrl.state_into(out_buf),
        "ctrl.events (list of Event)": lambda: ctrl.events,
        "ctrl.n_events": lambda: ctrl.n_events,
        "empty lambda (subtracted)": lambda: None,
    }
    per: dict[str, list[float]] = {k: [] for k in calls}
    N = 2000
    names = list(calls)
    for r in range(rounds):
        for k in range(len(names)):
            name = names[(k + r) % len(names)]
            f = calls[name]
            t0 = time.perf_counter_ns()
            for _ in range(N):
                f()
            per[name].append((time.perf_counter_ns() - t0) / N)
    empty = statistics.median(per["empty lambda (subtracted)"])
    lines = [f"{ctrl.n_events} events in the log; {N} calls per batch, {rounds} rounds; the empty lambda call "
             f"({empty:.0f} ns) subtracted.", "",
             "| read | per call, median [ns] | min | target <= 1000 ns |", "|---|---|---|---|"]
    out = {}
    for name in names[:-1]:
        m = statistics.median(per[name]) - empty
        out[name] = m
        lines.append(f"| {name} | {m:.0f} | {min(per[name]) - empty:.0f} | "
                     f"{'met' if m <= 1000 else 'missed'} |")
    return lines, out


def _savings(r: dict) -> str:
    """The saving of each subset against every signal, per tolerance."""
    parts = []
    for tol in (1e-6, 1e-4):
        e, st, fl = (r[(tol, k)] for k in ('signals=["e_c"]', 'signals=["q", "a_hat"]', "two output rows (floor)"))
        parts.append(f"at {tol:g}, one evaluated signal saves {100 * (1 - e):.0f} % of the call, state signals only "
                     f"{100 * (1 - st):.0f} %, the floor (two rows) {100 * (1 - fl):.0f} %")
    return ("Against every signal: " + "; ".join(parts) + ". The values are the full recording's bit for bit "
            "(tests/test_recording.py); the states (26 per row) are always recorded.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args()
    t0 = time.perf_counter()
    load = os.getloadavg()
    rec, rec_r = recording(a.rounds)
    rd, _ = reads(a.rounds)
    body = "\n".join([
        "## Recording only what is asked, and reading a Controller (`bench/record_bench.py`)", "",
        f"Command: `nice -n 10 .venv/bin/python bench/record_bench.py` ({time.perf_counter() - t0:.0f} s; load average "
        f"at start {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} on {os.cpu_count()} cores, shared: ratios within a "
        "round are what counts).", "",
        "### Recording: preset `default` (tsit5), 100 s, output every 0.01 s", "",
        *rec, "",
        _savings(rec_r), "",
        "### Reading a Controller (paper law, after 2,000 ticks of a sampled run)", "",
        *rd,
    ])
    print(body)
    if not a.no_write:
        replace_section(ROOT / "bench" / "results.md", "record_bench", body)


if __name__ == "__main__":
    main()
