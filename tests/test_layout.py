"""The package's layout rules that import-linter does not check (pyproject.toml [tool.importlinter] has the
layers and the no-cycles contracts): no module imports another module's underscore names."""
from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "python" / "avservo"


def _private_imports(path: Path) -> list[str]:
    """``from X import _y`` in one file, where _y is a name (a private module of the package, such as
    ``_core`` or ``_extras``, may be imported: it is the package's own)."""
    bad = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__") and not _is_module(node, a.name, path):
                    bad.append(f"{path.relative_to(PKG.parent)}:{node.lineno}: from {'.' * node.level}{node.module or ''} "
                               f"import {a.name}")
    return bad


def _is_module(node: ast.ImportFrom, name: str, path: Path) -> bool:
    if node.level:
        base = path.parent
        for _ in range(node.level - 1):
            base = base.parent
    else:
        if not (node.module or "").startswith("avservo"):
            return False
        base = PKG.parent
    for part in (node.module or "").split("."):
        if part:
            base = base / part
    return (base / f"{name}.py").exists() or (base / f"{name}.pyi").exists() or (base / name).is_dir()


def test_no_module_imports_another_modules_private_names() -> None:
    bad = [b for f in sorted(PKG.rglob("*.py")) for b in _private_imports(f)]
    assert not bad, "private names imported across modules (make them public where they are shared):\n" + "\n".join(bad)


def test_the_check_sees_a_private_import(tmp_path: Path) -> None:
    f = PKG / "output" / "x.py"  # a path inside the package, for relative_to; the file itself is never written
    tree = "from .numbers import _hidden\nfrom .. import _core\n"
    p = tmp_path / "x.py"
    p.write_text(tree)
    found = [n.names[0].name for n in ast.walk(ast.parse(tree)) if isinstance(n, ast.ImportFrom)
             and n.names[0].name.startswith("_") and not _is_module(n, n.names[0].name, f)]
    assert found == ["_hidden"]


def test_the_skeleton_commands_are_thin_on_the_command_line() -> None:
    """cli/reproduce.py, cli/simulate.py and cli/mujoco.py hold argparse registration and a one-line call into
    their tool (a Command of avservo.output.skeleton), nothing else: no other public function, and cmd_NAME is
    ``return Tool(args, argv).main()``."""
    for name in ("reproduce", "simulate", "mujoco"):
        tree = ast.parse((PKG / "cli" / f"{name}.py").read_text())
        funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert {f for f in funcs if not f.startswith("_")} == {"register", f"cmd_{name}"}, name
        body = [s for s in funcs[f"cmd_{name}"].body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))]
        assert len(body) == 1 and isinstance(body[0], ast.Return), name
        call = body[0].value
        assert isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute) and call.func.attr == "main", name
        assert not [n for n in tree.body if isinstance(n, ast.ClassDef)], name
