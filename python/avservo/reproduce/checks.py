"""Checks behind sentences of the reproduction report that the output grid and the studies alone cannot back.

- ``fine`` peaks: |tau_j| and |v_j| between output samples. The main run is re-run with an output grid
  ``FINE_FACTOR`` times finer over [t_(i-1), t_(i+1)] around each output-grid local maximum i of |x_j| within
  ``PEAK_REL`` of its grid peak. The integrator's steps do not depend on the output grid (rows come from its
  dense output), so this run is the main run, sampled more finely there; the samples it shares with the output
  grid are compared as a check.
- ``tolerance``: every completed study run the report quotes, re-run with rtol and atol divided by ``TIGHT``
  (RK4: dt divided by 10), and compared on the same output grid (the main run's own re-run is the studies'
  ``tol/tight``).
- ``probe_steps``: the gamma = 10 probe re-run with a tenth of its step budget, to tell whether the time
  advanced per step was still shrinking when the budget ran out.
- ``a_hat_drift``: how much of V_r(0) each initial error a_hat_i(0) - a_i accounts for (when one term is
  nearly all of it, Theorem 2's bound |a_hat_i - a_i| <= (2 Gamma_i V_r(0))^(1/2) is little more than that
  initial error), and how far each a_hat_i drifts.

``run_checks`` runs the simulations in one parallel batch (``avservo.simulate_many``).
"""
from __future__ import annotations

import math
import time
from typing import Any, Mapping, Optional, Sequence

import numpy as np

FINE_FACTOR = 1000        # refined output spacing: solver.output_dt / FINE_FACTOR
PEAK_REL = 0.5            # refine around every output-grid local maximum of at least this fraction of the peak
PEAK_MAX_WINDOWS = 3      # ... at most this many per component (the largest)
FINE_KEYS = ("tau", "v")  # signals whose peaks the report quotes
TIGHT = 100.0             # tolerance divisor of the re-runs
REL_OK = 0.01             # a re-run "agrees" when its changes are below this fraction of the run's scale
PROBE_FRACTION = 0.1      # the probe's second run: this fraction of its step budget
QUOTED_PREFIXES = ("sweep/", "filters/", "cascade/", "sign/", "long/")  # study runs whose numbers the report quotes


# ---------------------------------------------------------------- fine peaks

def _grid_spacing(t: np.ndarray) -> float:
    d = np.diff(np.asarray(t, dtype=float))
    d = d[d > 0]
    return float(np.median(d)) if d.size else 0.0


def peak_windows(t: np.ndarray, x: np.ndarray, rel: float = PEAK_REL,
                 max_windows: int = PEAK_MAX_WINDOWS) -> list[tuple[float, float]]:
    """[t_(i-1), t_(i+1)] around the largest output-grid local maxima of x (at least ``rel`` of its max)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    ok = np.isfinite(x)
    if t.size < 2 or not np.any(ok):
        return []
    xm = np.where(ok, x, -np.inf)
    top = float(np.max(xm))
    if not top > 0:
        return []
    left = np.concatenate([[-np.inf], xm[:-1]])
    right = np.concatenate([xm[1:], [-np.inf]])
    cand = np.nonzero((xm >= left) & (xm >= right) & (xm >= rel * top))[0]
    cand = cand[np.argsort(-xm[cand], kind="stable")][:max_windows]
    return [(float(t[max(i - 1, 0)]), float(t[min(i + 1, t.size - 1)])) for i in sorted(int(i) for i in cand)]


def _merge(windows: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(windows):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def fine_plan(cfg: Any, sig: Mapping[str, np.ndarray], keys: Sequence[str] = FINE_KEYS,
              factor: int = FINE_FACTOR) -> Optional[dict[str, Any]]:
    """The refined grid around the output-grid peaks of |x_j| (x in keys), or None when there is nothing to refine."""
    t = np.asarray(sig["t"], dtype=float)
    h = _grid_spacing(t)
    if t.size < 3 or h <= 0:
        return None
    wins: list[tuple[float, float]] = []
    for k in keys:
        if k not in sig:
            continue
        x = np.abs(np.asarray(sig[k], dtype=float))
        for j in range(x.shape[1] if x.ndim == 2 else 1):
            wins += peak_windows(t, x[:, j] if x.ndim == 2 else x)
    wins = _merge(wins)
    if not wins:
        return None
    step = h / factor
    pieces = [np.linspace(a, b, max(2, int(round((b - a) / step)) + 1)) for a, b in wins]
    te = np.unique(np.concatenate(pieces))
    return {"windows": wins, "t_eval": te, "spacing_s": step, "grid_spacing_s": h, "factor": factor,
            "keys": [k for k in keys if k in sig], "rel": PEAK_REL, "max_windows": PEAK_MAX_WINDOWS}


def fine_config(cfg: Any, fp: Mapping[str, Any]) -> Any:
    """The main config, run up to the last refined window with the refined output grid."""
    import avservo
    te = np.asarray(fp["t_eval"], dtype=float)
    return avservo.with_overrides(cfg, {"solver": {"duration": float(te[-1]), "t_eval": [float(x) for x in te]}})


def fine_peaks(res: Any, fp: Mapping[str, Any], sig: Mapping[str, np.ndarray]) -> Optional[dict[str, Any]]:
    """Peak |x_j| over the output grid and the refined windows, per key; None when the refined run fell short."""
    if res is None or not len(res.t):
        return None
    tf = np.asarray(res.t, dtype=float)
    te = np.asarray(fp["t_eval"], dtype=float)
    if tf.size != te.size:
        return None  # stopped inside a window: no refined peak
    t = np.asarray(sig["t"], dtype=float)
    # samples the two grids share (to a small fraction of the refined spacing)
    hi = np.clip(np.searchsorted(tf, t), 0, tf.size - 1)
    lo = np.clip(hi - 1, 0, tf.size - 1)
    idx = np.where(np.abs(tf[lo] - t) < np.abs(tf[hi] - t), lo, hi)
    shared = np.abs(tf[idx] - t) <= 1e-6 * fp["spacing_s"] + 1e-12
    out: dict[str, Any] = {"windows_s": [list(w) for w in fp["windows"]], "spacing_s": fp["spacing_s"],
                           "grid_spacing_s": fp["grid_spacing_s"], "factor": fp["factor"], "rel": fp["rel"],
                           "max_windows": fp["max_windows"],
                           "n_samples": int(tf.size), "n_shared_samples": int(shared.sum())}
    worst = 0.0
    for k in fp["keys"]:
        xg = np.abs(np.asarray(sig[k], dtype=float))
        xf = np.abs(np.asarray(res[k], dtype=float))
        if xg.ndim == 1:
            xg, xf = xg[:, None], xf[:, None]
        comps = []
        for j in range(xg.shape[1]):
            g = np.where(np.isfinite(xg[:, j]), xg[:, j], -np.inf)
            f = np.where(np.isfinite(xf[:, j]), xf[:, j], -np.inf)
            ig, jf = int(np.argmax(g)), int(np.argmax(f))
            grid_peak, t_grid = float(g[ig]), float(t[ig])
            fine_peak, t_fine = (float(f[jf]), float(tf[jf])) if f[jf] > grid_peak else (grid_peak, t_grid)
            comps.append({"grid_peak": grid_peak, "t_grid_s": t_grid, "peak": fine_peak, "t_s": t_fine,
                          "rise": fine_peak - grid_peak})
            if np.any(shared):
                a, b = xg[shared, j], xf[idx[shared], j]
                scale = max(float(np.nanmax(np.abs(a))), 1e-300)
                worst = max(worst, float(np.nanmax(np.abs(a - b))) / scale)
        out[k] = comps
    out["max_rel_diff_shared"] = worst  # the refined run against the main run where both have a sample
    return out


# ---------------------------------------------------------------- tightened tolerances

def tight_config(cfg: Any, used_steps: Optional[int] = None) -> Any:
    """``cfg`` with rtol, atol / TIGHT (dopri5) or dt / 10 (rk4), and a step budget that fits."""
    import avservo
    sv = cfg.solver
    tight = ({"rtol": max(sv.rtol / TIGHT, 1e-13), "atol": max(sv.atol / TIGHT, 1e-15)} if sv.method != "rk4"
             else {"dt": sv.dt / 10.0})
    budget = int(sv.max_steps)
    if used_steps:
        budget = max(budget, 10 * int(used_steps) + 1000)
    return avservo.with_overrides(cfg, {"solver": {**tight, "max_steps": budget}})


def quoted_runs(outs: Mapping[str, Any]) -> list[str]:
    """The completed study runs whose numbers the report quotes."""
    return [n for n, o in outs.items() if n.startswith(QUOTED_PREFIXES) and not o.failed and o.result is not None
            and len(o.result.t) > 1]


def tolerance_row(name: str, o: Any, tight: Any, window: float) -> dict[str, Any]:
    """A study run against its re-run at tightened tolerances, on the same output grid."""
    sv, tv = o.config.solver, tight.config.solver
    row: dict[str, Any] = {"name": name, "method": sv.method, "rtol": sv.rtol, "atol": sv.atol, "dt": sv.dt,
                           "tight_rtol": tv.rtol, "tight_atol": tv.atol, "tight_dt": tv.dt,
                           "duration_s": float(sv.duration), "completed": not tight.failed, "reason": tight.reason}
    r, q = o.result, tight.result
    if tight.failed or q is None or len(q.t) != len(r.t):
        return row
    t = np.asarray(r.t, dtype=float)
    w = min(window, 0.5 * float(t[-1]))
    last = t >= t[-1] - w
    ea, eb = np.asarray(r.e_c, dtype=float), np.asarray(q.e_c, dtype=float)
    na, nb = np.hypot(ea[:, 0], ea[:, 1]), np.hypot(eb[:, 0], eb[:, 1])
    ta, tb = np.asarray(r.tau, dtype=float), np.asarray(q.tau, dtype=float)
    rms_a = float(np.sqrt(np.mean(na[last] ** 2)))
    rms_b = float(np.sqrt(np.mean(nb[last] ** 2)))
    d_e = float(np.max(np.abs(ea - eb)))
    d_tau = float(np.max(np.abs(ta - tb)))
    peak_tau = float(np.max(np.abs(ta)))
    row.update({"window_s": w, "rms_last_px": rms_a, "rms_last_tight_px": rms_b, "max_abs_diff_e_c_px": d_e,
                "rel_diff_e_c": d_e / rms_a if rms_a > 0 else math.inf,
                "peak_e_c_px": float(np.max(na)), "peak_e_c_tight_px": float(np.max(nb)),
                "max_abs_diff_tau_Nm": d_tau, "rel_diff_tau": d_tau / peak_tau if peak_tau > 0 else math.inf})
    row["agrees"] = bool(row["rel_diff_e_c"] < REL_OK and row["rel_diff_tau"] < REL_OK)
    return row


# ---------------------------------------------------------------- gamma = 10 probe

def probe_steps(full: Any, part: Any, budget: int) -> Optional[dict[str, Any]]:
    """Time advanced per step over the first PROBE_FRACTION of the probe's step budget and over the rest."""
    if not (full.failed and part.failed and full.reason and "step budget" in full.reason
            and part.reason and "step budget" in part.reason):
        return None
    t_full, t_part = float(full.t_reached), float(part.t_reached)
    n_part = int(part.config.solver.max_steps)
    if not (math.isfinite(t_full) and math.isfinite(t_part)) or n_part >= budget:
        return None
    first, rest = t_part / n_part, (t_full - t_part) / (budget - n_part)
    return {"steps_first": n_part, "t_first_s": t_part, "per_step_first_s": first,
            "steps_rest": budget - n_part, "t_rest_s": t_full - t_part, "per_step_rest_s": rest,
            "shrinking": bool(rest < first)}


# ---------------------------------------------------------------- a_hat

def a_hat_drift(sig: Mapping[str, np.ndarray], a: np.ndarray, Gamma: np.ndarray, window: float,
                long_res: Any = None) -> dict[str, Any]:
    """Each a_hat_i against a_i, and each initial error's share of V_r(0) (Theorem 2's bound)."""
    t = np.asarray(sig["t"], dtype=float)
    ah = np.asarray(sig["a_hat"], dtype=float)
    a = np.asarray(a, dtype=float)
    G = np.asarray(Gamma, dtype=float)
    V0 = float(np.asarray(sig["V_r"], dtype=float)[0])
    at = ah - a[None, :]
    terms = 0.5 * at[0] ** 2 / G
    bound = np.sqrt(2.0 * G * V0)
    absat = np.abs(at)
    imax = np.argmax(absat, axis=0)
    after = absat[1:] if t.size > 1 else absat
    iafter = np.argmax(after, axis=0) + (1 if t.size > 1 else 0)
    last = t >= t[-1] - window
    i0 = int(np.argmax(last))
    span = float(t[-1] - t[i0])
    comps = []
    for i in range(a.size):
        c: dict[str, Any] = {
            "i": i + 1, "a": float(a[i]), "ratio_0": float(ah[0, i] / a[i]), "ratio_end": float(ah[-1, i] / a[i]),
            "ratio_min": float(np.min(ah[:, i]) / a[i]), "ratio_max": float(np.max(ah[:, i]) / a[i]),
            "abs_err_0": float(absat[0, i]), "max_abs_err": float(absat[imax[i], i]), "t_max_s": float(t[imax[i]]),
            "max_abs_err_after_0": float(absat[iafter[i], i]), "t_max_after_0_s": float(t[iafter[i]]),
            "bound": float(bound[i]), "share_of_V0": float(terms[i] / V0) if V0 > 0 else None,
            "ratio_rate_last_per_s": (float((ah[-1, i] - ah[i0, i]) / a[i] / span) if span > 0 else None)}
        c["drift"] = abs(c["ratio_end"] - c["ratio_0"])
        comps.append(c)
    out: dict[str, Any] = {"V_r0": V0, "a_tilde_part": float(terms.sum()), "sigma_part": V0 - float(terms.sum()),
                           "window_s": float(window), "components": comps}
    if long_res is not None and len(long_res.t) > 1:
        la = np.asarray(long_res.a_hat, dtype=float)
        out["long"] = {"t_end_s": float(np.asarray(long_res.t)[-1]),
                       "ratio_end": [float(x) for x in la[-1] / a],
                       "ratio_min": [float(x) for x in np.min(la, axis=0) / a],
                       "ratio_max": [float(x) for x in np.max(la, axis=0) / a],
                       "max_abs_err": [float(x) for x in np.max(np.abs(la - a[None, :]), axis=0)]}
    return out


# ---------------------------------------------------------------- all of it

def run_checks(cfg: Any, sig: Mapping[str, np.ndarray], outs: Optional[Mapping[str, Any]] = None,
               plan: Any = None, workers: Optional[int] = None) -> tuple[dict[str, Any], float]:
    """Run the check simulations in one batch; returns (numbers for metrics.json and the report, wall time)."""
    import avservo

    from avservo.reproduce.studies import outcome

    t0 = time.perf_counter()
    cfgs: dict[str, Any] = {}
    fp = fine_plan(cfg, sig)
    if fp is not None:
        try:
            cfgs["fine"] = fine_config(cfg, fp)
        except ValueError:  # a config the refined grid does not fit (e.g. too many samples)
            fp = None
    names: list[str] = []
    if outs is not None:
        names = quoted_runs(outs)
        for n in names:
            st = outs[n].stats
            cfgs[f"tight:{n}"] = tight_config(outs[n].config, (st.get("n_accepted") or 0) + (st.get("n_rejected") or 0))
        pr = outs.get("probe/dopri5")
        if pr is not None and plan is not None and pr.failed:
            budget = int(pr.config.solver.max_steps)
            cfgs["probe_part"] = avservo.with_overrides(
                pr.config, {"solver": {"max_steps": max(1, int(PROBE_FRACTION * budget))}})
    keys = list(cfgs)
    raw = avservo.simulate_many([cfgs[k] for k in keys], workers=workers) if keys else []
    got = {k: outcome(k, cfgs[k], r) for k, r in zip(keys, raw)}
    out: dict[str, Any] = {"fine_peaks": None, "tolerance": [], "probe_steps": None,
                           "tight_factor": TIGHT, "rel_ok": REL_OK}
    if fp is not None and "fine" in got:
        out["fine_peaks"] = fine_peaks(got["fine"].result, fp, sig)
    if outs is not None:
        window = float(plan.window) if plan is not None else 10.0
        out["tolerance"] = [tolerance_row(n, outs[n], got[f"tight:{n}"], window) for n in names]
        out["not_rechecked"] = [n for n in outs if n not in names and n != "tol/tight"]
        out["not_rechecked_stopped"] = [bool(outs[n].failed) for n in out["not_rechecked"]]
        if "probe_part" in got:
            pr = outs["probe/dopri5"]
            out["probe_steps"] = probe_steps(pr, got["probe_part"], int(pr.config.solver.max_steps))
    return out, time.perf_counter() - t0
