"""Figures of `avservo compare` (matplotlib Figure objects on the Agg canvas, as avservo.figures; no pyplot,
the global backend is left alone). Every figure reads the analysis dict of `avservo.compare.analyse()`.

- ``compare_<factor>``: mean rms |e_c| over the last window against one factor's levels, one series per
  controller, with the 95 % t-interval over the completed seeds; x at the top: every run of the cell failed;
- ``compare_rate_latency``: heatmaps of the mean rms |e_c| over frame rate x latency, one panel per controller,
  one colour scale;
- ``compare_effort``: rms |tau| and the torque chatter rms |d tau/dt| (last window) against the pixel noise;
- ``compare_failures``: the failure rate of every controller in every cell.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping

from avservo._extras import need as _need

_need("matplotlib", "avservo.compare_figures")
import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

from avservo.output.figstyle import RC, finish, legend_below, plain_log_y, rms_series, positive_range
from avservo.output.figstyle import new_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.patheffects import AbstractPathEffect

# paper variants in blues and greens (circles), the baselines in warm colours (squares)
STYLE = {
    "paper": ("#1f77b4", "o"), "paper_sigma": ("#17becf", "o"), "paper_deadzone": ("#9467bd", "o"),
    "paper_projection": ("#2ca02c", "o"), "kelly": ("#ff7f0e", "s"), "ibvs": ("#d62728", "s"),
    "broyden": ("#8c564b", "s"), "adaptive_jacobian": ("#e377c2", "s"), "paper_designed": ("#000000", "D"),
}
XLABEL = {"noise": "pixel noise $\\sigma_n$ [px]", "scale_error": "calibration scale error s (believed = (1 + s) × true)",
          "phi_error": "calibration rotation error [rad]", "a_hat_ratio": "initial arm parameters $\\hat a(0) / a$"}


def _style(name: str) -> tuple[str, str]:
    return STYLE.get(name, ("0.3", "D"))


def _series_panel(ax: Axes, an: Mapping[str, Any], factor: str, key: str = "rms") -> None:
    """One series per controller against the factor's levels (x shifted a little per controller)."""
    from matplotlib.transforms import blended_transform_factory

    from avservo.compare.verdict import as_metric
    from avservo.compare.cases import label
    levels = an["factors"][factor]["levels"]
    xs = np.array([float(lv["value"]) for lv in levels])
    ctrls = an["controllers"]
    span = float(np.ptp(xs)) or 1.0
    tr = blended_transform_factory(ax.transData, ax.transAxes)
    allc: list[Mapping[str, Any]] = []
    with matplotlib.rc_context(RC):
        for i, name in enumerate(ctrls):
            by = [an["cells"][lv["cell"]]["by_controller"][name] for lv in levels]
            cells = by if key == "rms" else [as_metric(st, key) for st in by]
            allc += cells
            col, mk = _style(name)
            dx = 0.012 * span * (i - (len(ctrls) - 1) / 2)
            rms_series(ax, tr, xs + dx, cells, col, label(name), 0.96 - 0.025 * (i % 4), marker=mk, annotate=False,
                        describe=False)
        lo, hi = positive_range(allc)
        if not math.isfinite(lo):
            lo, hi = 0.1, 10.0
        ax.set_yscale("log")
        ax.set_ylim(lo / 1.6, hi * 3.0)
        plain_log_y(ax)
        ax.set_xticks(xs)
        ax.set_xticklabels([f"{x:g}" for x in xs])
        ax.margins(x=0.08)


def _duration(an: Mapping[str, Any]) -> str:
    gr = an["grid"]
    return f"{gr['duration']:g} s runs, {gr['seeds']} seeds per cell"


def fig_factor(an: Mapping[str, Any], factor: str) -> Figure:
    """rms |e_c| over the last window against one factor (the others at the nominal cell)."""
    fig, axs = new_figure(1, 1, size=(8.0, 5.4))
    ax = axs[0, 0]
    _series_panel(ax, an, factor)
    nom = an["grid"]["nominal"]
    rest = {"noise": f"{nom['rate']:g} Hz, latency {nom['latency']:g}", "scale_error": "", "phi_error": "",
            "a_hat_ratio": ""}[factor]
    finish(ax, xlabel=XLABEL[factor], ylabel=f"rms $|e_c|$, last {an['grid']['window']:g} s [px] (log)",
            title=f"{an['factors'][factor]['label']} ({_duration(an)}{'; ' + rest if rest else ''})", legend=False)
    legend_below(ax, ncol=4)
    return fig


def fig_rate_latency(an: Mapping[str, Any]) -> Figure:
    """Mean rms |e_c| over frame rate x latency, one heatmap per controller on one (log) colour scale; a cell
    where every run failed is grey with a red x, one where some failed has a red triangle; numbers: the mean."""
    from matplotlib.colors import LogNorm

    from avservo.compare.cases import label
    from avservo.sweep.figures import heatmap
    levels = an["factors"]["rate_latency"]["levels"]
    rates = list(dict.fromkeys(float(lv["value"][0]) for lv in levels))
    lats = list(dict.fromkeys(float(lv["value"][1]) for lv in levels))
    ctrls = an["controllers"]
    ncol = min(4, len(ctrls))
    nrow = math.ceil(len(ctrls) / ncol)
    fig, axs = new_figure(nrow, ncol, size=(3.5 * ncol + 1.2, 3.0 * nrow + 0.9))
    cells_of: dict[str, dict[tuple[float, float], dict[str, Any]]] = {}
    vals: list[float] = []
    for name in ctrls:
        d: dict[tuple[float, float], dict[str, Any]] = {}
        for lv in levels:
            st = an["cells"][lv["cell"]]["by_controller"][name]
            m = st["mean_rms_px"]
            d[(float(lv["value"][0]), float(lv["value"][1]))] = {"median": math.nan if m is None else m,
                                                                  "n": st["n_runs"], "failed": st["n_broken"]}
            if m is not None and m > 0:
                vals.append(m)
        cells_of[name] = d
    vlim = (min(vals), max(vals)) if vals else (0.1, 10.0)
    mesh = None
    flat = list(axs.ravel())
    for ax, name in zip(flat, ctrls):
        mesh = heatmap(ax, rates, lats, cells_of[name], xlog=True, zlog=True, vlim=vlim)
        with matplotlib.rc_context(RC):
            for (r, lat), z in cells_of[name].items():
                if math.isfinite(z["median"]):
                    ax.text(r, lat, f"{z['median']:.2g}", ha="center", va="center", fontsize=7, color="w",
                            path_effects=_outline())
            ax.set_xticks(rates)
            ax.set_xticklabels([f"{r:g}" for r in rates])
            ax.minorticks_off()
            ax.set_yticks(lats)
        finish(ax, xlabel="frame rate [Hz]", ylabel="latency [frames]", title=label(name), legend=False)
        ax.grid(False)
    for ax in flat[len(ctrls):]:
        ax.set_visible(False)
    if mesh is not None:
        with matplotlib.rc_context(RC):
            cb = fig.colorbar(mesh, ax=flat[:len(ctrls)], shrink=0.9)
            use_log = isinstance(mesh.norm, LogNorm)
            cb.set_label(f"mean rms $|e_c|$, last {an['grid']['window']:g} s [px]" + (" (log)" if use_log else ""))
    fig.suptitle(f"Frame rate × latency ({_duration(an)}; noise {an['grid']['nominal']['noise']:g} px). "
                 "Grey with x: every run failed; triangle: some failed (excluded from the mean)", fontsize=9.5)
    return fig


def _outline() -> list[AbstractPathEffect]:
    from matplotlib import patheffects
    return [patheffects.withStroke(linewidth=2.0, foreground="k")]


def fig_effort(an: Mapping[str, Any]) -> Figure:
    """Control effort (rms |tau| over the run) and torque chatter (rms |d tau/dt| over the last window, from the
    held torque tick by tick) against the pixel noise."""
    fig, axs = new_figure(1, 2, size=(12.5, 5.2))
    for ax, key, ylab in ((axs[0, 0], "rms_tau", "rms $|\\tau|$ over the run [N m] (log)"),
                          (axs[0, 1], "chatter_last",
                           f"rms $|d\\tau/dt|$, last {an['grid']['window']:g} s [N m/s] (log)")):
        _series_panel(ax, an, "noise", key)
        finish(ax, xlabel=XLABEL["noise"], ylabel=ylab,
                title=("control effort" if key == "rms_tau" else "torque chatter") + f" ({_duration(an)})",
                legend=False)
    legend_below(axs[0, 0], ncol=4)
    return fig


def fig_failures(an: Mapping[str, Any]) -> Figure:
    """Failure rate (safe stop, early stop or non-finite signal) of every controller in every cell, the cells
    grouped by factor; the number is the count of failed runs."""
    from matplotlib.colors import Normalize

    from avservo.compare.verdict import cell_name
    from avservo.compare.cases import label
    ctrls = an["controllers"]
    keys = list(an["cells"])
    Z = np.array([[an["cells"][k]["by_controller"][c]["failure_rate"] for k in keys] for c in ctrls], dtype=float)
    N = np.array([[an["cells"][k]["by_controller"][c]["n_broken"] for k in keys] for c in ctrls])
    fig, axs = new_figure(1, 1, size=(max(7.0, 0.42 * len(keys) + 3.0), 0.45 * len(ctrls) + 3.6))
    ax = axs[0, 0]
    with matplotlib.rc_context(RC):
        cm = matplotlib.colormaps["Reds"]
        mesh = ax.pcolormesh(np.arange(len(keys) + 1), np.arange(len(ctrls) + 1), Z, cmap=cm, norm=Normalize(0, 1))
        for i in range(len(ctrls)):
            for j in range(len(keys)):
                if N[i, j]:
                    ax.text(j + 0.5, i + 0.5, str(int(N[i, j])), ha="center", va="center", fontsize=7,
                            color="w" if Z[i, j] > 0.5 else "k")
        ax.set_yticks(np.arange(len(ctrls)) + 0.5)
        ax.set_yticklabels([label(c) for c in ctrls])
        ax.invert_yaxis()
        ax.set_xticks(np.arange(len(keys)) + 0.5)
        ax.set_xticklabels([cell_name(an, k).replace("the nominal cell", "nominal") for k in keys], rotation=70,
                           ha="right", fontsize=7)
        cb = fig.colorbar(mesh, ax=ax, shrink=0.9)
        cb.set_label(f"failure rate (of {an['grid']['seeds']} runs per cell)")
    finish(ax, title=f"Failures per cell ({_duration(an)}; number: failed runs)", legend=False)
    ax.grid(False)
    return fig


def figures(an: Mapping[str, Any]) -> dict[str, Any]:
    """Every figure of the comparison, by file stem."""
    out = {f"compare_{f}": fig_factor(an, f) for f in ("noise", "scale_error", "phi_error", "a_hat_ratio")
           if len(an["factors"][f]["levels"]) > 1}
    out["compare_rate_latency"] = fig_rate_latency(an)
    out["compare_effort"] = fig_effort(an)
    out["compare_failures"] = fig_failures(an)
    return out
