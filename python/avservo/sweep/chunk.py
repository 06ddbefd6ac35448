"""ONE chunk of runs ([`run_chunk()`][avservo.sweep.chunk.run_chunk]) through ``avservo.api.simulate_many(..., workers=1)`` reduced to table
columns (and, on request, signals). It is the only function that runs simulations; the in-process pool
and Dask workers both call it, so a sweep gives the same numbers bit for bit whichever way it runs.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, NotRequired, Optional, Sequence, TypedDict

import numpy as np
from numpy.typing import NDArray

from avservo.sweep.fields import Overrides, apply_overrides
from avservo.sweep.metrics import CONVERGED_DEFAULTS, METRICS, Run, converged

if TYPE_CHECKING:
    from avservo.api import Result
    from avservo.config import Config, ConfigError


STATUSES = ("ok", "diverged", "config_error", "error")


class _ChunkResult(TypedDict):
    """What [`run_chunk()`][avservo.sweep.chunk.run_chunk] returns."""

    columns: dict[str, Any]
    elapsed_s: float
    signals: NotRequired[dict[int, dict[str, NDArray[np.float64]]]]


def run_chunk(base_json: str, items: Sequence[tuple[int, Overrides, float]], metrics: Sequence[str],
              signals: Optional[Sequence[str]] = None,
              thresholds: Optional[Mapping[str, float]] = None) -> _ChunkResult:
    """Run the given (run_id, overrides, window) items through ``avservo.api.simulate_many(..., workers=1)``.

    Returns plain columns: run_id, status, converged (status ok and every metric of ``thresholds`` at most
    its threshold; default [`CONVERGED_DEFAULTS`][avservo.sweep.metrics.CONVERGED_DEFAULTS]), reason, t_stop,
    wall_s, n_rhs, one per metric, ``elapsed_s``
    (the chunk's wall time) and, when ``signals`` names signals, ``signals`` = {run_id: {column: array}}.
    Pure function of its arguments (apart from wall times): the same item gives the same numbers in any
    process."""
    import avservo.api
    import avservo.config
    import avservo._version
    from avservo.config import Config, ConfigError

    t0 = time.perf_counter()
    bj = json.loads(base_json)
    cfgs: list[Config | ConfigError] = []
    for _, over, _w in items:
        try:
            cfgs.append(Config.model_validate(apply_overrides(bj, over)))
        except Exception as e:  # noqa: BLE001 - validated at planning; a worker with other code may differ
            cfgs.append(ConfigError(" ".join(str(e).split())))
    runnable = [c for c in cfgs if not isinstance(c, Exception)]
    results = iter(avservo.api.simulate_many(runnable, workers=1) if runnable else [])
    n = len(items)
    cols: dict[str, Any] = {"run_id": np.array([it[0] for it in items], dtype=np.int64),
                            "status": [], "converged": np.zeros(n, dtype=bool), "reason": [], "t_stop": np.full(n, np.nan),
                            "wall_s": np.full(n, np.nan), "n_rhs": np.full(n, -1, dtype=np.int64)}
    for m in metrics:
        cols[m] = np.full(n, np.nan)
    sig_out: dict[int, dict[str, NDArray[np.float64]]] = {}
    for i, ((rid, _over, window), c) in enumerate(zip(items, cfgs)):
        r = c if isinstance(c, Exception) else next(results)
        res = None
        if isinstance(r, avservo.api.DivergenceError):
            status, reason, res = "diverged", str(r.reason), r.partial
            cols["t_stop"][i] = float(r.t)
        elif isinstance(r, ConfigError):
            status, reason = "config_error", " ".join(str(r).split())
        elif isinstance(r, BaseException):
            status, reason = "error", f"{type(r).__name__}: {' '.join(str(r).split())}"
        else:
            status, reason, res = "ok", None, r
        cols["status"].append(status)
        cols["reason"].append(reason)
        if res is not None:
            st = res.stats
            cols["wall_s"][i] = float(st.get("wall_time_s", math.nan))
            cols["n_rhs"][i] = int(st.get("n_rhs", -1))
            if len(res.t) >= 1:
                run = Run(res, window)
                for m in metrics:
                    met = METRICS[m]
                    if status == "ok" or met.partial:
                        cols[m][i] = _metric(m, run)
                if status == "ok":
                    thr = CONVERGED_DEFAULTS if thresholds is None else thresholds
                    vals = {m: float(cols[m][i]) if m in cols else _metric(m, run) for m in thr}
                    cols["converged"][i] = converged(status, vals, thr)
                if signals:
                    sig_out[int(rid)] = _signal_columns(res, signals)
    out: _ChunkResult = {"columns": cols, "elapsed_s": time.perf_counter() - t0}
    if signals:
        out["signals"] = sig_out
    return out


def _metric(name: str, run: Run) -> float:
    """A metric of a run (NaN where it is undefined)."""
    try:
        return float(METRICS[name].fn(run))
    except (ValueError, FloatingPointError, IndexError, np.linalg.LinAlgError):
        return math.nan


def _signal_columns(res: Result, names: Sequence[str]) -> dict[str, NDArray[np.float64]]:
    """t and the named signals, one float64 array per component (names as in signals.csv: e_c_1, e_c_2)."""
    out = {"t": np.ascontiguousarray(res.t, dtype=float)}
    for k in names:
        x = np.asarray(res.signals[k], dtype=float)
        if x.ndim == 1:
            out[k] = np.ascontiguousarray(x)
        else:
            for j in range(x.shape[1]):
                out[f"{k}_{j + 1}"] = np.ascontiguousarray(x[:, j])
    return out


_INFO: Optional[dict[str, str]] = None


def worker_info() -> dict[str, str]:
    """What a worker runs: avservo's version, a hash of the compiled core and numpy's version (checked against
    the client's before a cluster is used)."""
    global _INFO
    if _INFO is None:
        import avservo.api
        import avservo.config
        import avservo._version
        from avservo._native import core as _core
        core = hashlib.sha256(Path(_core.__file__).read_bytes()).hexdigest()[:16]
        _INFO = {"avservo": avservo._version.__version__, "core": core, "numpy": np.__version__}
    return dict(_INFO)
