"""Issue 17's targets for the designed variant, measured on `avservo compare`'s default grid plus a drops
factor (Bernoulli 5 % and 20 %, Gilbert bursts of mean 5 frames at 5 % and 20 %), 20 seeds per cell.

Every controller of compare and "paper, designed for the camera" (avservo.design of each cell's config) run
the same cells and seeds; the metrics are compare's (rms |e_c| over the last 5 s, peak |tau_i|, chatter =
rms |d tau / dt| between ticks over the last 5 s); a run fails when it stopped early, latched a safe stop or
has a non-finite signal. Writes OUT/design_targets.json and OUT/design_targets.md (every number from the
runs).

    python bench/design_targets.py OUT [--seeds N] [--duration S]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import avservo
from avservo import atomic
from avservo import compare as C
from avservo.metrics import t_interval

DESIGNED = "paper_designed"
DROPS = (("bernoulli", 0.05), ("bernoulli", 0.2), ("gilbert", 0.05), ("gilbert", 0.2))
BURST = 5.0


def cell_config(base: Any, grid: C.Grid, cell: C.Cell, drops: tuple[str, float] | None) -> Any:
    cfg = avservo.with_overrides(C.prepared_base(base, grid), C.cell_overrides(cell))
    if drops is not None:
        cfg = avservo.with_overrides(cfg, {"vision.drop_model": drops[0], "vision.drop_rate": drops[1],
                                           "vision.burst_length": BURST})
    return cfg


def metrics(res: Any, window: float) -> dict[str, float]:
    failed = (not res.completed) or any(ev.kind == "safe_stop" for ev in res.events)
    t = np.asarray(res.t)
    last = t >= t[-1] - window
    e = np.linalg.norm(np.asarray(res.e_c), axis=1)
    tau = np.asarray(res.tau)
    ok = np.isfinite(e[last]).all() and np.isfinite(tau[last]).all()
    failed = failed or not ok
    dtau = np.diff(tau[last], axis=0) / np.diff(t[last])[:, None]
    return {"failed": float(failed),
            "rms_e_c_last": float(np.sqrt(np.mean(e[last] ** 2))) if not failed else math.nan,
            "peak_tau": float(np.nanmax(np.abs(tau))) if not failed else math.nan,
            "chatter_last": float(np.sqrt(np.mean(np.sum(dtau ** 2, axis=1)))) if not failed else math.nan}


def ci(x: np.ndarray) -> tuple[float, float, float]:
    """mean and 95 % t-interval over the completed runs (compare's statistics: avservo.metrics.t_interval)."""
    m = t_interval([float(v) for v in np.asarray(x, dtype=float) if math.isfinite(v)])
    return tuple(math.nan if v is None else float(v) for v in m)  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = replace(C.Grid(), seeds=args.seeds, duration=args.duration, window=min(5.0, args.duration / 4))
    base = avservo.preset("default")
    cells, _ = C.layout(grid)
    plan: list[tuple[str, C.Cell, tuple[str, float] | None]] = [(c.key, c, None) for c in cells]
    plan += [(f"{grid.nominal.key},drops={m}:{d:g}", grid.nominal, (m, d)) for m, d in DROPS]
    names = [n for n in C.CONTROLLERS if n != DESIGNED] + [DESIGNED]
    t0 = time.time()
    rows: list[dict[str, Any]] = []
    design_s = 0.0
    for key, cell, drops in plan:
        cc = cell_config(base, grid, cell, drops)
        cfgs, tags = [], []
        for name in names:
            if name == DESIGNED:
                t1 = time.time()
                one = avservo.design(avservo.with_overrides(cc, C.controller_overrides(C.PAPER, cell, base, C.Variants())))
                design_s += time.time() - t1
            else:
                one = avservo.with_overrides(cc, C.controller_overrides(name, cell, base, C.Variants()))
            for s in range(grid.seeds):
                cfgs.append(avservo.with_overrides(one, {"sampling.seed": s}))
                tags.append((name, s))
        for (name, s), res in zip(tags, avservo.simulate_many(cfgs)):
            if isinstance(res, avservo.DivergenceError) and res.partial is not None:
                res = res.partial
            m = metrics(res, grid.window) if not isinstance(res, BaseException) else \
                {"failed": 1.0, "rms_e_c_last": math.nan, "peak_tau": math.nan, "chatter_last": math.nan}
            rows.append({"cell": key, "controller": name, "seed": s, **m})
        print(f"{key}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    wall = time.time() - t0
    # per cell and controller
    summary: dict[str, Any] = {"seeds": grid.seeds, "duration": grid.duration, "window": grid.window,
                               "wall_s": wall, "design_s": design_s, "cells": {}}
    for key, _, _ in plan:
        per: dict[str, Any] = {}
        for name in names:
            rr = [r for r in rows if r["cell"] == key and r["controller"] == name]
            per[name] = {"fails": int(sum(r["failed"] for r in rr)), "n": len(rr)}
            for m in ("rms_e_c_last", "peak_tau", "chatter_last"):
                per[name][m] = ci(np.array([r[m] for r in rr], dtype=float))
        d = per[DESIGNED]["rms_e_c_last"]
        others = [n for n in names if n != DESIGNED]
        best_other = min(others, key=lambda n: per[n]["rms_e_c_last"][0] if math.isfinite(per[n]["rms_e_c_last"][0])
                         else math.inf)
        bo = per[best_other]["rms_e_c_last"]
        lowest = math.isfinite(d[0]) and (not math.isfinite(bo[0]) or d[2] < bo[1])
        k = per["kelly"]
        summary["cells"][key] = {"controllers": per, "best_other": best_other, "designed_lowest_separated": lowest,
                                 "designed_fails": per[DESIGNED]["fails"],
                                 "peak_tau_le_kelly": bool(math.isfinite(d[0]) and per[DESIGNED]["peak_tau"][0]
                                                           <= k["peak_tau"][0]) if math.isfinite(k["peak_tau"][0]) else None,
                                 "chatter_le_kelly": bool(per[DESIGNED]["chatter_last"][0] <= k["chatter_last"][0])
                                 if math.isfinite(k["chatter_last"][0]) else None}
    atomic.write_text(out / "design_targets.json", json.dumps(summary, indent=1, default=float) + "\n")
    atomic.write_text(out / "design_targets.md", report(summary, grid))
    print(report(summary, grid))
    return 0


def report(s: dict[str, Any], grid: C.Grid) -> str:
    cells = s["cells"]
    n = len(cells)
    zero = sum(1 for c in cells.values() if c["designed_fails"] == 0)
    low = sum(1 for c in cells.values() if c["designed_lowest_separated"])
    nom = cells[grid.nominal.key]["controllers"][DESIGNED]["rms_e_c_last"]
    lines = [f"# Issue 17 targets: the designed variant on compare's grid + drops ({s['seeds']} seeds, "
             f"{s['duration']:g} s runs, rms over the last {s['window']:g} s)", "",
             f"- fails 0 runs: {zero} of {n} cells"
             + ("" if zero == n else " (missed: " + ", ".join(f"{k}: {c['designed_fails']}" for k, c in cells.items()
                                                            if c["designed_fails"]) + ")"),
             f"- lowest mean rms |e_c|, intervals separating: {low} of {n} cells (target: {math.ceil(2 * n / 3)})",
             f"- nominal cell: {nom[0]:.3f} px (95 % interval {nom[1]:.3f}-{nom[2]:.3f}; target 0.7 px)",
             f"- peak torque <= Kelly's: {sum(1 for c in cells.values() if c['peak_tau_le_kelly'])} of "
             f"{sum(1 for c in cells.values() if c['peak_tau_le_kelly'] is not None)} cells where Kelly completed runs; "
             f"chatter <= Kelly's: {sum(1 for c in cells.values() if c['chatter_le_kelly'])} of "
             f"{sum(1 for c in cells.values() if c['chatter_le_kelly'] is not None)}",
             f"- wall time {s['wall_s']:.0f} s, of which design {s['design_s']:.1f} s", "",
             "| cell | designed fails | designed rms [px] | best other | its rms [px] | lowest (separated) | "
             "peak tau designed / Kelly [N m] | chatter designed / Kelly [N m/s] | paper fails |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k, c in cells.items():
        p = c["controllers"]
        d, b = p[DESIGNED], p[c["best_other"]]
        lines.append(f"| {k} | {d['fails']}/{d['n']} | {d['rms_e_c_last'][0]:.3f} | {C.label(c['best_other'])} | "
                     f"{b['rms_e_c_last'][0]:.3f} | {'yes' if c['designed_lowest_separated'] else 'no'} | "
                     f"{d['peak_tau'][0]:.3g} / {p['kelly']['peak_tau'][0]:.3g} | "
                     f"{d['chatter_last'][0]:.3g} / {p['kelly']['chatter_last'][0]:.3g} | {p['paper']['fails']}/{p['paper']['n']} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
