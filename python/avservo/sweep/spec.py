"""The sweep spec (`avservo sweep SPEC.toml`): base config, axes by dotted field path, design, seeds,
metrics. Errors are [`SpecError`][avservo.sweep.fields.SpecError] (a ``ValueError``) naming the spec key, the field and the point.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Optional, Sequence

import numpy as np

from avservo.sweep.fields import Overrides, PATH, SpecError, coerce, field_value, flatten_set, parse_path, set_path
from avservo.sweep.metrics import CONVERGED_DEFAULTS, DEFAULT_METRICS, METRICS

if TYPE_CHECKING:
    from avservo.config import ConfigError


DESIGNS = ("grid", "random", "lhs")


MAX_RUNS = 1_000_000
"""The most runs one sweep plans (points x seeds), and so the most points of an axis, samples or seeds:
checked from the spec's numbers before any point is made. A larger study is several sweeps."""


SEED_MAX = 2**63 - 1
"""The largest seed a sweep takes: the results table stores seeds as int64 (the config allows up to 2^64 - 1)."""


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
    derive: Optional[Callable[[Any], Overrides]] = None  # Python only: value -> overrides (a derived axis)

    @property
    def numeric(self) -> bool:
        """True if every value (or the range) of the axis is a number."""
        vals = self.values if self.values is not None else self.range
        assert vals is not None  # an axis has values or a range
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)


@dataclass
class Spec:
    """A parsed sweep spec: the base config, the axes, the design, the seeds, the metrics."""

    base: Any                        # avservo.config.Config
    base_source: str
    axes: list[Axis]
    design: str = "grid"
    samples: Optional[int] = None
    design_seed: int = 0
    seeds: Optional[tuple[int, ...]] = None   # None: one run per point with the config's own sampling.seed
    metrics: tuple[str, ...] = DEFAULT_METRICS
    window: Optional[float] = None
    invalid: str = "error"
    record: Optional[tuple[str, ...]] = None  # the signals each run records (None: all)
    # the converged column: metric -> largest value of a converged run ([sweep] converged = {...})
    converged: dict[str, float] = field(default_factory=lambda: dict(CONVERGED_DEFAULTS))
    name: str = "sweep"
    path: Optional[Path] = None
    text: Optional[str] = None
    base_file: Optional[Path] = None  # [base] config = FILE, resolved (symlinks too)

    @property
    def base_outside(self) -> bool:
        """True if the base config file lies outside the working directory (said on the console, and kept
        in sweep.json with its SHA-256)."""
        if self.base_file is None:
            return False
        cwd = Path.cwd().resolve()
        return cwd != self.base_file and cwd not in self.base_file.parents

    @property
    def n_seeds(self) -> int:
        """The number of seeds per point (1 without seeds)."""
        return len(self.seeds) if self.seeds else 1


_SPEC_KEYS = {"base": "the base config", "axis": "the swept axes ([[axis]] tables)", "sweep": "design and metrics"}


_BASE_KEYS = ("preset", "config", "set")


_AXIS_KEYS = ("field", "name", "values", "linspace", "logspace", "range", "scale")


_SWEEP_KEYS = ("name", "design", "samples", "seed", "seeds", "metrics", "window", "invalid", "converged", "record")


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


def _int(v: Any, where: str, lo: int = 0, hi: Optional[int] = None, what: str = "") -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{where}: expected an integer, got {v!r}")
    if v < lo:
        raise SpecError(f"{where}: must be >= {lo}, got {v}")
    if hi is not None and v > hi:
        raise SpecError(f"{where}: {v} is more than {hi:,}{what}")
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
    if n > MAX_RUNS:
        raise SpecError(f"{where}: num = {n} is more than {MAX_RUNS:,}, the most runs of one sweep")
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
    parsed = [parse_path(f, base, f"{where}.field") for f in fields]
    name = ax.get("name", fields[0] if len(fields) == 1 else "+".join(fields))
    if not isinstance(name, str) or not name:
        raise SpecError(f"{where}.name: expected a non-empty string, got {name!r}")
    where = f"axis {name!r}"
    kinds = [k for k in ("values", "linspace", "logspace", "range") if k in ax]
    if len(kinds) != 1:
        raise SpecError(f"{where}: give exactly one of values, linspace, logspace, range"
                        + (f" (got {', '.join(kinds)})" if kinds else ""))
    src = kinds[0]
    refs = [field_value(f, base, *p) for f, p in zip(fields, parsed)]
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
            coerce(lo, ref, f"{where}.range ({f})")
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
            c = coerce(v, ref, f"{where}, value {j + 1} of {len(vals)} ({f})")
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
    import avservo.api
    import avservo.config
    import avservo._version
    from avservo.config import ConfigError

    if not isinstance(b, dict):
        raise SpecError(f"{where}: expected a table, got {b!r}")
    _unknown(b, _BASE_KEYS, where)
    if "preset" in b and "config" in b:
        raise SpecError(f"{where}: give preset or config, not both")
    if "config" in b and not (isinstance(b["config"], str) and b["config"]):
        raise SpecError(f"{where} config: expected a file name (a string), got {b['config']!r}")
    if "preset" in b and not isinstance(b["preset"], str):
        raise SpecError(f"{where} preset: expected a preset name (a string), got {b['preset']!r}")
    try:
        if "config" in b:
            p = Path(b["config"])
            if not p.is_absolute() and base_dir is not None:
                p = base_dir / p
            base = avservo.config.load_config(p)
            source = f"config file {b['config']!r}"
        else:
            pname = b.get("preset", "default")
            base = avservo.config.preset(pname)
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
        over: Overrides = {}
        for path, v in flatten_set(sets).items():
            sec, key, idx = parse_path(path, bd, f"{where} set")
            set_path(over, bd, sec, key, idx, coerce(v, field_value(path, bd, sec, key, idx), f"{where} set {path}"))
        try:
            base = avservo.config.with_overrides(base, over)
        except ConfigError as e:
            raise SpecError(f"{where} set: {' '.join(str(e).split())}") from None
        source += ", with " + ", ".join(f"{k} = {v!r}" for k, v in flatten_set(sets).items())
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
        samples = _int(sw["samples"], "[sweep] samples", 1, MAX_RUNS, ", the most runs of one sweep")
    dseed = _int(sw.get("seed", 0), "[sweep] seed", 0)
    seeds = None
    if "seeds" in sw:
        s = sw["seeds"]
        if isinstance(s, list):
            if not s:
                raise SpecError("[sweep] seeds: empty list")
            if len(s) > MAX_RUNS:
                raise SpecError(f"[sweep] seeds: {len(s)} seeds is more than {MAX_RUNS:,}, the most runs of one sweep")
            seeds = tuple(_int(x, "[sweep] seeds", 0, SEED_MAX, " (2^63 - 1), the largest seed the results table "
                               "stores") for x in s)
            if len(set(seeds)) != len(seeds):
                raise SpecError(f"[sweep] seeds: repeated seed in {list(seeds)}")
        else:
            ns = _int(s, "[sweep] seeds", 1, MAX_RUNS, ", the most runs of one sweep")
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
    conv = _converged(sw.get("converged", {}))
    record = _parse_record(sw["record"], metrics) if "record" in sw else None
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
        m = PATH.match(f)
        if m and m.group(3) is not None and f"{m.group(1)}.{m.group(2)}" in flds:
            raise SpecError(f"field {f!r} and the whole {m.group(1)}.{m.group(2)} are both swept")
    if seeds is not None and "sampling.seed" in flds:
        raise SpecError("[sweep] seeds and an axis on sampling.seed: use one or the other")
    n_points = samples if samples is not None else math.prod(len(a.values or ()) for a in axes)
    n_runs = n_points * (len(seeds) if seeds else 1)
    if n_runs > MAX_RUNS:
        shape = " x ".join(str(len(a.values or ())) for a in axes) if samples is None else f"{samples} samples"
        raise SpecError(f"spec: {n_runs:,} runs ({shape} points x {len(seeds) if seeds else 1} seeds) is more than "
                        f"{MAX_RUNS:,}, the most runs of one sweep; use fewer points, or split the study into sweeps")
    bfile = None
    bdoc = doc.get("base", {})
    if isinstance(bdoc, dict) and isinstance(bdoc.get("config"), str):
        bfile = Path(bdoc["config"]) if Path(bdoc["config"]).is_absolute() or base_dir is None else base_dir / bdoc["config"]
        bfile = bfile.resolve()
    return Spec(base=base, base_source=source, axes=axes, design=design, samples=samples, design_seed=dseed,
                seeds=seeds, metrics=tuple(metrics), window=window, invalid=invalid, name=sname,
                converged=conv, record=record, base_file=bfile)


def _converged(c: Any) -> dict[str, float]:
    """The thresholds of the converged column: the defaults, with the spec's [sweep] converged = {metric = max}
    (a metric of METRICS; inf switches a default off)."""
    where = "[sweep] converged"
    if not isinstance(c, dict):
        raise SpecError(f"{where}: expected a table of metric = largest value, e.g. converged = {{rms_e_c_last = 1.0, "
                        f"peak_tau = 500.0}}, got {c!r}")
    out = dict(CONVERGED_DEFAULTS)
    for m, v in c.items():
        if m not in METRICS:
            raise SpecError(f"{where}: unknown metric {m!r}; valid: {', '.join(METRICS)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise SpecError(f"{where}.{m}: expected a number (the largest value of a converged run), got {v!r}")
        out[m] = float(v)
    return {m: v for m, v in out.items() if v != math.inf}


def _parse_record(rec: Any, metrics: Sequence[str]) -> tuple[str, ...]:
    """[sweep] record: the signal names each run records, a superset of what the metrics read."""
    from avservo.api import SIGNAL_NAMES

    if not isinstance(rec, list) or not all(isinstance(n, str) for n in rec):
        raise SpecError(f"[sweep] record: expected a list of signal names, got {rec!r}")
    for n in rec:
        if n not in SIGNAL_NAMES:
            raise SpecError(f"[sweep] record: unknown signal {n!r}; valid: {', '.join(SIGNAL_NAMES)}")
    missing = sorted({n for m in metrics for n in METRICS[m].needs} - set(rec))
    if missing:
        raise SpecError(f"[sweep] record: the metrics read {', '.join(missing)}, which the list leaves out; "
                        f"add {', '.join(repr(n) for n in missing)}")
    return tuple(n for n in SIGNAL_NAMES if n in rec)


def load_spec(path: str | Path) -> Spec:
    """A Spec from a TOML file."""
    import avservo.config
    from avservo.config import ConfigError

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"spec file '{p}' not found")
    text = p.read_text(encoding="utf-8")
    try:
        doc = avservo.config.parse_toml(text)
    except ConfigError as e:
        raise SpecError(str(e)) from None
    spec = parse_spec(doc, p.parent, name=p.stem)
    spec.path, spec.text = p, text
    return spec


_RESERVED = ("run_id", "point", "seed", "status", "converged", "reason", "t_stop", "wall_s", "n_rhs")
