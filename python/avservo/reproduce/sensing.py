"""The sensing study of `avservo reproduce`: the paper's controller in the sampled-data loop.

Three parts, all variants of the main configuration in ``sampling.mode = "sampled"``:

- **factors**: one sensing imperfection at a time (pixel noise, camera rate, latency, dropped frames),
  the others at their base (noise 0, 60 Hz, latency 0, no drops), several seeds per cell, rms |e_c|
  over the last window; plus a labelled diagnostic (the latency row with smaller adaptation gains);
- **convergence**: controller rate = camera rate = 1/T, exact sensing, against the continuous loop
  (same config, tight tolerances for both): max |e_c difference| per T and the observed order;
- **vs_update**: the visual servo at every tick on the held frame against only at frames;
- **designed**: every factor cell again with "paper, designed for the camera" (the real-camera variant,
  ``avservo.design``'s default rules for that cell's camera), same seeds.

A run that stops early (DivergenceError) or whose supervisor latched a safe stop is *broken*: it is
counted per cell and excluded from the cell's mean. Runs are executed in chunks through
``avservo.simulate_many`` and reduced to small summaries as they finish (bounded memory, progress).
"""
from __future__ import annotations

import math
import re
import time
from collections import Counter
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

import avservo
from avservo import metrics as M
from avservo.metrics import t_interval


FACTORS = ("noise", "rate", "latency", "drops")


FACTOR_INFO = {
    "noise": {"label": "pixel noise", "symbol": "σ", "unit": "px", "field": "vision.noise_std"},
    "rate": {"label": "camera rate", "symbol": "f_v", "unit": "Hz", "field": "vision.rate"},
    "latency": {"label": "latency", "symbol": "L", "unit": "frames", "field": "vision.latency"},
    "drops": {"label": "dropped frames (Bernoulli)", "symbol": "p", "unit": "%", "field": "vision.drop_rate"},
}


VS_MODES = ("every_tick", "on_frame")


INTERVAL = "95 % t-interval of the mean over the completed seeds (mean ± t(0.975, n-1) s / √n)"


def factor_values(plan: Any, factor: str) -> tuple[float, ...]:
    """The levels of a sensing factor (noise, rate, latency, drops) in ``plan``."""
    values: tuple[float, ...] = {"noise": plan.sensing_noise_px, "rate": plan.sensing_rates_hz,
                                 "latency": plan.sensing_latency_frames, "drops": plan.sensing_drop_rates}[factor]
    return values


def _cell_key(noise: float, rate: float, lat_frames: float, drop: float, gf: float, vs: str, duration: float,
              seed: Optional[int] = None) -> str:
    k = f"n={noise:g},rate={rate:g},lat={lat_frames:g},drop={drop:g},gf={gf:g},vs={vs},T={duration:g}"
    return k if seed is None else f"{k}/seed={seed}"


def _sampled(base: Any, plan: Any, *, noise: float, rate: float, lat_frames: float, drop: float, gf: float = 1.0,
             vs: Optional[str] = None, seed: int = 0, duration: Optional[float] = None) -> Any:
    """The main config in sampled mode with the given camera; latency in frames of the *base* rate.
    vs: sampling.vs_update (None: the main config's)."""
    vs = vs or base.sampling.vs_update
    over: dict[str, Any] = {
        "sampling": {"mode": "sampled", "controller_rate": plan.sensing_controller_rate, "vs_update": vs,
                     "seed": int(seed)},
        # one factor at a time: every other part of the camera's error model off, exact encoders
        "vision": {"rate": float(rate), "latency": float(lat_frames) / plan.sensing_base_rate_hz,
                   "noise_std": float(noise), "drop_rate": float(drop), "drop_model": "bernoulli",
                   "quantization": 0.0, "outlier_rate": 0.0},
        "encoder": {"counts_per_rev": 0, "velocity": "exact"},
        "solver": {"duration": float(plan.sensing_duration if duration is None else duration), "t_eval": None,
                   "max_steps": plan.sensing_max_steps},
    }
    if gf != 1.0:
        over["control"] = {"gamma_1": float(base.control.gamma_1) * gf, "gamma_2": float(base.control.gamma_2) * gf}
    return avservo.with_overrides(base, over)


# avservo.design is a function of the config: one design per distinct cell config in a process
_DESIGNS: dict[str, Any] = {}


def is_random(cfg: Any) -> bool:
    """Whether the run depends on sampling.seed (`avservo.config.random_sources`)."""
    from avservo.config import random_sources

    return bool(random_sources(cfg))


def _seeds(cfg: Any, n: int) -> list[int]:
    return list(range(n)) if is_random(cfg) else [0]


def build_sensing_configs(base: Any, plan: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """All runs of the study by name, and the layout (which runs form which cell).

    Cells that share a configuration (the base cell appears in every factor) share their runs.
    A cell without randomness (no noise, no drops, no outliers) is run with one seed only.
    """
    cfgs: dict[str, Any] = {}
    layout: dict[str, Any] = {"factors": {}, "diagnostic": None, "convergence": None, "vs_update": None,
                              "vs_default": base.sampling.vs_update}
    b = dict(noise=0.0, rate=plan.sensing_base_rate_hz, lat_frames=0.0, drop=0.0)

    def cell(gf: float = 1.0, vs: Optional[str] = None, nseeds: int = plan.sensing_seeds, duration: Optional[float] = None,
             **kw: float) -> list[str]:
        p = {**b, **kw}
        vs = vs or base.sampling.vs_update
        c0 = _sampled(base, plan, gf=gf, vs=vs, duration=duration, **p)
        names = []
        for s in _seeds(c0, nseeds):
            name = "sensing/" + _cell_key(p["noise"], p["rate"], p["lat_frames"], p["drop"], gf, vs,
                                          float(c0.solver.duration), s)
            if name not in cfgs:
                cfgs[name] = c0 if s == 0 else avservo.with_overrides(c0, {"sampling": {"seed": s}})
            names.append(name)
        return names

    arg = {"noise": "noise", "rate": "rate", "latency": "lat_frames", "drops": "drop"}
    for f in FACTORS:
        # the one key is a factor's keyword of cell(): noise, rate, lat_frames or drop
        layout["factors"][f] = [{"value": float(v), "runs": cell(**{arg[f]: float(v)})}  # type: ignore[arg-type]
                                for v in factor_values(plan, f)]
    # the same cells with the paper's scheme designed for each cell's camera (issue 17)
    designs: dict[str, Any] = {}

    def designed_cell(**kw: float) -> list[str]:
        from avservo.design import design
        p = {**b, **kw}
        c0 = _sampled(base, plan, **p)
        key = _cell_key(p["noise"], p["rate"], p["lat_frames"], p["drop"], 1.0, "designed", float(c0.solver.duration))
        if key not in designs:
            designs[key] = _DESIGNS.get(c0.model_dump_json()) or design(c0)
            _DESIGNS[c0.model_dump_json()] = designs[key]
        names = []
        for s in _seeds(c0, plan.sensing_seeds):
            name = f"sensing-designed/{key}/seed={s}"
            if name not in cfgs:
                cfgs[name] = avservo.with_overrides(designs[key], {"sampling": {"seed": s}})
            names.append(name)
        return names

    layout["designed"] = {f: [{"value": float(v), "runs": designed_cell(**{arg[f]: float(v)})}
                              for v in factor_values(plan, f)] for f in FACTORS}
    gf = plan.sensing_diag_gamma_factor
    if gf:
        layout["diagnostic"] = {"factor": "latency", "gamma_factor": gf,
                                "gamma": [float(base.control.gamma_1) * gf, float(base.control.gamma_2) * gf],
                                "cells": [{"value": float(v), "runs": cell(gf=gf, lat_frames=float(v))}
                                          for v in plan.sensing_latency_frames]}
    # continuous reference with the same duration and window
    cfgs["sensing/continuous"] = avservo.with_overrides(base, {
        "sampling": {"mode": "continuous"}, "solver": {"duration": plan.sensing_duration, "t_eval": None}})
    layout["continuous"] = "sensing/continuous"

    # convergence: controller rate = camera rate = 1/T, exact sensing, tight tolerances for both loops
    tight = {"rtol": plan.conv_tol, "atol": plan.conv_tol, "duration": plan.conv_duration, "t_eval": None,
             "max_steps": plan.sensing_max_steps}
    cfgs["conv/continuous"] = avservo.with_overrides(base, {"sampling": {"mode": "continuous"}, "solver": tight})
    conv = []
    for T in plan.conv_periods_s:
        name = f"conv/T={T:g}"
        cfgs[name] = avservo.with_overrides(base, {
            "sampling": {"mode": "sampled", "controller_rate": 1.0 / T, "vs_update": "every_tick", "seed": 0},
            "vision": {"rate": 1.0 / T, "latency": 0.0, "noise_std": 0.0, "drop_rate": 0.0, "outlier_rate": 0.0,
                       "quantization": 0.0},
            "encoder": {"counts_per_rev": 0, "velocity": "exact"},
            "solver": tight})
        conv.append({"period_s": float(T), "run": name})
    check: Optional[dict[str, Any]] = None
    if plan.conv_periods_s:
        # at equal rates every tick has a new frame, so vs_update should not matter: one run checks it
        T = plan.conv_periods_s[len(plan.conv_periods_s) // 2]
        check = {"period_s": float(T), "run": f"conv/T={T:g}/on_frame", "against": f"conv/T={T:g}"}
        cfgs[check["run"]] = avservo.with_overrides(cfgs[check["against"]], {"sampling": {"vs_update": "on_frame"}})
    layout["convergence"] = {"reference": "conv/continuous", "cells": conv, "on_frame_check": check}

    # visual servo between frames
    vs_cells = []
    for rate in plan.vs_rates_hz:
        for mode in VS_MODES:
            vs_cells.append({"rate": float(rate), "vs_update": mode,
                             "runs": cell(vs=mode, rate=float(rate), noise=plan.vs_noise_px, nseeds=plan.vs_seeds,
                                          duration=plan.vs_duration)})
    layout["vs_update"] = vs_cells
    return cfgs, layout


def _reason_kind(reason: str) -> str:
    """A run's stop reason without its run-specific numbers (for counting per cell)."""
    r = re.sub(r"\|sin q2\| = [-+0-9.eE]+,?\s*", "", reason)
    r = re.sub(r"\(\s*\)", "", r)
    return " ".join(r.split())


def summarize_run(name: str, cfg: Any, r: Any, window: float, keep_e_c: bool = False) -> dict[str, Any]:
    """A run reduced to the numbers the study needs; ``broken`` = stopped early or safe stop latched."""
    out: dict[str, Any] = {"name": name, "seed": int(cfg.sampling.seed), "duration_s": float(cfg.solver.duration),
                           "broken": False, "reason": None, "reason_kind": None, "t_stop_s": None,
                           "rms_e_c_last_px": None}
    res = r
    if isinstance(r, avservo.DivergenceError):
        res = getattr(r, "partial", None)
        out.update(broken=True, reason=str(r.reason), reason_kind=_reason_kind(str(r.reason)), t_stop_s=float(r.t))
    elif isinstance(r, BaseException):
        out.update(broken=True, reason=f"{type(r).__name__}: {r}", reason_kind=type(r).__name__)
        return out
    events = list(getattr(res, "events", []) or []) if res is not None else []
    stops = [i for i, e in enumerate(events) if e.kind == "safe_stop"]
    if stops:
        # the first stop counts: a run that latched a safe stop and later left the integrator's domain
        # (the arm, damped but not held, falls through the singular configuration) stopped at the safe stop
        i = stops[0]
        ts = float(events[i].t)
        cause = events[i - 1].kind if i > 0 else "unknown"
        if not out["broken"] or ts <= out["t_stop_s"]:
            why = f"supervisor safe stop ({cause})"
            then = f"; then {out['reason']} at t = {out['t_stop_s']:.6g} s" if out["broken"] else ""
            out.update(broken=True, reason=f"{why} at t = {ts:.6g} s{then}", reason_kind=why, t_stop_s=ts)
        out["safe_stop_t_s"] = ts
    out["events"] = dict(Counter(e.kind for e in events))
    if res is None or not len(res.t):
        return out
    t = np.asarray(res.t, dtype=float)
    e = M.err_norm(res.e_c)
    fin = np.isfinite(e)
    out["t_end_s"] = float(t[-1])
    out["max_e_c_px"] = float(e[fin].max()) if fin.any() else None
    tau = np.abs(np.asarray(res.tau, dtype=float))
    tau = tau[np.all(np.isfinite(tau), axis=1)]
    out["peak_tau_Nm"] = float(tau.max()) if tau.size else None
    sq = np.abs(np.sin(np.asarray(res.q, dtype=float)[:, 1]))
    sq = sq[np.isfinite(sq)]
    out["min_abs_sin_q2"] = float(sq.min()) if sq.size else None
    fr = getattr(res, "frames", None) or {}
    if "dropped" in fr and len(fr["dropped"]):
        d = np.asarray(fr["dropped"], dtype=bool)
        out["n_frames"], out["n_dropped"] = int(d.size), int(d.sum())
    if not out["broken"]:
        last = M.last_window_mask(t, window)
        out["rms_e_c_last_px"] = M.rms(e[last])
    if keep_e_c:
        out["_t"] = t
        out["_e_c"] = np.asarray(res.e_c, dtype=float)
    return out


def run_sensing(base: Any, plan: Any, workers: Optional[int] = None,
                progress: Optional[Callable[[int, int], object]] = None) -> tuple[dict[str, dict[str, Any]], dict[str, Any], float]:
    """Run every config of the study; returns per-run summaries by name, the layout and the wall time.

    progress(done, total) is called after each chunk.
    """
    cfgs, layout = build_sensing_configs(base, plan)
    names = list(cfgs)
    w = workers or _cpu_count()
    chunk = max(4 * w, 8)
    window = sensing_window(plan)
    out: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    if progress:
        progress(0, len(names))
    for i in range(0, len(names), chunk):
        part = names[i:i + chunk]
        res = avservo.simulate_many([cfgs[n] for n in part], workers=workers)
        for n, r in zip(part, res):
            out[n] = summarize_run(n, cfgs[n], r, window, keep_e_c=n.startswith("conv/"))
        del res
        if progress:
            progress(min(i + chunk, len(names)), len(names))
    return out, layout, time.perf_counter() - t0


def _cpu_count() -> int:
    import os
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def sensing_window(plan: Any) -> float:
    """The rms window of the sensing study: at most half a run."""
    return float(min(plan.sensing_window, 0.5 * plan.sensing_duration))


def n_runs(base: Any, plan: Any) -> int:
    """The number of runs of the sensing study."""
    return len(build_sensing_configs(base, plan)[0])


def cell_stats(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per-seed values, the mean and interval over the completed runs, and the broken runs counted by reason."""
    ok = [r for r in runs if not r["broken"]]
    broken = [r for r in runs if r["broken"]]
    vals = [r["rms_e_c_last_px"] for r in ok]
    m, lo, hi = t_interval(vals)
    t_stop = [r["t_stop_s"] for r in broken if r.get("t_stop_s") is not None]
    return {
        "n_runs": len(runs), "n_broken": len(broken), "n_completed": len(ok),
        "seeds": [r["seed"] for r in runs],
        "rms_per_seed_px": [r["rms_e_c_last_px"] for r in runs],  # None for a broken run
        "mean_rms_px": m, "ci95_lo_px": lo, "ci95_hi_px": hi,
        "std_rms_px": float(np.std(vals, ddof=1)) if len(vals) > 1 else None,
        "deterministic": len(runs) == 1,
        "reasons": dict(Counter(r["reason_kind"] for r in broken)),
        "t_stop_min_s": min(t_stop) if t_stop else None, "t_stop_max_s": max(t_stop) if t_stop else None,
        "peak_tau_broken_Nm": max((r["peak_tau_Nm"] for r in broken if r.get("peak_tau_Nm") is not None), default=None),
        "min_abs_sin_q2_broken": min((r["min_abs_sin_q2"] for r in broken if r.get("min_abs_sin_q2") is not None),
                                     default=None),
        "safe_stops": sum(1 for r in runs if r.get("safe_stop_t_s") is not None),
        # realised fraction of dropped exposures, pooled over the completed runs (complete frame tables)
        "drop_fraction_completed": (sum(r.get("n_dropped", 0) for r in ok) / sum(r.get("n_frames", 0) for r in ok)
                                    if sum(r.get("n_frames", 0) for r in ok) else None),
        "runs": [r["name"] for r in runs],
    }


def analyse_sensing(runs: dict[str, dict[str, Any]], layout: dict[str, Any], plan: Any) -> dict[str, Any]:
    """Every number the report quotes from the sensing study (JSON-serializable after metrics.json_safe)."""
    def cells(spec: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
        return [{"value": c["value"], **cell_stats([runs[n] for n in c["runs"]])} for c in spec]

    out: dict[str, Any] = {
        "interval": INTERVAL,
        "duration_s": float(plan.sensing_duration), "window_s": sensing_window(plan),
        "seeds": int(plan.sensing_seeds), "controller_rate_hz": float(plan.sensing_controller_rate),
        "vs_default": layout.get("vs_default", "on_frame"),
        "base": {"noise_px": 0.0, "rate_hz": float(plan.sensing_base_rate_hz), "latency_frames": 0.0, "drop_rate": 0.0},
        "base_rate_hz": float(plan.sensing_base_rate_hz),
        "factors": {f: {**FACTOR_INFO[f], "cells": cells(layout["factors"][f])} for f in FACTORS},
    }
    for c in out["factors"]["latency"]["cells"]:
        c["latency_s"] = c["value"] / plan.sensing_base_rate_hz
    cr = runs[layout["continuous"]]
    out["continuous"] = {"rms_e_c_last_px": cr["rms_e_c_last_px"], "broken": cr["broken"], "reason": cr["reason"]}
    dg = layout.get("diagnostic")
    if dg:
        out["diagnostic"] = {"factor": dg["factor"], "gamma_factor": dg["gamma_factor"], "gamma": dg["gamma"],
                             "cells": cells(dg["cells"])}
        for c in out["diagnostic"]["cells"]:
            c["latency_s"] = c["value"] / plan.sensing_base_rate_hz
    if layout.get("designed"):
        out["designed"] = {f: {**FACTOR_INFO[f], "cells": cells(layout["designed"][f])} for f in FACTORS}
    out["breakage"] = breakage_summary(runs, layout)
    out["convergence"] = convergence_rows(runs, layout["convergence"], plan)
    vs = []
    for c in layout["vs_update"]:
        vs.append({"rate_hz": c["rate"], "vs_update": c["vs_update"], **cell_stats([runs[n] for n in c["runs"]])})
    out["vs_update"] = {"duration_s": float(plan.vs_duration), "noise_px": float(plan.vs_noise_px),
                        "seeds": int(plan.vs_seeds), "window_s": sensing_window(plan), "cells": vs}
    return out


def convergence_rows(runs: dict[str, dict[str, Any]], spec: dict[str, Any], plan: Any) -> dict[str, Any]:
    """The convergence study: per controller period, the largest |e_c| difference to the continuous loop."""
    ref = runs[spec["reference"]]
    rows = []
    for c in spec["cells"]:
        r = runs[c["run"]]
        row: dict[str, Any] = {"period_s": c["period_s"], "rate_hz": 1.0 / c["period_s"], "broken": r["broken"],
                               "reason": r["reason"], "max_diff_e_c_px": None}
        if not r["broken"] and not ref["broken"] and "_t" in r and "_t" in ref and np.array_equal(r["_t"], ref["_t"]):
            row["max_diff_e_c_px"] = float(np.max(M.err_norm(r["_e_c"] - ref["_e_c"])))
        rows.append(row)
    for a, b in zip(rows, rows[1:]):
        ea, eb = a["max_diff_e_c_px"], b["max_diff_e_c_px"]
        b["observed_order"] = (math.log(ea / eb) / math.log(a["period_s"] / b["period_s"])
                               if (ea and eb and ea > 0 and eb > 0) else None)
    if rows:
        rows[0]["observed_order"] = None
    chk = None
    c = spec.get("on_frame_check")
    if c:
        a, b = runs[c["run"]], runs[c["against"]]
        chk = {"period_s": c["period_s"], "max_diff_e_c_px": None, "broken": a["broken"] or b["broken"]}
        if not chk["broken"] and np.array_equal(a["_t"], b["_t"]):
            chk["max_diff_e_c_px"] = float(np.max(M.err_norm(a["_e_c"] - b["_e_c"])))
    return {"duration_s": float(plan.conv_duration), "rtol": float(plan.conv_tol), "atol": float(plan.conv_tol),
            "reference_broken": ref["broken"], "reference_reason": ref["reason"], "rows": rows,
            "on_frame_check": chk}


def breakage_summary(runs: dict[str, dict[str, Any]], layout: dict[str, Any]) -> dict[str, Any]:
    """How the broken runs of the factor and diagnostic cells ended (each run counted once)."""
    names: list[str] = []
    for spec in list(layout["factors"].values()) + ([layout["diagnostic"]["cells"]] if layout.get("diagnostic") else []):
        for c in spec:
            names += [n for n in c["runs"] if n not in names]
    rs = [runs[n] for n in names]
    br = [r for r in rs if r["broken"]]
    ss = [r for r in br if r.get("safe_stop_t_s") is not None]
    sing = [r for r in br if r.get("safe_stop_t_s") is None and "singular" in (r["reason_kind"] or "")]
    taus = [r["peak_tau_Nm"] for r in br if r.get("peak_tau_Nm") is not None]
    ts = [r["t_stop_s"] for r in br if r.get("t_stop_s") is not None]
    return {"n_runs": len(rs), "n_broken": len(br), "n_safe_stop": len(ss), "n_integrator_singular_no_safe_stop": len(sing),
            "reasons": dict(Counter(r["reason_kind"] for r in br)),
            "peak_tau_Nm_max": max(taus) if taus else None, "peak_tau_Nm_median": float(np.median(taus)) if taus else None,
            "t_stop_median_s": float(np.median(ts)) if ts else None,
            "n_stop_before_1s": sum(1 for t in ts if t < 1.0)}
