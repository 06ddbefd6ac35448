"""The parameter table of a report: every config field with its value and its source (preset, paper).
"""
from __future__ import annotations
import re
from typing import Any
from .numbers import g
from avservo.reproduce.report import cite_items


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                out.update(_flatten(v, key))
            else:
                out[key] = v
    return out


def same(a: Any, b: Any) -> bool:
    """Whether two config values are equal as values: lists and tuples item by item, dicts key by key,
    numbers as floats (so 1 and 1.0 are the same; booleans are not numbers)."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return set(a) == set(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return float(a) == float(b)
    same: bool = a == b
    return same


def value_text(v: Any) -> str:
    """A config value as a report shows it: None is "auto", a dict "k = v, ...", a long list its length."""
    if v is None:
        return "auto"
    if isinstance(v, str):
        return v
    if isinstance(v, dict):
        return ", ".join(f"{k} = {value_text(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)) and len(v) > 6:
        return f"[{len(v)} values]"
    return g(v, 6)


def parameter_rows(cfg: Any, base_name: str, prov_base: dict[str, Any], prov_paper: dict[str, Any], base_cfg: Any,
                   paper_cfg: Any) -> list[list[str]]:
    """One row per config value: value used, the paper's value, source and note."""
    used = _flatten(cfg.model_dump(mode="json"))
    base = _flatten(base_cfg.model_dump(mode="json"))
    paper = _flatten(paper_cfg.model_dump(mode="json"))
    rows = []
    for k, v in used.items():
        src, note = prov_base.get(k, ("-", ""))
        if k not in base or not same(v, base[k]):
            src, note = "user", f"preset {base_name!r} has {value_text(base.get(k))}"
        psrc, pnote = prov_paper.get(k, ("", ""))
        printed = re.match(r"paper: ([^,;(]+?)\s*[,;(]", pnote) if psrc == "choice" else None
        pv = (value_text(paper[k]) if (k in paper and psrc == "paper") else
              printed.group(1) if printed else "not given")  # a "choice" note "paper: X, ..." names the printed X
        rows.append([f"`{k}`", value_text(v), pv, src, cite_items(note)])
    return rows
