"""Figures of the reproduction (matplotlib Figure objects with the Agg canvas; no pyplot, and
the global backend is left alone). Style and saving: `avservo.output.figstyle`.
"""
# long: every figure of the reproduction report, one function each, sharing the log-scale helpers
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

from avservo._extras import need as _need
_need("matplotlib", "avservo.figures")
import matplotlib  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402
from avservo import metrics as M  # noqa: E402
if TYPE_CHECKING:
    from matplotlib.axes import Axes
from avservo.output.figstyle import GREY, RC, c, new_figure, finish, legend_below, plain_log_y, positive_range, rms_series


FIG_TITLES = {
    "fig2_tracking_error": "Fig. 2 - image tracking errors e_c1, e_c2",
    "fig3_image_trajectory": "Fig. 3 - camera-plane trajectories y_c against y_cd",
    "fig4_torques": "Fig. 4 - control torques tau_1, tau_2",
    "fig5_theta": "theta_1, theta_2 against the matching family theta∗",
    "fig6_a_hat": "robot parameter estimates a_hat against a",
    "fig7_lyapunov": "V_r of eq. (11)",
}


def _log_floor(x: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    out: np.ndarray = np.maximum(np.asarray(x, dtype=float), floor)
    return out


def log_zero_start(t: np.ndarray, y: np.ndarray) -> Optional[float]:
    """For a log axis: the time of the first sample after the leading exact zeros of y (e_c(0) = 0 exactly when
    the arm starts on y_cd(0)); None when y(t_0) is not zero (or y is zero throughout)."""
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    if not y.size or y[0] != 0.0:
        return None
    nz = np.nonzero(y != 0.0)[0]
    return float(t[nz[0]]) if nz.size else None


def _log_series(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, Optional[float]]:
    """(t, y) for a log axis: drawn from the first nonzero sample, other non-positive values masked (a gap,
    not a plunge to a floor); and the time of the first sample drawn when leading zeros were dropped."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    t1 = log_zero_start(t, y)
    if t1 is not None:
        k = int(np.searchsorted(t, t1))
        t, y = t[k:], y[k:]
    return t, np.where(y > 0, y, np.nan), t1


def zero_start_label(t1: Optional[float], what: str = "e_c") -> str:
    """Legend suffix of a log curve drawn from its first nonzero sample."""
    return "" if t1 is None else f" (from $t$ = {t1:g} s: ${what}(0) = 0$)"


def zero_start_caption(t1: Optional[float], what: str = "|e_c|") -> str:
    """Caption sentence for the same (empty when the curve starts at a nonzero value)."""
    if t1 is None:
        return ""
    return (f"; the log plot of {what} starts at its first nonzero sample, t = {t1:g} s: {what} = 0 exactly at "
            "t = 0 (the arm starts on the desired image point), which a log scale cannot show")


def _zoom_start(t: np.ndarray, frac: float = 0.05, min_s: float = 1.0) -> float:
    """Start of a 'after the first transient' view."""
    return float(min(max(min_s, frac * t[-1]), 0.5 * t[-1]))


def _log_ylim(ax: Axes, x: np.ndarray, t: np.ndarray, decades: float = 7.0) -> None:
    """Log limits from the positive samples, at most ``decades`` below the peak (the log curves start at their
    first nonzero sample, so their start stays inside the axes unless it is that far below the peak)."""
    x = np.asarray(x, dtype=float)
    m = np.isfinite(x) & (x > 0)
    if not np.any(m):
        return
    hi = float(np.nanmax(x[np.isfinite(x)]))
    lo = max(float(x[m].min()), hi * 10.0 ** (-decades))
    ax.set_ylim(lo / 2.0, hi * 2.0)


def fig_tracking_error(sig: Mapping[str, np.ndarray], thresholds: Sequence[float] = (1.0, 0.1)) -> Figure:
    """Fig. 2: e_c1, e_c2 against t (whole run, after the first transient) and |e_c| on a log scale."""
    t, e = sig["t"], sig["e_c"]
    z0 = _zoom_start(t)
    fig, axs = new_figure(3, 1, size=(7.4, 7.6))
    a0, a1, a2 = axs[:, 0]
    with matplotlib.rc_context(RC):
        for ax in (a0, a1):
            ax.plot(t, e[:, 0], color=c(1), label="$e_{c1}$")
            ax.plot(t, e[:, 1], color=c(2), label="$e_{c2}$")
        m = t >= z0
        a1.set_xlim(z0, t[-1])
        if np.any(m):
            lim = float(np.nanmax(np.abs(e[m])))
            if np.isfinite(lim) and lim > 0:
                a1.set_ylim(-1.1 * lim, 1.1 * lim)
        n = M.err_norm(e)
        tl, nl, t1 = _log_series(t, n)
        a2.semilogy(tl, nl, color="k", lw=1.1, label="$|e_c|$" + zero_start_label(t1))
        for thr, ls in zip(thresholds, (":", "-.")):
            a2.axhline(thr, color=GREY, ls=ls, lw=1.0, label=f"{thr:g} px")
        _log_ylim(a2, n, t)
    finish(a0, ylabel="$e_c$ [px]", title="Image tracking errors $e_c = y_c - y_{cd}$ (whole run)", loc="upper right")
    finish(a1, ylabel="$e_c$ [px]", title=f"after the first transient (t > {z0:g} s)", loc="upper right", ncol=2)
    finish(a2, xlabel="t [s]", ylabel="$|e_c|$ [px] (log)", title="norm of the error, log scale", loc="upper right",
            ncol=3)
    return fig


def fig_image_trajectory(sig: Mapping[str, np.ndarray], first: float = 10.0) -> Figure:
    """Fig. 3: y_c against y_cd in the image plane, and both coordinates against t over the first seconds."""
    t, yc, yd = sig["t"], sig["y_c"], sig["y_cd"]
    fig, axs = new_figure(1, 2, size=(10.5, 4.5))
    a0, a1 = axs[0, 0], axs[0, 1]
    with matplotlib.rc_context(RC):
        a0.plot(yc[:, 0], yc[:, 1], color=c(3), lw=1.8, alpha=0.9, label="$y_c$ (end effector)", zorder=2)
        a0.plot(yd[:, 0], yd[:, 1], color="k", ls="--", lw=1.0, label="$y_{cd}$ (desired)", zorder=3)
        a0.plot(yc[0, 0], yc[0, 1], "o", color="k", ms=5, label="start", zorder=4)
        a0.set_aspect("equal", adjustable="datalim")
        T1 = min(first, float(t[-1]))
        m = t <= T1 + 1e-12
        for i in (1, 2):
            a1.plot(t[m], yc[m, i - 1], color=c(i), lw=1.6, label=f"$y_{{c{i}}}$")
            a1.plot(t[m], yd[m, i - 1], color=c(i), ls="--", lw=1.0, alpha=0.9,
                    label=f"$y_{{cd{i}}}$")
    finish(a0, xlabel="$y_{c1}$ [px]", ylabel="$y_{c2}$ [px]", title="Camera plane (whole run)")
    finish(a1, xlabel="t [s]", ylabel="image coordinate [px]", title=f"Coordinates, first {T1:g} s",
            loc="upper right", ncol=2)
    return fig


def fig_torques(sig: Mapping[str, np.ndarray], first: float = 2.0) -> Figure:
    """Fig. 4: tau_1, tau_2 over the first seconds and over the rest of the run."""
    t, tau = sig["t"], sig["tau"]
    z0 = _zoom_start(t)
    T1 = min(first, float(t[-1]))
    fig, axs = new_figure(2, 1, size=(7.4, 5.8))
    with matplotlib.rc_context(RC):
        for ax in axs[:, 0]:
            for i in (1, 2):
                ax.plot(t, tau[:, i - 1], color=c(i), label=f"$\\tau_{i}$")
        axs[0, 0].set_xlim(0.0, T1)
        m = t >= z0
        axs[1, 0].set_xlim(z0, t[-1])
        if np.any(m):
            lo, hi = float(np.nanmin(tau[m])), float(np.nanmax(tau[m]))
            pad = 0.08 * max(hi - lo, 1e-9)
            axs[1, 0].set_ylim(lo - pad, hi + pad)
    finish(axs[0, 0], ylabel="torque [N m]", title=f"Control torques, first {T1:g} s", loc="upper right")
    finish(axs[1, 0], xlabel="t [s]", ylabel="torque [N m]", title=f"t > {z0:g} s (colours as above)", legend=False)
    return fig


def fig_theta(sig: Mapping[str, np.ndarray], K_p: np.ndarray, u_sdu: float) -> Figure:
    """theta_2 against theta_2* = K_p^{-1}[1]; theta_1 against the family member closest at the end.

    The SDU member of the family is drawn dotted when it lies within the plotted range.
    """
    t, th1, th2 = sig["t"], sig["theta_1"], sig["theta_2"]
    u_end = float(-th1[-1, 2])
    t1c, t2s = M.theta_family(K_p, u_end)
    t1s, _ = M.theta_family(K_p, u_sdu)
    fig, axs = new_figure(2, 1, size=(7.2, 6.2), sharex=True)
    a0, a1 = axs[0, 0], axs[1, 0]
    # entries 1-2 are m/px, entry 3 is dimensionless: entry 3 on its own right-hand axis
    with matplotlib.rc_context(RC):
        a0r = a0.twinx()

    def _rng(x: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
        lo, hi = min(float(np.nanmin(x)), float(np.min(ref))), max(float(np.nanmax(x)), float(np.max(ref)))
        return lo, hi, 0.1 * max(hi - lo, 1e-12)

    lo, hi, pad = _rng(th1[:, :2], t1c[:2])
    lo3, hi3, pad3 = _rng(th1[:, 2], t1c[2:])
    sdu_in = bool(np.all((t1s[:2] >= lo - 3 * pad) & (t1s[:2] <= hi + 3 * pad))
                  and lo3 - 3 * pad3 <= t1s[2] <= hi3 + 3 * pad3)
    with matplotlib.rc_context(RC):
        for i in (1, 2, 3):
            ax = a0 if i < 3 else a0r
            ax.plot(t, th1[:, i - 1], color=c(i), label=f"$\\theta_{{1,{i}}}$" + (" (right)" if i == 3 else ""))
            ax.axhline(t1c[i - 1], color=c(i), ls="--", lw=1.1, label=f"$\\theta^*_{{1,{i}}}$")
            if sdu_in:
                ax.axhline(t1s[i - 1], color=c(i), ls=":", lw=1.0, label=f"SDU $\\theta^*_{{1,{i}}}$")
        a0.set_ylim(lo - pad, hi + pad)
        a0r.set_ylim(lo3 - pad3, hi3 + pad3)
        a0r.set_ylabel("$\\theta_{1,3}$ [-] (dimensionless)", color=c(3))
        h0, l0 = a0.get_legend_handles_labels()
        h3, l3 = a0r.get_legend_handles_labels()
        for i in (1, 2):
            a1.plot(t, th2[:, i - 1], color=c(i), label=f"$\\theta_{{2,{i}}}$")
            a1.axhline(t2s[i - 1], color=c(i), ls="--", lw=1.1, label=f"$\\theta^*_{{2,{i}}}$")
    sdu_note = "; dotted: SDU member" if sdu_in else ""
    finish(a0, ylabel="$\\theta_{1,1}, \\theta_{1,2}$ [m/px]", title=f"$\\theta_1$; dashed: $\\theta_1^*(u)$ with $u=-\\theta_{{1,3}}(t_{{end}})$"
            f" = {u_end:.3g}{sdu_note}", legend=False)
    with matplotlib.rc_context(RC):
        a0.legend(h0 + h3, l0 + l3, loc="upper right", fontsize=RC["legend.fontsize"], framealpha=0.85, ncol=3)
    finish(a1, xlabel="t [s]", ylabel="$\\theta_2$ [m/px]", title="$\\theta_2$; dashed: $\\theta_2^*$ = row 2 of $K_p^{-1}$",
            loc="upper right", ncol=2)
    return fig


def fig_a_hat(sig: Mapping[str, np.ndarray], a: np.ndarray) -> Figure:
    """a_hat_i / a_i against t; the true values are the dashed line at 1."""
    t, ah = sig["t"], sig["a_hat"]
    a = np.asarray(a, dtype=float)
    fig, axs = new_figure(1, 1, size=(7.2, 4.0))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        for i in range(1, ah.shape[1] + 1):
            ax.plot(t, ah[:, i - 1] / a[i - 1], color=c(i), label=f"$\\hat a_{i}/a_{i}$  ($a_{i}$={a[i - 1]:.4g})")
        ax.axhline(1.0, color="k", ls="--", lw=1.1, label="true value")
    finish(ax, xlabel="t [s]", ylabel="$\\hat a_i / a_i$ [-]", title="Robot parameter estimates (ratio to the truth)",
            loc="best")
    return fig


def fig_lyapunov(sig: Mapping[str, np.ndarray]) -> Figure:
    """V_r of eq. (11) against t (log scale)."""
    t, V = sig["t"], np.asarray(sig["V_r"], dtype=float)
    fig, axs = new_figure(1, 1, size=(7.2, 3.8))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        if np.all(V > 0) and V.max() > 10 * V.min():
            ax.semilogy(t, V, color="k", label="$V_r$")
        else:
            ax.plot(t, V, color="k", label="$V_r$")
    finish(ax, xlabel="t [s]", ylabel="$V_r$ [J]",
            title="$V_r = \\frac{1}{2}\\sigma^T M \\sigma + \\frac{1}{2}\\tilde a^T \\Gamma^{-1} \\tilde a$ (eq. 11, joint space)")
    return fig


def fig_filters(res_zero: Any, res_ss: Any, horizon: float, stopped: Optional[Mapping[str, str]] = None) -> Figure:
    """First-second transient of |e_c|, |tau|, |v| for the two filter starts; x marks a run that stopped. A curve
    that is exactly 0 at t = 0 starts at its first nonzero sample (said in the panel's title)."""
    fig, axs = new_figure(1, 3, size=(11.5, 4.3))
    styles = {"zero": dict(color=c(4), ls="-"), "steady_state": dict(color=c(1), ls="-")}
    stopped = stopped or {}
    keys = (("e_c", "e_c", "$|e_c|$", "px"), ("tau", "\\tau", "$|\\tau|$", "N m"), ("v", "v", "$|v|$", "m/s$^2$"))
    starts: dict[str, list[float]] = {k[0]: [] for k in keys}
    runs = [(n, r) for n, r in (("zero", res_zero), ("steady_state", res_ss)) if r is not None and len(r.t)]
    with matplotlib.rc_context(RC):
        for name, r in runs:
            t = np.asarray(r.t)
            m = t <= horizon + 1e-12
            lab = f'filters = "{name}"' + (" (stopped: x)" if name in stopped else "")
            for ax, (key, _, _, _) in zip(axs[0], keys):
                y = M.err_norm(np.asarray(r[key])[m])
                tl, yl, t1 = _log_series(t[m], y)
                if t1 is not None:
                    starts[key].append(t1)
                ax.semilogy(tl, yl, label=lab, **styles[name])
                if name in stopped and y.size and y[-1] > 0:
                    ax.plot(t[m][-1], y[-1], "x", color=styles[name]["color"], ms=9, mew=2)
        for ax, (key, _, _, _) in zip(axs[0], keys):
            ys = [M.err_norm(np.asarray(r[key])[np.asarray(r.t) <= horizon + 1e-12]) for _, r in runs]
            if ys:
                _log_ylim(ax, np.concatenate(ys), np.zeros(1), decades=6)
    for ax, (key, sym, lab, unit) in zip(axs[0], keys):
        t1 = max(starts[key]) if starts[key] else None
        finish(ax, xlabel="t [s]", ylabel=f"{lab} [{unit}] (log)",
                title=f"{lab}, first {horizon:g} s" + ("" if t1 is None else f"\n(from $t$ = {t1:g} s: ${sym}(0) = 0$)"),
                legend=False)
    with matplotlib.rc_context(RC):
        h, lb = axs[0, 0].get_legend_handles_labels()
        if h:
            fig.legend(h, lb, loc="outside lower center", ncol=len(h), fontsize=RC["legend.fontsize"],
                       framealpha=0.85)
    if stopped:
        fig.suptitle("x: run stopped - " + "; ".join(f'"{k}": {v}' for k, v in stopped.items()), fontsize=9)
    return fig


def _math_num(v: float) -> str:
    """A tick value in math text: plain digits, or a power of ten."""
    if v == 0:
        return "$0$"
    k = math.floor(math.log10(abs(v)) + 1e-9)
    if -3 <= k <= 3:
        return f"${v:g}$"
    m = v / 10.0 ** k
    if abs(m - round(m)) < 1e-9 and round(abs(m)) == 1:
        return f"${'-' if m < 0 else ''}10^{{{k}}}$"
    return f"${m:.3g} \\times 10^{{{k}}}$"


def _math_log_axis(ax: Axes, axis: str = "y", lo: Optional[float] = None, hi: Optional[float] = None) -> None:
    """A log axis with every tick label in math text: decades as 10^k when the range spans 3 decades or more,
    else 1, 2, 5 per decade as plain numbers."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    a = ax.yaxis if axis == "y" else ax.xaxis
    if lo is None or hi is None:
        lo, hi = (ax.get_ylim() if axis == "y" else ax.get_xlim())
    wide = lo > 0 and hi / lo >= 1e3
    a.set_major_locator(LogLocator(base=10.0, subs=(1.0,) if wide else (1.0, 2.0, 5.0)))
    a.set_major_formatter(FuncFormatter(lambda v, _: f"$10^{{{int(round(math.log10(v)))}}}$" if wide and v > 0
                                        else _math_num(v)))
    a.set_minor_formatter(NullFormatter())


# long: four panels that share the sweep's rows and the marks of runs that stopped early
def fig_gamma_sweep(rows: Sequence[Mapping[str, Any]], chosen: Optional[float] = None, window: float = 10.0,
                    duration: Optional[float] = None) -> Figure:
    """Against gamma: rms |e_c| in the last window, peak |e_c|, time to stay below 1 px, and solver cost.

    The same marks in every panel: a completed run is a blue dot; a run that stopped early is red, an x at its
    value where the value exists up to the stop (peak |e_c|, RHS evaluations per simulated second) and a hollow
    square at the top of the panel where it has none (rms over the last window, settling time, or no output
    sample after t = 0); a completed run that never stays below 1 px is an orange triangle at the top. One
    legend for the figure names the stop reason(s) from the rows."""
    from matplotlib.lines import Line2D
    from matplotlib.transforms import blended_transform_factory

    from avservo.output.numbers import stop_kind

    g = np.array([r["gamma"] for r in rows], dtype=float)
    ok = np.array([bool(r["completed"]) for r in rows])
    n_out = np.array([np.inf if r.get("n_output_samples") is None else float(r["n_output_samples"]) for r in rows])

    def col(k: str) -> np.ndarray:
        return np.array([np.nan if r.get(k) is None else float(r[k]) for r in rows])

    kinds = list(dict.fromkeys(stop_kind(r.get("reason")) for r in rows if not r["completed"]))
    why = kinds[0] if len(kinds) == 1 else "reasons in the table"
    fig, axs = new_figure(2, 2, size=(10.5, 7.6))
    specs = ((axs[0, 0], "rms_e_c_last_px", f"rms $|e_c|$ over the last {window:g} s [px]", True),
             (axs[0, 1], "max_e_c_px", "peak $|e_c|$ [px]", True),
             (axs[1, 0], "time_below_1px_s", "$|e_c|$ stays below 1 px after [s]", False),
             (axs[1, 1], "rhs_per_sim_s", "RHS evaluations per simulated second", True))
    top = 0.93
    s_ok: dict[str, Any] = dict(marker="o", ls="-", color=c(1), ms=5)
    s_val: dict[str, Any] = dict(marker="x", ls="none", color=c(4), ms=8, mew=2)
    s_none: dict[str, Any] = dict(marker="s", ls="none", mfc="none", color=c(4), ms=8, mew=1.8)
    s_never: dict[str, Any] = dict(marker="^", ls="none", color=c(2), ms=7)
    used: set[str] = set()
    with matplotlib.rc_context(RC):
        for ax, k, lab, logy in specs:
            y = col(k)
            tr = blended_transform_factory(ax.transData, ax.transAxes)
            good = ok & np.isfinite(y) & ((y > 0) if logy else True)
            ax.plot(g[good], y[good], **s_ok)
            used.add("ok")
            has = np.isfinite(y) & ((y > 0) if logy else True)
            if k == "max_e_c_px":
                has &= n_out > 1  # a run stopped before its first output sample after t = 0 has no peak
            val = ~ok & has
            none = ~ok & ~has
            if np.any(val):
                ax.plot(g[val], y[val], **s_val)
                used.add("val")
            if np.any(none):
                ax.plot(g[none], np.full(int(none.sum()), top), transform=tr, **s_none)
                used.add("none")
            never = ok & ~np.isfinite(y)
            if np.any(never):
                ax.plot(g[never], np.full(int(never.sum()), top), transform=tr, **s_never)
                used.add("never")
            if chosen is not None:
                ax.axvline(chosen, color=GREY, ls="--", lw=1.0)
                used.add("chosen")
            ax.set_xscale("log")
            if logy:
                ax.set_yscale("log")
                fin = y[has]
                if fin.size:
                    lo, hi = float(fin.min()), float(fin.max())
                    ax.set_ylim(lo / 1.6, hi * 3.0)  # room at the top for the marks without a value
                    _math_log_axis(ax, "y", lo, hi)
            else:
                from matplotlib.ticker import FuncFormatter
                if duration:
                    ax.set_ylim(0.0, 1.12 * duration)
                ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: _math_num(v)))
            _math_log_axis(ax, "x", float(g.min()), float(g.max()))
            finish(ax, xlabel="$\\gamma_1 = \\gamma_2$", ylabel=lab, legend=False)
        handles = {"ok": (Line2D([], [], **s_ok), "completed run"),
                   "val": (Line2D([], [], **s_val), f"stopped early ({why}): value up to the stop"),
                   "none": (Line2D([], [], **s_none), f"stopped early ({why}): no value (at the top)"),
                   "never": (Line2D([], [], **s_never), "completed, never stays below 1 px (at the top)"),
                   "chosen": (Line2D([], [], color=GREY, ls="--", lw=1.0),
                              f"default $\\gamma$ = {_math_num(chosen)}" if chosen is not None else "")}
        hs = [handles[k] for k in ("ok", "val", "none", "never", "chosen") if k in used]
        fig.legend([h for h, _ in hs], [t for _, t in hs], loc="outside lower center", ncol=2,
                   fontsize=RC["legend.fontsize"], framealpha=0.85)
        fig.suptitle(f"$\\gamma$ sweep: {duration:g} s per run, every other setting as in the main run"
                     if duration else "$\\gamma$ sweep", fontsize=10.5)
    return fig


def fig_compare(a: Any, b: Any, label_a: str, label_b: str, title: str,
                stopped: Optional[Mapping[str, Optional[str]]] = None) -> Figure:
    """|e_c| of two runs on a log scale; stopped = {label: why} marks a run that stopped early with x."""
    fig, axs = new_figure(1, 1, size=(7.4, 3.9))
    ax = axs[0, 0]
    stopped = stopped or {}
    es, ts = [], []
    starts: list[float] = []
    with matplotlib.rc_context(RC):
        for r, lab, col, ls in ((a, label_a, c(1), "-"), (b, label_b, c(4), "--")):
            if r is None or not len(r.t):
                continue
            e = M.err_norm(r.e_c)
            t = np.asarray(r.t, dtype=float)
            es.append(e)
            ts.append(t)
            why = stopped.get(lab)
            tl, el, t1 = _log_series(t, e)
            if t1 is not None:
                starts.append(t1)
            ax.semilogy(tl, el, color=col, ls=ls, label=lab + (f"\nstopped: {why}" if why else ""))
            if why and e[-1] > 0:
                ax.plot(t[-1], float(e[-1]), "x", color=col, ms=9, mew=2)
        ax.axhline(1.0, color=GREY, ls=":", lw=1.0, label="1 px")
        if es:
            _log_ylim(ax, np.concatenate(es), np.concatenate(ts))
    note = f"\n($|e_c|$ from $t$ = {max(starts):g} s: $e_c(0) = 0$)" if starts else ""
    finish(ax, xlabel="t [s]", ylabel="$|e_c|$ [px] (log)", title=title + note)
    return fig


def fig_long(res: Any, window: float) -> Figure:
    """|e_c| over the long-horizon run, with the rms of each window as steps."""
    fig, axs = new_figure(1, 1, size=(7.4, 3.9))
    ax = axs[0, 0]
    t = np.asarray(res.t, dtype=float)
    e = M.err_norm(res.e_c)
    ws = M.window_stats(t, e, window)
    with matplotlib.rc_context(RC):
        tl, el, t1 = _log_series(t, e)
        ax.semilogy(tl, el, color="k", lw=0.7, alpha=0.6, label="$|e_c|$" + zero_start_label(t1))
        ax.step([w["t0"] for w in ws] + [ws[-1]["t1"]], [w["rms"] for w in ws] + [ws[-1]["rms"]], where="post",
                color=c(1), lw=2.0, label=f"rms per {window:g} s window")
        ax.axhline(1.0, color=GREY, ls=":", lw=1.0, label="1 px")
        ax.axhline(0.1, color=GREY, ls="-.", lw=1.0, label="0.1 px")
        _log_ylim(ax, e, t)
    finish(ax, xlabel="t [s]", ylabel="$|e_c|$ [px] (log)", title=f"Long horizon: {t[-1]:g} s, same configuration",
            loc="upper right", ncol=2)
    return fig


def fig_sensing_factor(factor: str, fac: Mapping[str, Any], window: float, duration: float,
                       continuous_rms: Optional[float] = None, diagnostic: Optional[Mapping[str, Any]] = None,
                       base_rate: float = 60.0) -> Figure:
    """One factor of the sensing study: rms |e_c| over the last window against the factor's value."""
    from matplotlib.transforms import blended_transform_factory

    cells = list(fac["cells"])
    v = np.array([c["value"] for c in cells], dtype=float)
    xs = v * 100.0 if factor == "drops" else v
    fig, axs = new_figure(1, 1, size=(7.2, 5.0))
    ax = axs[0, 0]
    tr = blended_transform_factory(ax.transData, ax.transAxes)
    with matplotlib.rc_context(RC):
        if factor == "noise":
            nz = v[v > 0]
            ax.set_xscale("symlog", linthresh=float(nz.min()) if nz.size else 1.0, linscale=0.6)
        elif factor == "rate":
            ax.set_xscale("log")
        rms_series(ax, tr, xs, cells, c(1), "default gains", 0.93)
        if diagnostic:
            dc = list(diagnostic["cells"])
            dx = np.array([d["value"] for d in dc], dtype=float)
            shift = 0.06 * (float(np.ptp(xs)) or 1.0)
            rms_series(ax, tr, dx + shift, dc, c(5), f"diagnostic, $\\gamma_1, \\gamma_2$ × {diagnostic['gamma_factor']:g}",
                        0.75, marker="D")
        if continuous_rms is not None and math.isfinite(continuous_rms):
            ax.axhline(continuous_rms, color=GREY, ls="--", lw=1.0,
                       label=f"continuous loop ({continuous_rms:.3g} px)")
        ax.margins(x=0.1)
        ax.set_xticks(xs)
        if factor == "latency":
            ax.set_xticklabels([f"{x:g}\n({1e3 * x / base_rate:.3g} ms)" for x in xs])
        elif factor == "rate":
            ax.set_xticklabels([f"{x:g}" for x in xs])
            ax.minorticks_off()
        else:
            ax.set_xticklabels([f"{x:g}" for x in xs])
        lo, hi = positive_range(cells + (list(diagnostic["cells"]) if diagnostic else []))
        if continuous_rms:
            lo, hi = min(lo, continuous_rms), max(hi, continuous_rms)
        if not math.isfinite(lo):
            lo, hi = 0.1, 10.0
        ax.set_yscale("log")
        ax.set_ylim(lo / 1.6, hi * 4.0)  # room at the top for the stopped-cell marks
        plain_log_y(ax)
    xl = {"noise": "pixel noise $\\sigma$ [px] (symlog)", "rate": "camera rate [Hz] (log)",
          "latency": f"latency [frames at {base_rate:g} Hz]", "drops": "dropped frames [%] (Bernoulli)"}[factor]
    finish(ax, xlabel=xl, ylabel=f"rms $|e_c|$, last {window:g} s [px] (log)",
            title=f"Sensing study: {fac.get('label', factor)} ({duration:g} s runs, 1 kHz controller)", legend=False)
    legend_below(ax)
    return fig


def fig_convergence(conv: Mapping[str, Any]) -> Figure:
    """max |e_c(sampled) - e_c(continuous)| against the period T = controller = camera period (log-log)."""
    rows = [r for r in conv["rows"] if r.get("max_diff_e_c_px")]
    fig, axs = new_figure(1, 1, size=(6.4, 4.2))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        if rows:
            T = np.array([r["period_s"] for r in rows]) * 1e3
            e = np.array([r["max_diff_e_c_px"] for r in rows])
            ax.loglog(T, e, "o-", color=c(1), label="sampled against continuous")
            i = len(T) // 2
            ax.loglog(T, e[i] * T / T[i], ":", color=GREY, label="slope 1 (first order)")
            for r, x, y in zip(rows, T, e):
                if r.get("observed_order") is not None:
                    ax.annotate(f"order {r['observed_order']:.2f}", (x, y), textcoords="offset points",
                                xytext=(8, -4), fontsize=8)
            ax.set_xticks(T)
            ax.set_xticklabels([f"{x:g}" for x in T])
            ax.minorticks_off()
            ax.set_ylim(e.min() / 1.6, e.max() * 1.6)
            plain_log_y(ax)
            ax.set_xlim(T.min() / 1.3, T.max() * 1.3)
    finish(ax, xlabel="period T of controller and camera [ms] (log)", ylabel="max $|\\Delta e_c|$ [px] (log)",
            title=f"Convergence to the continuous loop ({conv['duration_s']:g} s, exact sensing)", loc="upper left")
    return fig


def fig_vs_update(vs: Mapping[str, Any], continuous_rms: Optional[float] = None) -> Figure:
    """rms |e_c| against the camera rate for the visual servo at every tick and only at frames."""
    from matplotlib.transforms import blended_transform_factory

    fig, axs = new_figure(1, 1, size=(7.2, 5.0))
    ax = axs[0, 0]
    tr = blended_transform_factory(ax.transData, ax.transAxes)
    lo, hi = math.inf, 0.0
    with matplotlib.rc_context(RC):
        ax.set_xscale("log")
        rates = []
        for mode, col, ymark, mk, f in (("every_tick", c(1), 0.93, "o", 1.0), ("on_frame", c(2), 0.78, "s", 1.04)):
            cells = [x for x in vs["cells"] if x["vs_update"] == mode]
            xs = np.array([x["rate_hz"] for x in cells]) * f
            rates = [x["rate_hz"] for x in cells]
            rms_series(ax, tr, xs, cells, col, f'vs_update = "{mode}"', ymark, marker=mk)
            clo, chi = positive_range(cells)
            lo, hi = min(lo, clo), max(hi, chi)
        if continuous_rms is not None and math.isfinite(continuous_rms):
            ax.axhline(continuous_rms, color=GREY, ls="--", lw=1.0, label=f"continuous loop ({continuous_rms:.3g} px)")
            lo, hi = min(lo, continuous_rms), max(hi, continuous_rms)
        if not math.isfinite(lo):
            lo, hi = 0.1, 10.0
        ax.margins(x=0.1)
        ax.set_xticks(rates)
        ax.set_xticklabels([f"{x:g}" for x in rates])
        ax.minorticks_off()
        ax.set_yscale("log")
        ax.set_ylim(lo / 1.6, hi * 4.0)
        plain_log_y(ax)
    finish(ax, xlabel="camera rate [Hz] (log; controller 1 kHz)", ylabel="rms $|e_c|$, last window [px] (log)",
            title="Visual servo between frames: every tick on the held frame, or only at frames", legend=False)
    legend_below(ax)
    return fig


# supervisor event kinds, top to bottom in the event panel (saturation_start/_end drawn as one bar row)
EVENT_ROWS = ("frame_missing", "frame_invalid", "encoder_invalid", "saturation", "hold_expired", "singular",
              "nonfinite_torque", "safe_stop")


def saturation_intervals(events: Sequence[Any], t_end: float) -> list[tuple[float, float]]:
    """(start, end) of each interval between a saturation_start and the next saturation_end (or t_end)."""
    out, t0 = [], None
    for e in events:
        if e[1] == "saturation_start" and t0 is None:
            t0 = float(e[0])
        elif e[1] == "saturation_end" and t0 is not None:
            out.append((t0, float(e[0])))
            t0 = None
    if t0 is not None:
        out.append((t0, max(float(t_end), t0)))
    return out


# long: the panels of one sampled run (frames, measurement error, events) on one time axis
def fig_frames_events(sig: Mapping[str, np.ndarray], frames: Mapping[str, np.ndarray], events: Sequence[Any],
                      latency: float = 0.0, t_end: Optional[float] = None, stopped_at: Optional[float] = None) -> Figure:
    """Sampled mode: every exposure's measured image point y_c_meas (dots at the exposure time; dropped frames
    as grey x, outliers circled) against the true y_c, the measurement error of each delivered frame, and the
    supervisor's events on a time axis (a safe stop is the red vertical line in every panel). t_end: the time
    the run reached (default: the last output sample; later for a run that stopped between samples);
    stopped_at: the time a run that stopped early stopped (a black dash-dotted line in every panel)."""
    t, yc = np.asarray(sig["t"], dtype=float), np.asarray(sig["y_c"], dtype=float)
    t_reach = float(t_end) if t_end is not None else (float(t[-1]) if t.size else 0.0)
    te = np.asarray(frames.get("t_exposure", []), dtype=float)
    meas = np.asarray(frames.get("y_c_meas", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
    true = np.asarray(frames.get("y_c_true", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
    dropped = np.asarray(frames.get("dropped", np.zeros(0, bool)), dtype=bool)
    outl = np.any(np.asarray(frames.get("outlier", np.zeros((0, 2))), dtype=float).reshape(-1, 2) != 0.0, axis=1)
    td = np.asarray(frames.get("t_delivery", te), dtype=float)
    late = td > t_reach * (1 + 1e-12) + 1e-12  # still in flight at the end of the run
    good = ~dropped
    err = np.sqrt(np.sum((meas - true) ** 2, axis=1)) if te.size else np.zeros(0)
    show_err = bool(np.any(err[good] > 0)) if te.size else False
    n = 4 if show_err else 3
    fig, axs = new_figure(n, 1, size=(8.2, 2.3 * n + 1.2), sharex=True, gridspec_kw={"height_ratios": [3, 3] + [2] * (n - 2)})
    axs = axs[:, 0]
    ms = 3.5 if te.size <= 300 else (2.0 if te.size <= 3000 else 1.2)
    stops = [float(e[0]) for e in events if e[1] == "safe_stop"]
    with matplotlib.rc_context(RC):
        for i in (1, 2):
            ax = axs[i - 1]
            ax.plot(t, yc[:, i - 1], color=c(i), lw=1.3, label=f"true $y_{{c{i}}}$", zorder=2)
            if te.size:
                ax.plot(te[good & ~late], meas[good & ~late, i - 1], ".", color="k", ms=ms, label="frame (measured)",
                        zorder=3)
                if np.any(good & late):
                    ax.plot(te[good & late], meas[good & late, i - 1], "o", mfc="none", color=GREY, ms=ms + 1, mew=0.8,
                            label="not delivered by the end", zorder=3)
                if np.any(dropped):
                    ax.plot(te[dropped], meas[dropped, i - 1], "x", color=GREY, ms=ms + 2, mew=1.0,
                            label="dropped frame", zorder=3)
                if np.any(outl & good):
                    ax.plot(te[outl & good], meas[outl & good, i - 1], "o", mfc="none", color=c(4), ms=ms + 4,
                            mew=1.2, label="outlier", zorder=4)
        if show_err:
            ax = axs[2]
            ax.semilogy(te[good], _log_floor(err[good], 1e-6), ".", color="k", ms=ms, label="frame not dropped")
            if np.any(outl & good):
                ax.semilogy(te[outl & good], _log_floor(err[outl & good], 1e-6), "o", mfc="none", color=c(4),
                            ms=ms + 4, mew=1.2, label="outlier")
            pos = err[good][err[good] > 0]
            if pos.size:
                ax.set_ylim(max(float(pos.min()) / 2.0, float(pos.max()) * 1e-6), float(pos.max()) * 2.0)
        ax = axs[-1]
        kinds = {e[1] for e in events}
        rows = [k for k in EVENT_ROWS if (k in kinds or (k == "saturation" and kinds & {"saturation_start",
                                                                                         "saturation_end"}))]
        rows += sorted(k for k in kinds if k not in EVENT_ROWS and not k.startswith("saturation_"))
        ypos = {k: len(rows) - 1 - j for j, k in enumerate(rows)}
        t_end = t_reach
        col = {"frame_missing": c(2), "frame_invalid": c(5), "encoder_invalid": c(5), "saturation": c(3),
               "safe_stop": c(4), "hold_expired": c(4), "singular": c(4), "nonfinite_torque": c(4)}
        for k in rows:
            y = ypos[k]
            if k == "saturation":
                iv = saturation_intervals(events, t_end)
                ax.broken_barh([(a, max(b - a, 1e-9 * max(t_end, 1.0))) for a, b in iv], (y - 0.3, 0.6),
                               color=col[k], alpha=0.7)
                ax.plot([a for a, _ in iv], [y] * len(iv), "|", color=col[k], ms=10, mew=1.5)
                continue
            ts = [float(e[0]) for e in events if e[1] == k]
            ax.plot(ts, [y] * len(ts), "|", color=col.get(k, "k"), ms=12, mew=2.0, zorder=4)
        if rows:
            ax.set_yticks([ypos[k] for k in rows])
            ax.set_yticklabels([f"{k} ({sum(1 for e in events if e[1] == k) if k != 'saturation' else len(saturation_intervals(events, t_end))})"
                                for k in rows])
            ax.set_ylim(-0.7, len(rows) - 0.3)
        else:
            ax.set_yticks([])
            ax.text(0.5, 0.5, "no supervisor events", transform=ax.transAxes, ha="center", va="center", color=GREY)
        for a in axs:
            for t_stop in stops:
                a.axvline(t_stop, color=c(4), lw=1.4, ls="--", alpha=0.6, zorder=1.5,
                          label="safe stop" if a is axs[0] else None)
            if stopped_at is not None and math.isfinite(stopped_at):
                a.axvline(stopped_at, color="k", lw=1.2, ls="-.", zorder=1.5,
                          label="run stopped early" if a is axs[0] else None)
        if t.size:
            right = max(t_end, float(te.max()) if te.size else 0.0)
            if stopped_at is not None and math.isfinite(stopped_at):
                right = max(right, 1.03 * stopped_at)  # keep the stop line off the frame
            axs[-1].set_xlim(0.0, right)
    lat = f"\neach is delivered {latency * 1e3:g} ms after its exposure" if latency > 0 else ""
    finish(axs[0], ylabel="$y_{c1}$ [px]", title=f"Camera frames (dots, at their exposure time) and the true $y_c${lat}",
            loc="best", ncol=2)
    finish(axs[1], ylabel="$y_{c2}$ [px]", loc="best", ncol=2)
    if show_err:
        finish(axs[2], ylabel="$|y_{c,meas} - y_c|$ [px]", title="measurement error of each delivered frame (log)",
                loc="upper right", ncol=2)
    finish(axs[-1], xlabel="t [s]", title="supervisor events (count per kind; saturation: bars, count of intervals)",
            legend=False)
    return fig
