"""The reference that stands alone (issue 20, item 3): no Sphinx roles in a docstring or a docs page."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# :func:`x`, :class:`~a.b`, :py:meth:`x`: Sphinx's roles, which mkdocs shows literally
SPHINX_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|obj|exc|ref|const|term|doc):`")


def _sources() -> list[Path]:
    files = sorted((ROOT / "python" / "avservo").rglob("*.py")) + sorted((ROOT / "python" / "avservo").rglob("*.pyi"))
    files += sorted((ROOT / "crates" / "avservo-py" / "src").rglob("*.rs"))  # the compiled core's docstrings
    files += sorted((ROOT / "docs").rglob("*.md")) + [ROOT / "README.md"]
    return files


def test_sphinx_role_pattern_matches_the_roles() -> None:
    assert SPHINX_ROLE.search("see :func:`simulate`") and SPHINX_ROLE.search(":class:`~avservo.config.Config`")
    assert not SPHINX_ROLE.search("see [`simulate()`][avservo.api.simulate] or `a:b`")


def test_no_sphinx_role_in_docstrings_or_docs() -> None:
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
            for p in _sources() for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if SPHINX_ROLE.search(line)]
    assert not hits, "Sphinx roles show literally on the mkdocs site; use [`name`][avservo.module.name] or " \
                     "backticks:\n" + "\n".join(hits[:40])


# ---------------------------------------------------------------- the config reference
import importlib.util
import math
import typing

import pytest
from pydantic import BaseModel

import avservo
import avservo.config as C


def _hooks():  # scripts/mkdocs_hooks.py, the site's hooks (mkdocs.yml), imported by path
    spec = importlib.util.spec_from_file_location("mkdocs_hooks", ROOT / "scripts" / "mkdocs_hooks.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _models() -> list[type[BaseModel]]:
    """Every config model: Config, its sections, the reference kinds and the sinusoid term."""
    out: list[type[BaseModel]] = [C.Config, C.SinusoidTerm]
    for f in C.Config.model_fields.values():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out.append(ann)
    out += [C.PaperReference, C.ConstantReference, C.SinusoidsReference, C.SampledReference]
    return out


def _numeric(tp: typing.Any) -> bool:
    """True if the field holds numbers (float, int, vectors of them), not a choice, a flag or tables."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Annotated, typing.Union, tuple, list):
        return any(_numeric(a) for a in args if a is not type(None))
    return tp in (float, int)


def test_every_config_field_has_a_description_and_a_unit() -> None:
    missing = []
    for model in _models():
        for name, f in model.model_fields.items():
            extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
            unit = extra.get("unit")
            if not f.description or not unit:
                missing.append(f"{model.__name__}.{name}: description {f.description!r}, unit {unit!r}")
            elif _numeric(f.annotation) and unit == C.NO_UNIT:
                missing.append(f"{model.__name__}.{name}: a number with unit '-' (use '1' if dimensionless)")
            elif not _numeric(f.annotation) and unit != C.NO_UNIT:
                missing.append(f"{model.__name__}.{name}: a choice, flag or table with unit {unit!r} (use '-')")
    assert not missing, "\n".join(missing)
    assert len(_models()) == 26


def test_field_reference_covers_every_field() -> None:
    rows = C.field_reference()
    sections = [m for m in _models() if m not in (C.Config, C.SinusoidTerm)]
    n_fields = sum(len(m.model_fields) for m in sections) + len(C.SinusoidTerm.model_fields)
    assert len(rows) == n_fields == len({r["path"] for r in rows})
    by = {r["path"]: r for r in rows}
    assert by["camera.f"]["unit"] == "m" and by["camera.f"]["limits"] == "> 0"
    assert by["control.gamma_1"]["presets"] == {"paper": 10.0, "default": 3e-6, "real_camera": 1e-6}
    assert by["reference[paper].w_r"]["presets"]["default"] == 1.0
    assert "default" not in by["reference[constant].value"]["presets"]  # no preset uses that kind


def test_the_rendered_config_page_shows_every_default_unit_and_range() -> None:
    hooks = _hooks()
    page = (ROOT / "docs" / "reference" / "config.md").read_text()
    assert hooks.CONFIG_MARKER in page
    md = hooks.on_page_markdown(page, None, None, None)
    assert hooks.CONFIG_MARKER not in md
    lines = md.splitlines()
    default = avservo.preset("default").model_dump()
    for r in C.field_reference():
        name = r["name"] if r["kind"] is None else f"[{r['kind']}] {r['name']}"
        row = [ln for ln in lines if ln.startswith(f"| `{name}` |")]
        assert len(row) >= 1, r["path"]
        if r["kind"] in (None, "paper") and "[k]" not in r["name"]:
            value = default[r["section"]][r["name"]]
            cell = hooks.fmt_value(value).replace("|", "\\|")
            assert any(f"| `{cell}` | `{r['unit'].replace('|', chr(92) + '|')}` |" in ln for ln in row), (r["path"], row)
            if r["limits"]:
                assert any(r["limits"] in ln for ln in row), r["path"]
    # spot checks against the preset as the core defines it
    assert "| `f` | `0.008` | `m` | `> 0` |" in md
    assert "| `gamma_1` | `3e-06` | `m/px^3` | `>= 0` |" in md and "paper: `10`" in md
    assert "| `phi` | `1` | `rad` | `in (-pi/2, pi/2)` |" in md


_SIMPLE = re.compile(r"^(?:(?P<op>>=|>) (?P<x>-?[\d.e+-]+)|in (?P<lo_b>[\[(])(?P<lo>-?[\w.+/-]+), (?P<hi>-?[\w.+/-]+)"
                     r"(?P<hi_b>[\])]))$")


def _num(s: str) -> float:
    return {"pi/2": math.pi / 2, "-pi/2": -math.pi / 2}.get(s, None) or float(s)


_VARIANT = ("compensation", "adaptation", "start")  # act in the sampled loop only: probed on preset real_camera


def _accepts(path: str, value: float, width: typing.Optional[int]) -> bool:
    v: typing.Any = value if width is None else [value] * width
    try:
        avservo.preset("real_camera" if path.split(".")[0] in _VARIANT else "default", {path: v})
    except ValueError:  # ConfigError
        return False
    return True


def _probes() -> list[tuple[str, str, typing.Optional[int], bool]]:
    """(path, limits, vector width, integer) of every field whose documented range is a simple bound."""
    out = []
    default = avservo.preset("default").model_dump()
    for r in C.field_reference():
        if r["kind"] not in (None, "paper") or not r["limits"] or not _SIMPLE.match(r["limits"]) or "[k]" in r["name"]:
            continue
        path = f"{r['section']}.{r['name']}"
        value = default[r["section"]][r["name"]]
        width = len(value) if isinstance(value, (list, tuple)) else None
        if value is None:  # an optional vector: its length from the type
            width = 2 if "x 2" in r["type"] else 3 if "x 3" in r["type"] else 5 if "x 5" in r["type"] else None
        out.append((path, r["limits"], width, r["type"].startswith("int")))
    return out


@pytest.mark.parametrize("path,limits,width,integer", _probes(), ids=lambda x: str(x))
def test_documented_ranges_are_the_checks(path: str, limits: str, width: typing.Optional[int], integer: bool) -> None:
    """The range the reference shows is what the config checks refuse: the bound and just past it."""
    m = _SIMPLE.match(limits)
    assert m is not None
    eps = 1 if integer else 1e-9
    if m["op"]:
        x = float(m["x"])
        if not (integer and x < 0):
            assert not _accepts(path, x - eps if m["op"] == ">=" else x, width), f"{path}: {limits}"
        assert _accepts(path, x if m["op"] == ">=" else x + (eps if integer else max(1e-6, abs(x) * 1e-6)), width)
    else:
        lo, hi = _num(m["lo"]), _num(m["hi"]) if m["hi"] not in ("2^64", "2^40") else None
        assert not _accepts(path, lo - eps if m["lo_b"] == "[" else lo, width), f"{path}: {limits}"
        assert _accepts(path, lo if m["lo_b"] == "[" else lo + 1e-6, width), f"{path}: {limits}"
        if hi is not None:
            assert not _accepts(path, hi + eps if m["hi_b"] == "]" else hi, width), f"{path}: {limits}"
            assert _accepts(path, hi if m["hi_b"] == "]" else hi - 1e-6, width), f"{path}: {limits}"


def test_range_probes_cover_the_simple_ranges() -> None:
    paths = {p for p, *_ in _probes()}
    assert {"camera.f", "camera.phi", "vision.drop_rate", "broyden.alpha", "control.gamma_1", "supervisor.sin_q2_min",
            "solver.singular_tol", "actuator.tau_max", "calibration.scale_error"} <= paths
    assert len(paths) >= 50


# ---------------------------------------------------------------- equations on the site
def test_equations_are_typeset_by_mathjax_shipped_with_the_site() -> None:
    yml = (ROOT / "mkdocs.yml").read_text()
    assert "pymdownx.arithmatex" in yml and "generic: true" in yml
    js = re.findall(r"^extra_javascript:\n((?:  - .*\n)+)", yml, re.M)
    assert js, "mkdocs.yml: no extra_javascript"
    scripts = [ln.strip()[2:] for ln in js[0].splitlines()]
    assert scripts == ["javascripts/mathjax-config.js", "assets/mathjax/tex-svg.js"]
    assert not any(re.match(r"https?:", x) for x in scripts)
    assert not re.search(r"https?://", (ROOT / "docs" / "javascripts" / "mathjax-config.js").read_text())
    assert re.search(r"^  font: false", yml, re.M)  # the theme's web fonts are not fetched either
    hooks = _hooks()
    src = hooks.mathjax_dir()
    for rel, dest in hooks.MATHJAX_FILES.items():  # what on_files copies into the site
        assert (src / rel).is_file() and (src / rel).stat().st_size > 0, src / rel
    assert (src / "es5" / "tex-svg.js").stat().st_size > 1_000_000  # the whole single-file build, no web fonts


def test_notation_gives_the_papers_equations_numbered_as_in_the_paper() -> None:
    text = (ROOT / "docs" / "notation.md").read_text()
    blocks = re.findall(r"^\$\$\n(.*?)\n\$\$$", text, re.M | re.S)
    tags = [int(t) for b in blocks for t in re.findall(r"\\tag\{(\d+)\}", b)]
    assert len(tags) == len(blocks) == len(set(tags)) >= 30  # one number per equation, none twice
    assert {1, 2, 3, 8, 9, 10, 11, 18, 24, 28, 31, 41, 42, 46, 47, 48, 49} <= set(tags)
    eq = dict(zip(tags, blocks))
    assert r"\operatorname{sgn}(d_i)" in eq[41] and r"\frac{f}{Z}" in eq[2] and "c_5" in eq[49]
