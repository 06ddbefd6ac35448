"""The document model of every report, and the one place its markdown is written.

A report is a `Doc`: a list of markdown blocks and the `Figure` objects they show. Its
pieces are `Section` objects (a ``Doc`` is one), composed explicitly: a report's skeleton template
names its slots and the builder fills each with a section
(`avservo.output.templates.compose()`); nothing is placed by searching for heading text. Fixed prose
lives in the templates; the block methods below (`Section.h()`, `Section.p()`, ...) and the
module's block functions, which the templates use as filters, write the computed tables, lists and
figures. report.md is `Doc.to_markdown()`; report.html is rendered from that same markdown by
`avservo.output.html.render()`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence, Union


@dataclass
class Figure:
    """A figure a report shows: its file and the bytes report.html embeds.

    Parameters
    ----------
    path : str
        The image file, relative to the output directory (the markdown links it).
    caption : str
        The caption (also the image's alt text).
    data : bytes
        The image bytes embedded in report.html.
    mime : str
        Their MIME type (``image/png``, ``image/svg+xml``).
    also : list of str
        The other files of the same figure (e.g. its SVG), relative.
    """

    path: str
    caption: str
    data: bytes
    mime: str
    also: list[str] = field(default_factory=list)


#: One line of the report's file list: a file (or the files of one figure), relative, and its description.
FileEntry = tuple[Union[str, list[str]], str]


def heading(level: int, text: str) -> str:
    """A markdown heading.

    Parameters
    ----------
    level : int
        1 for the title, 2 for a section, ...
    text : str
        The heading's text.

    Returns
    -------
    str
        ``"## text"`` for level 2.
    """
    return "#" * level + " " + text


def bullets(items: Iterable[str]) -> str:
    """A markdown bullet list, one item a line.

    Parameters
    ----------
    items : iterable of str
        The items' text (inline markdown).

    Returns
    -------
    str
        ``"- a\\n- b"``.
    """
    return "\n".join("- " + it for it in items)


def table(header: Sequence[Any], rows: Iterable[Sequence[Any]]) -> str:
    """A markdown (GFM) table; a ``|`` in a cell is escaped.

    Parameters
    ----------
    header : sequence
        The column headings.
    rows : iterable of sequences
        The rows; every cell is written with ``str``.

    Returns
    -------
    str
        The header line, the separator line and one line a row.
    """
    def esc(x: Any) -> str:
        return str(x).replace("|", "\\|")
    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def figure(f: Figure) -> str:
    """A figure in markdown: the image, then its caption in italics.

    Parameters
    ----------
    f : Figure
        The figure.

    Returns
    -------
    str
        ``"![caption](path)\\n\\n*caption*"``.
    """
    return f"![{f.caption}]({f.path})\n\n*{f.caption}*"


def code(text: str) -> str:
    """A fenced code block.

    Parameters
    ----------
    text : str
        The block's text, verbatim.

    Returns
    -------
    str
        The text between two lines of three backticks.
    """
    return "```\n" + text + "\n```"


def file_items(files: Iterable[FileEntry]) -> list[str]:
    """The items of a report's "Files" list: each file (or the files of one figure) in code, then its
    description.

    Parameters
    ----------
    files : iterable of FileEntry
        (file or list of files, description); an empty description leaves the colon out.

    Returns
    -------
    list of str
        One item per entry, e.g. ``"`config.toml`: the configuration used"``.
    """
    return [", ".join(f"`{n}`" for n in (f if isinstance(f, (list, tuple)) else [f])) + (f": {desc}" if desc else "")
            for f, desc in files]


@dataclass
class Section:
    """A piece of a report: markdown blocks (separated by one blank line) and the figures they show.

    Build one with the block methods, or from a template (`avservo.output.templates.section()`); add
    another section's blocks with `add()`.

    Parameters
    ----------
    blocks : list of str
        The markdown blocks, in order.
    figures : list of Figure
        The figures the blocks show (report.html embeds them).
    """

    blocks: list[str] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        """Append a heading (see `heading()`)."""
        self.blocks.append(heading(level, text))

    def p(self, text: str) -> None:
        """Append a paragraph (inline markdown: `code`, **bold**, *italics*)."""
        self.blocks.append(text)

    def ul(self, items: Sequence[str]) -> None:
        """Append a bullet list (see `bullets()`)."""
        self.blocks.append(bullets(items))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        """Append a table (see `table()`)."""
        self.blocks.append(table(header, rows))

    def fig(self, f: Figure) -> None:
        """Append a figure (see `figure()`) and keep it for report.html."""
        self.blocks.append(figure(f))
        self.figures.append(f)

    def code(self, text: str) -> None:
        """Append a fenced code block (see `code()`)."""
        self.blocks.append(code(text))

    def md(self, text: str, figures: Iterable[Figure] = ()) -> None:
        """Append markdown written elsewhere (a rendered template) as one block, with the figures it shows.

        Parameters
        ----------
        text : str
            The markdown, without a trailing newline.
        figures : iterable of Figure
            The figures it shows.
        """
        self.blocks.append(text)
        self.figures.extend(figures)

    def add(self, other: "Section") -> None:
        """Append another section's blocks and figures.

        Parameters
        ----------
        other : Section
            The section to append.
        """
        self.blocks.extend(other.blocks)
        self.figures.extend(other.figures)

    def markdown(self) -> str:
        """The section's markdown: its blocks separated by a blank line, no trailing newline.

        Returns
        -------
        str
            The markdown.
        """
        return "\n\n".join(self.blocks)

    def __bool__(self) -> bool:
        return bool(self.blocks)


@dataclass
class Doc(Section):
    """A whole report: a `Section` written as report.md and rendered as report.html."""

    def to_markdown(self) -> str:
        """report.md: the markdown with a final newline.

        Returns
        -------
        str
            The markdown file's text.
        """
        return self.markdown() + "\n"

    def to_html(self, title: str) -> str:
        """report.html: the same markdown rendered by `avservo.output.html.render()`, figures embedded.

        Parameters
        ----------
        title : str
            The page's title.

        Returns
        -------
        str
            The self-contained HTML page.
        """
        from avservo.output import html
        return html.render(self.to_markdown(), self.figures, title)


def write(doc: Doc, out_dir: Path, title: str = "avservo reproduction report") -> tuple[Path, Path]:
    """Write OUT/report.md and OUT/report.html (atomically) from one document.

    Parameters
    ----------
    doc : Doc
        The report.
    out_dir : Path
        The output directory.
    title : str
        The HTML page's title.

    Returns
    -------
    (Path, Path)
        The paths of report.md and report.html.
    """
    md = out_dir / "report.md"
    ht = out_dir / "report.html"
    from avservo import atomic
    text = doc.to_markdown()
    atomic.write_text(md, text)
    from avservo.output import html
    atomic.write_text(ht, html.render(text, doc.figures, title))
    return md, ht
