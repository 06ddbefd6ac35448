"""The reports' templates: Jinja2, markdown out.

Each tool keeps its templates as package data beside its code (``avservo/reproduce/templates/``,
``avservo/compare/templates/``). A template
holds a document's skeleton or a section's fixed prose, one paragraph a line as in the markdown it writes,
and is filled with values computed in Python; the filters ``g``, ``pct``, ``bullets``, ``table``,
``figure`` and ``code`` write numbers and blocks the way `avservo.output.numbers` and
`avservo.output.document` do. Undefined names are errors (``StrictUndefined``).
"""
from __future__ import annotations

import functools
from typing import Any, Iterable, Mapping, Optional

from avservo.output import document, numbers
from avservo.output.document import Doc, Figure, Section


@functools.lru_cache(maxsize=None)
def environment(package: str) -> Any:
    """The Jinja2 environment of one tool package's templates.

    Parameters
    ----------
    package : str
        The package whose ``templates/`` folder holds the templates, e.g. ``"avservo.reproduce"``.

    Returns
    -------
    jinja2.Environment
        No autoescaping (the output is markdown), blocks trimmed, undefined names an error.
    """
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader(package, "templates"), autoescape=False, trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=False, undefined=jinja2.StrictUndefined)
    env.filters.update(g=numbers.g, pct=numbers.pct, bullets=document.bullets, figure=document.figure,
                       code=document.code)
    env.globals.update(table=document.table, heading=document.heading)
    return env


def render(package: str, name: str, /, **values: Any) -> str:
    """Render one template to markdown.

    Parameters
    ----------
    package : str
        The tool package that holds the template (see `environment()`).
    name : str
        The template's file name, e.g. ``"report.md.j2"``.
    **values
        The values it is filled with.

    Returns
    -------
    str
        The markdown, without a trailing newline.
    """
    return str(environment(package).get_template(name).render(**values)).rstrip("\n")


def section(package: str, name: str, shows: Iterable[Figure] = (), /, **values: Any) -> Section:
    """A section from a template: its rendered markdown as one block, with the figures it shows.

    Parameters
    ----------
    package, name : str
        The template (see `render()`).
    shows : iterable of Figure
        The figures the template shows (report.html embeds them); positional, so that no value's name is
        taken.
    **values
        The values it is filled with.

    Returns
    -------
    Section
        The section.
    """
    s = Section()
    s.md(render(package, name, **values), shows)
    return s


def compose(package: str, name: str, slots: Mapping[str, Optional[Section]], /, **values: Any) -> Doc:
    """A whole report from its skeleton template, each named slot filled with a section.

    The skeleton names its slots (``{{ conclusion }}``, ``{% if robustness %}...``); each is given the
    markdown of its section, or ``""`` for a section that is None or empty, so the skeleton leaves it out.
    The report's figures are those of its sections, in slot order.

    Parameters
    ----------
    package, name : str
        The skeleton template (see `render()`).
    slots : mapping of str to Section or None
        The sections, by slot name.
    **values
        The skeleton's other values.

    Returns
    -------
    Doc
        The report.
    """
    text = render(package, name, **values, **{k: (s.markdown() if s else "") for k, s in slots.items()})
    d = Doc()
    d.md(text, [f for s in slots.values() if s for f in s.figures])
    return d
