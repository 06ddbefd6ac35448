"""The marked sections of bench/results.md: each benchmark script keeps its own block between
`<!-- NAME:start -->` and `<!-- NAME:end -->`, replaced in place (written atomically)."""
from __future__ import annotations

import os
from pathlib import Path


def replace_section(path: Path, name: str, body: str) -> None:
    """Put `body` between the markers of `name` in `path` (appended if absent)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    text = f"{start}\n{body.strip()}\n{end}\n"
    old = path.read_text() if path.exists() else ""
    if start in old and end in old:
        a, rest = old.split(start, 1)
        _, b = rest.split(end, 1)
        new = a.rstrip() + "\n\n" + text + b.lstrip("\n")
    else:
        new = old.rstrip() + "\n\n" + text
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(new)
    os.replace(tmp, path)  # readers never see a half-written file
