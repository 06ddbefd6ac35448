"""Reading a sweep's table back: numpy columns, the summary per metric, and the grid as an xarray Dataset.
"""
from __future__ import annotations

import json
import re
from pathlib import Path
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


def _field_units() -> dict[str, str]:
    """config field path -> unit (from the config reference)."""
    from avservo.config import field_reference

    return {f"{r['section']}.{r['name']}": str(r["unit"]) for r in field_reference() if r["kind"] in (None, "paper")}


def to_xarray(results: pa.Table | str | Path) -> Any:
    """A sweep's results as an xarray Dataset, for ``.sel`` and ``.plot``: a grid design (and seeds) become
    dimensions, one per axis (plus ``seed`` with several seeds), with the metrics, ``status``, ``converged``,
    ``reason``, ``t_stop``, ``wall_s`` and ``run_id`` as variables over them; a random or Latin-hypercube design
    (not a grid) keeps one dimension ``run`` with the axes as coordinates. Units in the attributes: a metric's,
    and an axis's where it sets one config field. ``results``: the table, or a sweep's output directory.
    Needs xarray (``avservo[xarray]``)."""
    from avservo.sweep.metrics import METRICS
    from avservo.sweep.store import load_results

    _need("xarray", "avservo.sweep.to_xarray()")
    _need("pandas", "avservo.sweep.to_xarray()")  # the table goes through a DataFrame
    tab = results if not isinstance(results, (str, Path)) else load_results(results)
    meta = json.loads((tab.schema.metadata or {}).get(b"avservo.sweep", b"{}"))
    axes: list[str] = list(meta.get("axes", []))
    df = tab.to_pandas()
    for a in axes:  # vectors (pairs) as their JSON text: an index needs hashable values
        if df[a].map(lambda v: isinstance(v, (list, tuple)) or hasattr(v, "tolist")).any():
            df[a] = df[a].map(lambda v: json.dumps(list(v)) if v is not None and not isinstance(v, str) else v)
    n_seeds = df["seed"].nunique()
    dims = axes + (["seed"] if n_seeds > 1 else [])
    n_points = df[axes].drop_duplicates().shape[0] if axes else 0
    grid = bool(axes) and int(np.prod([df[a].nunique() for a in axes])) == n_points == df["point"].nunique() \
        and not df.duplicated(dims).any()
    drop = ["point"] + ([] if n_seeds > 1 else ["seed"])
    if grid:
        ds = df.drop(columns=drop).set_index(dims).sort_index().to_xarray()
    else:
        ds = df.rename_axis("run").to_xarray().set_coords(axes + ["seed"])
    units = _field_units()
    for a in axes:
        fields = meta.get("axis_fields", {}).get(a, [])
        if len(fields) == 1 and units.get(fields[0].split("[")[0]) not in (None, "-"):
            ds[a].attrs["units"] = units[fields[0].split("[")[0]]
        if fields:
            ds[a].attrs["long_name"] = ", ".join(fields)
    for name, info in meta.get("metrics", {}).items():
        if name in ds:
            ds[name].attrs.update({"units": info["unit"] if info["unit"] != "-" else "1", "long_name": info["doc"]})
    for name, unit in (("t_stop", "s"), ("wall_s", "s")):
        if name in ds:
            ds[name].attrs["units"] = unit
    if "converged" in ds:
        thr = meta.get("converged") or {}
        ds["converged"].attrs["long_name"] = ", ".join(["status ok"] + [
            f"{m} <= {v:g} {METRICS[m].unit if m in METRICS else ''}".rstrip() for m, v in thr.items()])
    ds.attrs["avservo_fingerprint"] = str(meta.get("fingerprint", ""))
    return ds
