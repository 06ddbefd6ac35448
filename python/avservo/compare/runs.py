"""The runs table of `avservo compare` (one row per run) and its statistics per cell.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Any, Mapping, Optional

import numpy as np

from avservo import sweep
from avservo.compare.cases import CELL_FIELDS, CONTROLLERS, Cases, FACTORS, Grid, METRIC_NAMES, factors_of, label
from avservo.compare.verdict import verdict


FAIL_KINDS = ("safe_stop", "diverged", "nonfinite", "error")


def failure_kind(status: str, safe_stop_t: float, n_nonfinite: float, rms: float) -> Optional[str]:
    """Why a run counts as failed (None: it did not): the supervisor's safe stop (also when the run diverged
    afterwards), the integrator stopped early (DivergenceError), a non-finite signal (or no rms), or another
    error."""
    if math.isfinite(safe_stop_t):
        return "safe_stop"
    if status == "diverged":
        return "diverged"
    if status != "ok":
        return "error"
    if (math.isfinite(n_nonfinite) and n_nonfinite > 0) or not math.isfinite(rms):
        return "nonfinite"
    return None


def runs_table(tab: Any, cases: Cases) -> dict[str, np.ndarray]:
    """One row per run: controller, kind, the cell's factor values, seed, status, reason, failed, fail_kind,
    the metrics and the core's wall time."""
    cols = sweep.table_columns(tab)
    n = len(cols["run_id"])
    case = cols["case"]
    out: dict[str, Any] = {"run_id": np.asarray(cols["run_id"], dtype=np.int64),
                           "controller": np.array([cases.controller[k] for k in case], dtype=object),
                           "kind": np.array([CONTROLLERS[cases.controller[k]][0] for k in case], dtype=object),
                           "cell": np.array([cases.cell[k].key for k in case], dtype=object)}
    for f in CELL_FIELDS:
        out[f] = np.array([getattr(cases.cell[k], f) for k in case], dtype=float)
    out["drop_model"] = np.array([cases.cell[k].drop_model if cases.cell[k].drop_rate > 0 else None for k in case],
                                 dtype=object)
    out["drop_rate"] = np.array([cases.cell[k].drop_rate for k in case], dtype=float)
    out["seed"] = np.asarray(cols["seed"], dtype=np.int64)
    out["status"] = cols["status"]
    out["reason"] = cols["reason"]
    for m in METRIC_NAMES:
        out[m] = np.asarray(cols[m], dtype=float)
    fk = [failure_kind(str(out["status"][i]), out["safe_stop_t"][i], out["n_nonfinite"][i], out["rms_e_c_last"][i])
          for i in range(n)]
    out["failed"] = np.array([k is not None for k in fk], dtype=bool)
    out["fail_kind"] = np.array(fk, dtype=object)
    out["wall_s"] = np.asarray(cols["wall_s"], dtype=float)
    return out


def write_table(cols: Mapping[str, np.ndarray], path_parquet: Any, path_csv: Any) -> None:
    """The runs table as Parquet and CSV (each written to a temporary name, then renamed)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from avservo import atomic

    arrs: dict[str, pa.Array[Any]] = {}
    for k, v in cols.items():
        v = np.asarray(v)
        if v.dtype == object:
            arrs[k] = pa.array([None if x is None else str(x) for x in v], type=pa.string())
        elif v.dtype.kind == "f":
            arrs[k] = pa.array(v, mask=~np.isfinite(v), type=pa.float64())
        else:
            arrs[k] = pa.array(v)
    t = pa.table(arrs)
    atomic.write_with(path_parquet, lambda p: pq.write_table(t, p, compression="zstd"), suffix=".parquet")
    atomic.write_with(path_csv, lambda p: pacsv.write_csv(t, p), suffix=".csv")


INTERVAL = ("95 % t-interval of the mean over the completed seeds: mean ± t(0.975, n − 1) s / √n (n completed "
            "runs, s their standard deviation)")


FAIL_INTERVAL = "95 % Wilson score interval of the failure proportion"


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[Optional[float], Optional[float]]:
    """Wilson score interval of a proportion k / n."""
    if n <= 0:
        return None, None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _mean_ci(x: np.ndarray) -> dict[str, Optional[float]]:
    from avservo.metrics import t_interval
    m, lo, hi = t_interval([float(v) for v in x if math.isfinite(v)])
    return {"mean": m, "lo": lo, "hi": hi}


def _run_key(rows: Mapping[str, np.ndarray], i: int) -> tuple[Any, ...]:
    """Run i's outcome and every metric of the runs table, to the last bit (NaN equal to NaN)."""
    vals = tuple(float(np.asarray(rows[m], dtype=float)[i]).hex() for m in METRIC_NAMES if m in rows)
    return (bool(np.asarray(rows["failed"])[i]), str(np.asarray(rows["fail_kind"], dtype=object)[i])) + vals


def run_identity(rows: Mapping[str, np.ndarray]) -> tuple[bool, Optional[str]]:
    """(deterministic, signature) of one controller's runs in one cell. deterministic: at least two runs and every
    run identical to the first in its outcome and in every metric of the runs table, to the last bit (no random
    source changed anything: one deterministic run, repeated). signature: a digest of the runs in seed order, equal
    for two cells exactly when their runs are identical in the same sense (None without runs)."""
    import hashlib
    n = int(np.asarray(rows["failed"]).size)
    if not n:
        return False, None
    keys = [_run_key(rows, i) for i in range(n)]
    seeds = [int(s) for s in np.asarray(rows["seed"])]
    h = hashlib.sha256(repr(sorted(zip(seeds, keys))).encode()).hexdigest()[:16]
    return n >= 2 and all(k == keys[0] for k in keys), h


def cell_stats(rows: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Statistics of the runs of one controller in one cell (rows: columns of runs_table restricted to them).
    Failed runs are counted and excluded from every mean. Keys as avservo.sensing.cell_stats where they mean the
    same (n_runs, n_broken = failed runs, mean_rms_px, ci95_lo_px, ci95_hi_px); ``deterministic`` and
    ``signature`` as [`run_identity()`][avservo.compare.run_identity]."""
    det, sig = run_identity(rows)
    failed = np.asarray(rows["failed"], dtype=bool)
    ok = ~failed
    n, k = int(failed.size), int(failed.sum())
    rms = _mean_ci(np.asarray(rows["rms_e_c_last"], dtype=float)[ok])
    flo, fhi = wilson(k, n)
    fk = [x for x in rows["fail_kind"] if x is not None]
    # when a failed run stopped: its safe stop, else the last output time it reached
    tt = [float(a if math.isfinite(a) else b) for a, b in zip(
        np.asarray(rows["safe_stop_t"], dtype=float)[failed], np.asarray(rows["t_end"], dtype=float)[failed])]
    vals = np.asarray(rows["rms_e_c_last"], dtype=float)
    return {
        "n_runs": n, "n_broken": k, "n_completed": n - k, "deterministic": det, "signature": sig,
        "failure_rate": k / n if n else None, "failure_lo": flo, "failure_hi": fhi,
        "fail_kinds": dict(Counter(fk)),
        "mean_rms_px": rms["mean"], "ci95_lo_px": rms["lo"], "ci95_hi_px": rms["hi"],
        "rms_per_seed_px": [float(v) if (not f and math.isfinite(v)) else None for v, f in zip(vals, failed)],
        "seeds": [int(s) for s in rows["seed"]],
        "rms_tau": _mean_ci(np.asarray(rows["rms_tau"], dtype=float)[ok]),
        "chatter_last": _mean_ci(np.asarray(rows["chatter_last"], dtype=float)[ok]),
        "chatter": _mean_ci(np.asarray(rows["chatter"], dtype=float)[ok]),
        "peak_tau": _mean_ci(np.asarray(rows["peak_tau"], dtype=float)[ok]),
        "t_stop_max_s": max([t for t in tt if math.isfinite(t)], default=None),
        "t_stop_min_s": min([t for t in tt if math.isfinite(t)], default=None),
        "wall_median_s": float(np.nanmedian(rows["wall_s"])) if np.any(np.isfinite(rows["wall_s"])) else None,
    }


def analyse(cols: Mapping[str, np.ndarray], cases: Cases, grid: Grid) -> dict[str, Any]:
    """Every number of the report (JSON-serializable after metrics.json_safe)."""
    ctrl = np.asarray(cols["controller"], dtype=object)
    cellk = np.asarray(cols["cell"], dtype=object)
    cells: dict[str, Any] = {}
    for c in cases.cells:
        by = {}
        for name in grid.controllers:
            m = (ctrl == name) & (cellk == c.key)
            by[name] = cell_stats({k: np.asarray(v)[m] for k, v in cols.items()})
        cells[c.key] = {"cell": c.as_dict(), "factors": factors_of(c, cases.factors), "by_controller": by}
    factors = {f: {**FACTORS[f], "levels": [{"value": list(v) if isinstance(v, tuple) else v, "cell": c.key}
                                           for v, c in levels]}
               for f, levels in cases.factors.items()}
    failed = np.asarray(cols["failed"], dtype=bool)
    overall = {}
    for name in grid.controllers:
        m = ctrl == name
        k, n = int(failed[m].sum()), int(m.sum())
        w = np.asarray(cols["wall_s"], dtype=float)[m]
        overall[name] = {"n_runs": n, "n_failed": k, "failure_rate": k / n if n else None,
                         "fail_kinds": dict(Counter(x for x in np.asarray(cols["fail_kind"])[m] if x is not None)),
                         "wall_median_s": float(np.nanmedian(w)) if np.any(np.isfinite(w)) else None,
                         "wall_max_s": float(np.nanmax(w)) if np.any(np.isfinite(w)) else None}
    an = {"grid": grid.as_dict(), "controllers": list(grid.controllers),
          "labels": {k: label(k) for k in grid.controllers}, "interval": INTERVAL, "fail_interval": FAIL_INTERVAL,
          "n_runs": int(len(ctrl)), "n_cells": len(cases.cells), "nominal": grid.nominal.key,
          "cells": cells, "factors": factors, "overall": overall}
    an["verdict"] = verdict(an)
    return an
