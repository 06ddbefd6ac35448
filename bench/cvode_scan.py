"""SUNDIALS CVODE and diffsol against the in-core methods on the work-precision loop (issue 22,
item 2): builds and runs `bench/ode-contenders` (a crate outside the workspace; `bench/setup`
installs libsundials-dev and builds it) and writes the marked section `cvode_scan` of
bench/results.md.

    nice -n 10 .venv/bin/python bench/cvode_scan.py [--rounds 5] [--no-write]

The loop and the error measure are bench/work_precision.py's (preset `paper`, gamma 1e-5, steady-state
filters, 100 s, output every 0.01 s; max |e_c - e_c_ref| [px] against dopri5 at 1e-12). Every method
integrates the core's `ClosedLoop` RHS from Rust in one process with the same observer; CPU times are
thread CPU medians over rounds that rotate the methods. A tolerance reaches a level L when it and every
tighter one scanned reach L (work_precision.py's rule, `bdf_scan.reach`); the cost at L is that
tolerance's, not interpolated.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CRATE = ROOT / "bench" / "ode-contenders"
sys.path.insert(0, str(ROOT / "bench"))
from bdf_scan import LEVELS, reach  # noqa: E402
from sections import replace_section  # noqa: E402

CORE = ("dopri5", "tsit5", "bdf")
NUMERIC = ("n_rhs", "n_steps", "n_rejected", "n_jac", "n_lu", "allocs_setup", "allocs_run")
NOTES = {
    "cvode-adams": "CV_ADAMS, fixed-point iteration (CVODE's choice for non-stiff problems)",
    "cvode-adams-newton": "CV_ADAMS, Newton with the dense direct solver, CVODE's difference-quotient Jacobian",
    "cvode-bdf": "CV_BDF, Newton with the dense direct solver, CVODE's difference-quotient Jacobian",
    "cvode-bdf-corejac": "CV_BDF as cvode-bdf, the Jacobian by the core's `fd_jacobian` (CVodeSetJacFn)",
    "diffsol-bdf": "diffsol Bdf, nalgebra dense LU",
    "diffsol-tr_bdf2": "diffsol Sdirk with Tableau::tr_bdf2",
    "diffsol-esdirk34": "diffsol Sdirk with Tableau::esdirk34",
    "diffsol-tsit45": "diffsol ExplicitRk with Tableau::tsit45",
}


def parse_scan(out: str) -> list[dict]:
    """The scan's rows (header line first, one row per method and tolerance)."""
    lines = out.strip().splitlines()
    keys = lines[0].split()
    assert keys[:2] == ["method", "tol"] and keys[-2:] == ["deterministic", "stop"], keys
    rows = []
    for ln in lines[1:]:
        d = dict(zip(keys, ln.split()))
        r = {"method": d["method"], "tol": float(d["tol"]), "err": float(d["max_err_e_c_px"]),
             "cpu": float(d["cpu_ms_median"]), "det": d["deterministic"] == "1", "stop": d["stop"]}
        r.update({k: int(d[k]) for k in NUMERIC})
        rows.append(r)
    return rows


def parse_behaviour(out: str) -> dict[tuple[str, str], dict]:
    """(method, case) -> how the run stopped, where, and the rows it served."""
    lines = out.strip().splitlines()
    assert lines[0].split()[:2] == ["method", "case"]
    res = {}
    for ln in lines[1:]:
        m, case, why, t, rows, last = ln.split()
        res[(m, case)] = {"stop": why.replace("_", " "), "t": float(t), "rows": int(rows), "last": float(last)}
    return res


def at_levels(rows: list[dict]) -> dict[str, dict[float, dict | None]]:
    """method -> level -> the scan point reaching it (None: not reached)."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    return {m: {L: reach([r for r in rows if r["method"] == m], L) for L in LEVELS} for m in methods}


def front(got: dict[str, dict[float, dict | None]], L: float) -> dict | None:
    """The cheapest in-core point reaching L (None: no in-core method reaches it)."""
    pts = [got[c][L] for c in CORE if got.get(c, {}).get(L) is not None]
    return min(pts, key=lambda g: g["cpu"]) if pts else None


def verdict(got: dict[str, dict[float, dict | None]]) -> dict[str, dict[str, list[float]]]:
    """contender -> in-core method (and "front", the cheapest in-core method at each level) -> the
    levels where the contender is NOT cheaper (CPU) than it (a level the contender does not reach
    counts as not cheaper; one the in-core method does not reach counts as cheaper if the contender
    reaches it)."""
    res: dict[str, dict[str, list[float]]] = {}
    for m, lv_ in got.items():
        if m in CORE:
            continue
        res[m] = {}
        for c in CORE + ("front",):
            miss = []
            for L in LEVELS:
                a, b = lv_[L], (front(got, L) if c == "front" else got[c][L])
                if a is None or (b is not None and a["cpu"] >= b["cpu"]):
                    miss.append(L)
            res[m][c] = miss
    return res


def rules(rows: list[dict], beh: dict, m: str) -> dict:
    """The core's rules for method m over the scan: allocations while integrating (max over the
    runs, and whether they grow with the run), bit-identical rounds, and whether the interrupt and
    the NaN RHS stop it as they stop the core (interrupted; StepSizeCollapse)."""
    rs = [r for r in rows if r["method"] == m]
    allocs = [r["allocs_run"] for r in rs]
    return {"allocs": max(allocs), "grows": len(set(allocs)) > 1, "det": all(r["det"] for r in rs),
            "interrupt": "interrupt" in beh[(m, "interrupt@50")]["stop"].lower(),
            "nan": "stepsizecollapse" in beh[(m, "nan-rhs@30")]["stop"].lower().replace(" ", "")}


def lv(L: float) -> str:
    """A level as written in the issue: 1e-3, 1e-5, 1e-7."""
    return f"{L:.0e}".replace("e-0", "e-")


def ratio(a: dict | None, b: dict | None) -> str:
    return f"{a['cpu'] / b['cpu']:.2f}x" if a is not None and b is not None else ""


def render(rows: list[dict], beh: dict, versions: str, cmd: str, wall: float, load: tuple) -> str:
    """The section's Markdown: every sentence from the data."""
    got = at_levels(rows)
    methods = list(got)
    body = [
        "## SUNDIALS CVODE and diffsol on the loop (`bench/cvode_scan.py`)", "",
        f"Command: `{cmd}` ({wall:.0f} s; load average at start {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} on "
        f"{os.cpu_count()} cores, shared). {versions} The work-precision loop (preset `paper`, gamma 1e-5, steady-state "
        "filters, 100 s, output every 0.01 s); error = max |e_c - e_c_ref| [px] against dopri5 at 1e-12. Every method "
        "integrates the core's `ClosedLoop` RHS (`OdeSystem<26>`) called from Rust in one process, with the same "
        "observer (e_c from `ClosedLoop::signals` at the 10,001 output times): the in-core `dopri5`, `tsit5`, `bdf` "
        "through `Integrator::integrate`, the contenders one step at a time (CVODE's CV_ONE_STEP, diffsol's `step`) "
        "with the stop time at 100 s, outputs interpolated inside the last step (CVodeGetDky, `interpolate_inplace`) "
        "and the core's checks after every step (step-size collapse below 10 eps |t|, finite state, the loop's "
        "`check`, `progress`). diffsol has no Jacobian of its own without an LLVM/Enzyme backend: it is given J v as a "
        "forward difference of the same RHS (27 RHS per dense Jacobian, as the core's `fd_jacobian`). RHS counts are "
        "calls of the RHS, the Jacobians' included; LUs: LU factorizations (core) or linear-solver setups (CVODE "
        "`nsetups`, diffsol `number_of_linear_solver_setups`, each one factorization of the dense iteration matrix). "
        "Rejected: error-test plus nonlinear-solver failures. CPU: thread CPU time of the whole call (a contender's "
        "setup included). Scan: rtol = atol over half decades from 1e-3 to 1e-12; a method stops after two consecutive "
        "points at or below 1e-7 px or a run over 4 s.", "",
        "| method | what |", "|---|---|"]
    body += [f"| {m} | {NOTES[m]} |" for m in methods if m in NOTES]
    body += ["", "### Cost at the levels", "",
             "| level [px] | method | tolerance reaching it | RHS | steps | Jacobians | LUs | CPU [ms] | / dopri5 | / tsit5 "
             "| / bdf | allocations while integrating |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for L in LEVELS:
        for m in methods:
            g = got[m][L]
            if g is None:
                tight = min((r for r in rows if r["method"] == m), key=lambda r: r["tol"])
                body.append(f"| {lv(L)} | {m} | not reached (tightest {tight['tol']:.3g}: {tight['err']:.2g} px) | > "
                            f"{tight['n_rhs']} | | | | > {tight['cpu']:.1f} | | | | |")
                continue
            rel = " | ".join(ratio(g, got[c][L]) for c in CORE)
            body.append(f"| {lv(L)} | {m} | {g['tol']:.3g} ({g['err']:.2g} px) | {g['n_rhs']} | {g['n_steps']} | "
                        f"{g['n_jac']} | {g['n_lu']} | {g['cpu']:.1f} | {rel} | {g['allocs_run']} |")
    body += ["", "### The core's rules", "",
             "Allocations: heap allocations (malloc, calloc, realloc, of Rust and of the C library alike: the bench "
             "executable interposes them) in the solver's setup and between the first and the last step, over the whole "
             "scan. Deterministic: every round of every scan point gave the same e_c bit for bit and the same counts. "
             "Interrupt: `progress` returns false from t = 50 s (tol 1e-6); NaN RHS: the loop's RHS is NaN from t = 30 s "
             "on (the core stops there with StepSizeCollapse).", "",
             "| method | allocations in setup | allocations while integrating (per step; per Jacobian) | deterministic "
             "| interrupt at 50 s | NaN RHS from 30 s |", "|---|---|---|---|---|---|"]
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        setup = sorted({r["allocs_setup"] for r in rs})
        runs = [r["allocs_run"] for r in rs]
        per_step = [r["allocs_run"] / max(r["n_steps"], 1) for r in rs]
        per_jac = [r["allocs_run"] / r["n_jac"] for r in rs if r["n_jac"]]
        run_s = "0" if max(runs) == 0 else (
            f"{min(runs)}-{max(runs)} ({min(per_step):.3f}-{max(per_step):.3f}"
            + (f"; {min(per_jac):.2f}-{max(per_jac):.2f}" if per_jac else "") + ")")
        det = "yes" if all(r["det"] for r in rs) else "no: " + ", ".join(f"{r['tol']:.3g}" for r in rs if not r["det"])
        cells = []
        for case in ("interrupt@50", "nan-rhs@30"):
            b = beh[(m, case)]
            cells.append(f"{b['stop']} at t = {b['t']:.4f} s, {b['rows']} rows (last {b['last']:.2f} s)")
        body.append(f"| {m} | {'-'.join(str(s) for s in (setup[0], setup[-1])) if len(setup) > 1 else setup[0]} | "
                    f"{run_s} | {det} | {cells[0]} | {cells[1]} |")
    body += verdict_text(rows, beh, got)
    body += ["", "Every point of the scan:", "",
             "| method | tol | RHS | steps | rejected | Jacobians | LUs | max err e_c [px] | CPU [ms] | allocations "
             "setup / run | stopped |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        body.append(f"| {r['method']} | {r['tol']:.3g} | {r['n_rhs']} | {r['n_steps']} | {r['n_rejected']} | {r['n_jac']} "
                    f"| {r['n_lu']} | {r['err']:.3g} | {r['cpu']:.2f} | {r['allocs_setup']} / {r['allocs_run']} | "
                    f"{r['stop'].replace('_', ' ')} |")
    return "\n".join(body)


def verdict_text(rows: list[dict], beh: dict, got: dict) -> list[str]:
    """The answer to issue 22's question, from the levels table and the rules table."""
    ver = verdict(got)
    out = ["", "### Does a contender beat an in-core method at every level?", "",
           "Cheaper: less CPU time at the level (a level the in-core method does not reach counts for a contender that "
           "reaches it; one the contender does not reach counts against it). The front: the cheapest in-core method at "
           "each level.", "",
           "| contender | " + " | ".join(f"cheaper than {c}" for c in CORE) + " | cheaper than the front | CPU / front at "
           + ", ".join(lv(L) for L in LEVELS) + " px |", "|---|---|---|---|---|---|"]
    for m, v in ver.items():
        cells = ["every level" if not v[c] else "not at " + ", ".join(lv(L) for L in v[c]) for c in CORE + ("front",)]
        rel = ", ".join(ratio(got[m][L], front(got, L)) or "n/r" for L in LEVELS)
        out.append(f"| {m} | " + " | ".join(cells) + f" | {rel} |")
    out.append("")
    wins = [(m, c) for m, v in ver.items() for c in CORE if not v[c]]
    if not wins:
        out.append("No contender is cheaper than an in-core method at every level.")
    for m, c in wins:
        nr = [lv(L) for L in LEVELS if got[c][L] is None]
        r = rules(rows, beh, m)
        fails = []
        if r["allocs"]:
            fails.append(f"allocates while integrating (up to {r['allocs']} per run"
                         + (", growing with the run" if r["grows"] else "") + ")")
        if not r["det"]:
            fails.append("is not bit-identical across rounds")
        if not (r["interrupt"] and r["nan"]):
            fails.append("does not stop on the interrupt or the NaN RHS as the core does")
        out.append(f"- {m} is cheaper than {c} at every level" + (f" ({c} does not reach {', '.join(nr)} px)" if nr else "")
                   + ("; it meets the core's rules as driven here (no allocation while integrating, bit-identical "
                      "rounds, interrupt and NaN RHS stop it as they stop the core)" if not fails else
                      "; of the core's rules it " + " and ".join(fails)) + ".")
    beat_front = [m for m, v in ver.items() if not v["front"]]
    if not beat_front:
        out.append("")
        out.append("No contender is cheaper than the front at every level, so none is proposed for the core: "
                   + "; ".join(f"{m} misses it at {', '.join(lv(L) for L in v['front'])} px" for m, v in ver.items()) + ".")
    for m in beat_front:
        r = rules(rows, beh, m)
        ok_rules = not r["allocs"] and r["det"] and r["interrupt"] and r["nan"]
        out.append("")
        out.append(f"{m} is cheaper than the front at every level" + (
            " and meets the core's rules as driven here: proposed for the core." if ok_rules else
            ", but does not meet the core's rules (see the table above): not proposed."))
    return out


def versions() -> str:
    """SUNDIALS (Debian package, headers built against), sundials-sys and diffsol (Cargo.lock)."""
    lock = (CRATE / "Cargo.lock").read_text()

    def crate(name: str) -> str:
        m = re.search(r'name = "' + re.escape(name) + r'"\nversion = "([^"]+)"', lock)
        return m.group(1) if m else "?"
    deb = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", "libsundials-dev"], capture_output=True,
                         text=True).stdout.strip() or "?"
    hdr = subprocess.run([str(CRATE / "target/release/ode-contenders"), "versions"], check=True, capture_output=True,
                         text=True).stdout.split()[-1]
    return (f"Versions: SUNDIALS {hdr} (the system's library, Debian libsundials-dev {deb}), sundials-sys "
            f"{crate('sundials-sys')}, diffsol {crate('diffsol')} (nalgebra {crate('nalgebra')}).")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--save-raw", type=Path, help="also keep the executable's output (JSON) here")
    ap.add_argument("--from-raw", type=Path, help="render a saved run instead of running")
    a = ap.parse_args()
    if a.rounds < 2:
        ap.error("--rounds must be at least 2 (determinism compares rounds)")
    if a.from_raw:
        raw = json.loads(a.from_raw.read_text())
    else:
        subprocess.run(["cargo", "build", "--release", "-q", "--manifest-path", str(CRATE / "Cargo.toml")], check=True)
        exe = str(CRATE / "target/release/ode-contenders")
        load = os.getloadavg()
        t0 = time.perf_counter()
        scan = subprocess.run([exe, "scan", str(a.rounds)], check=True, capture_output=True, text=True).stdout
        beh = subprocess.run([exe, "behaviour"], check=True, capture_output=True, text=True).stdout
        raw = {"scan": scan, "behaviour": beh, "wall": time.perf_counter() - t0, "load": load, "versions": versions(),
               "cmd": f"nice -n 10 .venv/bin/python bench/cvode_scan.py --rounds {a.rounds}"}
        if a.save_raw:
            a.save_raw.write_text(json.dumps(raw))
    text = render(parse_scan(raw["scan"]), parse_behaviour(raw["behaviour"]), raw["versions"], raw["cmd"], raw["wall"],
                  tuple(raw["load"]))
    print(text)
    if not a.no_write:
        replace_section(ROOT / "bench" / "results.md", "cvode_scan", text)


if __name__ == "__main__":
    main()
