"""The in-core multistep methods (BDF, Adams, LSODA's switching) against the explicit pairs on the work-precision
loop (issue 22, item 1): runs
`crates/avservo-bench/examples/bdf_scan.rs` and writes the marked section `bdf_scan` of bench/results.md.

    nice -n 10 .venv/bin/python bench/bdf_scan.py [--rounds 5] [--no-write]

The loop and the error measure are bench/work_precision.py's (preset `paper`, gamma 1e-5, steady-state
filters, 100 s, output every 0.01 s; max |e_c - e_c_ref| [px] against dopri5 at 1e-12). A tolerance reaches a
level L when it and every tighter one scanned reach L (work_precision.py's rule); the cost at L is that
tolerance's, not interpolated. CPU times are thread CPU medians over rounds that rotate the methods.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from sections import replace_section  # noqa: E402

LEVELS = (1e-3, 1e-5, 1e-7)
PAIRS = ("dopri5", "tsit5")


def reach(rows: list[dict], level: float) -> dict | None:
    """The loosest tolerance that, with every tighter one, reaches `level` (None: none does)."""
    rows = sorted(rows, key=lambda r: r["tol"])  # tight to loose
    best = None
    for r in rows:
        if r["err"] > level:
            break
        best = r
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args()
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "avservo-bench", "--example", "bdf_scan"], cwd=ROOT,
                   check=True)
    load = os.getloadavg()
    t0 = time.perf_counter()
    out = subprocess.run([str(ROOT / "target/release/examples/bdf_scan"), str(a.rounds)], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    lines = out.strip().splitlines()
    keys = lines[0].split()
    rows = []
    for ln in lines[1:]:
        v = ln.split()
        rows.append({"method": v[0], "tol": float(v[1]), "n_rhs": int(v[2]), "steps": int(v[3]), "rej": int(v[4]),
                     "jac": int(v[5]), "lu": int(v[6]), "sw": int(v[7]), "err": float(v[8]), "cpu": float(v[9])})
    assert keys[0] == "method" and len(keys) == 10
    methods = list(dict.fromkeys(r["method"] for r in rows))
    body = [
        "## In-core multistep methods against the explicit pairs (`bench/bdf_scan.py`)", "",
        f"Command: `nice -n 10 .venv/bin/python bench/bdf_scan.py --rounds {a.rounds}` ({wall:.0f} s; load average at "
        f"start {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} on {os.cpu_count()} cores, shared). The work-precision "
        "loop (preset `paper`, gamma 1e-5, steady-state filters, 100 s, output every 0.01 s); error = max |e_c - "
        "e_c_ref| [px] against dopri5 at 1e-12. `bdf`: `solver.method = \"bdf\"` through `simulate` (the LU kept by "
        "CVODE's rule) with the loop's analytic Jacobian; `adams`: Adams-Moulton orders 1-12 by functional iteration "
        "(LSODE's non-stiff mode); `lsoda`: both with LSODA's switching (starts with Adams; switches = Adams <-> BDF "
        "changes); `bdf-scipy-lu-rule`: the BDF with a new LU at every step-size or order change (scipy's BDF), called "
        "on the loop directly; `bdf-fd-jacobian`: `bdf`'s LU rule with the Jacobian by forward differences "
        "(`OdeSystem::jacobian`'s default) in place of the analytic one, called directly (CPU times of the direct "
        "calls: medians over the rounds, run after the rotation). RHS counts include what the Jacobians evaluate: 1 "
        "for the analytic one after a Newton failure (f at the predictor), 27 by forward differences. CPU / best "
        "pair: against the faster of dopri5 and tsit5 at that level, in the same run.", "",
        "| level [px] | method | tolerance reaching it | RHS | steps | Jacobians | LUs | switches | CPU time [ms] | "
        "CPU / best pair |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for L in LEVELS:
        got = {m: reach([r for r in rows if r["method"] == m], L) for m in methods}
        pairs = [g for m, g in got.items() if g is not None and m in PAIRS]
        best = min((g["cpu"] for g in pairs), default=None)
        for m in methods:
            g = got[m]
            if g is None:
                tight = min((r for r in rows if r["method"] == m), key=lambda r: r["tol"])
                body.append(f"| {L:g} | {m} | not reached (tightest {tight['tol']:.3g}: {tight['err']:.2g} px) | > "
                            f"{tight['n_rhs']} | | | | | > {tight['cpu']:.1f} | |")
                continue
            rel = f"{g['cpu'] / best:.2f}x" if best else ""
            body.append(f"| {L:g} | {m} | {g['tol']:.3g} ({g['err']:.2g} px) | {g['n_rhs']} | {g['steps']} | {g['jac']} "
                        f"| {g['lu']} | {g['sw']} | {g['cpu']:.1f} | {rel} |")
    body += ["", "Every point of the scan:", "", "| method | tol | RHS | steps | rejected | Jacobians | LUs | switches | max "
             "err e_c [px] | CPU time [ms] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        body.append(f"| {r['method']} | {r['tol']:.3g} | {r['n_rhs']} | {r['steps']} | {r['rej']} | {r['jac']} | {r['lu']} "
                    f"| {r['sw']} | {r['err']:.3g} | {r['cpu']:.2f} |")
    text = "\n".join(body)
    print(text)
    if not a.no_write:
        replace_section(ROOT / "bench" / "results.md", "bdf_scan", text)


if __name__ == "__main__":
    main()
