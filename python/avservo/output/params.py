"""Config values in a report: flattening a config, comparing two values, a value as text."""
from __future__ import annotations

import re
from typing import Any

from avservo.output.numbers import g


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """A nested dict (or config) as dotted paths to values."""
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                out.update(flatten(v, key))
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
    equal: bool = a == b
    return equal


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
