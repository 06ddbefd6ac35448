"""Figure style shared by every tool: colours, rc settings, axes helpers, and saving a figure
(matplotlib Figure objects with the Agg canvas; no pyplot, and the global backend is left alone).

Colour code everywhere: component/index 1 blue, 2 orange, 3 green, 4 red, 5 purple; desired or
matching values are dashed in the colour of their component.
"""
from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

from avservo._extras import need as _need
_need("matplotlib", "avservo.figures")
import matplotlib  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from avservo import atomic
if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.transforms import Transform
    from matplotlib.typing import LegendLocType, RcKeyType


COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")


GREY = "0.35"


RC: dict[RcKeyType, Any] = {"font.size": 9.5, "axes.grid": True, "grid.alpha": 0.3, "axes.titlesize": 10.5, "legend.fontsize": 8.5,
      "legend.framealpha": 0.85, "lines.linewidth": 1.4, "savefig.dpi": 130}


def c(i: int) -> str:
    """Colour of component i (1-based)."""
    return COLORS[(i - 1) % len(COLORS)]


def new_figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (7.0, 4.2),
         **kw: Any) -> tuple[Figure, np.ndarray]:
    """A figure in the package's style with an (nrows, ncols) array of axes (constrained layout)."""
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)
        axs = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axs


def finish(ax: Axes, xlabel: Optional[str] = None, ylabel: Optional[str] = None, title: Optional[str] = None,
            legend: bool = True, loc: LegendLocType = "best", ncol: int = 1) -> None:
    """Label, title and (with ``legend``) the legend of ``ax``, in the package's style."""
    with matplotlib.rc_context(RC):
        if xlabel:
            ax.set_xlabel(xlabel)
        if ylabel:
            ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        ax.grid(True, alpha=0.3)
        if legend and ax.get_legend_handles_labels()[0]:
            ax.legend(loc=loc, fontsize=RC["legend.fontsize"], framealpha=0.85, ncol=ncol)


def plain_log_y(ax: Axes) -> None:
    """Log y axis with plain tick labels (1, 2, 5 per decade)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    ax.set_yscale("log")
    lo, hi = ax.get_ylim()
    wide = lo > 0 and hi / lo > 1e3
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0,) if wide else (1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def rms_series(ax: Axes, tr: Transform, xs: npt.ArrayLike, cells: Sequence[Mapping[str, Any]], color: str,
                label: str, y_broken: float, marker: str = "o", annotate: bool = True, describe: bool = True) -> None:
    """Mean rms per cell with the interval as error bars; a cell whose runs all stopped is an x at y_broken
    (axes fraction) with "k/n stopped"; a partly broken cell gets the count next to its point.
    annotate=False: no counts written (many series in one panel); describe=False: the legend names the series
    only (the caption says what the bars are)."""
    xs = np.asarray(xs, dtype=float)
    m = np.array([np.nan if c.get("mean_rms_px") is None else c["mean_rms_px"] for c in cells], dtype=float)
    lo = np.array([np.nan if c.get("ci95_lo_px") is None else c["ci95_lo_px"] for c in cells], dtype=float)
    hi = np.array([np.nan if c.get("ci95_hi_px") is None else c["ci95_hi_px"] for c in cells], dtype=float)
    ok = np.isfinite(m)
    single = ok & ~np.isfinite(lo)
    multi = ok & np.isfinite(lo)
    if np.any(ok):
        ax.plot(xs[ok], m[ok], "-", color=color, lw=1.0, alpha=0.6)
    if np.any(multi):
        # a lower bound at or below 0 cannot be drawn on the log axis: the bar stops just above 0
        lower = np.minimum(m[multi] - lo[multi], 0.999 * m[multi])
        ax.errorbar(xs[multi], m[multi], yerr=[lower, hi[multi] - m[multi]], fmt=marker, color=color, ms=5,
                    capsize=4, lw=1.3, label=f"{label}: mean, 95 % t-interval over seeds" if describe else label)
    if np.any(single):
        ax.plot(xs[single], m[single], marker, mfc="white", color=color, ms=6, mew=1.6,
                label=f"{label}: one run (no randomness in the cell)" if describe or not np.any(multi) else None)
    first = True
    for i, (x, cell) in enumerate(zip(xs, cells)):
        k, n = cell["n_broken"], cell["n_runs"]
        if not k:
            continue
        if ok[i] and not annotate:
            continue
        if ok[i]:
            ax.annotate(f"{k}/{n} stopped\n(mean of {n - k})", (x, m[i]), textcoords="offset points", xytext=(6, 4),
                        color=c_red() if color == c(1) else color, fontsize=8)
        else:
            ax.plot([x], [y_broken], "x", color=c_red() if color == c(1) else color, ms=10, mew=2.2, transform=tr,
                    label=(f"{label}: every run stopped" if first and describe else None))
            first = False
            if not annotate:
                continue
            ts = cell.get("t_stop_max_s")
            when = f"\nby t = {ts:.3g} s" if ts is not None else ""
            ax.text(x, y_broken - 0.04, f"{k}/{n} stopped{when}", transform=tr, ha="center", va="top", fontsize=7.5,
                    color=c_red() if color == c(1) else color)


def positive_range(cells: Sequence[Mapping[str, Any]],
                   keys: Sequence[str] = ("ci95_lo_px", "mean_rms_px", "ci95_hi_px")) -> tuple[float, float]:
    """(smallest, largest) positive value of the given keys over the cells; (inf, 0) when there is none."""
    lo, hi = math.inf, 0.0
    for cc in cells:
        for k in keys:
            val = cc.get(k)
            if val is not None and val > 0:
                lo, hi = min(lo, val), max(hi, val)
    return lo, hi


def c_red() -> str:
    """The palette's red."""
    return c(4)


def legend_below(ax: Axes, ncol: int = 2) -> None:
    """The legend of ``ax`` below the axes, in ``ncol`` columns."""
    with matplotlib.rc_context(RC):
        h, lab = ax.get_legend_handles_labels()
        if h:
            ax.legend(h, lab, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=ncol,
                      fontsize=RC["legend.fontsize"], framealpha=0.85)


def save(fig: Figure, path_stem: Path, fmt: str) -> Path:
    """Save ``fig`` as PATH_STEM.FMT atomically, at the style's dpi; the path."""
    path = Path(f"{path_stem}.{fmt}")
    with matplotlib.rc_context(RC):
        atomic.savefig(fig, path, format=fmt, dpi=RC["savefig.dpi"], metadata=_meta(fmt))
    return path


REPORT_DPI = 300


REPORT_FORMATS = ("png", "svg")  # every figure of a report, always; the HTML embeds the PNG


def png_300(fig: Figure, dpi: int = REPORT_DPI) -> bytes:
    """The figure as a PNG at ``dpi``, with a palette of at most 256 colours where Pillow is installed (the
    plots use a few thousand colours, nearly all antialiasing shades; the palette keeps the file about the
    size of a 130 dpi full-colour PNG)."""
    buf = io.BytesIO()
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        with matplotlib.rc_context(RC):
            fig.savefig(buf, format="png", dpi=dpi, metadata=_meta("png"))
        return buf.getvalue()
    with matplotlib.rc_context(RC):
        fig.savefig(buf, format="raw", dpi=dpi)  # RGBA pixels: no PNG encoded only to be decoded again
    raw = buf.getvalue()
    w, h = int(fig.get_figwidth() * dpi), int(fig.get_figheight() * dpi)  # the Agg renderer's size
    im: Image.Image
    if w * h * 4 != len(raw):  # pragma: no cover - a backend that sizes its canvas otherwise
        buf = io.BytesIO()
        with matplotlib.rc_context(RC):
            fig.savefig(buf, format="png", dpi=dpi, metadata=_meta("png"))
        im = Image.open(io.BytesIO(buf.getvalue()))
        im.load()
    else:
        im = Image.frombuffer("RGBA", (w, h), raw, "raw", "RGBA", 0, 1)
    q = im.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    q.save(out, format="png", dpi=(dpi, dpi))
    return out.getvalue()


def save_report(fig: Figure, path_stem: Path, extra: Sequence[str] = ()) -> tuple[list[Path], bytes]:
    """A report figure as STEM.png (300 dpi) and STEM.svg, plus STEM.FMT for each of ``extra`` (e.g. "pdf"),
    each written atomically; returns the paths (PNG first) and the PNG's bytes (to embed in the HTML)."""
    path_stem = Path(path_stem)
    png = png_300(fig)
    paths = [atomic.write_bytes(Path(f"{path_stem}.png"), png)]
    # The PNG's draw has laid the figure out (constrained layout, in figure fractions: the same at any dpi).
    # Without a layout engine the other formats keep that layout and draw once, not twice (a layout pass and
    # the drawing); the engine is put back afterwards.
    engine = fig.get_layout_engine()
    with matplotlib.rc_context({**RC, "figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)
    try:
        for fmt in ("svg", *[f for f in extra if f not in REPORT_FORMATS]):
            path = Path(f"{path_stem}.{fmt}")
            with matplotlib.rc_context({**RC, "svg.hashsalt": "avservo"}):
                atomic.savefig(fig, path, format=fmt, dpi=REPORT_DPI, metadata=_meta(fmt))
            paths.append(path)
    finally:
        fig.set_layout_engine(engine)
    return paths, png


def _meta(fmt: str) -> dict[str, Optional[str]]:
    # fixed metadata so repeated runs write identical files where the backend allows it
    if fmt == "png":
        return {"Software": None}
    if fmt == "svg":
        return {"Date": None}
    if fmt == "pdf":
        return {"CreationDate": None}
    return {}


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """``fig`` as PNG bytes at ``dpi``, for embedding in a report."""
    buf = io.BytesIO()
    with matplotlib.rc_context(RC):
        fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
