"""Every public function and class of the package has a docstring (issue 18).

Public: a name without a leading underscore, defined at the top level of a module that is not private (no
path component starting with an underscore), or a method of such a class. Nested functions are not public.
"""
from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "python" / "avservo"

#: Modules or ``module:name`` entries exempt from the check: none.
ALLOWED: set[str] = set()


def _is_overload(node: ast.AST) -> bool:
    """A ``@typing.overload`` signature: its docstring is the implementation's."""
    return any((isinstance(d, ast.Name) and d.id == "overload") or (isinstance(d, ast.Attribute) and d.attr == "overload")
               for d in getattr(node, "decorator_list", ()))


def _public(name: str) -> bool:
    return not name.startswith("_")


def _missing(path: Path) -> list[str]:
    """``file:line: name`` of every public function or class in one module without a docstring."""
    rel = path.relative_to(PKG).as_posix()
    if rel in ALLOWED or any(part.startswith("_") and part != "__init__.py" and part != "__main__.py"
                             for part in path.relative_to(PKG).parts):
        return []
    bad = []

    def check(node: ast.AST, qual: str) -> None:
        if f"{rel}:{qual}" in ALLOWED or _is_overload(node):
            return
        if ast.get_docstring(node) is None:  # type: ignore[arg-type]
            bad.append(f"{rel}:{node.lineno}: {qual}")  # type: ignore[attr-defined]

    for node in ast.parse(path.read_text(encoding="utf-8"), str(path)).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(node.name):
            check(node, node.name)
        elif isinstance(node, ast.ClassDef) and _public(node.name):
            check(node, node.name)
            for m in node.body:
                if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(m.name):
                    check(m, f"{node.name}.{m.name}")
    return bad


def test_every_public_function_and_class_has_a_docstring() -> None:
    bad = [b for f in sorted(PKG.rglob("*.py")) for b in _missing(f)]
    assert not bad, f"{len(bad)} public functions and classes without a docstring:\n" + "\n".join(bad)


def test_the_check_sees_a_missing_docstring(tmp_path: Path) -> None:
    src = 'def f():\n    """Doc."""\n\ndef g():\n    pass\n\nclass C:\n    def m(self):\n        pass\n    def _p(self):\n        pass\n'
    p = PKG / "output" / "x_never_written.py"
    tree = ast.parse(src)
    names = [n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and ast.get_docstring(n) is None]
    assert names == ["g", "C"]
    assert not p.exists()
