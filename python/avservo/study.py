"""Parameter studies (`avservo sweep`): a TOML spec, its plan of runs, their execution in-process or on a
Dask cluster, a Parquet table of results, and resume after a crash or a kill.

Pieces, in the order a sweep uses them:

- :func:`load_spec` / :func:`parse_spec`: the spec (base config, axes by dotted field path, design, seeds,
  metrics). Errors are :class:`SpecError` (a ``ValueError``) naming the spec key, the field and the point.
- :func:`make_plan`: every run of the sweep (``run_id = point * n_seeds + k``), each point validated by the
  same checks as ``avservo.simulate`` (pydantic + the core's ranges) before anything runs.
- :func:`run_chunk`: ONE chunk of runs through ``avservo.simulate_many(..., workers=1)`` reduced to table
  columns (and, on request, signals). It is the only function that runs simulations; the in-process pool
  and Dask workers both call it, so a sweep gives the same numbers bit for bit whichever way it runs.
- :class:`Store`: DIR/sweep.json (the plan's fingerprint), one Parquet part per finished chunk in
  DIR/parts/ (written to a temporary name, then renamed), the merged DIR/results.parquet. The set of part
  files is the sweep's state: a re-run reads the run ids they hold and runs the rest.
- :func:`execute`: the scheduler loop shared by both back ends (:class:`ThreadRunner`, :class:`DaskRunner`):
  chunks sized to about ``CHUNK_TARGET_S`` of work each from the measured cost per run, at most two chunks
  in flight per worker, a part written as each chunk finishes, a clean stop on request.

pyarrow is imported only by the storage functions and dask only by :class:`DaskRunner`, so a Dask worker
that runs :func:`run_chunk` imports neither.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import queue
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, NotRequired, Optional, Sequence, TextIO, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from concurrent.futures import Future

    import pyarrow as pa

    from .api import Result
    from .config import Config, ConfigError

from ._extras import need as _need

FORMAT = 1
DESIGNS = ("grid", "random", "lhs")
STATUSES = ("ok", "diverged", "config_error", "error")
CHUNK_TARGET_S = 1.0       # wall seconds of work per chunk (see chunk_size())
CHUNK_FIRST = 4            # runs per chunk before any cost is measured
CHUNK_MAX = 2000
INFLIGHT_PER_WORKER = 2


#: nested config overrides: {section: {field: value}}
_Overrides = dict[str, dict[str, Any]]


class SpecError(ValueError):
    """A bad sweep spec: the message names the key (e.g. ``axis[1].linspace``), the field and the point."""


# ---------------------------------------------------------------- metrics

@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    doc: str
    fn: Callable[["_Run"], float]
    partial: bool = False   # also computed on the partial result of a run that stopped early
    log: bool = False       # figures: log scale when the values span decades


class _Run:
    """What a metric sees of one run (arrays computed once, lazily)."""

    def __init__(self, res: Result, window: float):
        self.res = res
        self.t = np.asarray(res.t, dtype=float)
        self.window = window
        self._e: Optional[NDArray[np.float64]] = None

    @property
    def e(self) -> NDArray[np.float64]:
        """|e_c| per sample (Euclidean norm; column sums, not a reduction over a 2-wide axis)."""
        if self._e is None:
            ec = np.asarray(self.res.signals["e_c"], dtype=float)
            e: NDArray[np.float64] = np.sqrt(ec[:, 0] * ec[:, 0] + ec[:, 1] * ec[:, 1])
            self._e = e
        return self._e

    @property
    def last(self) -> NDArray[np.bool_]:
        m: NDArray[np.bool_] = self.t >= self.t[-1] - self.window
        return m

    def tau(self, j: int) -> NDArray[np.float64]:
        return np.asarray(self.res.signals["tau"][:, j], dtype=float)


def _nanmax(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def _settle(r: _Run, thr: float) -> float:
    """Earliest sample time after which |e_c| stays below thr to the end (NaN: never)."""
    above = np.nonzero(~(r.e < thr))[0]
    if above.size == 0:
        return float(r.t[0])
    i = int(above[-1]) + 1
    return float(r.t[i]) if i < r.t.size else math.nan


def _rel_err_theta_2(r: _Run) -> float:
    th2 = np.asarray(r.res.signals["theta_2"][-1], dtype=float)
    star = np.linalg.inv(np.asarray(r.res.K_p, dtype=float))[1]
    return float(np.linalg.norm(th2 - star) / np.linalg.norm(star))


def _tau_norm(r: _Run) -> NDArray[np.float64]:
    a, b = r.tau(0), r.tau(1)
    return np.sqrt(a * a + b * b)


def _tau_rate(r: _Run) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """|tau(t_i+1) - tau(t_i)| / (t_i+1 - t_i) between successive output rows, and the mask of the rows
    (their later sample) in the last window. With solver.output_dt = the controller period, the rows are
    the ticks and this is |d tau/dt| of the held (zero-order-hold) torque, tick by tick."""
    dt = np.diff(r.t)
    da, db = np.diff(r.tau(0)), np.diff(r.tau(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.sqrt(da * da + db * db) / dt
    return rate, r.last[1:]


def _tau_rate_last(r: _Run) -> NDArray[np.float64]:
    rate, last = _tau_rate(r)
    x: NDArray[np.float64] = rate[last]
    return x


def _first_safe_stop(r: _Run) -> float:
    ts = [float(e.t) for e in getattr(r.res, "events", ()) if e.kind == "safe_stop"]
    return min(ts) if ts else math.nan


def _n_nonfinite(r: _Run) -> float:
    """Output rows with a non-finite q, qdot or e_c, or a non-finite tau after the controller's first
    finite one (before its first frame the controller's signals are NaN by design)."""
    sig = r.res.signals

    def finite(x: ArrayLike) -> NDArray[np.bool_]:  # column by column (a reduction over a 2-wide axis is slow)
        a = np.asarray(x, dtype=float)
        f: NDArray[np.bool_] = np.isfinite(a[:, 0]) & np.isfinite(a[:, 1])
        return f

    bad = ~(np.isfinite(r.e) & finite(sig["q"]) & finite(sig["qdot"]))
    tf = finite(sig["tau"])
    first = int(np.argmax(tf)) if tf.any() else tf.size
    bad[first:] |= ~tf[first:]
    return float(np.count_nonzero(bad))


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("rms_e_c_last", "px", "rms |e_c| over the last window", lambda r: _rms(r.e[r.last]), log=True),
    Metric("max_e_c_last", "px", "max |e_c| over the last window", lambda r: _nanmax(r.e[r.last]), log=True),
    Metric("peak_e_c", "px", "max |e_c| over the run (up to the stop if it stopped)", lambda r: _nanmax(r.e),
           partial=True, log=True),
    Metric("final_e_c", "px", "|e_c| at the last sample", lambda r: float(r.e[-1]), log=True),
    Metric("peak_tau", "N m", "max over both joints of max |tau_i| (up to the stop)",
           lambda r: max(_nanmax(np.abs(r.tau(0))), _nanmax(np.abs(r.tau(1)))), partial=True, log=True),
    Metric("peak_tau_1", "N m", "max |tau_1| (up to the stop)", lambda r: _nanmax(np.abs(r.tau(0))), partial=True),
    Metric("peak_tau_2", "N m", "max |tau_2| (up to the stop)", lambda r: _nanmax(np.abs(r.tau(1))), partial=True),
    Metric("rms_tau_last", "N m", "rms |tau| over the last window", lambda r: _rms(_tau_norm(r)[r.last])),
    Metric("settle_1px", "s", "time after which |e_c| stays below 1 px (null: never)", lambda r: _settle(r, 1.0)),
    Metric("settle_0p1px", "s", "time after which |e_c| stays below 0.1 px (null: never)",
           lambda r: _settle(r, 0.1)),
    Metric("min_abs_sin_q2", "-", "min |sin q2| (distance from the arm's singularity; up to the stop)",
           lambda r: -_nanmax(-np.abs(np.sin(np.asarray(r.res.signals["q"][:, 1], dtype=float)))),
           partial=True),
    Metric("rel_err_theta_2", "-", "|theta_2(T) - theta_2*| / |theta_2*| at the end (theta_2* = row 2 of K_p^-1)",
           _rel_err_theta_2, log=True),
    Metric("t_end", "s", "last output time reached", lambda r: float(r.t[-1]), partial=True),
    Metric("rms_tau", "N m", "rms |tau| over the run (control effort)", lambda r: _rms(_tau_norm(r)), log=True),
    Metric("chatter", "N m/s", "rms |d tau/dt| between output rows over the run (with output_dt = the controller "
           "period: of the held torque, tick by tick)", lambda r: _rms(_tau_rate(r)[0]), log=True),
    Metric("chatter_last", "N m/s", "rms |d tau/dt| between output rows over the last window (see chatter)",
           lambda r: _rms(_tau_rate_last(r)), log=True),
    Metric("safe_stop_t", "s", "time of the supervisor's first safe stop (null: none; sampled mode)",
           _first_safe_stop, partial=True),
    Metric("n_nonfinite", "-", "output rows with a non-finite q, qdot, e_c, or tau after its first finite row",
           _n_nonfinite, partial=True),
)}
DEFAULT_METRICS = ("rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px")


def default_window(duration: float) -> float:
    """Metrics window when the spec sets none: 10 s, at most half the run."""
    return min(10.0, 0.5 * float(duration))


# ---------------------------------------------------------------- field paths

_PATH = re.compile(r"^([A-Za-z_]\w*)\.([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def _parse_path(path: Any, base: Mapping[str, Any], where: str) -> tuple[str, str, Optional[int]]:
    """(section, key, index) of 'section.key' or 'section.key[i]', checked against the base config."""
    if not isinstance(path, str):
        raise SpecError(f"{where}: a field path is a string like 'camera.phi', got {path!r}")
    m = _PATH.match(path)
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


def _field_value(path: str, base: Mapping[str, Any], sec: str, key: str, idx: Optional[int]) -> Any:
    v = base[sec][key]
    return v[idx] if idx is not None else v


def _coerce(v: Any, ref: Any, path: str) -> Any:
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


def _set_path(over: _Overrides, base: Mapping[str, Any], sec: str, key: str, idx: Optional[int], v: Any) -> None:
    """over[sec][key] = v (a whole vector rebuilt from the base, or an earlier override, for an index)."""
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


def _flatten_set(d: Mapping[str, Any]) -> dict[str, Any]:
    """{'solver': {'duration': 5}} (TOML's unquoted dotted keys) and {'solver.duration': 5} both ->
    {'solver.duration': 5}; only the section level is unfolded."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict) and "." not in k:
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


# ---------------------------------------------------------------- spec

@dataclass(frozen=True)
class Axis:
    """One swept quantity: a column of the table, set into one or more config fields."""
    name: str
    fields: tuple[str, ...]
    values: Optional[tuple[Any, ...]] = None       # grid points, or the discrete set a random design draws from
    range: Optional[tuple[float, float]] = None    # random / lhs over [lo, hi]
    scale: str = "linear"                          # linear | log (log: logspace axes and log ranges)
    source: str = "values"                         # values | linspace | logspace | range
    integer: bool = False                          # the fields are integers (range samples are rounded)
    derive: Optional[Callable[[Any], _Overrides]] = None  # Python only: value -> overrides (a derived axis)

    @property
    def numeric(self) -> bool:
        vals = self.values if self.values is not None else self.range
        assert vals is not None  # an axis has values or a range
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)


@dataclass
class Spec:
    base: Any                        # avservo.Config
    base_source: str
    axes: list[Axis]
    design: str = "grid"
    samples: Optional[int] = None
    design_seed: int = 0
    seeds: Optional[tuple[int, ...]] = None   # None: one run per point with the config's own sampling.seed
    metrics: tuple[str, ...] = DEFAULT_METRICS
    window: Optional[float] = None
    invalid: str = "error"
    name: str = "sweep"
    path: Optional[Path] = None
    text: Optional[str] = None

    @property
    def n_seeds(self) -> int:
        return len(self.seeds) if self.seeds else 1


_SPEC_KEYS = {"base": "the base config", "axis": "the swept axes ([[axis]] tables)", "sweep": "design and metrics"}
_BASE_KEYS = ("preset", "config", "set")
_AXIS_KEYS = ("field", "name", "values", "linspace", "logspace", "range", "scale")
_SWEEP_KEYS = ("name", "design", "samples", "seed", "seeds", "metrics", "window", "invalid")


def _unknown(d: Mapping[str, Any], valid: Sequence[str], where: str) -> None:
    bad = [k for k in d if k not in valid]
    if bad:
        raise SpecError(f"{where}: unknown key {bad[0]!r}; valid keys: {', '.join(valid)}")


def _num(v: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(f"{where}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise SpecError(f"{where}: must be > 0, got {v!r}")
    return float(v)


def _int(v: Any, where: str, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{where}: expected an integer, got {v!r}")
    if v < lo:
        raise SpecError(f"{where}: must be >= {lo}, got {v}")
    return v


def _space(v: Any, where: str, log: bool) -> list[float]:
    """linspace / logspace = [start, stop, num] or {start, stop, num}; logspace endpoints are values."""
    if isinstance(v, dict):
        _unknown(v, ("start", "stop", "num"), where)
        try:
            v = [v["start"], v["stop"], v["num"]]
        except KeyError as e:
            raise SpecError(f"{where}: missing key {e.args[0]!r} (start, stop, num)") from None
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise SpecError(f"{where}: expected [start, stop, num], got {v!r}")
    a, b = _num(v[0], f"{where} start"), _num(v[1], f"{where} stop")
    n = v[2]
    if isinstance(n, bool) or not isinstance(n, int):
        raise SpecError(f"{where}: num must be an integer, got {n!r}")
    if n < 1:
        raise SpecError(f"{where}: empty axis (num = {n}); give num >= 1")
    if log:
        if not (a > 0 and b > 0):
            raise SpecError(f"{where}: logspace endpoints must be > 0; they are values, not exponents "
                            f"(for 1e-7 .. 1e-4 write [1e-7, 1e-4, {n}]), got {a:g}, {b:g}")
        return [float(x) for x in np.geomspace(a, b, n)]
    return [float(x) for x in np.linspace(a, b, n)]


def _parse_axis(i: int, ax: Any, base: Mapping[str, Any], design: str) -> Axis:
    where = f"axis[{i}]"
    if not isinstance(ax, dict):
        raise SpecError(f"{where}: expected a table ([[axis]] with field = ...), got {ax!r}")
    _unknown(ax, _AXIS_KEYS, where)
    if "field" not in ax:
        raise SpecError(f"{where}: missing 'field' (a dotted config path like 'camera.phi', or a list of them)")
    fields = ax["field"] if isinstance(ax["field"], list) else [ax["field"]]
    if not fields:
        raise SpecError(f"{where}.field: empty list of fields")
    parsed = [_parse_path(f, base, f"{where}.field") for f in fields]
    name = ax.get("name", fields[0] if len(fields) == 1 else "+".join(fields))
    if not isinstance(name, str) or not name:
        raise SpecError(f"{where}.name: expected a non-empty string, got {name!r}")
    where = f"axis {name!r}"
    kinds = [k for k in ("values", "linspace", "logspace", "range") if k in ax]
    if len(kinds) != 1:
        raise SpecError(f"{where}: give exactly one of values, linspace, logspace, range"
                        + (f" (got {', '.join(kinds)})" if kinds else ""))
    src = kinds[0]
    refs = [_field_value(f, base, *p) for f, p in zip(fields, parsed)]
    integer = all(isinstance(r, int) and not isinstance(r, bool) for r in refs)
    scale = ax.get("scale", "log" if src == "logspace" else "linear")
    if scale not in ("linear", "log"):
        raise SpecError(f"{where}.scale: expected 'linear' or 'log', got {scale!r}")
    if src == "range":
        if design == "grid":
            raise SpecError(f"{where}: range = [lo, hi] is for design = 'random' or 'lhs'; a grid needs values, "
                            "linspace or logspace")
        r = ax["range"]
        if not isinstance(r, (list, tuple)) or len(r) != 2:
            raise SpecError(f"{where}.range: expected [lo, hi], got {r!r}")
        lo, hi = _num(r[0], f"{where}.range lo"), _num(r[1], f"{where}.range hi")
        if not lo < hi:
            raise SpecError(f"{where}.range: empty range, lo = {lo:g} must be < hi = {hi:g}")
        if scale == "log" and not lo > 0:
            raise SpecError(f"{where}.range: a log range needs lo > 0, got {lo:g}")
        for f, ref in zip(fields, refs):
            _coerce(lo, ref, f"{where}.range ({f})")
        return Axis(name, tuple(fields), None, (lo, hi), scale, src, integer)
    if src == "values":
        vals = ax["values"]
        if not isinstance(vals, list):
            raise SpecError(f"{where}.values: expected a list, got {vals!r}")
        if not vals:
            raise SpecError(f"{where}.values: empty axis (no values)")
    else:
        vals = _space(ax[src], f"{where}.{src}", src == "logspace")
    out = []
    for j, v in enumerate(vals):
        cv: Any = None
        for f, ref in zip(fields, refs):
            c = _coerce(v, ref, f"{where}, value {j + 1} of {len(vals)} ({f})")
            cv = c if cv is None else cv
        out.append(cv)
    if src != "values" and integer:
        out = [int(round(v)) for v in out]
    seen = set()
    for v in out:
        k = json.dumps(v, sort_keys=True)
        if k in seen:
            raise SpecError(f"{where}: value {v!r} appears twice")
        seen.add(k)
    return Axis(name, tuple(fields), tuple(out), None, scale, src, integer)


def parse_base(b: Any, base_dir: Optional[Path] = None, where: str = "[base]") -> tuple[Any, str]:
    """The base config of a [base] table (preset = NAME or config = FILE, and set = {field = value}) and a
    description of its source. Also the [base] of `avservo compare --config`."""
    import avservo
    from .config import ConfigError

    if not isinstance(b, dict):
        raise SpecError(f"{where}: expected a table, got {b!r}")
    _unknown(b, _BASE_KEYS, where)
    if "preset" in b and "config" in b:
        raise SpecError(f"{where}: give preset or config, not both")
    try:
        if "config" in b:
            p = Path(b["config"])
            if not p.is_absolute() and base_dir is not None:
                p = base_dir / p
            base = avservo.load_config(p)
            source = f"config file {b['config']!r}"
        else:
            pname = b.get("preset", "default")
            base = avservo.preset(pname)
            source = f"preset {pname!r}"
    except FileNotFoundError as e:
        raise SpecError(f"{where} config: {e}") from None
    except ValueError as e:
        raise SpecError(f"{where}: {' '.join(str(e).split())}") from None
    sets = b.get("set", {})
    if not isinstance(sets, dict):
        raise SpecError(f"{where} set: expected a table of field = value, got {sets!r}")
    if sets:
        bd = base.model_dump()
        over: _Overrides = {}
        for path, v in _flatten_set(sets).items():
            sec, key, idx = _parse_path(path, bd, f"{where} set")
            _set_path(over, bd, sec, key, idx, _coerce(v, _field_value(path, bd, sec, key, idx), f"{where} set {path}"))
        try:
            base = avservo.with_overrides(base, over)
        except ConfigError as e:
            raise SpecError(f"{where} set: {' '.join(str(e).split())}") from None
        source += ", with " + ", ".join(f"{k} = {v!r}" for k, v in _flatten_set(sets).items())
    return base, source


def parse_spec(doc: Mapping[str, Any], base_dir: Optional[Path] = None, *, name: str = "sweep") -> Spec:
    """A Spec from the parsed TOML document (paths in it relative to base_dir)."""
    _unknown(doc, tuple(_SPEC_KEYS), "spec")
    base, source = parse_base(doc.get("base", {}), base_dir)

    sw = doc.get("sweep", {})
    if not isinstance(sw, dict):
        raise SpecError(f"[sweep]: expected a table, got {sw!r}")
    _unknown(sw, _SWEEP_KEYS, "[sweep]")
    design = sw.get("design", "grid")
    if design not in DESIGNS:
        raise SpecError(f"[sweep] design: {design!r}; expected one of {', '.join(DESIGNS)}")
    samples = None
    if design == "grid":
        for k in ("samples", "seed"):
            if k in sw:
                raise SpecError(f"[sweep] {k}: applies to design = 'random' or 'lhs' (design is 'grid')")
    else:
        if "samples" not in sw:
            raise SpecError(f"[sweep] samples: design = {design!r} needs the number of points, e.g. samples = 100")
        samples = _int(sw["samples"], "[sweep] samples", 1)
    dseed = _int(sw.get("seed", 0), "[sweep] seed", 0)
    seeds = None
    if "seeds" in sw:
        s = sw["seeds"]
        if isinstance(s, list):
            if not s:
                raise SpecError("[sweep] seeds: empty list")
            seeds = tuple(_int(x, "[sweep] seeds", 0) for x in s)
            if len(set(seeds)) != len(seeds):
                raise SpecError(f"[sweep] seeds: repeated seed in {list(seeds)}")
        else:
            ns = _int(s, "[sweep] seeds", 1)
            seeds = tuple(range(ns))
    metrics = sw.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics:
        raise SpecError(f"[sweep] metrics: expected a non-empty list of names, got {metrics!r}")
    for m in metrics:
        if m not in METRICS:
            raise SpecError(f"[sweep] metrics: unknown metric {m!r}; valid: {', '.join(METRICS)}")
    if len(set(metrics)) != len(metrics):
        raise SpecError("[sweep] metrics: a metric is listed twice")
    window = _num(sw["window"], "[sweep] window", positive=True) if "window" in sw else None
    invalid = sw.get("invalid", "error")
    if invalid not in ("error", "record"):
        raise SpecError(f"[sweep] invalid: expected 'error' (stop before running) or 'record' (keep the point as a "
                        f"config_error row), got {invalid!r}")
    sname = sw.get("name", name)
    if not isinstance(sname, str):
        raise SpecError(f"[sweep] name: expected a string, got {sname!r}")

    axes_doc = doc.get("axis", [])
    if isinstance(axes_doc, dict):
        axes_doc = [axes_doc]
    if not isinstance(axes_doc, list) or not axes_doc:
        raise SpecError("spec: no axis; add [[axis]] tables, e.g. [[axis]] field = \"camera.phi\" "
                        "linspace = [-1.0, 1.0, 11]")
    bd = base.model_dump()
    axes = [_parse_axis(i, a, bd, design) for i, a in enumerate(axes_doc)]
    names = [a.name for a in axes]
    for n in names:
        if names.count(n) > 1:
            raise SpecError(f"axis {n!r}: two axes have this name; give one a name = ...")
        if n in _RESERVED:
            raise SpecError(f"axis {n!r}: the name is a column of the results table; give the axis a name = ...")
        if n in METRICS:
            raise SpecError(f"axis {n!r}: the name is a metric's; give the axis another name = ...")
    flds = [f for a in axes for f in a.fields]
    for f in flds:
        if flds.count(f) > 1:
            raise SpecError(f"field {f!r} is set by two axes")
        m = _PATH.match(f)
        if m and m.group(3) is not None and f"{m.group(1)}.{m.group(2)}" in flds:
            raise SpecError(f"field {f!r} and the whole {m.group(1)}.{m.group(2)} are both swept")
    if seeds is not None and "sampling.seed" in flds:
        raise SpecError("[sweep] seeds and an axis on sampling.seed: use one or the other")
    return Spec(base=base, base_source=source, axes=axes, design=design, samples=samples, design_seed=dseed,
                seeds=seeds, metrics=tuple(metrics), window=window, invalid=invalid, name=sname)


def load_spec(path: str | Path) -> Spec:
    """A Spec from a TOML file."""
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"spec file '{p}' not found")
    text = p.read_text(encoding="utf-8")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"invalid TOML: {e}") from None
    spec = parse_spec(doc, p.parent, name=p.stem)
    spec.path, spec.text = p, text
    return spec


# ---------------------------------------------------------------- plan

_RESERVED = ("run_id", "point", "seed", "status", "reason", "t_stop", "wall_s", "n_rhs")


@dataclass
class Plan:
    spec: Spec
    points: list[dict[str, Any]]            # axis name -> value, per point
    overrides: list[_Overrides]             # nested config overrides, per point
    seeds: list[int]                        # sampling.seed per point (the config's own when spec.seeds is None)
    invalid: dict[int, str]                 # point -> config error message (spec.invalid = "record")
    base_json: str
    fingerprint: str
    window: list[float]                     # metrics window per point [s]

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_runs(self) -> int:
        return len(self.points) * self.spec.n_seeds

    def run(self, run_id: int) -> tuple[int, int, _Overrides]:
        """(point, seed, overrides) of a run."""
        p, k = divmod(run_id, self.spec.n_seeds)
        ov = self.overrides[p]
        if self.spec.seeds is None:
            return p, self.seeds[p], ov
        s = self.spec.seeds[k]
        return p, s, {**ov, "sampling": {**ov.get("sampling", {}), "seed": s}}


def _values(a: Axis) -> tuple[Any, ...]:
    """The discrete values of an axis of a grid, or of a random design's axis without a range."""
    assert a.values is not None, f"axis {a.name!r} has no values"
    return a.values


def design_points(spec: Spec) -> list[dict[str, Any]]:
    """Axis values per point: the grid (last axis fastest), or random / Latin-hypercube samples."""
    if spec.design == "grid":
        return [dict(zip((a.name for a in spec.axes), combo))
                for combo in itertools.product(*(_values(a) for a in spec.axes))]
    rng = np.random.Generator(np.random.PCG64(spec.design_seed))
    assert spec.samples is not None  # parse_spec requires samples for a random / lhs design
    n, d = int(spec.samples), len(spec.axes)
    if spec.design == "random":
        u = rng.random((n, d))
    else:  # lhs: one sample in each of n equal strata of every axis, strata paired at random
        u = np.empty((n, d))
        for j in range(d):
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    pts = []
    for i in range(n):
        row: dict[str, Any] = {}
        for j, a in enumerate(spec.axes):
            x = float(u[i, j])
            if a.range is not None:
                lo, hi = a.range
                v = math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))) if a.scale == "log" else lo + x * (hi - lo)
                v = min(max(v, lo), hi)
                row[a.name] = int(round(v)) if a.integer else v
            else:
                vals = _values(a)
                row[a.name] = vals[min(int(x * len(vals)), len(vals) - 1)]
        pts.append(row)
    return pts


def _fmt_point(point: Mapping[str, Any]) -> str:
    def f(v: Any) -> str:
        return f"{v:.6g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)
    return ", ".join(f"{k} = {f(v)}" for k, v in point.items())


def make_plan(spec: Spec, *, signals: Optional[Sequence[str]] = None,
              progress: Optional[Callable[[int, int], None]] = None) -> Plan:
    """Every run of the sweep, each point validated (pydantic, then the core's range checks) first.

    A bad point raises SpecError naming the axis field and the point (spec.invalid = "error"), or is kept
    as a config_error row (spec.invalid = "record")."""
    from pydantic import ValidationError

    from . import _core
    from .config import Config, ConfigError

    base = spec.base
    bd = base.model_dump()
    base_json = base.to_json()
    bj = json.loads(base_json)
    paths = {f: _parse_path(f, bd, f"axis {a.name!r}") for a in spec.axes for f in a.fields}
    field_axis = {f: a for a in spec.axes for f in a.fields}
    pts = design_points(spec)
    overrides: list[_Overrides] = []
    seeds: list[int] = []
    windows: list[float] = []
    invalid: dict[int, str] = {}
    n = len(pts)
    first_err: Optional[str] = None
    n_bad = 0
    for i, pt in enumerate(pts):
        over: _Overrides = {}
        for a in spec.axes:
            for f in a.fields:
                _set_path(over, bd, *paths[f], pt[a.name])
            if a.derive is not None:
                for sec, vals in a.derive(pt[a.name]).items():
                    over.setdefault(sec, {}).update(vals)
        msg = None
        cfg: Optional[Config] = None
        try:
            cfg = Config.model_validate(apply_overrides(bj, over))
            _core.validate(cfg.to_json())
        except ValidationError as e:
            er = e.errors()[0]
            loc = ".".join(str(x) for x in er["loc"] if not (isinstance(x, str) and x in
                                                              {"paper", "constant", "sinusoids", "sampled"}))
            msg = f"{loc}: {er['msg']} (got {er.get('input')!r})"
        except (ConfigError, ValueError) as e:
            msg = " ".join(str(e).split())
        if msg is None and spec.seeds is not None and len(spec.seeds) > 1 and cfg is not None \
                and cfg.sampling.mode == "continuous":
            msg = (f"[sweep] seeds = {len(spec.seeds)} noise seeds, but the point runs in sampling.mode = "
                   "'continuous', which has no randomness; set sampling.mode = 'sampled' in [base] set, or drop seeds")
        if msg is not None:
            n_bad += 1
            hit = [f for f in field_axis if msg.startswith(f + " ") or msg.startswith(f + ":") or
                   msg.startswith(f.split("[")[0] + " ") or msg.startswith(f.split("[")[0] + ":")]
            where = f"axis {field_axis[hit[0]].name!r} (field {hit[0]}), " if hit else ""
            full = f"{where}point {i + 1} of {n} ({_fmt_point(pt)}): {msg}"
            if spec.invalid == "record":
                invalid[i] = msg
            elif first_err is None:
                first_err = full
            seeds.append(int(bd["sampling"]["seed"]))
            windows.append(spec.window or default_window(bd["solver"]["duration"]))
        else:
            assert cfg is not None  # msg is None: cfg validated
            seeds.append(int(cfg.sampling.seed))
            windows.append(spec.window if spec.window is not None else default_window(cfg.solver.duration))
        overrides.append(over)
        if progress is not None and (i % 500 == 499 or i == n - 1):
            progress(i + 1, n)
    if first_err is not None:
        more = f" (and {n_bad - 1} more invalid point{'s' if n_bad > 2 else ''})" if n_bad > 1 else ""
        raise SpecError(first_err + more + "; nothing was run")
    h = hashlib.sha256()
    h.update(json.dumps({"format": FORMAT, "base": base_json, "axes": [a.name for a in spec.axes],
                         "metrics": list(spec.metrics), "window": spec.window, "seeds": spec.seeds,
                         "signals": sorted(signals) if signals else None}, sort_keys=True).encode())
    for i, over in enumerate(overrides):
        h.update(json.dumps([over, seeds[i]], sort_keys=True).encode())
    return Plan(spec, pts, overrides, seeds, invalid, base_json, h.hexdigest()[:32], windows)


# ---------------------------------------------------------------- one chunk (runs in a worker)

class _ChunkResult(TypedDict):
    """What :func:`run_chunk` returns."""

    columns: dict[str, Any]
    elapsed_s: float
    signals: NotRequired[dict[int, dict[str, NDArray[np.float64]]]]


def run_chunk(base_json: str, items: Sequence[tuple[int, _Overrides, float]], metrics: Sequence[str],
              signals: Optional[Sequence[str]] = None) -> _ChunkResult:
    """Run the given (run_id, overrides, window) items through ``avservo.simulate_many(..., workers=1)``.

    Returns plain columns: run_id, status, reason, t_stop, wall_s, n_rhs, one per metric, ``elapsed_s``
    (the chunk's wall time) and, when ``signals`` names signals, ``signals`` = {run_id: {column: array}}.
    Pure function of its arguments (apart from wall times): the same item gives the same numbers in any
    process."""
    import avservo
    from .config import Config, ConfigError

    t0 = time.perf_counter()
    bj = json.loads(base_json)
    cfgs: list[Config | ConfigError] = []
    for _, over, _w in items:
        try:
            cfgs.append(Config.model_validate(apply_overrides(bj, over)))
        except Exception as e:  # noqa: BLE001 - validated at planning; a worker with other code may differ
            cfgs.append(ConfigError(" ".join(str(e).split())))
    runnable = [c for c in cfgs if not isinstance(c, Exception)]
    results = iter(avservo.simulate_many(runnable, workers=1) if runnable else [])
    n = len(items)
    cols: dict[str, Any] = {"run_id": np.array([it[0] for it in items], dtype=np.int64),
                            "status": [], "reason": [], "t_stop": np.full(n, np.nan),
                            "wall_s": np.full(n, np.nan), "n_rhs": np.full(n, -1, dtype=np.int64)}
    for m in metrics:
        cols[m] = np.full(n, np.nan)
    sig_out: dict[int, dict[str, NDArray[np.float64]]] = {}
    for i, ((rid, _over, window), c) in enumerate(zip(items, cfgs)):
        r = c if isinstance(c, Exception) else next(results)
        res = None
        if isinstance(r, avservo.DivergenceError):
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
                run = _Run(res, window)
                for m in metrics:
                    met = METRICS[m]
                    if status == "ok" or met.partial:
                        try:
                            cols[m][i] = met.fn(run)
                        except (ValueError, FloatingPointError, IndexError, np.linalg.LinAlgError):
                            cols[m][i] = math.nan
                if signals:
                    sig_out[int(rid)] = _signal_columns(res, signals)
    out: _ChunkResult = {"columns": cols, "elapsed_s": time.perf_counter() - t0}
    if signals:
        out["signals"] = sig_out
    return out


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
        import avservo
        from . import _core
        core = hashlib.sha256(Path(_core.__file__).read_bytes()).hexdigest()[:16]
        _INFO = {"avservo": avservo.__version__, "core": core, "numpy": np.__version__}
    return dict(_INFO)


# ---------------------------------------------------------------- storage

def _axis_type(axis: Axis, values: Iterable[Any]) -> pa.DataType:
    import pyarrow as pa
    vals = [v for v in values]
    if all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return pa.float64()
    if all(isinstance(v, str) for v in vals):
        return pa.string()
    if all(isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v) for v in vals):
        return pa.list_(pa.float64())
    return pa.string()  # mixed (e.g. "auto" and pairs): stored as JSON text


def schema(plan: Plan) -> pa.Schema:
    """Columns of the results table, in order."""
    import pyarrow as pa
    fields: list[pa.Field[Any]] = [pa.field("run_id", pa.int64()), pa.field("point", pa.int64())]
    for a in plan.spec.axes:
        fields.append(pa.field(a.name, _axis_type(a, (p[a.name] for p in plan.points))))
    fields += [pa.field("seed", pa.int64()), pa.field("status", pa.string()), pa.field("reason", pa.string()),
               pa.field("t_stop", pa.float64())]
    fields += [pa.field(m, pa.float64()) for m in plan.spec.metrics]
    fields += [pa.field("wall_s", pa.float64()), pa.field("n_rhs", pa.int64())]
    meta: dict[bytes | str, bytes | str]
    meta = {"avservo.sweep": json.dumps({"format": FORMAT, "fingerprint": plan.fingerprint,
                                         "metrics": {m: {"unit": METRICS[m].unit, "doc": METRICS[m].doc}
                                                     for m in plan.spec.metrics},
                                         "axes": [a.name for a in plan.spec.axes]})}
    return pa.schema(fields, metadata=meta)


def chunk_table(plan: Plan, cols: Mapping[str, Any], sch: Optional[pa.Schema] = None) -> pa.Table:
    """A pyarrow table (schema of :func:`schema`) from the columns run_chunk returned."""
    import pyarrow as pa
    sch = sch if sch is not None else schema(plan)
    rid = np.asarray(cols["run_id"], dtype=np.int64)
    pts = rid // plan.spec.n_seeds
    data: dict[str, Any] = {"run_id": rid, "point": pts}
    for a in plan.spec.axes:
        typ = sch.field(a.name).type
        vals = [plan.points[int(p)][a.name] for p in pts]
        data[a.name] = [json.dumps(v) if (pa.types.is_string(typ) and not isinstance(v, str)) else v for v in vals]
    data["seed"] = np.array([plan.run(int(r))[1] for r in rid], dtype=np.int64)
    data["status"], data["reason"] = list(cols["status"]), list(cols["reason"])
    for k in ("t_stop", *plan.spec.metrics, "wall_s"):
        x = np.asarray(cols[k], dtype=float)
        data[k] = pa.array(x, mask=~np.isfinite(x), type=pa.float64())
    data["n_rhs"] = pa.array(np.asarray(cols["n_rhs"], dtype=np.int64), mask=np.asarray(cols["n_rhs"]) < 0)
    return pa.table({f.name: pa.array(data[f.name], type=f.type) if not isinstance(data[f.name], pa.Array)
                     else data[f.name] for f in sch}, schema=sch)


class StoreError(Exception):
    """The output directory cannot take this sweep (another sweep, in use, or unreadable)."""


class Store:
    """The files of one sweep in DIR (see the module docstring). Only the process that runs the sweep
    writes them; an exclusive lock on DIR/.lock keeps a second process out."""

    def __init__(self, out: str | Path) -> None:
        _need("pyarrow", "avservo.study")  # the store is Parquet: a missing pyarrow names its extra
        self.out = Path(out)
        self.parts = self.out / "parts"
        self.sigdir = self.out / "signals"
        self.manifest = self.out / "sweep.json"
        self.results = self.out / "results.parquet"
        self._lock_fh: Optional[TextIO] = None
        self._seq = 0
        self._schema: Optional[pa.Schema] = None

    # -- opening
    def lock(self) -> None:
        import fcntl
        self.out.mkdir(parents=True, exist_ok=True)
        fh = open(self.out / ".lock", "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise StoreError(f"output directory '{self.out}' is in use by another avservo sweep") from None
        self._lock_fh = fh

    def unlock(self) -> None:
        if self._lock_fh is not None:
            self._lock_fh.close()
            self._lock_fh = None

    OWN = ("sweep.json", "spec.toml", "base.toml", "parts", "signals", "figures", "results.parquet", "summary.md",
           "summary.json", ".lock")

    def only_ours(self) -> bool:
        """DIR holds nothing but this module's files (e.g. a sweep killed before its manifest was written)."""
        if not self.out.is_dir():
            return True
        return all(p.name in self.OWN or (p.name.startswith(".") and p.name.endswith(".tmp"))
                   for p in self.out.iterdir())

    def existing(self) -> Optional[dict[str, Any]]:
        if not self.manifest.exists():
            return None
        try:
            man: dict[str, Any] = json.loads(self.manifest.read_text(encoding="utf-8"))
            return man
        except (OSError, ValueError) as e:
            raise StoreError(f"'{self.manifest}' is unreadable ({e}); use --force to start the sweep over") from None

    def clear(self) -> None:
        """Remove this module's files from DIR (for --force), leaving other files alone."""
        import shutil
        for d in (self.parts, self.sigdir, self.out / "figures"):
            if d.is_dir():
                shutil.rmtree(d)
        for f in (self.results, self.manifest, self.out / "summary.md", self.out / "summary.json",
                  self.out / "spec.toml", self.out / "base.toml"):
            if f.exists():
                f.unlink()

    def start(self, plan: Plan, *, signals: Optional[Sequence[str]], command: str) -> None:
        """Write the manifest (once, before any run) and the spec/base copies."""
        import avservo
        from . import atomic as IO

        self.parts.mkdir(parents=True, exist_ok=True)
        if signals:
            self.sigdir.mkdir(exist_ok=True)
        sp = plan.spec
        man = {"format": FORMAT, "fingerprint": plan.fingerprint, "avservo": avservo.__version__,
               "name": sp.name, "n_points": plan.n_points, "n_runs": plan.n_runs, "n_seeds": sp.n_seeds,
               "design": sp.design, "axes": [{"name": a.name, "fields": list(a.fields), "source": a.source,
                                              "scale": a.scale} for a in sp.axes],
               "metrics": list(sp.metrics), "window": sp.window, "signals": list(signals) if signals else None,
               "base": sp.base_source, "command": command,
               "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        self.write_copies(plan)
        IO.write_text(self.manifest, json.dumps(man, indent=1))  # last: it marks the directory as this sweep's

    def write_copies(self, plan: Plan) -> None:
        """DIR/spec.toml and DIR/base.toml (the spec as given, its resolved base config)."""
        import avservo
        from . import atomic as IO
        if plan.spec.text is not None:
            IO.write_text(self.out / "spec.toml", plan.spec.text)
        IO.write_text(self.out / "base.toml", avservo.dump_config(plan.spec.base))

    def _part_files(self, d: Path) -> list[Path]:
        return sorted(d.glob("part-*.parquet")) if d.is_dir() else []

    def done_ids(self, fingerprint: Optional[str] = None) -> set[int]:
        """Run ids in the finished part files; leftover temporary files are removed, an unreadable part is
        set aside (renamed *.bad) so that its runs are run again. With ``fingerprint``, a part written by
        another sweep (its schema metadata) is refused (StoreError)."""
        import pyarrow.parquet as pq
        for d in (self.parts, self.sigdir):
            if d.is_dir():
                for tmp in d.glob(".*.tmp"):
                    tmp.unlink(missing_ok=True)
        done: set[int] = set()
        seq = 0
        for f in self._part_files(self.parts):
            seq = max(seq, int(re.sub(r"\D", "", f.stem) or 0))
            try:
                tab = pq.read_table(f, columns=["run_id"])
                ids: list[Any] = tab.column("run_id").to_pylist()  # int64, never null (the schema)
                meta = json.loads((tab.schema.metadata or {}).get(b"avservo.sweep", b"{}"))
            except Exception:  # noqa: BLE001 - a damaged file: its runs are redone
                f.rename(f.with_suffix(".parquet.bad"))
                continue
            if fingerprint is not None and meta.get("fingerprint") != fingerprint:
                raise StoreError(f"'{f}' belongs to another sweep (fingerprint {meta.get('fingerprint')}); use "
                                 "--force to start over, or choose another --out")
            done.update(int(i) for i in ids)
        self._seq = seq
        return done

    def write_part(self, plan: Plan, cols: Mapping[str, Any], sig: Optional[Mapping[int, Mapping[str, np.ndarray]]]) -> Path:
        import pyarrow as pa
        import pyarrow.parquet as pq
        from . import atomic as IO

        if self._schema is None:
            self._schema = schema(plan)
        self._seq += 1
        name = f"part-{self._seq:06d}.parquet"
        if sig:  # signals first: a part in parts/ means its runs are complete, signals included
            rows = sorted(sig)
            keys = list(sig[rows[0]])
            st = pa.table({"run_id": pa.array(rows, type=pa.int64()),
                           **{k: pa.array([sig[r][k] for r in rows], type=pa.list_(pa.float64())) for k in keys}})
            IO.write_with(self.sigdir / name, lambda p: pq.write_table(st, p, compression="zstd"), suffix=".parquet")
        tab = chunk_table(plan, cols, self._schema)
        IO.write_with(self.parts / name, lambda p: pq.write_table(tab, p, compression="zstd"), suffix=".parquet")
        return self.parts / name

    def merge(self, plan: Plan) -> pa.Table:
        """DIR/results.parquet: every part, one row per run, sorted by run_id (duplicates dropped)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        from . import atomic as IO

        sch = schema(plan)
        tabs = [pq.read_table(f).cast(sch) for f in self._part_files(self.parts)]
        tab = pa.concat_tables(tabs) if tabs else sch.empty_table()
        tab = _dedupe_sorted(tab)
        IO.write_with(self.results, lambda p: pq.write_table(tab, p, compression="zstd"), suffix=".parquet")
        return tab


def _dedupe_sorted(tab: pa.Table) -> pa.Table:
    import pyarrow.compute as pc
    tab = tab.take(pc.sort_indices(tab, sort_keys=[("run_id", "ascending")]))
    rid = tab.column("run_id").to_numpy()
    if rid.size > 1 and np.any(rid[1:] == rid[:-1]):
        keep = np.concatenate([[True], rid[1:] != rid[:-1]])
        tab = tab.filter(keep)
    return tab


def load_results(out: str | Path) -> pa.Table:
    """The results table of a sweep directory (results.parquet, or the parts of an unfinished sweep)."""
    _need("pyarrow", "avservo.study")
    import pyarrow.parquet as pq
    out = Path(out)
    if (out / "results.parquet").exists():
        return pq.read_table(out / "results.parquet")
    import pyarrow as pa
    tabs = [pq.read_table(f) for f in sorted((out / "parts").glob("part-*.parquet"))]
    if not tabs:
        raise FileNotFoundError(f"no results in '{out}'")
    return _dedupe_sorted(pa.concat_tables(tabs, promote_options="permissive"))


def load_signals(out: str | Path, run_id: int) -> dict[str, np.ndarray]:
    """Signals of one run of a sweep run with --signals: {'t': ..., 'e_c_1': ..., ...}."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq
    for f in sorted((Path(out) / "signals").glob("part-*.parquet")):
        tab = pq.read_table(f)
        m = pc.equal(tab.column("run_id"), int(run_id))  # type: ignore[call-overload]  # stubs lack Python scalars
        sub = tab.filter(m)
        if sub.num_rows:
            return {k: np.asarray(sub.column(k)[0].as_py(), dtype=float) for k in sub.column_names if k != "run_id"}
    raise KeyError(f"no signals stored for run {run_id} in '{out}' (was the sweep run with --signals?)")


# ---------------------------------------------------------------- runners

class ThreadRunner:
    """In-process: ``workers`` threads, each running whole chunks through simulate_many(workers=1). The core
    releases the GIL while it integrates, so the threads use the cores; the Python work of one chunk
    (configs, metrics) overlaps the integration of another."""

    kind = "in-process"

    def __init__(self, workers: Optional[int] = None) -> None:
        from concurrent.futures import ThreadPoolExecutor
        self.workers = int(workers or os.cpu_count() or 1)
        self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="avservo-sweep")

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        return self._pool.submit(fn, *args)

    def describe(self) -> str:
        return f"in-process, {self.workers} thread{'s' if self.workers != 1 else ''}"

    def close(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)  # idempotent


class DaskRunner:
    """A dask.distributed cluster: a LocalCluster started here (``local(n)``: n worker processes with one
    thread each) or an existing scheduler (``connect(address)``). Each task is one chunk."""

    kind = "dask"

    def __init__(self, client: Any, cluster: Any = None, label: str = "") -> None:
        self.client, self.cluster, self.label = client, cluster, label

    # Dask's own background work on an idle LocalCluster of 2 workers (measured here, client + nannies +
    # workers): 156 ms of CPU per second by default, 8 % of a 2-core machine, mostly the workers' statistical
    # profiler (every 10 ms), the event loops' 20 ms tick and the 100 ms memory monitors. With these settings
    # 28 ms/s. Chunks are few and long, so none of it is needed; no work stealing either (two chunks in flight
    # per worker already balance the load).
    LOCAL_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                    "distributed.scheduler.work-stealing": False, "distributed.admin.system-monitor.interval": "2s",
                    "distributed.worker.memory.monitor-interval": "1s",
                    "distributed.scheduler.active-memory-manager.start": False}

    @classmethod
    def local(cls, workers: Optional[int] = None) -> "DaskRunner":
        import logging

        import dask
        from dask.distributed import Client, LocalCluster
        n = int(workers or os.cpu_count() or 1)
        with dask.config.set(cls.LOCAL_CONFIG):
            cluster = LocalCluster(  # type: ignore[no-untyped-call]  # distributed leaves it unannotated
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster)  # type: ignore[no-untyped-call]  # as LocalCluster
        return cls(client, cluster, f"dask LocalCluster, {n} worker process{'es' if n != 1 else ''}")

    @classmethod
    def connect(cls, address: str, timeout: float = 10.0) -> "DaskRunner":
        from dask.distributed import Client
        client = Client(address, timeout=timeout)  # type: ignore[no-untyped-call]  # distributed leaves it unannotated
        return cls(client, None, f"dask scheduler {address}")

    @property
    def workers(self) -> int:
        info = self.client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def check_workers(self) -> None:
        """Every worker runs the same avservo (same core build), or the results would not be comparable.
        (Calling it also imports avservo in every worker, so the first chunk does not pay for that.)"""
        mine = worker_info()
        theirs = self.client.run(worker_info)
        if not theirs:
            raise StoreError(f"{self.label}: the cluster has no workers")
        for addr, info in theirs.items():
            if info != mine:
                raise StoreError(f"{self.label}: worker {addr} runs {info}, this process {mine}; install the same "
                                 "avservo build on every worker")

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:  # a distributed.Future
        return self.client.submit(fn, *args, pure=False)

    def describe(self) -> str:
        return f"{self.label} ({self.workers} thread{'s' if self.workers != 1 else ''})"

    def close(self, wait: bool = True) -> None:
        if self.client is None:
            return
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()


# ---------------------------------------------------------------- execution

def chunk_size(remaining: int, workers: int, per_run_s: Optional[float], fixed: Optional[int] = None) -> int:
    """Runs in the next chunk.

    - before any chunk has finished: CHUNK_FIRST runs (the first wave measures the cost per run);
    - then about CHUNK_TARGET_S (1 s) of one worker's time at the measured cost per run (an exponential
      average of finished chunks' wall time / runs). What a chunk costs besides its runs, measured here: about
      10 ms of the client's CPU on Dask (task, transfer, the scheduler's share; 5 ms of it the Parquet part,
      also in-process), so about 1 %; a kill loses at most INFLIGHT_PER_WORKER chunks per worker (about 2 s of
      work), and the progress bar moves about once a second per worker;
    - never more than remaining / (2 workers), so the end of the sweep still keeps every worker busy,
      and never more than CHUNK_MAX (2000) runs, so a chunk's result stays small.
    ``fixed`` (--chunk-size) overrides all of this."""
    if fixed:
        return max(1, min(int(fixed), remaining))
    if per_run_s is None:
        n = CHUNK_FIRST
    else:
        n = int(CHUNK_TARGET_S / max(per_run_s, 1e-6))
    n = min(n, CHUNK_MAX, math.ceil(remaining / (2 * max(workers, 1))))
    return max(1, min(n, remaining))


@dataclass
class ExecStats:
    ran: int = 0
    failed: int = 0
    wall_s: float = 0.0
    chunks: int = 0
    chunk_sizes: list[int] = field(default_factory=list)
    stopped: bool = False
    by_status: dict[str, int] = field(default_factory=dict)


def execute(plan: Plan, store: Store, runner: Any, todo: Sequence[int], *, signals: Optional[Sequence[str]] = None,
            fixed_chunk: Optional[int] = None, on_chunk: Optional[Callable[[int, int], None]] = None,
            should_stop: Callable[[], bool] = lambda: False) -> ExecStats:
    """Run the run ids in ``todo`` on ``runner``, a part file per finished chunk.

    ``on_chunk(n_runs, n_failed)`` is called after each part is written. When ``should_stop()`` turns true,
    no chunk is submitted any more; the chunks in flight are waited for and written, then it returns with
    ``stopped = True``. An exception in a chunk (not a diverged run: a crashed worker) propagates after
    the other in-flight chunks are written."""
    st = ExecStats()
    t0 = time.perf_counter()
    pending = list(todo)
    pos = 0
    done_q: "queue.Queue[Any]" = queue.Queue()
    inflight: dict[Any, int] = {}
    per_run: Optional[float] = None
    workers = runner.workers
    metrics = tuple(plan.spec.metrics)
    sig = tuple(signals) if signals else None
    error: Optional[BaseException] = None

    def submit_more() -> None:
        nonlocal pos
        while pos < len(pending) and len(inflight) < INFLIGHT_PER_WORKER * workers and not should_stop() \
                and error is None:
            n = chunk_size(len(pending) - pos, workers, per_run, fixed_chunk)
            ids = pending[pos:pos + n]
            pos += n
            items = []
            for rid in ids:
                p, _s, ov = plan.run(rid)
                items.append((rid, ov, plan.window[p]))
            fut = runner.submit(run_chunk, plan.base_json, items, metrics, sig)
            inflight[fut] = len(ids)
            fut.add_done_callback(done_q.put)
            st.chunks += 1
            st.chunk_sizes.append(len(ids))

    submit_more()
    while inflight:
        try:
            fut = done_q.get(timeout=0.2)
        except queue.Empty:
            if should_stop():
                st.stopped = True
            continue
        n = inflight.pop(fut, None)
        if n is None:
            continue
        try:
            out = fut.result()
        except BaseException as e:  # noqa: BLE001 - a crashed chunk: write what finished, then raise
            if error is None:
                error = e
            continue
        cols = out["columns"]
        store.write_part(plan, cols, out.get("signals"))
        nf = sum(1 for s in cols["status"] if s != "ok")
        for s in cols["status"]:
            st.by_status[s] = st.by_status.get(s, 0) + 1
        st.ran += n
        st.failed += nf
        el = float(out["elapsed_s"]) / max(n, 1)
        per_run = el if per_run is None else 0.5 * per_run + 0.5 * el
        if on_chunk is not None:
            on_chunk(n, nf)
        if should_stop():
            st.stopped = True
        submit_more()
    st.stopped = st.stopped or (pos < len(pending) and error is None)
    st.wall_s = time.perf_counter() - t0
    if error is not None:
        raise error
    return st


def record_invalid(plan: Plan, store: Store, done: set[int]) -> int:
    """Rows for the points kept as config errors (spec.invalid = "record") not yet in a part."""
    ids = [p * plan.spec.n_seeds + k for p in sorted(plan.invalid) for k in range(plan.spec.n_seeds)]
    ids = [i for i in ids if i not in done]
    if not ids:
        return 0
    n = len(ids)
    cols = {"run_id": np.array(ids, dtype=np.int64), "status": ["config_error"] * n,
            "reason": [plan.invalid[i // plan.spec.n_seeds] for i in ids], "t_stop": np.full(n, np.nan),
            "wall_s": np.full(n, np.nan), "n_rhs": np.full(n, -1, dtype=np.int64)}
    for m in plan.spec.metrics:
        cols[m] = np.full(n, np.nan)
    store.write_part(plan, cols, None)
    done.update(ids)
    return n


def sweep(spec: Spec | str | Path, out: str | Path, *, runner: Any = None, workers: Optional[int] = None,
          signals: Optional[Sequence[str]] = None, force: bool = False, chunk: Optional[int] = None) -> pa.Table:
    """Run (or resume) a sweep from Python; returns the results table (pyarrow.Table).

    ``runner``: a ThreadRunner (default, ``workers`` threads) or a DaskRunner; it is not closed here when
    given."""
    sp = load_spec(spec) if isinstance(spec, (str, Path)) else spec
    plan = make_plan(sp, signals=signals)
    store = Store(out)
    store.lock()
    own = runner is None
    try:
        prev = store.existing()
        if prev is not None and (force or prev.get("fingerprint") != plan.fingerprint):
            if not force:
                raise StoreError(f"'{out}' holds another sweep (fingerprint {prev.get('fingerprint')}); "
                                 "use force=True to start over")
            store.clear()
            prev = None
        if prev is None:
            store.start(plan, signals=signals, command="avservo.study.sweep")
        done = store.done_ids(plan.fingerprint)
        record_invalid(plan, store, done)
        todo = [i for i in range(plan.n_runs) if i not in done]
        if todo:
            runner = runner or ThreadRunner(workers)
            execute(plan, store, runner, todo, signals=signals, fixed_chunk=chunk)
        return store.merge(plan)
    finally:
        if own and runner is not None:
            runner.close()
        store.unlock()


# ---------------------------------------------------------------- reading a table back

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
