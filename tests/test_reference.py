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
