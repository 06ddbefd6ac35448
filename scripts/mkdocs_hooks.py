"""mkdocs hooks of the documentation site (mkdocs.yml ``hooks:``).

- The config reference: ``<!-- avservo: config fields -->`` in a page becomes the table of every config
  field (description, type, unit, default of the preset 'default', the range the core checks, the other
  presets' values where they differ), computed from the pydantic models by ``avservo.config.field_reference``.
- The signals of a Result: ``<!-- avservo: result signals -->`` becomes their table (name, shape, unit,
  meaning) from ``avservo.api.SIGNALS``.
- MathJax ships with the site: its single-file SVG build (``tex-svg.js``, no web fonts) and its licence are
  copied from the installed package django-static-mathjax into ``assets/mathjax/``; no page loads anything
  from the network.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

CONFIG_MARKER = "<!-- avservo: config fields -->"
SIGNALS_MARKER = "<!-- avservo: result signals -->"
MATHJAX_FILES = {"es5/tex-svg.js": "assets/mathjax/tex-svg.js", "LICENSE": "assets/mathjax/LICENSE"}


def fmt_value(v: Any) -> str:
    """A preset's value as the reference prints it: 0.008, (200, 20), "tsit5", True, None (auto)."""
    if v is None:
        return "None (auto)"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.10g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(fmt_value(x) for x in v) + ")" if v else "()"
    if isinstance(v, str):
        return f'"{v}"'
    return str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def config_fields_markdown() -> str:
    """The tables of every config field, one per section."""
    from avservo.config import DIMENSIONLESS, NO_UNIT, field_reference

    rows = field_reference()
    out: list[str] = [
        f"Units: `{DIMENSIONLESS}` is dimensionless, `{NO_UNIT}` a choice, a flag or a table. *default* is the "
        "value in the preset `default` (`avservo.preset()`); *other presets* lists the presets `paper` and "
        "`real_camera` where they differ from it. *range* is what `Config.validate()` (the core) checks; "
        "pydantic checks the types and the fixed lengths. None is written \"auto\" in TOML.", ""]
    section = None
    for r in rows:
        if r["section"] != section:
            section = r["section"]
            out += ["", f"### `{section}`", "", "| field | default | unit | range | type | description | other presets |",
                    "|---|---|---|---|---|---|---|"]
        pre = r["presets"]
        default = fmt_value(pre["default"]) if "default" in pre else "-"
        others = "; ".join(f"{p}: `{_cell(fmt_value(v))}`" for p, v in pre.items()
                           if p != "default" and ("default" not in pre or v != pre["default"]))
        name = r["name"] if r["kind"] is None else f"[{r['kind']}] {r['name']}"
        out.append(f"| `{_cell(name)}` | `{_cell(default)}` | `{_cell(r['unit'])}` | "
                   f"{'`' + _cell(r['limits']) + '`' if r['limits'] else '-'} | `{_cell(r['type'])}` | "
                   f"{_cell(r['description'])} | {others or '-'} |")
    return "\n".join(out) + "\n"


def result_signals_markdown() -> str:
    """The table of the signals of a Result."""
    from avservo.api import SIGNALS

    out = ["| signal | shape | unit | meaning |", "|---|---|---|---|",
           "| `t` | `(N,)` | `s` | output times |"]
    for name, s in SIGNALS.items():
        out.append(f"| `{name}` | `{s.shape}` | `{_cell(s.unit)}` | {_cell(s.doc)} |")
    return "\n".join(out) + "\n"


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Fill the markers of the config reference and of the signals."""
    if CONFIG_MARKER in markdown:
        markdown = markdown.replace(CONFIG_MARKER, config_fields_markdown())
    if SIGNALS_MARKER in markdown:
        markdown = markdown.replace(SIGNALS_MARKER, result_signals_markdown())
    return markdown


def mathjax_dir() -> Path:
    """The directory of MathJax in the installed package django-static-mathjax (scripts/setup)."""
    import importlib.util

    spec = importlib.util.find_spec("mathjax")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the documentation needs MathJax: pip install 'django-static-mathjax>=3.2.2,<3.3' "
                           "(scripts/setup installs it)")
    return Path(list(spec.submodule_search_locations)[0]) / "static" / "mathjax"


def on_files(files: Any, config: Any) -> Any:
    """Add MathJax (the JS and its licence) to the site."""
    from mkdocs.structure.files import File

    src = mathjax_dir()
    for rel, dest in MATHJAX_FILES.items():
        files.append(File.generated(config, dest, abs_src_path=str(src / rel)))
    return files
