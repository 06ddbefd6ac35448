"""Dotted field paths of a config (``SECTION.FIELD`` or ``SECTION.FIELD[i]``): parse, coerce, apply; and
[`SpecError`][avservo.sweep.fields.SpecError], the error of a bad spec or field path.
"""
from __future__ import annotations

import math
import re
from typing import Any, Mapping, Optional

import numpy as np


#: nested config overrides: {section: {field: value}}
Overrides = dict[str, dict[str, Any]]


class SpecError(ValueError):
    """A bad sweep spec: the message names the key (e.g. ``axis[1].linspace``), the field and the point."""


PATH = re.compile(r"^([A-Za-z_]\w*)\.([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def parse_path(path: Any, base: Mapping[str, Any], where: str) -> tuple[str, str, Optional[int]]:
    """(section, key, index) of 'section.key' or 'section.key[i]', checked against the base config."""
    if not isinstance(path, str):
        raise SpecError(f"{where}: a field path is a string like 'camera.phi', got {path!r}")
    m = PATH.match(path)
    if not m:
        raise SpecError(f"{where}: field {path!r} is not a path of the form SECTION.FIELD or SECTION.FIELD[i] "
                        "(e.g. 'camera.phi', 'initial.q[1]')")
    sec, key, idx = m.group(1), m.group(2), m.group(3)
    if sec not in base:
        raise SpecError(f"{where}: unknown field {path!r}: no config section {sec!r}; sections: {', '.join(base)}")
    if not isinstance(base[sec], dict) or key not in base[sec]:
        valid = ", ".join(base[sec]) if isinstance(base[sec], dict) else ""
        kind = f" (reference kind {base[sec].get('kind')!r})" if sec == "reference" else ""
        raise SpecError(f"{where}: unknown field {path!r}; fields of {sec}{kind}: {valid}")
    if key == "kind" and sec == "reference":
        raise SpecError(f"{where}: {path!r} cannot be swept (another kind of reference has other fields); "
                        "use a base config with that reference instead")
    if idx is not None:
        cur = base[sec][key]
        if not isinstance(cur, (list, tuple)):
            what = "auto" if cur is None else type(cur).__name__
            raise SpecError(f"{where}: {path!r}: {sec}.{key} is {what} in the base config, not a vector; "
                            f"set {sec}.{key} whole (e.g. in [base] set) or sweep the whole field")
        if int(idx) >= len(cur):
            raise SpecError(f"{where}: {path!r}: index {idx} out of range; {sec}.{key} has {len(cur)} entries "
                            f"(indices 0..{len(cur) - 1})")
        return sec, key, int(idx)
    return sec, key, None


def field_value(path: str, base: Mapping[str, Any], sec: str, key: str, idx: Optional[int]) -> Any:
    """The base config's value at a parsed field path (section, key, index)."""
    v = base[sec][key]
    return v[idx] if idx is not None else v


def coerce(v: Any, ref: Any, path: str) -> Any:
    """v converted to the kind of the base value ref; SpecError naming the field on a wrong type.
    A base value of None (auto) or a vector leaves the check to the config model."""
    if isinstance(v, np.generic):
        v = v.item()

    def kind(x: Any) -> str:
        return "a boolean" if isinstance(x, bool) else "an integer" if isinstance(x, int) else (
            "a number" if isinstance(x, float) else "a string" if isinstance(x, str) else
            "a list" if isinstance(x, (list, tuple)) else "a table" if isinstance(x, dict) else type(x).__name__)

    if ref is None:
        return list(v) if isinstance(v, tuple) else v
    if isinstance(ref, bool):
        if not isinstance(v, bool):
            raise SpecError(f"{path}: expected a boolean (true/false), got {v!r} ({kind(v)})")
        return v
    if isinstance(ref, int):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(f"{path}: expected an integer, got {v!r} ({kind(v)})")
        if isinstance(v, float):
            if not (math.isfinite(v) and v == int(v)):
                raise SpecError(f"{path}: expected an integer, got {v!r}")
            v = int(v)
        return v
    if isinstance(ref, float):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(f"{path}: expected a number, got {v!r} ({kind(v)})")
        return float(v)
    if isinstance(ref, str):
        if not isinstance(v, str):
            raise SpecError(f"{path}: expected a string, got {v!r} ({kind(v)})")
        return v
    if isinstance(ref, (list, tuple)):
        if isinstance(v, str):
            return v  # e.g. "auto"; the config model decides
        if not isinstance(v, (list, tuple)):
            raise SpecError(f"{path}: expected a list of {len(ref)} values, got {v!r} ({kind(v)})")
        if ref and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in ref):
            if len(v) != len(ref) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise SpecError(f"{path}: expected a list of {len(ref)} numbers, got {v!r}")
            return [float(x) for x in v]
        return list(v)
    return v


def set_path(over: Overrides, base: Mapping[str, Any], sec: str, key: str, idx: Optional[int], v: Any) -> None:
    """``over[sec][key] = v`` (a whole vector rebuilt from the base, or an earlier override, for an index)."""
    s = over.setdefault(sec, {})
    if idx is None:
        s[key] = v
    else:
        cur = list(s.get(key, base[sec][key]))
        cur[idx] = v
        s[key] = cur


def apply_overrides(base: Mapping[str, Any], over: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """A config dict: base with the sections in ``over`` updated (shallow copies; base is not modified)."""
    d = dict(base)
    for sec, vals in over.items():
        s = dict(d[sec])
        s.update(vals)
        d[sec] = s
    return d


def flatten_set(d: Mapping[str, Any]) -> dict[str, Any]:
    """{'solver': {'duration': 5}} (TOML's unquoted dotted keys) and {'solver.duration': 5} both ->
    {'solver.duration': 5}; only the section level is unfolded."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict) and "." not in k:
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out
