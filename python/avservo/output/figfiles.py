"""Saving a figure into an output directory as the `Figure` a report embeds."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from avservo.output.document import Figure


def figure_file(fig: Any, out_dir: Path, stem: str, fmt: str, caption: str) -> Figure:
    """Save ``fig`` as OUT/figures/STEM.FMT (atomically) and return the Figure that embeds it in a report
    (for fmt = pdf, a PNG copy is embedded)."""
    from avservo.output import figstyle
    (Path(out_dir) / "figures").mkdir(parents=True, exist_ok=True)
    path = figstyle.save(fig, Path(out_dir) / "figures" / stem, fmt)
    data, mime = ((figstyle.png_bytes(fig), "image/png") if fmt == "pdf" else
                  (path.read_bytes(), "image/png" if fmt == "png" else "image/svg+xml"))
    return Figure(f"figures/{path.name}", caption, data, mime)


def report_figure(fig: Any, out_dir: Path, stem: str, caption: str, extra: Sequence[str] = ()) -> Figure:
    """Save ``fig`` as OUT/figures/STEM.png (300 dpi) and STEM.svg (plus STEM.FMT for each of ``extra``),
    atomically, and return the Figure that embeds the PNG in a report."""
    from avservo.output import figstyle
    (Path(out_dir) / "figures").mkdir(parents=True, exist_ok=True)
    paths, png = figstyle.save_report(fig, Path(out_dir) / "figures" / stem, extra)
    return Figure(f"figures/{paths[0].name}", caption, png, "image/png", [f"figures/{p.name}" for p in paths[1:]])
