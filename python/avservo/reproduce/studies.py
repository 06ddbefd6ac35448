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
from avservo import metrics as M


@dataclass(frozen=True)
class StudyPlan:
    """Durations and budgets of the studies (simulated seconds / integrator steps)."""
    sweep_gammas: tuple[float, ...] = (1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
    sweep_duration: float = 100.0
    sweep_max_steps: int = 300_000
    window: float = 10.0            # metrics window of the sweep ("last 10 s")
    filters_duration: float = 2.0
    filters_horizon: float = 1.0    # peaks are taken over [0, horizon]
    filters_output_dt: float = 1e-3
    probe_duration: float = 1.0
    probe_max_steps: int = 1_000_000
    probe_rk4_dt: float = 1e-4
    probe_rk4_duration: float = 0.05
    cascade_duration: float = 100.0
    sign_duration: float = 20.0
    study_max_steps: int = 500_000  # budget of the filter, cascade and sign runs
    long_factor: float = 10.0       # long-horizon run: this many times the main duration
    long_output_dt: float = 0.05
    long_max_steps: int = 2_000_000
    # sensing study (avservo.sensing): the main config in sampling.mode = "sampled"
    sensing: bool = True
    sensing_duration: float = 100.0
    sensing_window: float = 10.0          # rms |e_c| over the last window (at most half the duration)
    sensing_seeds: int = 10               # seeds per cell with randomness (cells without: 1 run)
    sensing_controller_rate: float = 1000.0
    sensing_base_rate_hz: float = 60.0    # camera rate of every cell but the rate factor's; latency in its frames
    sensing_noise_px: tuple[float, ...] = (0.0, 0.1, 0.3, 1.0, 3.0)
    sensing_rates_hz: tuple[float, ...] = (30.0, 60.0, 120.0, 250.0, 1000.0)
    sensing_latency_frames: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0)
    sensing_drop_rates: tuple[float, ...] = (0.0, 0.05, 0.2)
    sensing_diag_gamma_factor: float = 0.1  # diagnostic: the latency row with gamma_1, gamma_2 times this (0: none)
    sensing_max_steps: int = 1_000_000
    conv_periods_s: tuple[float, ...] = (4e-3, 2e-3, 1e-3, 5e-4)
    conv_duration: float = 5.0
    conv_tol: float = 1e-10
    vs_rates_hz: tuple[float, ...] = (30.0, 60.0, 120.0, 250.0)
    vs_duration: float = 100.0
    vs_noise_px: float = 0.1
    vs_seeds: int = 3
    quick: bool = False

    @classmethod
    def full(cls) -> "StudyPlan":
        """The full studies (the report's numbers)."""
        return cls()

    @classmethod
    def quick_plan(cls) -> "StudyPlan":
        """The quick studies (`reproduce --quick`): short runs, numbers not meaningful."""
        return cls(sweep_gammas=(1e-6, 3e-6, 10.0), sweep_duration=2.0, sweep_max_steps=5_000, window=1.0,
                   filters_duration=0.5, filters_horizon=0.5, probe_duration=0.2, probe_max_steps=5_000,
                   probe_rk4_duration=0.01, cascade_duration=2.0, sign_duration=2.0, study_max_steps=20_000,
                   long_factor=2.0, long_output_dt=0.02, sensing_duration=10.0, sensing_window=5.0,
                   sensing_seeds=3, conv_duration=1.0, vs_duration=10.0, vs_seeds=2, quick=True)

    def as_dict(self) -> dict[str, Any]:
        """The plan as a plain dict (tuples as lists), for metrics.json."""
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
        """The run's solver statistics (empty without a result)."""
        return dict(getattr(self.result, "stats", None) or {})

    @property
    def duration(self) -> float:
        """The simulated time the run asked for [s]."""
        return float(self.config.solver.duration)


def outcome(name: str, cfg: Any, r: Any) -> Outcome:
    """The Outcome of study run ``name``: ``r`` is its Result or the DivergenceError it raised."""
    if isinstance(r, avservo.DivergenceError):
        part = getattr(r, "partial", None)
        t = float(getattr(r, "t", float("nan")))
        if part is not None and len(part.t):
            t = float(part.t[-1]) if not math.isfinite(t) else t
        return Outcome(name, cfg, part, True, str(getattr(r, "reason", r)), t)
    if isinstance(r, BaseException):
        return Outcome(name, cfg, None, True, f"{type(r).__name__}: {r}", float("nan"), error=str(r))
    return Outcome(name, cfg, r, False, None, float(r.t[-1]))


def signals_of(res: Any) -> dict[str, np.ndarray]:
    """All signals of a Result as a dict that includes "t"."""
    return {"t": np.asarray(res.t), **{k: np.asarray(v) for k, v in res.signals.items()}}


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
    budget = {"max_steps": plan.study_max_steps}
    for f in ("zero", "steady_state"):
        out[f"filters/{f}"] = ov(base, {"initial": {"filters": f},
                                        "solver": {"duration": plan.filters_duration, "output_dt": plan.filters_output_dt,
                                                   "t_eval": None, **budget}})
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
        out[f"cascade/{c}"] = ov(base, {"control": {"cascade": c},
                                        "solver": {"duration": plan.cascade_duration, **budget}})
    derived = tuple(int(s) for s in avservo.sdu(avservo.camera_matrix(base.camera)).sgn_d)
    out["sign/derived"] = ov(base, {"control": {"sgn_d": list(derived)},
                                    "solver": {"duration": plan.sign_duration, **budget}})
    out["sign/table1"] = ov(base, {"control": {"sgn_d": [1, 1]}, "solver": {"duration": plan.sign_duration, **budget}})
    T = float(base.solver.duration)
    out["long/main"] = ov(base, {"solver": {"duration": plan.long_factor * T, "t_eval": None,
                                            "output_dt": max(plan.long_output_dt, float(base.solver.output_dt)),
                                            "max_steps": plan.long_max_steps}})
    # same run with tolerances (or the RK4 step) tightened a hundredfold
    sv = base.solver
    tight = ({"rtol": max(sv.rtol / 100.0, 1e-13), "atol": max(sv.atol / 100.0, 1e-15)} if sv.method != "rk4"
             else {"dt": sv.dt / 10.0})
    out["tol/tight"] = ov(base, {"solver": {**tight, "max_steps": plan.long_max_steps}})
    return out


def run_studies(base: Any, plan: StudyPlan, workers: Optional[int] = None) -> tuple[dict[str, Outcome], float]:
    """Run every study config in one parallel batch; returns outcomes by name and the wall time."""
    cfgs = build_configs(base, plan)
    names = list(cfgs)
    t0 = time.perf_counter()
    res = avservo.simulate_many([cfgs[n] for n in names], workers=workers)
    wall = time.perf_counter() - t0
    return {n: outcome(n, cfgs[n], r) for n, r in zip(names, res)}, wall


# ---------------------------------------------------------------- analysis of the outcomes

def _safe_summary(o: Outcome, window: float) -> dict[str, Any]:
    """Error metrics of a run; for a run that stopped early only the peak up to the stop is kept."""
    r = o.result
    if r is None or len(r.t) < 1:
        return {}
    t = np.asarray(r.t, dtype=float)
    e = M.err_norm(r.e_c)
    fin = np.isfinite(e)
    t, e = t[fin], e[fin]
    out: dict[str, Any] = {"t_end_s": float(t[-1]) if t.size else None,
                           "max_e_c_px": float(e.max()) if e.size else None,
                           "n_output_samples": int(t.size)}  # 1: stopped before the first sample after t = 0
    sq = np.abs(np.sin(np.asarray(r.q, dtype=float)[:, 1]))
    sq = sq[np.isfinite(sq)]
    out["min_abs_sin_q2"] = float(sq.min()) if sq.size else None
    if o.failed or t.size < 2:
        out.update({"rms_e_c_last_px": None, "time_below_1px_s": None, "final_e_c_px": None})
        return out
    last = M.last_window_mask(t, window)
    out.update({"rms_e_c_last_px": M.rms(e[last]), "time_below_1px_s": M.time_below(t, e, 1.0),
                "final_e_c_px": float(e[-1])})
    return out


def _cost(o: Outcome) -> dict[str, Any]:
    s = o.stats
    t = o.t_reached if math.isfinite(o.t_reached) else float("nan")
    n_rhs = s.get("n_rhs")
    return {"n_rhs": n_rhs, "n_accepted": s.get("n_accepted"), "n_rejected": s.get("n_rejected"),
            "h_min": s.get("h_min"), "h_max": s.get("h_max"), "wall_time_s": s.get("wall_time_s"),
            "rhs_per_sim_s": (n_rhs / t) if (n_rhs and t and t > 0) else None}


def gamma_sweep_rows(outs: dict[str, Outcome], plan: StudyPlan) -> list[dict[str, Any]]:
    """One row per gamma of the sweep: completed or why not, metrics, cost."""
    rows = []
    for g in plan.sweep_gammas:
        o = outs[f"sweep/{_gamma_label(g)}"]
        row = {"gamma": g, "completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached}
        row.update(_safe_summary(o, plan.window))
        row.update(_cost(o))
        rows.append(row)
    return rows


def filter_rows(outs: dict[str, Outcome], plan: StudyPlan) -> dict[str, dict[str, Any]]:
    """The filter-start study: early peaks with the filters started at zero and at steady state."""
    rows = {}
    for f in ("zero", "steady_state"):
        o = outs[f"filters/{f}"]
        row: dict[str, Any] = {"completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached}
        if o.result is not None and len(o.result.t):
            row.update(M.early_peaks(signals_of(o.result), plan.filters_horizon))
            row["e_c_at_end_px"] = float(M.err_norm(o.result.e_c)[-1])
            row["min_abs_sin_q2"] = float(np.abs(np.sin(np.asarray(o.result.q)[:, 1])).min())
            row["n_rhs"] = o.stats.get("n_rhs")
        rows[f] = row
    # the same window on both sides: peaks over the shorter of the two horizons (a run that stopped early)
    hs = [r["horizon_s"] for r in rows.values() if "horizon_s" in r]
    if len(hs) == 2:
        h = min(hs)
        for f in ("zero", "steady_state"):
            res = outs[f"filters/{f}"].result
            assert res is not None
            rows[f]["common"] = M.early_peaks(signals_of(res), h)
    return rows


def probe_rows(outs: dict[str, Outcome], main_stats: dict[str, Any], main_duration: float) -> dict[str, dict[str, Any]]:
    """The gamma = 10 probe with Dopri5 and RK4: how far each got and at what cost."""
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
    """The joint-space cascade study: metrics of the consistent and the literal reading."""
    return {c: _run_summary(outs[f"cascade/{c}"], plan.window, K_p, u_sdu) for c in ("consistent", "literal")}


def sign_rows(outs: dict[str, Outcome], plan: StudyPlan, K_p: np.ndarray, u_sdu: float) -> dict[str, dict[str, Any]]:
    """The sign study: metrics with sgn(d) derived from K_p and as Table 1 prints it."""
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


def long_rows(outs: dict[str, Outcome], plan: StudyPlan) -> dict[str, Any]:
    """Windowed rms of |e_c| over the long-horizon run (windows of a tenth of its duration)."""
    o = outs["long/main"]
    row: dict[str, Any] = {"completed": not o.failed, "reason": o.reason, "t_reached_s": o.t_reached,
                           "duration_s": o.duration, "output_dt": float(o.config.solver.output_dt)}
    r = o.result
    if r is not None and len(r.t) > 1:
        t = np.asarray(r.t, dtype=float)
        e = M.err_norm(r.e_c)
        W = o.duration / 10.0
        row["window_s"] = W
        row["windows"] = M.window_stats(t, e, W)
        row["time_below_px"] = {"1": M.time_below(t, e, 1.0), "0.1": M.time_below(t, e, 0.1)}
        rr = [w["rms"] for w in row["windows"]]
        half = rr[len(rr) // 2:]
        row["decreasing_second_half"] = bool(len(half) > 1 and all(b < a for a, b in zip(half, half[1:])))
        row["min_abs_sin_q2"] = float(np.abs(np.sin(np.asarray(r.q)[:, 1])).min())
        row["peak_tau_last_window_Nm"] = M.peak_abs(np.asarray(r.tau)[M.last_window_mask(t, W)])
        row["peak_tau_Nm"] = M.peak_abs(r.tau)
        if np.all(np.isfinite(r.theta_1[-1])):
            K_p = np.asarray(r.K_p, dtype=float)
            th = M.theta_errors(r.theta_1[-1], r.theta_2[-1], K_p, 0.0)
            row["rel_err_theta_2"] = th["rel_err_theta_2"]
            row["rel_err_theta_1_closest"] = th["rel_err_theta_1_closest"]
    row.update({k: v for k, v in _cost(o).items() if k in ("n_rhs", "wall_time_s")})
    return row


def tolerance_rows(outs: dict[str, Outcome], main_sig: Optional[M.Signals], window: float) -> dict[str, Any]:
    """Main run against the same run with tightened tolerances: how much of e_c is integration error."""
    o = outs["tol/tight"]
    sv = o.config.solver
    row: dict[str, Any] = {"completed": not o.failed, "reason": o.reason, "method": sv.method,
                           "rtol": sv.rtol, "atol": sv.atol, "dt": sv.dt}
    r = o.result
    if main_sig is None or r is None or o.failed or len(r.t) != len(main_sig["t"]):
        return row
    e_m = np.asarray(main_sig["e_c"], dtype=float)
    e_t = np.asarray(r.e_c, dtype=float)
    em, et = M.err_norm(e_m), M.err_norm(e_t)
    last = M.last_window_mask(np.asarray(r.t), window)
    row.update({"max_abs_diff_e_c_px": float(np.max(np.abs(e_m - e_t))),
                "rms_last_main_px": M.rms(em[last]), "rms_last_tight_px": M.rms(et[last]),
                "max_abs_diff_tau_Nm": float(np.max(np.abs(np.asarray(main_sig["tau"]) - np.asarray(r.tau)))),
                "n_rhs": o.stats.get("n_rhs")})
    return row


def analyse(outs: dict[str, Outcome], plan: StudyPlan, *, K_p: np.ndarray, u_sdu: float,
            main_stats: dict[str, Any], main_duration: float, main_sig: Optional[M.Signals] = None,
            window: float = 10.0) -> dict[str, Any]:
    """Every number the report quotes from the studies (JSON-serializable after metrics.json_safe)."""
    return {
        "plan": plan.as_dict(),
        "gamma_sweep": gamma_sweep_rows(outs, plan),
        "filters": filter_rows(outs, plan),
        "gamma10_probe": probe_rows(outs, main_stats, main_duration),
        "cascade": cascade_rows(outs, plan, K_p, u_sdu),
        "sign": sign_rows(outs, plan, K_p, u_sdu),
        "long": long_rows(outs, plan),
        "tolerance": tolerance_rows(outs, main_sig, window),
    }
