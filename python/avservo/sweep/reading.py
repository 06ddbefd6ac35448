"""Reading a sweep's table back: numpy columns and the summary per metric.
"""
from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np

from avservo._extras import need as _need
from avservo.sweep.chunk import STATUSES

if TYPE_CHECKING:
    import pyarrow as pa


def table_columns(tab: pa.Table) -> dict[str, np.ndarray]:
    """Columns of a results table as numpy arrays (null -> NaN for numbers, None for strings)."""
    pa = _need("pyarrow", "avservo.study")
    out = {}
    for name in tab.column_names:
        col = tab.column(name)
        if pa.types.is_floating(col.type) or pa.types.is_integer(col.type):
            out[name] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float) if col.null_count else \
                col.to_numpy()
        else:
            out[name] = np.array(col.to_pylist(), dtype=object)
    return out


# a number standing alone (not the 2 of q2 or A2): 1e-03, -0.5, 4
_NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def group_reasons(reasons: Sequence[Optional[str]], top: int = 5) -> dict[str, int]:
    """The most frequent stop reasons, counted by their text with the numbers set aside; each shown with its
    numbers as the runs wrote them: the value where they agree, else the range ``min..max`` ("arm Jacobian
    near singular (|sin q2| = 9.896e-1..9.897e-1, assumption A2)")."""
    groups: dict[str, tuple[int, list[list[tuple[float, str]]]]] = {}
    for r in reasons:
        if r is None:
            continue
        text = str(r)
        key = _NUMBER.sub("\x00", text)
        nums = _NUMBER.findall(text)
        n, vals = groups.get(key, (0, [[] for _ in nums]))
        for j, x in enumerate(nums):
            vals[j].append((float(x), x))
        groups[key] = (n + 1, vals)
    out: dict[str, int] = {}
    for key, (n, vals) in sorted(groups.items(), key=lambda kv: -kv[1][0])[:top]:
        parts = key.split("\x00")
        shown = parts[0]
        for j, rest in enumerate(parts[1:]):
            lo, hi = min(vals[j]), max(vals[j])
            shown += lo[1] if lo[0] == hi[0] else f"{lo[1]}..{hi[1]}"
            shown += rest
        out[shown[:160]] = n
    return out


def summarize(tab: pa.Table, spec_metrics: Sequence[str]) -> dict[str, Any]:
    """Counts by status and of converged runs, the most frequent stop reasons (with their numbers), and
    min / median / max of each metric over ok runs."""
    cols = table_columns(tab)
    st = cols["status"]
    counts = {s: int(np.sum(st == s)) for s in STATUSES if np.any(st == s)}
    reasons = group_reasons([r for s, r in zip(st, cols["reason"]) if s != "ok"])
    ok = st == "ok"
    met = {}
    for m in spec_metrics:
        x = np.asarray(cols[m], dtype=float)
        x = x[ok & np.isfinite(x)]
        met[m] = ({"n": int(x.size), "min": float(x.min()), "median": float(np.median(x)), "max": float(x.max())}
                  if x.size else {"n": 0, "min": None, "median": None, "max": None})
    w = np.asarray(cols["wall_s"], dtype=float)
    conv = cols.get("converged")
    return {"n_runs": int(len(st)), "by_status": counts,
            "n_converged": int(sum(bool(c) for c in conv)) if conv is not None else None,
            "reasons": reasons, "metrics": met,
            "core_wall_s_total": float(np.nansum(w)) if w.size else 0.0}

