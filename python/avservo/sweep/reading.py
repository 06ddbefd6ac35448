"""Reading a sweep's table back: numpy columns and the summary per metric.
"""
from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any, Sequence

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


def summarize(tab: pa.Table, spec_metrics: Sequence[str]) -> dict[str, Any]:
    """Counts by status, the most frequent stop reasons, and min / median / max of each metric over ok runs."""
    cols = table_columns(tab)
    st = cols["status"]
    counts = {s: int(np.sum(st == s)) for s in STATUSES if np.any(st == s)}
    reasons: dict[str, int] = {}
    for s, r in zip(st, cols["reason"]):
        if s != "ok" and r is not None:
            key = re.sub(r"[-+]?\d[\d.eE+-]*", "#", str(r))[:120]
            reasons[key] = reasons.get(key, 0) + 1
    ok = st == "ok"
    met = {}
    for m in spec_metrics:
        x = np.asarray(cols[m], dtype=float)
        x = x[ok & np.isfinite(x)]
        met[m] = ({"n": int(x.size), "min": float(x.min()), "median": float(np.median(x)), "max": float(x.max())}
                  if x.size else {"n": 0, "min": None, "median": None, "max": None})
    w = np.asarray(cols["wall_s"], dtype=float)
    return {"n_runs": int(len(st)), "by_status": counts,
            "reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])[:5]), "metrics": met,
            "core_wall_s_total": float(np.nansum(w)) if w.size else 0.0}
