"""The extra studies behind the reproduction report: one batch of runs through simulate_many.

Each study is a set of variants of the main config (same camera, arm, reference, solver tolerances),
so re-running `avservo reproduce` from the saved config.toml also reproduces the studies.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np

import avservo

from . import metrics as M


@dataclass(frozen=True)
class StudyPlan:
    """Durations and budgets of the studies (simulated seconds / integrator steps)."""
    sweep_gammas: tuple[float, ...] = (1e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
    sweep_duration: float = 30.0
    sweep_max_steps: int = 60_000
    window: float = 10.0            # metrics window of the sweep ("last 10 s")
    filters_duration: float = 2.0
    filters_horizon: float = 1.0    # peaks are taken over [0, horizon]
    probe_duration: float = 1.0
    probe_max_steps: int = 40_000
    probe_rk4_dt: float = 1e-4
    probe_rk4_duration: float = 0.05
    cascade_duration: float = 30.0
    sign_duration: float = 10.0
    quick: bool = False

    @classmethod
    def full(cls) -> "StudyPlan":
        return cls()

    @classmethod
    def quick_plan(cls) -> "StudyPlan":
        return cls(sweep_gammas=(1e-6, 1e-5, 10.0), sweep_duration=2.0, sweep_max_steps=5_000, window=1.0,
                   filters_duration=0.5, filters_horizon=0.5, probe_duration=0.2, probe_max_steps=2_000,
                   probe_rk4_duration=0.01, cascade_duration=2.0, sign_duration=2.0, quick=True)

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class Outcome:
    """One study run: the result, or the partial result and reason when it stopped early."""
    name: str
    config: Any
    result: Any = None              # Result (complete or partial) or None
    failed: bool = False
    reason: Optional[str] = None
    t_reached: float = float("nan")
    error: Optional[str] = None     # failures that carry no partial result

    @property
    def stats(self) -> dict[str, Any]:
        return dict(getattr(self.result, "stats", None) or {})

    @property
    def duration(self) -> float:
        return float(self.config.solver.duration)


def _outcome(name: str, cfg: Any, r: Any) -> Outcome:
    if isinstance(r, avservo.DivergenceError):
        part = getattr(r, "partial", None)
        t = float(getattr(r, "t", float("nan")))
        if part is not None and len(part.t):
            t = float(part.t[-1]) if not math.isfinite(t) else t
        return Outcome(name, cfg, part, True, str(getattr(r, "reason", r)), t)
    if isinstance(r, BaseException):
        return Outcome(name, cfg, None, True, f"{type(r).__name__}: {r}", float("nan"), error=str(r))
    return Outcome(name, cfg, r, False, None, float(r.t[-1]))


def _gamma_label(g: float) -> str:
    return f"gamma={g:g}"


def build_configs(base: Any, plan: StudyPlan) -> dict[str, Any]:
    """All study configs, by name, in a fixed order."""
    ov = avservo.with_overrides
    out: dict[str, Any] = {}
    for g in plan.sweep_gammas:
        out[f"sweep/{_gamma_label(g)}"] = ov(base, {
            "control": {"gamma_1": g, "gamma_2": g},
            "solver": {"duration": plan.sweep_duration, "max_steps": plan.sweep_max_steps}})
    for f in ("zero", "steady_state"):
        out[f"filters/{f}"] = ov(base, {"initial": {"filters": f}, "solver": {"duration": plan.filters_duration}})
    # gamma = 10 literally as in Sec. 6 (filters at zero), adaptive solver under a step budget ...
    out["probe/dopri5"] = ov(base, {
        "control": {"gamma_1": 10.0, "gamma_2": 10.0}, "initial": {"filters": "zero"},
        "solver": {"method": "dopri5", "duration": plan.probe_duration, "max_steps": plan.probe_max_steps}})
    # ... and with a fixed-step RK4
    out["probe/rk4"] = ov(base, {
        "control": {"gamma_1": 10.0, "gamma_2": 10.0}, "initial": {"filters": "zero"},
        "solver": {"method": "rk4", "dt": plan.probe_rk4_dt, "duration": plan.probe_rk4_duration,
                   "output_dt": plan.probe_rk4_dt * 10}})
    for c in ("consistent", "literal"):
        out[f"cascade/{c}"] = ov(base, {"control": {"cascade": c}, "solver": {"duration": plan.cascade_duration}})
    derived = tuple(int(s) for s in avservo.sdu(avservo.camera_matrix(base.camera)).sgn_d)
    out["sign/derived"] = ov(base, {"control": {"sgn_d": list(derived)}, "solver": {"duration": plan.sign_duration}})
    out["sign/table1"] = ov(base, {"control": {"sgn_d": [1, 1]}, "solver": {"duration": plan.sign_duration}})
    return out


def run_studies(base: Any, plan: StudyPlan, workers: Optional[int] = None) -> tuple[dict[str, Outcome], float]:
    """Run every study config in one parallel batch; returns outcomes by name and the wall time."""
    cfgs = build_configs(base, plan)
    names = list(cfgs)
    t0 = time.perf_counter()
    many = getattr(avservo, "simulate_many", None)
    if many is not None:
        res = many([cfgs[n] for n in names], workers=workers)
    else:  # development fallback only
        res = []
        for n in names:
            try:
                res.append(avservo.simulate(cfgs[n]))
            except Exception as e:  # noqa: BLE001 - recorded in the outcome
                res.append(e)
    wall = time.perf_counter() - t0
    return {n: _outcome(n, cfgs[n], r) for n, r in zip(names, res)}, wall


# ---------------------------------------------------------------- analysis of the outcomes

def _safe_summary(o: Outcome, window: float) -> dict[str, Any]:
    r = o.result
    if r is None or len(r.t) < 2:
        return {}
    t = np.asarray(r.t, dtype=float)
    e = M.err_norm(r.e_c)
    fin = np.isfinite(e)
    if not fin.all():
        t, e = t[fin], e[fin]
        if t.size < 2:
            return {}
    last = M.last_window_mask(t, window)
    return {"t_end_s": float(t[-1]), "rms_e_c_last_px": M.rms(e[last]), "max_e_c_px": float(e.max()),
            "time_below_1px_s": M.time_below(t, e, 1.0), "first_below_1px_s": M.first_time_below(t, e, 1.0, 1e-9),
            "final_e_c_px": float(e[-1])}


def _cost(o: Outcome) -> dict[str, Any]:
    s = o.stats
    t = o.t_reached if math.isfinite(o.t_reached) else float("nan")
    n_rhs = s.get("n_rhs")
    return {"n_rhs": n_rhs, "n_accepted": s.get("n_accepted"), "n_rejected": s.get("n_rejected"),
            "h_min": s.get("h_min"), "h_max": s.get("h_max"), "wall_time_s": s.get("wall_time_s"),
            "rhs_per_sim_s": (n_rhs / t) if (n_rhs and t and t > 0) else None}


def gamma_sweep_rows(outs: dict[str, Outcome], plan: StudyPlan) -> list[dict[str, Any]]:
    rows = []
    for g in plan.sweep_gammas:
        o = outs[f"sweep/{_gamma_label(g)}"]
        row = {"gamma": g, "completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached}
        row.update(_safe_summary(o, plan.window))
        row.update(_cost(o))
        rows.append(row)
    return rows


def filter_rows(outs: dict[str, Outcome], plan: StudyPlan) -> dict[str, dict[str, Any]]:
    rows = {}
    for f in ("zero", "steady_state"):
        o = outs[f"filters/{f}"]
        row: dict[str, Any] = {"completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached}
        if o.result is not None and len(o.result.t):
            row.update(M.early_peaks(o.result.signals, plan.filters_horizon))
            row["e_c_at_end_px"] = float(M.err_norm(o.result.e_c)[-1])
        rows[f] = row
    return rows


def probe_rows(outs: dict[str, Outcome], main_stats: dict[str, Any], main_duration: float) -> dict[str, dict[str, Any]]:
    rows = {}
    for k in ("dopri5", "rk4"):
        o = outs[f"probe/{k}"]
        row: dict[str, Any] = {"completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached,
                               "duration_s": o.duration, "method": o.config.solver.method}
        if k == "rk4":
            row["dt"] = float(o.config.solver.dt)
        row.update(_cost(o))
        r = o.result
        if r is not None and len(r.t):
            e = M.err_norm(r.e_c)
            e = e[np.isfinite(e)]
            row["max_e_c_px"] = float(e.max()) if e.size else None
            th = np.abs(np.hstack([r.theta_1, r.theta_2]))
            th = th[np.all(np.isfinite(th), axis=1)]
            row["max_abs_theta"] = float(th.max()) if th.size else None
        rows[k] = row
    m_rhs = main_stats.get("n_rhs")
    rows["main"] = {"rhs_per_sim_s": (m_rhs / main_duration) if m_rhs else None,
                    "h_min": main_stats.get("h_min"), "h_max": main_stats.get("h_max"),
                    "wall_time_s": main_stats.get("wall_time_s"), "n_rhs": m_rhs}
    # cost of a full run at gamma = 10 at the measured rate (if the probe got anywhere)
    d = rows["dopri5"]
    if d.get("rhs_per_sim_s") and m_rhs and main_stats.get("wall_time_s"):
        rate = m_rhs / main_stats["wall_time_s"]  # RHS evaluations per wall second of the main run
        need = d["rhs_per_sim_s"] * main_duration
        d["extrapolated_rhs_for_main_duration"] = need
        d["extrapolated_wall_s_for_main_duration"] = need / rate
    return rows


def cascade_rows(outs: dict[str, Outcome], plan: StudyPlan, K_p: np.ndarray, u_sdu: float) -> dict[str, dict[str, Any]]:
    return {c: _run_summary(outs[f"cascade/{c}"], plan.window, K_p, u_sdu) for c in ("consistent", "literal")}


def sign_rows(outs: dict[str, Outcome], plan: StudyPlan, K_p: np.ndarray, u_sdu: float) -> dict[str, dict[str, Any]]:
    rows = {}
    for k in ("derived", "table1"):
        o = outs[f"sign/{k}"]
        row = _run_summary(o, min(plan.window, o.duration / 2), K_p, u_sdu)
        row["sgn_d"] = list(o.config.control.sgn_d)
        rows[k] = row
    return rows


def _run_summary(o: Outcome, window: float, K_p: np.ndarray, u_sdu: float) -> dict[str, Any]:
    row: dict[str, Any] = {"completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached,
                           "duration_s": o.duration}
    row.update(_safe_summary(o, window))
    r = o.result
    if r is not None and len(r.t) > 1 and np.all(np.isfinite(r.theta_1[-1])):
        th = M.theta_errors(r.theta_1[-1], r.theta_2[-1], K_p, u_sdu)
        row["err_theta_2"] = th["err_theta_2"]
        row["err_theta_1_closest"] = th["err_theta_1_closest"]
        row["peak_tau_Nm"] = M.peak_abs(r.tau)
    row.update({k: v for k, v in _cost(o).items() if k in ("n_rhs", "wall_time_s")})
    return row


def analyse(outs: dict[str, Outcome], plan: StudyPlan, *, K_p: np.ndarray, u_sdu: float,
            main_stats: dict[str, Any], main_duration: float) -> dict[str, Any]:
    """Every number the report quotes from the studies (JSON-serializable after metrics.json_safe)."""
    return {
        "plan": plan.as_dict(),
        "gamma_sweep": gamma_sweep_rows(outs, plan),
        "filters": filter_rows(outs, plan),
        "gamma10_probe": probe_rows(outs, main_stats, main_duration),
        "cascade": cascade_rows(outs, plan, K_p, u_sdu),
        "sign": sign_rows(outs, plan, K_p, u_sdu),
    }
