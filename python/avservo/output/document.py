"""The document model of every report: :class:`Doc` (headings, paragraphs, tables, figures, lists)
written as report.md and as a self-contained report.html.

Text blocks use a tiny inline markup shared by both outputs: `code` and **bold**.
"""
from __future__ import annotations
import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence, Union


@dataclass
class Figure:
    path: str            # relative to the output dir
    caption: str
    data: bytes          # embedded image bytes
    mime: str
    also: list[str] = field(default_factory=list)  # the other files of the same figure (e.g. its SVG), relative


#: One line of the report's file list: a file (or the files of one figure), relative, and its description.
FileEntry = tuple[Union[str, list[str]], str]


@dataclass
class Doc:
    blocks: list[tuple[Any, ...]] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items: Sequence[str]) -> None:
        self.blocks.append(("ul", list(items)))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        self.blocks.append(("table", list(header), [[str(x) for x in r] for r in rows]))

    def fig(self, f: Figure) -> None:
        self.blocks.append(("fig", f))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    # -- markdown
    def to_markdown(self) -> str:
        out = []
        for b in self.blocks:
            k = b[0]
            if k == "h":
                out.append("#" * b[1] + " " + b[2])
            elif k == "p":
                out.append(b[1])
            elif k == "ul":
                out.append("\n".join("- " + it for it in b[1]))
            elif k == "table":
                hdr, rows = b[1], b[2]
                def esc(x: str) -> str:
                    return x.replace("|", "\\|")
                lines = ["| " + " | ".join(esc(h) for h in hdr) + " |", "|" + "---|" * len(hdr)]
                lines += ["| " + " | ".join(esc(x) for x in r) + " |" for r in rows]
                out.append("\n".join(lines))
            elif k == "fig":
                f = b[1]
                out.append(f"![{f.caption}]({f.path})\n\n*{f.caption}*")
            elif k == "code":
                out.append("```\n" + b[1] + "\n```")
        return "\n\n".join(out) + "\n"

    # -- html
    def to_html(self, title: str) -> str:
        body = []
        for b in self.blocks:
            k = b[0]
            if k == "h":
                lvl = min(b[1], 6)
                anchor = re.sub(r"[^a-z0-9]+", "-", b[2].lower()).strip("-")
                body.append(f'<h{lvl} id="{anchor}">{_inline(b[2])}</h{lvl}>')
            elif k == "p":
                body.append(f"<p>{_inline(b[1])}</p>")
            elif k == "ul":
                body.append("<ul>" + "".join(f"<li>{_inline(it)}</li>" for it in b[1]) + "</ul>")
            elif k == "table":
                hdr = "".join(f"<th>{_inline(h)}</th>" for h in b[1])
                rows = "".join("<tr>" + "".join(f"<td>{_inline(x)}</td>" for x in r) + "</tr>" for r in b[2])
                body.append(f'<div class="tw"><table><thead><tr>{hdr}</tr></thead><tbody>{rows}</tbody></table></div>')
            elif k == "fig":
                f = b[1]
                src = f"data:{f.mime};base64," + base64.b64encode(f.data).decode("ascii")
                body.append(f'<figure><img src="{src}" alt="{html.escape(f.caption)}">'
                            f"<figcaption>{_inline(f.caption)}</figcaption></figure>")
            elif k == "code":
                body.append(f"<pre>{html.escape(b[1])}</pre>")
        css = ("body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;"
               "padding:0 1em;line-height:1.45;color:#222}table{border-collapse:collapse;font-size:0.9em;margin:0.6em 0}"
               "td,th{border:1px solid #ccc;padding:3px 7px;text-align:left;vertical-align:top}th{background:#f2f2f2}"
               ".tw{overflow-x:auto}code,pre{background:#f5f5f5;border-radius:3px}code{padding:0 3px}"
               "pre{padding:0.6em;overflow-x:auto}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}"
               "figcaption{font-size:0.9em;color:#555}h1{border-bottom:2px solid #ddd}h2{border-bottom:1px solid #eee;"
               "margin-top:1.6em}")
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(title)}</title><style>{css}</style></head><body>\n"
                + "\n".join(body) + "\n</body></html>\n")


def _inline(s: str) -> str:
    parts = re.split(r"(`[^`]*`)", s)
    out = []
    for p in parts:
        if len(p) >= 2 and p.startswith("`") and p.endswith("`"):
            out.append("<code>" + html.escape(p[1:-1]) + "</code>")
        else:
            e = html.escape(p)
            e = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", e)
            e = re.sub(r"\*([^*\s][^*]*?)\*", r"<em>\1</em>", e)
            out.append(e)
    return "".join(out)


def write(doc: Doc, out_dir: Path, title: str = "avservo reproduction report") -> tuple[Path, Path]:
    md = out_dir / "report.md"
    ht = out_dir / "report.html"
    from avservo import atomic
    atomic.write_text(md, doc.to_markdown())
    atomic.write_text(ht, doc.to_html(title))
    return md, ht
