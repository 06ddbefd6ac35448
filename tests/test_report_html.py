"""report.html is rendered from report.md (markdown-it-py): the same text, tables and figures, and every
figure embedded (issue 18: one source for each document)."""
from __future__ import annotations

import base64
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from avservo.output import html as H
from avservo.output.document import Doc, Figure

_PNG = b"\x89PNG\r\n\x1a\n" + b"0" * 16
# characters that are markup in one of the two forms (and so may be in one and not the other)
_MARKUP = str.maketrans("", "", "*`_\\|#")


class _Text(HTMLParser):
    """The visible text of a page (an image counts as its alt text), the data URIs of its images and the
    number of its tables."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.parts: list[str] = []
        self.srcs: list[str] = []
        self.tables = 0
        self._skip = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in ("style", "title", "script"):
            self._skip += 1
        elif tag == "img":
            a = dict(attrs)
            self.parts.append(a.get("alt") or "")
            self.srcs.append(a.get("src") or "")
        elif tag == "table":
            self.tables += 1

    def handle_endtag(self, tag: str) -> None:
        if tag in ("style", "title", "script"):
            self._skip -= 1

    def handle_data(self, data: str) -> None:
        if not self._skip:
            self.parts.append(data)


def _flat(text: str) -> str:
    """Text without markup characters and without whitespace (tags and markdown syntax break lines and words
    differently)."""
    return "".join(text.translate(_MARKUP).split())


def markdown_text(md: str) -> str:
    """What a reader of the markdown sees: images as their alt text; no table rules, fences, list or heading
    markers."""
    lines = []
    for ln in md.splitlines():
        if re.fullmatch(r"\|(---\|)+", ln) or ln.startswith("```"):
            continue
        ln = re.sub(r"^(- |#+ )", "", ln)
        lines.append(re.sub(r"!\[([^\]]*)\]\([^)]*\)", r" \1 ", ln))
    return _flat("\n".join(lines))


def _same(got: str, want: str) -> None:
    if got != want:
        i = next((k for k, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))
        pytest.fail(f"report.html and report.md differ at {i}:\n html: ...{got[max(0, i - 80):i + 80]}\n"
                    f"   md: ...{want[max(0, i - 80):i + 80]}")


def html_page(page: str) -> _Text:
    p = _Text()
    p.feed(page)
    return p


def assert_html_shows_markdown(out: Path) -> None:
    """OUT/report.html shows the text and tables of OUT/report.md, and embeds every image it links, with the
    bytes of the linked file."""
    md = (out / "report.md").read_text(encoding="utf-8")
    page = html_page((out / "report.html").read_text(encoding="utf-8"))
    _same(_flat("".join(page.parts)), markdown_text(md))
    assert page.tables == len(re.findall(r"^\|(---\|)+$", md, flags=re.M))
    links = re.findall(r"!\[[^\]]*\]\(([^)]*)\)", md)
    assert len(page.srcs) == len(links) and all(s.startswith("data:image/") for s in page.srcs)
    for path, src in zip(links, page.srcs):
        if path.endswith((".png", ".svg")):  # a PDF figure embeds a PNG copy
            assert base64.b64decode(src.split(",", 1)[1]) == (out / path).read_bytes(), path


def _doc() -> Doc:
    d = Doc()
    d.h(1, "Title with `code`")
    d.p("A paragraph with **bold**, *italics*, `a | b`, |e_c| < 1 px and θ_i* (no emphasis) & <not a tag>.")
    d.ul(["one `x`", "two **y**"])
    d.table(["metric", "value"], [("rms |e_c|", "0.1 px"), ("`code|pipe`", "2")])
    d.fig(Figure("figures/a.png", "rms |e_c| against γ", _PNG, "image/png"))
    d.code("verbatim <text>")
    return d


def test_every_block_is_rendered_once_from_the_markdown(tmp_path: Path) -> None:
    d = _doc()
    page = d.to_html("t")
    assert page == H.render(d.to_markdown(), d.figures, "t")
    assert '<h1 id="title-with-code">' in page and "<strong>bold</strong>" in page and "<em>italics</em>" in page
    assert "<code>a | b</code>" in page and "&lt;not a tag&gt;" in page and '<div class="tw"><table>' in page
    assert "<td>rms |e_c|</td>" in page and "<code>code|pipe</code>" in page
    assert "data:image/png;base64," + base64.b64encode(_PNG).decode() in page and 'src="figures/' not in page
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "a.png").write_bytes(_PNG)
    from avservo.output import document
    document.write(d, tmp_path, "t")
    assert_html_shows_markdown(tmp_path)


def test_an_image_that_is_not_a_figure_of_the_document_is_an_error() -> None:
    d = Doc()
    d.p("![x](figures/missing.png)")
    with pytest.raises(ValueError, match="not one of the document's figures"):
        d.to_html("t")


def test_sections_compose_by_slot_not_by_heading() -> None:
    from avservo.output.document import Section
    a, b = Section(), Section()
    a.h(2, "A")
    b.h(2, "Parameters and their sources")  # a heading's text places nothing
    a.add(b)
    assert a.markdown() == "## A\n\n## Parameters and their sources" and not Section()
