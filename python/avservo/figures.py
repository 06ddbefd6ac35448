"""Figures of the reproduction (matplotlib, Agg, no pyplot state).

Colour code everywhere: component/index 1 blue, 2 orange, 3 green, 4 red, 5 purple; desired or
matching values are dashed in the colour of their component.
"""
from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import numpy as np  # noqa: E402

from . import metrics as M  # noqa: E402

COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")
GREY = "0.35"
RC = {"font.size": 9.5, "axes.grid": True, "grid.alpha": 0.3, "axes.titlesize": 10.5, "legend.fontsize": 8.5,
      "legend.framealpha": 0.85, "lines.linewidth": 1.4, "savefig.dpi": 130}

FIG_TITLES = {
    "fig2_tracking_error": "Fig. 2 - image tracking errors e_c1, e_c2",
    "fig3_image_trajectory": "Fig. 3 - camera-plane trajectories y_c against y_cd",
    "fig4_torques": "Fig. 4 - control torques tau_1, tau_2",
    "fig5_theta": "theta_1, theta_2 against the matching family theta*",
    "fig6_a_hat": "robot parameter estimates a_hat against a",
    "fig7_lyapunov": "V_r of eq. (11)",
}


def c(i: int) -> str:
    """Colour of component i (1-based)."""
    return COLORS[(i - 1) % len(COLORS)]


def _fig(nrows: int = 1, ncols: int = 1, size=(7.0, 4.2), **kw):
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)
        axs = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axs


def _finish(ax, xlabel=None, ylabel=None, title=None, legend=True, loc="best"):
    with matplotlib.rc_context(RC):
        if xlabel:
            ax.set_xlabel(xlabel)
        if ylabel:
            ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        ax.grid(True, alpha=0.3)
        if legend and ax.get_legend_handles_labels()[0]:
            ax.legend(loc=loc, fontsize=RC["legend.fontsize"], framealpha=0.85)


def _log_floor(x: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    return np.maximum(np.asarray(x, dtype=float), floor)


def _zoom_start(t: np.ndarray, frac: float = 0.05, min_s: float = 1.0) -> float:
    """Start of a 'after the first transient' view."""
    return float(min(max(min_s, frac * t[-1]), 0.5 * t[-1]))


# ---------------------------------------------------------------- main run

def fig_tracking_error(sig: Mapping[str, np.ndarray], thresholds=(1.0, 0.1)):
    """Fig. 2: e_c1, e_c2 against t (linear), and |e_c| on a log scale with the 1 px / 0.1 px lines."""
    t, e = sig["t"], sig["e_c"]
    fig, axs = _fig(2, 1, size=(7.2, 5.6), sharex=True)
    a0, a1 = axs[0, 0], axs[1, 0]
    with matplotlib.rc_context(RC):
        a0.plot(t, e[:, 0], color=c(1), label="$e_{c1}$")
        a0.plot(t, e[:, 1], color=c(2), label="$e_{c2}$")
        lim = np.nanmax(np.abs(e[t >= _zoom_start(t)])) if t[-1] > 2 else None
        if lim is not None and np.isfinite(lim) and lim > 0 and np.nanmax(np.abs(e)) > 5 * lim:
            ax_in = a0.inset_axes([0.45, 0.52, 0.52, 0.43])
            ax_in.plot(t, e[:, 0], color=c(1), lw=1.0)
            ax_in.plot(t, e[:, 1], color=c(2), lw=1.0)
            ax_in.set_xlim(_zoom_start(t), t[-1])
            ax_in.set_ylim(-1.15 * lim, 1.15 * lim)
            ax_in.set_title(f"zoom t > {_zoom_start(t):g} s", fontsize=8)
            ax_in.tick_params(labelsize=7)
            ax_in.grid(True, alpha=0.3)
        n = M.err_norm(e)
        a1.semilogy(t, _log_floor(n), color="k", lw=1.1, label="$|e_c|$")
        for thr, ls in zip(thresholds, (":", "-.")):
            a1.axhline(thr, color=GREY, ls=ls, lw=1.0, label=f"{thr:g} px")
    _finish(a0, ylabel="tracking error [px]", title="Image tracking errors $e_c = y_c - y_{cd}$", loc="lower left")
    _finish(a1, xlabel="t [s]", ylabel="$|e_c|$ [px] (log)", loc="upper right")
    return fig


def fig_image_trajectory(sig: Mapping[str, np.ndarray]):
    """Fig. 3: y_c against y_cd in the image plane, and both coordinates against t."""
    t, yc, yd = sig["t"], sig["y_c"], sig["y_cd"]
    fig, axs = _fig(1, 2, size=(10.0, 4.4))
    a0, a1 = axs[0, 0], axs[0, 1]
    with matplotlib.rc_context(RC):
        a0.plot(yd[:, 0], yd[:, 1], color=GREY, ls="--", lw=1.6, label="$y_{cd}$ (desired)")
        a0.plot(yc[:, 0], yc[:, 1], color=c(3), lw=1.0, label="$y_c$")
        a0.plot(yc[0, 0], yc[0, 1], "o", color="k", ms=5, label="start")
        a0.set_aspect("equal", adjustable="datalim")
        for i in (1, 2):
            a1.plot(t, yc[:, i - 1], color=c(i), label=f"$y_{{c{i}}}$")
            a1.plot(t, yd[:, i - 1], color=c(i), ls="--", lw=1.2, label=f"$y_{{cd{i}}}$")
    _finish(a0, xlabel="$y_{c1}$ [px]", ylabel="$y_{c2}$ [px]", title="Camera plane")
    _finish(a1, xlabel="t [s]", ylabel="image coordinate [px]", title="Coordinates against time", loc="upper right")
    return fig


def fig_torques(sig: Mapping[str, np.ndarray]):
    """Fig. 4: tau_1, tau_2 against t, full run and the part after the first transient."""
    t, tau = sig["t"], sig["tau"]
    fig, axs = _fig(2, 1, size=(7.2, 5.6))
    with matplotlib.rc_context(RC):
        for ax in axs[:, 0]:
            for i in (1, 2):
                ax.plot(t, tau[:, i - 1], color=c(i), label=f"$\\tau_{i}$")
        z0 = _zoom_start(t)
        m = t >= z0
        axs[1, 0].set_xlim(z0, t[-1])
        if np.any(m):
            lo, hi = float(np.nanmin(tau[m])), float(np.nanmax(tau[m]))
            pad = 0.08 * max(hi - lo, 1e-9)
            axs[1, 0].set_ylim(lo - pad, hi + pad)
    _finish(axs[0, 0], ylabel="torque [N m]", title="Control torques (whole run)")
    _finish(axs[1, 0], xlabel="t [s]", ylabel="torque [N m]", title=f"t > {z0:g} s", loc="upper right")
    return fig


def fig_theta(sig: Mapping[str, np.ndarray], K_p: np.ndarray, u_sdu: float):
    """theta_2 against theta_2* = K_p^{-1}[1]; theta_1 against the family member closest at the end."""
    t, th1, th2 = sig["t"], sig["theta_1"], sig["theta_2"]
    u_end = float(-th1[-1, 2])
    t1c, t2s = M.theta_family(K_p, u_end)
    t1s, _ = M.theta_family(K_p, u_sdu)
    fig, axs = _fig(2, 1, size=(7.2, 6.0), sharex=True)
    with matplotlib.rc_context(RC):
        a0, a1 = axs[0, 0], axs[1, 0]
        for i in (1, 2, 3):
            a0.plot(t, th1[:, i - 1], color=c(i), label=f"$\\theta_{{1,{i}}}$")
            a0.axhline(t1c[i - 1], color=c(i), ls="--", lw=1.1, label=f"$\\theta^*_{{1,{i}}}$ (u={u_end:.3g})")
            a0.axhline(t1s[i - 1], color=c(i), ls=":", lw=1.0, alpha=0.8,
                       label=f"$\\theta^*_{{1,{i}}}$ SDU" if i == 1 else None)
        for i in (1, 2):
            a1.plot(t, th2[:, i - 1], color=c(i), label=f"$\\theta_{{2,{i}}}$")
            a1.axhline(t2s[i - 1], color=c(i), ls="--", lw=1.1, label=f"$\\theta^*_{{2,{i}}}$")
    _finish(a0, ylabel="$\\theta_1$ [m/px]", title="$\\theta_1$; dashed: matching member with $u=-\\theta_{1,3}(t_{end})$, "
            "dotted: SDU member", loc="upper right")
    _finish(a1, xlabel="t [s]", ylabel="$\\theta_2$ [m/px]", title="$\\theta_2$; dashed: $K_p^{-1}$ row 2",
            loc="upper right")
    for ax in (a0, a1):
        leg = ax.get_legend()
        if leg is not None:
            leg.set_ncols(3 if ax is a0 else 2)
    return fig


def fig_a_hat(sig: Mapping[str, np.ndarray], a: np.ndarray):
    """a_hat_i / a_i against t; the true values are the dashed line at 1."""
    t, ah = sig["t"], sig["a_hat"]
    a = np.asarray(a, dtype=float)
    fig, axs = _fig(1, 1, size=(7.2, 4.0))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        for i in range(1, ah.shape[1] + 1):
            ax.plot(t, ah[:, i - 1] / a[i - 1], color=c(i), label=f"$\\hat a_{i}/a_{i}$  ($a_{i}$={a[i - 1]:.4g})")
        ax.axhline(1.0, color="k", ls="--", lw=1.1, label="true value")
    _finish(ax, xlabel="t [s]", ylabel="$\\hat a_i / a_i$ [-]", title="Robot parameter estimates (ratio to the truth)",
            loc="best")
    return fig


def fig_lyapunov(sig: Mapping[str, np.ndarray]):
    """V_r of eq. (11) against t (log scale)."""
    t, V = sig["t"], np.asarray(sig["V_r"], dtype=float)
    fig, axs = _fig(1, 1, size=(7.2, 3.8))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        if np.all(V > 0):
            ax.semilogy(t, V, color="k", label="$V_r$")
        else:
            ax.plot(t, V, color="k", label="$V_r$")
    _finish(ax, xlabel="t [s]", ylabel="$V_r$ [J]",
            title="$V_r = \\frac{1}{2}\\sigma^T M \\sigma + \\frac{1}{2}\\tilde a^T \\Gamma^{-1} \\tilde a$ (eq. 11, joint space)")
    return fig


# ---------------------------------------------------------------- studies

def fig_filters(res_zero: Any, res_ss: Any, horizon: float):
    """First-second transient of |e_c|, |tau|, |v| for the two filter starts."""
    fig, axs = _fig(1, 3, size=(11.0, 3.6))
    styles = {"zero": dict(color=c(4), ls="-"), "steady_state": dict(color=c(1), ls="-")}
    with matplotlib.rc_context(RC):
        for name, r in (("zero", res_zero), ("steady_state", res_ss)):
            if r is None or not len(r.t):
                continue
            t = np.asarray(r.t)
            m = t <= horizon + 1e-12
            for ax, key in zip(axs[0], ("e_c", "tau", "v")):
                ax.semilogy(t[m], _log_floor(M.err_norm(np.asarray(r[key])[m]), 1e-9), label=f'filters="{name}"',
                            **styles[name])
    for ax, (lab, unit) in zip(axs[0], (("|e_c|", "px"), ("|tau|", "N m"), ("|v|", "m/s^2"))):
        _finish(ax, xlabel="t [s]", ylabel=f"{lab} [{unit}] (log)", title=f"{lab}, first {horizon:g} s")
    return fig


def fig_gamma_sweep(rows: Sequence[Mapping[str, Any]], chosen: Optional[float] = None, window: float = 10.0):
    """rms |e_c| in the last window, peak |e_c|, and time to stay below 1 px against gamma."""
    g = np.array([r["gamma"] for r in rows], dtype=float)
    ok = np.array([bool(r["completed"]) for r in rows])

    def col(k):
        return np.array([np.nan if r.get(k) is None else float(r[k]) for r in rows])

    fig, axs = _fig(1, 3, size=(11.5, 3.9))
    specs = (("rms_e_c_last_px", f"rms |e_c|, last {window:g} s [px]", True),
             ("max_e_c_px", "peak |e_c| [px]", True),
             ("time_below_1px_s", "time after which |e_c| < 1 px [s]", False))
    with matplotlib.rc_context(RC):
        for ax, (k, lab, logy) in zip(axs[0], specs):
            y = col(k)
            good = ok & np.isfinite(y)
            if k == "time_below_1px_s":
                good = ok & np.isfinite(y)
            ax.plot(g[good], y[good], "o-", color=c(1), label="completed")
            bad = ~ok
            if np.any(bad):
                yb = np.where(np.isfinite(y), y, np.nan)
                yy = yb[bad]
                top = np.nanmax(y[good]) if np.any(good) else 1.0
                yy = np.where(np.isfinite(yy), yy, top)
                ax.plot(g[bad], yy, "x", color=c(4), ms=8, mew=2, label="stopped early (step budget / divergence)")
            never = ok & ~np.isfinite(y)
            if k == "time_below_1px_s" and np.any(never):
                top = np.nanmax(y[good]) if np.any(good) else 1.0
                ax.plot(g[never], np.full(never.sum(), top), "^", color=c(2), ms=7, label="never stays below 1 px")
            if chosen is not None:
                ax.axvline(chosen, color=GREY, ls="--", lw=1.0, label=f"default gamma = {chosen:g}")
            ax.set_xscale("log")
            if logy:
                ax.set_yscale("log")
            _finish(ax, xlabel="$\\gamma_1 = \\gamma_2$", ylabel=lab, legend=(ax is axs[0, 0]), loc="best")
    return fig


def fig_compare(a: Any, b: Any, label_a: str, label_b: str, title: str):
    """|e_c| of two runs on a log scale."""
    fig, axs = _fig(1, 1, size=(7.2, 3.8))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        for r, lab, col, ls in ((a, label_a, c(1), "-"), (b, label_b, c(4), "--")):
            if r is None or not len(r.t):
                continue
            e = M.err_norm(r.e_c)
            ax.semilogy(r.t, _log_floor(e), color=col, ls=ls, label=lab)
        ax.axhline(1.0, color=GREY, ls=":", lw=1.0, label="1 px")
    _finish(ax, xlabel="t [s]", ylabel="$|e_c|$ [px] (log)", title=title)
    return fig


# ---------------------------------------------------------------- output

def save(fig, path_stem: Path, fmt: str) -> Path:
    path = Path(f"{path_stem}.{fmt}")
    with matplotlib.rc_context(RC):
        fig.savefig(path, format=fmt, dpi=RC["savefig.dpi"], metadata=_meta(fmt))
    return path


def _meta(fmt: str) -> dict:
    # fixed metadata so repeated runs write identical files where the backend allows it
    if fmt == "png":
        return {"Software": None}
    if fmt == "svg":
        return {"Date": None}
    if fmt == "pdf":
        return {"CreationDate": None}
    return {}


def png_bytes(fig, dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    with matplotlib.rc_context(RC):
        fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
