"""Figures of a sweep (matplotlib Figure objects on the Agg canvas, as avservo.figures; no pyplot).

- one axis: a line plot per metric against the axis (median over the seeds of a point, min-max band
  when there are several), failed runs as red x at the top of the panel with their count;
- two axes of a grid: a heatmap per metric (median over the seeds of the completed runs of each cell),
  cells where every run failed in grey with a red x, cells where some failed with a red corner mark;
- otherwise (random / Latin-hypercube designs, three or more axes): each metric against each axis as a
  scatter, failed runs as red x at the top.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

from avservo._extras import need as _need

_need("matplotlib", "avservo.study_figures")
import matplotlib  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from avservo.output import figstyle
from avservo.output.figstyle import GREY, RC, finish, legend_below, c
from avservo.output.figstyle import new_figure

if TYPE_CHECKING:
    from os import PathLike
    from pathlib import Path

    import pyarrow as pa
    from matplotlib.axes import Axes
    from matplotlib.collections import QuadMesh
    from matplotlib.figure import Figure

FAIL = "#d62728"


def _is_num(vals: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in vals)


def _log_ok(x: np.ndarray, want: bool) -> bool:
    x = x[np.isfinite(x)]
    return bool(want and x.size and np.all(x > 0) and x.max() / x.min() > 30)


def metric_words(metric: str, metrics: Mapping[str, Any]) -> str:
    """A metric in words for a figure: its description up to the first parenthesis ("rms |e_c| over the last
    window"), its name where the registry has none."""
    m = metrics.get(metric)
    doc = str(getattr(m, "doc", "") or "").split(" (")[0].strip()
    return doc or metric


def _label(metric: str, metrics: Mapping[str, Any]) -> str:
    """An axis or colorbar label: the metric in words with its unit ("rms |e_c| over the last window [px]")."""
    m = metrics.get(metric)
    w = metric_words(metric, metrics)
    return f"{w} [{m.unit}]" if m is not None and m.unit not in ("", "-") else w


def _edges(v: np.ndarray, log: bool) -> NDArray[np.float64]:
    """Cell edges around sorted centres (geometric midpoints on a log axis)."""
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return np.array([v[0] / 1.5, v[0] * 1.5]) if log and v[0] > 0 else np.array([v[0] - 0.5, v[0] + 0.5])
    if log:
        lv = np.log(v)
        mid = 0.5 * (lv[1:] + lv[:-1])
        e: NDArray[np.float64] = np.exp(np.concatenate([[lv[0] - (mid[0] - lv[0])], mid, [lv[-1] + (lv[-1] - mid[-1])]]))
        return e
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def cell_stats(xs: np.ndarray, keys: Sequence[np.ndarray], y: np.ndarray,
               ok: np.ndarray) -> dict[tuple[Any, ...], dict[str, float]]:
    """Median, min, max of y over the completed runs of each cell, and the runs / failures per cell.
    keys: one array per axis (cell coordinates of every run); returns dicts keyed by the cell tuple."""
    out: dict[tuple[Any, ...], dict[str, float]] = {}
    vals: dict[tuple[Any, ...], list[float]] = {}  # finite y of the completed runs per cell
    for i in range(len(y)):
        k = tuple(kk[i] for kk in keys)
        d = out.setdefault(k, {"n": 0, "failed": 0})
        vk = vals.setdefault(k, [])
        d["n"] += 1
        if ok[i]:
            if np.isfinite(y[i]):
                vk.append(float(y[i]))
        else:
            d["failed"] += 1
    for k, d in out.items():
        v = np.asarray(vals[k], dtype=float)
        d["median"] = float(np.median(v)) if v.size else math.nan
        d["min"] = float(v.min()) if v.size else math.nan
        d["max"] = float(v.max()) if v.size else math.nan
    return out


def heatmap(ax: Axes, xv: Sequence[Any], yv: Sequence[Any], cells: Mapping[tuple[Any, ...], Mapping[str, float]], *,
            xlog: bool = False, ylog: bool = False, zlog: bool = False, label: str = "", cmap: str = "viridis",
            fig: Optional[Figure] = None, vlim: Optional[tuple[float, float]] = None,
            mark_some: bool = True) -> QuadMesh:
    """A heatmap of cells[(x, y)]["median"] on the grid xv x yv; failures marked (see the module doc).
    mark_some: draw the hollow triangle of a cell where some runs failed at its centre (a caller that writes a
    number there draws its own mark beside the number)."""
    from matplotlib.colors import LogNorm, Normalize

    xnum, ynum = _is_num(xv), _is_num(yv)
    xc = np.asarray(xv, dtype=float) if xnum else np.arange(len(xv), dtype=float)
    yc = np.asarray(yv, dtype=float) if ynum else np.arange(len(yv), dtype=float)
    ox, oy = np.argsort(xc), np.argsort(yc)
    xs, ys = xc[ox], yc[oy]
    xkeys = [xv[i] for i in ox]
    ykeys = [yv[i] for i in oy]
    Z = np.full((len(ys), len(xs)), np.nan)
    allfail = np.zeros_like(Z, dtype=bool)
    somefail = np.zeros_like(Z, dtype=bool)
    for j, ky in enumerate(ykeys):
        for i, kx in enumerate(xkeys):
            d = cells.get((kx, ky))
            if d is None:
                continue
            Z[j, i] = d["median"]
            allfail[j, i] = d["failed"] == d["n"] and d["n"] > 0
            somefail[j, i] = 0 < d["failed"] < d["n"]
    fin = Z[np.isfinite(Z)]
    with matplotlib.rc_context(RC):
        xe, ye = _edges(xs, xlog and xnum), _edges(ys, ylog and ynum)
        if vlim is not None:
            lo, hi = vlim
        else:
            lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)
        use_log = zlog and fin.size and lo > 0 and hi / lo > 30
        norm = LogNorm(lo, hi) if use_log else Normalize(lo, hi if hi > lo else lo + 1.0)
        cm = matplotlib.colormaps[cmap].with_extremes(bad="0.82")
        mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(Z), cmap=cm, norm=norm, shading="flat")
        X, Y = np.meshgrid(xs, ys)
        if np.any(~np.isfinite(Z) & ~allfail):
            ax.plot([], [], "s", color="0.82", ms=7, ls="none", label="no value (metric undefined, e.g. never settled)")
        if np.any(allfail):
            ax.plot(X[allfail], Y[allfail], "x", color=FAIL, ms=6, mew=1.6, ls="none",
                    label="every run of the cell failed")
        if mark_some and np.any(somefail):
            ax.plot(X[somefail], Y[somefail], "^", mfc="none", color=FAIL, ms=5, mew=1.1, ls="none",
                    label="some runs of the cell failed")
        if xlog and xnum:
            ax.set_xscale("log")
        if ylog and ynum:
            ax.set_yscale("log")
        ax.set_xlim(xe[0], xe[-1])
        ax.set_ylim(ye[0], ye[-1])
        if not xnum:
            ax.set_xticks(xs)
            ax.set_xticklabels([str(k) for k in xkeys])
        if not ynum:
            ax.set_yticks(ys)
            ax.set_yticklabels([str(k) for k in ykeys])
        ax.grid(False)
        if fig is not None:
            cb = fig.colorbar(mesh, ax=ax, shrink=0.92)
            cb.set_label(label + (" (log)" if use_log else ""))
    return mesh


def _fail_marks(ax: Axes, x: np.ndarray, failed: np.ndarray, total: np.ndarray, label: bool = True) -> None:
    from matplotlib.transforms import blended_transform_factory
    tr = blended_transform_factory(ax.transData, ax.transAxes)
    m = failed > 0
    if np.any(m):
        ax.plot(x[m], np.full(int(m.sum()), 0.95), "x", color=FAIL, ms=7, mew=1.8, transform=tr, ls="none",
                label="failed runs (count/runs at the value)" if label else None)
        for xi, f, n in zip(x[m], failed[m], total[m]):
            ax.annotate(f"{int(f)}/{int(n)}", (xi, 0.95), xycoords=tr, textcoords="offset points", xytext=(0, -11),
                        ha="center", fontsize=7, color=FAIL)


def line_plot(tab_cols: Mapping[str, np.ndarray], axis: Any, metrics: Sequence[str], registry: Mapping[str, Any],
              title: str = "") -> Figure:
    """Line plots of each metric against one axis (see the module doc)."""
    xv_all = tab_cols[axis.name]
    ok = tab_cols["status"] == "ok"
    vals = list(dict.fromkeys(xv_all.tolist()))
    num = _is_num(vals)
    xs = np.asarray(vals, dtype=float) if num else np.arange(len(vals), dtype=float)
    order = np.argsort(xs)
    n = len(metrics)
    fig: Figure
    fig, axs = new_figure(n, 1, size=(7.4, 2.5 * n + 0.9), sharex=True)
    for k, (m, ax) in enumerate(zip(metrics, axs[:, 0])):
        y = np.asarray(tab_cols[m], dtype=float)
        cells = cell_stats(xv_all, [xv_all], y, ok)
        med = np.array([cells[(v,)]["median"] for v in vals])[order]
        lo = np.array([cells[(v,)]["min"] for v in vals])[order]
        hi = np.array([cells[(v,)]["max"] for v in vals])[order]
        fl = np.array([cells[(v,)]["failed"] for v in vals])[order]
        tot = np.array([cells[(v,)]["n"] for v in vals])[order]
        x = xs[order]
        with matplotlib.rc_context(RC):
            ax.plot(x, med, "o-", color=c(1), ms=3.5, label="median over seeds" if np.any(tot > 1) else "run")
            if np.any(tot > 1):
                ax.fill_between(x, lo, hi, color=c(1), alpha=0.2, lw=0, label="min-max over seeds")
            if axis.scale == "log" and num and np.all(x > 0):
                ax.set_xscale("log")
            if _log_ok(np.concatenate([med, lo, hi]), getattr(registry.get(m), "log", False)):
                ax.set_yscale("log")
            _fail_marks(ax, x, fl, tot, label=(k == 0))
            if not num:
                ax.set_xticks(x)
                ax.set_xticklabels([str(vals[i]) for i in order])
        finish(ax, xlabel=axis.name if k == n - 1 else None, ylabel=_label(m, registry),
                title=title if k == 0 else None, loc="best")
    return fig


def heatmaps(tab_cols: Mapping[str, np.ndarray], ax_x: Any, ax_y: Any, metrics: Sequence[str],
             registry: Mapping[str, Any], title: str = "") -> Figure:
    """One heatmap panel per metric over two grid axes (see the module doc)."""
    xv_all, yv_all = tab_cols[ax_x.name], tab_cols[ax_y.name]
    ok = tab_cols["status"] == "ok"
    xv = list(dict.fromkeys(xv_all.tolist()))
    yv = list(dict.fromkeys(yv_all.tolist()))
    n = len(metrics)
    ncol = 1 if n == 1 else 2
    nrow = math.ceil(n / ncol)
    fig: Figure
    fig, axs = new_figure(nrow, ncol, size=(6.2 * ncol, 4.3 * nrow + 0.4))
    flat = list(axs.ravel())
    for k, (m, ax) in enumerate(zip(metrics, flat)):
        cells = cell_stats(xv_all, [xv_all, yv_all], np.asarray(tab_cols[m], dtype=float), ok)
        heatmap(ax, xv, yv, cells, xlog=ax_x.scale == "log", ylog=ax_y.scale == "log",
                zlog=getattr(registry.get(m), "log", False), label=_label(m, registry), fig=fig)
        finish(ax, xlabel=ax_x.name, ylabel=ax_y.name, title=f"{metric_words(m, registry)} ({m})", loc="upper right",
               legend=False)
        ax.grid(False)
        legend_below(ax)
    for ax in flat[n:]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def scatter_plots(tab_cols: Mapping[str, np.ndarray], axes: Sequence[Any], metrics: Sequence[str],
                  registry: Mapping[str, Any], title: str = "") -> Figure:
    """Each metric against each axis (up to 4 axes), failed runs as red x at the top."""
    axes = list(axes)[:4]
    ok = tab_cols["status"] == "ok"
    fig: Figure
    fig, axs = new_figure(len(metrics), len(axes), size=(3.6 * len(axes) + 0.8, 2.6 * len(metrics) + 0.8))
    from matplotlib.transforms import blended_transform_factory
    for i, m in enumerate(metrics):
        y = np.asarray(tab_cols[m], dtype=float)
        for j, a in enumerate(axes):
            ax = axs[i, j]
            xv = tab_cols[a.name]
            num = _is_num(xv.tolist())
            if num:
                x = np.asarray(xv, dtype=float)
            else:
                cats = list(dict.fromkeys(xv.tolist()))
                x = np.array([cats.index(v) for v in xv], dtype=float)
            with matplotlib.rc_context(RC):
                good = ok & np.isfinite(y)
                ax.plot(x[good], y[good], ".", color=c(1), ms=3, alpha=0.7, label="completed run")
                bad = ~ok
                if np.any(bad):
                    tr = blended_transform_factory(ax.transData, ax.transAxes)
                    ax.plot(x[bad], np.full(int(bad.sum()), 0.95), "x", color=FAIL, ms=5, mew=1.2, ls="none",
                            transform=tr, label="failed run")
                if a.scale == "log" and num and np.all(x > 0):
                    ax.set_xscale("log")
                if _log_ok(y[good], getattr(registry.get(m), "log", False)):
                    ax.set_yscale("log")
                if not num:
                    ax.set_xticks(range(len(cats)))
                    ax.set_xticklabels([str(v) for v in cats])
            finish(ax, xlabel=a.name if i == len(metrics) - 1 else None,
                    ylabel=_label(m, registry) if j == 0 else None, legend=(i == 0 and j == 0))
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def sweep_figures(tab: pa.Table, plan: Any, registry: Mapping[str, Any],
                  metrics: Optional[Sequence[str]] = None) -> dict[str, Figure]:
    """The figures of a finished sweep, by file stem."""
    from avservo.sweep.reading import table_columns

    cols = table_columns(tab)
    sp = plan.spec
    mets = list(metrics or sp.metrics)[:6]
    axes = sp.axes
    title = f"{sp.name}: {len(cols['status'])} runs"
    if len(axes) == 1 and sp.design == "grid":
        return {"lines": line_plot(cols, axes[0], mets, registry, title)}
    if len(axes) == 2 and sp.design == "grid":
        return {"heatmaps": heatmaps(cols, axes[0], axes[1], mets, registry, title)}
    return {"scatter": scatter_plots(cols, axes, mets, registry, title)}


def save_all(figs: Mapping[str, Figure], out_dir: str | PathLike[str], fmt: str = "png") -> list[Path]:
    """Save every figure as OUT_DIR/STEM.FMT; the paths."""
    from pathlib import Path
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [figstyle.save(fig, out_dir / stem, fmt) for stem, fig in figs.items()]


__all__ = ["heatmap", "heatmaps", "line_plot", "scatter_plots", "sweep_figures", "save_all", "cell_stats", "GREY"]
