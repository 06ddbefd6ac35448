"""Metrics of a closed-loop run, computed from plain arrays.

Everything here is a pure function of numpy arrays (a ``Result.signals`` dict, or the same arrays
read back from ``signals.npz`` / ``signals.csv``), so the CLI and the tests compute the same numbers.
|e_c| is the Euclidean norm of the 2-vector e_c in pixels; times are sample times of the output grid.
"""
from __future__ import annotations

import functools
import math
from os import PathLike
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

Signals = Mapping[str, np.ndarray]

# Order in which signals are written to CSV/npz (keys missing from a run are skipped).
SIGNAL_ORDER = ("t", "q", "qdot", "y", "y_c", "y_cd", "e_c", "r", "tau", "v", "sigma",
                "theta_1", "theta_2", "a_hat", "V_r", "x_r", "omega_f")


def err_norm(e_c: np.ndarray) -> NDArray[np.float64]:
    """|e_c| per sample (Euclidean norm over the two image coordinates)."""
    e = np.asarray(e_c, dtype=float)
    n: NDArray[np.float64] = np.sqrt(np.sum(e * e, axis=1)) if e.ndim == 2 else np.abs(e)
    return n


def rms(x: np.ndarray) -> float:
    """Root mean square of ``x`` (NaN for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def window_stats(t: np.ndarray, e: np.ndarray, window: float) -> list[dict[str, float]]:
    """rms and max of e over [k W, (k+1) W); the last window is closed and may be shorter."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.size == 0:
        return []
    t_end = float(t[-1])
    n = max(1, int(math.ceil((t_end - t[0]) / window - 1e-9)))
    out = []
    for k in range(n):
        t0 = float(t[0]) + k * window
        t1 = min(t0 + window, t_end)
        m = (t >= t0) & ((t < t1) if k < n - 1 else (t <= t1))
        if not np.any(m):
            continue
        out.append({"t0": t0, "t1": t1, "rms": rms(e[m]), "max": float(np.max(e[m]))})
    return out


def last_window_mask(t: np.ndarray, window: float) -> NDArray[np.bool_]:
    """True at the samples of the last ``window`` seconds of ``t``."""
    t = np.asarray(t, dtype=float)
    m: NDArray[np.bool_] = t >= t[-1] - window
    return m


def time_below(t: np.ndarray, e: np.ndarray, threshold: float) -> Optional[float]:
    """Earliest sample time after which e stays below threshold until the end; None if never."""
    t = np.asarray(t, dtype=float)
    above = np.nonzero(np.asarray(e, dtype=float) >= threshold)[0]
    if above.size == 0:
        return float(t[0])
    i = int(above[-1]) + 1
    return float(t[i]) if i < t.size else None


def first_time_below(t: np.ndarray, e: np.ndarray, threshold: float, after: float = 0.0) -> Optional[float]:
    """First sample time >= after at which e < threshold; None if never."""
    t = np.asarray(t, dtype=float)
    idx = np.nonzero((t >= after) & (np.asarray(e, dtype=float) < threshold))[0]
    return float(t[idx[0]]) if idx.size else None


def peak_abs(x: np.ndarray) -> list[float]:
    """max |x| per column (or a one-element list for 1-D x)."""
    x = np.abs(np.asarray(x, dtype=float))
    if x.size == 0:
        return []
    return [float(v) for v in (x.max(axis=0) if x.ndim == 2 else [x.max()])]


def theta_family(K_p: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    """Matching parameters: theta_1* = [K_p^{-1}[0] + u K_p^{-1}[1], -u], theta_2* = K_p^{-1}[1]."""
    Ki = np.linalg.inv(np.asarray(K_p, dtype=float))
    return np.concatenate([Ki[0] + u * Ki[1], [-u]]), Ki[1].copy()


def theta_errors(theta_1: np.ndarray, theta_2: np.ndarray, K_p: np.ndarray, u_sdu: float) -> dict[str, Any]:
    """Distance of the final theta from the matching family (pitfalls item 6).

    u_closest = -theta_1[2] picks the member of the family that agrees in the third coordinate;
    u_sdu is the member given by the SDU factorization used (U[0, 1]).
    err_theta_1_* are over entries 1-2 (m/px); diff_theta_1_3_* is entry 3 (dimensionless).
    """
    th1 = np.asarray(theta_1, dtype=float)
    th2 = np.asarray(theta_2, dtype=float)
    u_close = float(-th1[2])
    t1c, t2s = theta_family(K_p, u_close)
    t1s, _ = theta_family(K_p, u_sdu)
    e2 = float(np.linalg.norm(th2 - t2s))
    # entries 1-2 of theta_1 are m/px, entry 3 is dimensionless: never mix them in one norm
    e1c = float(np.linalg.norm(th1[:2] - t1c[:2]))
    e1s = float(np.linalg.norm(th1[:2] - t1s[:2]))
    return {
        "theta_1": th1.tolist(), "theta_2": th2.tolist(),
        "u_closest": u_close, "u_sdu": float(u_sdu),
        "theta_1_star_closest": t1c.tolist(), "theta_1_star_sdu": t1s.tolist(), "theta_2_star": t2s.tolist(),
        "err_theta_1_closest": e1c, "err_theta_1_sdu": e1s, "err_theta_2": e2,
        "diff_theta_1_3_closest": float(th1[2] - t1c[2]), "diff_theta_1_3_sdu": float(th1[2] - t1s[2]),
        "rel_err_theta_1_closest": e1c / float(np.linalg.norm(t1c[:2])),
        "rel_err_theta_2": e2 / float(np.linalg.norm(t2s)),
    }


def lyapunov_stats(t: np.ndarray, V: np.ndarray) -> dict[str, float]:
    """Range of V_r of eq. (11) and its largest rise between successive samples (Theorem 2: dV_r/dt <= 0)."""
    V = np.asarray(V, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):  # inf - inf in a run whose V_r overflowed: NaN, ignored by max
        d = np.diff(V)
    rise = float(max(0.0, d.max())) if d.size else 0.0
    return {"initial": float(V[0]), "final": float(V[-1]), "min": float(V.min()), "max": float(V.max()),
            "max_rise": rise, "max_rise_rel": rise / float(V.max()) if V.max() > 0 else 0.0}


def a_tilde_bound(a_hat: np.ndarray, a: np.ndarray, Gamma: np.ndarray, V0: float) -> dict[str, Any]:
    """Theorem 2: V_r non-increasing gives |a_hat_i - a_i| <= sqrt(2 Gamma_i V_r(0)) along the run."""
    at = np.abs(np.asarray(a_hat, dtype=float) - np.asarray(a, dtype=float)[None, :])
    bound = np.sqrt(2.0 * np.asarray(Gamma, dtype=float) * float(V0))
    mx = at.max(axis=0)
    return {"max_abs_a_tilde": mx.tolist(), "bound": bound.tolist(), "holds": bool(np.all(mx <= bound * (1 + 1e-9)))}


def workspace_check(y_cd: np.ndarray, y_c0: np.ndarray, K_p: np.ndarray, l1: float, l2: float) -> dict[str, Any]:
    """Reachability of the desired path: y_m = K_p^{-1}(y_cd - y_c0) inside |l1-l2| < |y_m| < l1+l2.

    Also the |sin q2| the arm would need to sit exactly on y_m (law of cosines), a lower bound on the
    distance of the desired path from the Jacobian singularity q2 = 0, pi (assumption A2).
    """
    Ki = np.linalg.inv(np.asarray(K_p, dtype=float))
    y_m = (np.asarray(y_cd, dtype=float) - np.asarray(y_c0, dtype=float)) @ Ki.T
    rad = np.sqrt(np.sum(y_m * y_m, axis=1))
    inner, outer = abs(l1 - l2), l1 + l2
    c2 = np.clip((rad**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    s2 = np.sqrt(1.0 - c2 * c2)
    return {"radius_min_m": float(rad.min()), "radius_max_m": float(rad.max()), "inner_m": inner, "outer_m": outer,
            "reachable": bool(rad.min() > inner and rad.max() < outer), "desired_min_abs_sin_q2": float(s2.min())}


def early_peaks(sig: Signals, horizon: float = 1.0) -> dict[str, float]:
    """Peaks of |e_c|, |tau| and |v| (norms over components) over t in [0, horizon]."""
    t = np.asarray(sig["t"], dtype=float)
    m = t <= horizon + 1e-12
    return {"horizon_s": float(min(horizon, t[-1])),
            "e_c_px": float(err_norm(sig["e_c"][m]).max()),
            "tau_Nm": float(err_norm(sig["tau"][m]).max()),
            "v_m_s2": float(err_norm(sig["v"][m]).max())}


def signal_bounds(sig: Signals, window: float) -> dict[str, dict[str, float]]:
    """sup |x| over the run and over the last window, per signal (evidence of boundedness)."""
    t = np.asarray(sig["t"], dtype=float)
    m = last_window_mask(t, window)
    out = {}
    for k in ordered_keys(sig):
        if k == "t":
            continue
        x = np.abs(np.asarray(sig[k], dtype=float))
        out[k] = {"sup": float(x.max()), "sup_last": float(x[m].max())}
    return out


def summarize(sig: Signals, *, K_p: np.ndarray, u_sdu: float, window: float = 10.0,
              thresholds: Sequence[float] = (1.0, 0.1)) -> dict[str, Any]:
    """All headline metrics of one run (the table printed by `avservo reproduce` and metrics.json)."""
    t = np.asarray(sig["t"], dtype=float)
    e = err_norm(sig["e_c"])
    last = last_window_mask(t, window)
    out: dict[str, Any] = {
        "t_end_s": float(t[-1]), "n_samples": int(t.size), "window_s": float(window),
        "windows": window_stats(t, e, window),
        "rms_e_c_last_px": rms(e[last]), "max_e_c_last_px": float(e[last].max()),
        "max_e_c_px": float(e.max()), "final_e_c_px": float(e[-1]),
        "time_below_px": {f"{thr:g}": time_below(t, e, thr) for thr in thresholds},
        "peak_tau_Nm": peak_abs(sig["tau"]),
        "peak_v_m_s2": peak_abs(sig["v"]),
        "theta": theta_errors(sig["theta_1"][-1], sig["theta_2"][-1], K_p, u_sdu),
        "V_r": lyapunov_stats(t, sig["V_r"]),
        "min_abs_sin_q2": float(np.abs(np.sin(np.asarray(sig["q"], dtype=float)[:, 1])).min()),
    }
    return out


def ordered_keys(sig: Signals) -> list[str]:
    """Signal names in SIGNAL_ORDER first, then any others in their given order."""
    return [k for k in SIGNAL_ORDER if k in sig] + [k for k in sig if k not in SIGNAL_ORDER]


def flatten_columns(sig: Signals) -> tuple[list[str], np.ndarray]:
    """Column names (x_1, x_2, ... for vector signals) and the matrix written to signals.csv."""
    names, cols = [], []
    for k in ordered_keys(sig):
        x = np.asarray(sig[k], dtype=float)
        if x.ndim == 1:
            names.append(k)
            cols.append(x[:, None])
        else:
            names.extend(f"{k}_{j + 1}" for j in range(x.shape[1]))
            cols.append(x)
    return names, np.hstack(cols)


def columns_to_signals(names: Sequence[str], data: np.ndarray) -> dict[str, np.ndarray]:
    """Inverse of flatten_columns: 'x_1', 'x_2' -> x (N, 2); a name without a numeric suffix -> (N,)."""
    data = np.atleast_2d(np.asarray(data, dtype=float))
    groups: dict[str, list[int]] = {}
    for j, n in enumerate(names):
        base, _, idx = n.rpartition("_")
        groups.setdefault(base if (base and idx.isdigit()) else n, []).append(j)
    out = {}
    for k, js in groups.items():
        out[k] = data[:, js[0]].copy() if (len(js) == 1 and names[js[0]] == k) else data[:, js].copy()
    return out


def load_csv(path: str | PathLike[str]) -> dict[str, np.ndarray]:
    """The signals of a signals.csv (or a gzip-compressed signals.csv.gz) written by a command, by name (the
    inverse of [`flatten_columns()`][avservo.metrics.flatten_columns])."""
    import gzip
    with (gzip.open(path, "rt", encoding="utf-8") if str(path).endswith(".gz") else
          open(path, encoding="utf-8")) as fh:
        names = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return columns_to_signals(names, data)


def json_safe(x: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats for json.dump (NaN/inf -> None)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


# ---------------------------------------------------------------- statistics over seeds
def t_interval(x: Sequence[float], level: float = 0.95) -> tuple[Optional[float], Optional[float], Optional[float]]:
    """Mean and the two-sided t-interval of the mean; (mean, None, None) for a single value. The quantile
    is [`t_quantile_two_sided()`][avservo.metrics.t_quantile_two_sided] (no scipy at run time)."""
    a = np.asarray([v for v in x if v is not None], dtype=float)
    if a.size == 0:
        return None, None, None
    m = float(a.mean())
    if a.size < 2:
        return m, None, None
    half = float(t_quantile_two_sided(level, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size))
    return m, m - half, m + half


def _t_central(theta: float, df: int) -> float:
    """P(|T| <= sqrt(df) tan(theta)) for Student's t with an integer df >= 1 (Abramowitz and Stegun
    26.7.3-4: finite sums in cos(theta))."""
    s, c = math.sin(theta), math.cos(theta)
    c2 = c * c
    if df % 2:  # odd
        term, acc = c, (c if df > 1 else 0.0)
        for k in range(3, df - 1, 2):
            term *= c2 * (k - 1) / k
            acc += term
        return 2.0 / math.pi * (theta + s * acc)
    term, acc = 1.0, 1.0
    for k in range(2, df - 1, 2):
        term *= c2 * (k - 1) / k
        acc += term
    return s * acc


@functools.lru_cache(maxsize=256)
def t_quantile_two_sided(level: float, df: int) -> float:
    """t with P(|T| <= t) = level for Student's t with df degrees of freedom (an integer >= 1), i.e.
    the quantile at 0.5 + level/2; bisection on theta = atan(t / sqrt(df)) (relative error below 1e-14
    at level 0.95, about 1e-13 at 0.999)."""
    if not (0.0 < level < 1.0) or int(df) != df or df < 1:
        raise ValueError(f"level = {level!r} must be in (0, 1) and df = {df!r} an integer >= 1")
    df = int(df)
    lo, hi = 0.0, math.pi / 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if _t_central(mid, df) < level:
            lo = mid
        else:
            hi = mid
    return math.sqrt(df) * math.tan(0.5 * (lo + hi))
