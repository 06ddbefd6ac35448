"""report.html from report.md: the one HTML renderer of every report.

The markdown a report writes (`avservo.output.document.Section.markdown()`) is parsed by markdown-it-py
(CommonMark with its table rule, raw HTML off, so a ``<`` in the text stays text) and rendered with three
small overrides: an image's ``src`` (a path relative to the output directory) is replaced by the figure's
bytes as a base64 data URI, so report.html is self-contained; tables are wrapped in a horizontally
scrolling ``div``; headings get an ``id`` from their text.
"""
from __future__ import annotations

import base64
import html
import re
from typing import Any, Iterable, Mapping, Protocol, Sequence

CSS = ("body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;"
       "padding:0 1em;line-height:1.45;color:#222}table{border-collapse:collapse;font-size:0.9em;margin:0.6em 0}"
       "td,th{border:1px solid #ccc;padding:3px 7px;text-align:left;vertical-align:top}th{background:#f2f2f2}"
       ".tw{overflow-x:auto}code,pre{background:#f5f5f5;border-radius:3px}code{padding:0 3px}"
       "pre{padding:0.6em;overflow-x:auto}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}"
       "figcaption{font-size:0.9em;color:#555}h1{border-bottom:2px solid #ddd}h2{border-bottom:1px solid #eee;"
       "margin-top:1.6em}")


class Embeddable(Protocol):
    """What the renderer needs of a figure (`avservo.output.document.Figure` is one)."""

    path: str
    data: bytes
    mime: str


def anchor(text: str) -> str:
    """The ``id`` of a heading: its markdown text lower-cased, every run of other characters a hyphen.

    Parameters
    ----------
    text : str
        The heading's text as written in the markdown.

    Returns
    -------
    str
        The anchor, e.g. ``"key-metrics-main-run"``.
    """
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def data_uri(fig: Embeddable) -> str:
    """A figure's bytes as a ``data:`` URI.

    Parameters
    ----------
    fig : Embeddable
        The figure (its ``mime`` and ``data``).

    Returns
    -------
    str
        ``data:MIME;base64,...``.
    """
    return f"data:{fig.mime};base64," + base64.b64encode(fig.data).decode("ascii")


def parser() -> Any:
    """The markdown-it-py parser of the reports, with the renderer overrides of this module.

    Returns
    -------
    markdown_it.MarkdownIt
        CommonMark with tables, raw HTML disabled; images, tables and headings rendered as described in
        the module docstring. The figures to embed are passed per render in ``env["figures"]`` (path ->
        figure).
    """
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")

    def image(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: Mapping[str, Any]) -> str:
        tok = tokens[idx]
        src = str(tok.attrGet("src"))
        figs: Mapping[str, Embeddable] = env.get("figures", {})
        if src not in figs:
            raise ValueError(f"report.html: the image {src!r} is not one of the document's figures")
        tok.attrSet("src", data_uri(figs[src]))
        return str(self.image(tokens, idx, options, env))

    def table_open(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: Any) -> str:
        return '<div class="tw">' + str(self.renderToken(tokens, idx, options, env))

    def table_close(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: Any) -> str:
        return str(self.renderToken(tokens, idx, options, env)) + "</div>\n"

    def heading_open(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: Any) -> str:
        tokens[idx].attrSet("id", anchor(tokens[idx + 1].content))
        return str(self.renderToken(tokens, idx, options, env))

    md.add_render_rule("image", image)
    md.add_render_rule("table_open", table_open)
    md.add_render_rule("table_close", table_close)
    md.add_render_rule("heading_open", heading_open)
    return md


def render(markdown: str, figures: Iterable[Embeddable], title: str) -> str:
    """A self-contained HTML page from a report's markdown.

    Parameters
    ----------
    markdown : str
        The report's markdown (what report.md holds).
    figures : iterable of Embeddable
        Every figure the markdown shows, matched to its image by ``path``.
    title : str
        The page's ``<title>``.

    Returns
    -------
    str
        The page, every figure embedded as a data URI.

    Raises
    ------
    ValueError
        If the markdown shows an image that is not among ``figures``.
    """
    body = str(parser().render(markdown, {"figures": {f.path: f for f in figures}}))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>\n"
            + body + "</body></html>\n")
