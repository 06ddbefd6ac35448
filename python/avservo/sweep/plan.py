"""The plan of a sweep ([`make_plan()`][avservo.sweep.plan.make_plan]): every run (``run_id = point * n_seeds + k``), each point
validated by the same checks as ``avservo.simulate`` (pydantic + the core's ranges) before anything runs.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping, Optional, Sequence

import numpy as np

from avservo.sweep.fields import Overrides, SpecError, apply_overrides, parse_path, set_path
from avservo.sweep.metrics import default_window
from avservo.sweep.spec import SEED_MAX, Axis, Spec

if TYPE_CHECKING:
    from avservo.config import Config, ConfigError


FORMAT = 1


@dataclass
class Plan:
    """A validated spec expanded: every point's values, config overrides and seeds, and the fingerprint."""

    spec: Spec
    points: list[dict[str, Any]]            # axis name -> value, per point
    overrides: list[Overrides]             # nested config overrides, per point
    seeds: list[int]                        # sampling.seed per point (the config's own when spec.seeds is None)
    invalid: dict[int, str]                 # point -> config error message (spec.invalid = "record")
    base_json: str
    fingerprint: str
    window: list[float]                     # metrics window per point [s]
    notes: list[str] = field(default_factory=list)  # warnings about the plan (also issued as SweepWarning)

    @property
    def n_points(self) -> int:
        """The number of points."""
        return len(self.points)

    @property
    def n_runs(self) -> int:
        """The number of runs: points × seeds."""
        return len(self.points) * self.spec.n_seeds

    def run(self, run_id: int) -> tuple[int, int, Overrides]:
        """(point, seed, overrides) of a run."""
        p, k = divmod(run_id, self.spec.n_seeds)
        ov = self.overrides[p]
        if self.spec.seeds is None:
            return p, self.seeds[p], ov
        s = self.spec.seeds[k]
        return p, s, {**ov, "sampling": {**ov.get("sampling", {}), "seed": s}}


class SweepWarning(UserWarning):
    """A sweep that runs but may not do what its spec says (e.g. seeds on configs without randomness)."""


def _values(a: Axis) -> tuple[Any, ...]:
    """The discrete values of an axis of a grid, or of a random design's axis without a range."""
    assert a.values is not None, f"axis {a.name!r} has no values"
    return a.values


def n_points(spec: Spec) -> int:
    """The number of points of the spec's design, from its numbers alone (no point is made)."""
    if spec.design != "grid":
        assert spec.samples is not None  # parse_spec requires samples for a random / lhs design
        return int(spec.samples)
    return math.prod(len(_values(a)) for a in spec.axes)


def _unit_samples(spec: Spec) -> np.ndarray:
    """The (samples, axes) uniform numbers in [0, 1) of a random or Latin-hypercube design."""
    rng = np.random.Generator(np.random.PCG64(spec.design_seed))
    n, d = n_points(spec), len(spec.axes)
    if spec.design == "random":
        return rng.random((n, d))
    u = np.empty((n, d))  # lhs: one sample in each of n equal strata of every axis, strata paired at random
    for j in range(d):
        u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return u


def _sample_row(spec: Spec, u: np.ndarray) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for j, a in enumerate(spec.axes):
        x = float(u[j])
        if a.range is not None:
            lo, hi = a.range
            v = math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))) if a.scale == "log" else lo + x * (hi - lo)
            v = min(max(v, lo), hi)
            row[a.name] = int(round(v)) if a.integer else v
        else:
            vals = _values(a)
            row[a.name] = vals[min(int(x * len(vals)), len(vals) - 1)]
    return row


def design_points(spec: Spec, only: Optional[Sequence[int]] = None) -> list[dict[str, Any]]:
    """Axis values per point: the grid (last axis fastest), or random / Latin-hypercube samples; with
    ``only``, just those points (by index), without making the others."""
    names = [a.name for a in spec.axes]
    if spec.design == "grid":
        if only is None:
            return [dict(zip(names, combo)) for combo in itertools.product(*(_values(a) for a in spec.axes))]
        sizes = [len(_values(a)) for a in spec.axes]
        pts = []
        for i in only:  # mixed radix, last axis fastest
            idx = []
            for m in reversed(sizes):
                i, r = divmod(i, m)
                idx.append(r)
            pts.append({a.name: _values(a)[k] for a, k in zip(spec.axes, reversed(idx))})
        return pts
    u = _unit_samples(spec)
    return [_sample_row(spec, u[i]) for i in (range(len(u)) if only is None else only)]


def _fmt_point(point: Mapping[str, Any]) -> str:
    def f(v: Any) -> str:
        return f"{v:.6g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)
    return ", ".join(f"{k} = {f(v)}" for k, v in point.items())


def _check_point(spec: Spec, bd: Mapping[str, Any], bj: Any, paths: Mapping[str, tuple[str, str, Optional[int]]],
                 pt: Mapping[str, Any]) -> tuple[Overrides, Optional[Config], Optional[str]]:
    """A point's overrides, its validated config and None, or None and the config error's message."""
    from pydantic import ValidationError

    from avservo._native import core as _core
    from avservo.config import Config, ConfigError

    over: Overrides = {}
    for a in spec.axes:
        for f in a.fields:
            set_path(over, bd, *paths[f], pt[a.name])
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
    if msg is None and cfg is not None and cfg.sampling.seed > SEED_MAX:
        msg = (f"sampling.seed: {cfg.sampling.seed} is more than 2^63 - 1, the largest seed a sweep's table stores; "
               "give a smaller seed")
    if msg is None and spec.seeds is not None and len(spec.seeds) > 1 and cfg is not None \
            and cfg.sampling.mode == "continuous":
        msg = (f"[sweep] seeds = {len(spec.seeds)} noise seeds, but the point runs in sampling.mode = "
               "'continuous', which has no randomness; set sampling.mode = 'sampled' in [base] set, or drop seeds")
    return over, (cfg if msg is None else None), msg


def _where(msg: str, field_axis: Mapping[str, Axis]) -> str:
    hit = [f for f in field_axis if msg.startswith(f + " ") or msg.startswith(f + ":") or
           msg.startswith(f.split("[")[0] + " ") or msg.startswith(f.split("[")[0] + ":")]
    return f"axis {field_axis[hit[0]].name!r} (field {hit[0]}), " if hit else ""


def make_plan(spec: Spec, *, signals: Optional[Sequence[str]] = None,
              progress: Optional[Callable[[int, int], None]] = None) -> Plan:
    """Every run of the sweep, each point validated (pydantic, then the core's range checks) first.

    A bad point raises SpecError naming the axis field and the point (spec.invalid = "error"), or is kept
    as a config_error row (spec.invalid = "record")."""
    from avservo.config import random_sources

    base = spec.base
    bd = base.model_dump()
    base_json = base.to_json()
    bj = json.loads(base_json)
    paths = {f: parse_path(f, bd, f"axis {a.name!r}") for a in spec.axes for f in a.fields}
    field_axis = {f: a for a in spec.axes for f in a.fields}
    pts = design_points(spec)
    overrides: list[Overrides] = []
    seeds: list[int] = []
    windows: list[float] = []
    invalid: dict[int, str] = {}
    n = len(pts)
    first_err: Optional[str] = None
    n_bad = 0
    n_fixed = 0  # valid points whose seeds all give the same run (no random source)
    for i, pt in enumerate(pts):
        over, cfg, msg = _check_point(spec, bd, bj, paths, pt)
        if msg is not None:
            n_bad += 1
            full = f"{_where(msg, field_axis)}point {i + 1} of {n} ({_fmt_point(pt)}): {msg}"
            if spec.invalid == "record":
                invalid[i] = msg
            elif first_err is None:
                first_err = full
            seeds.append(int(bd["sampling"]["seed"]))
            windows.append(spec.window or default_window(bd["solver"]["duration"]))
        else:
            assert cfg is not None  # msg is None: cfg validated
            if spec.seeds is not None and len(spec.seeds) > 1 and not random_sources(cfg):
                n_fixed += 1
            seeds.append(int(cfg.sampling.seed))
            windows.append(spec.window if spec.window is not None else default_window(cfg.solver.duration))
        overrides.append(over)
        if progress is not None and (i % 500 == 499 or i == n - 1):
            progress(i + 1, n)
    if first_err is not None:
        more = f" (and {n_bad - 1} more invalid point{'s' if n_bad > 2 else ''})" if n_bad > 1 else ""
        raise SpecError(first_err + more + "; nothing was run")
    notes = []
    if n_fixed:
        assert spec.seeds is not None
        notes.append(f"[sweep] seeds = {len(spec.seeds)}, but {n_fixed} of {n} points have no random source "
                     "(vision.noise_std, vision.drop_rate and vision.outlier_rate are 0), so their "
                     f"{len(spec.seeds)} seeds run identical copies; give the base a random source (e.g. [base] set "
                     "vision.noise_std = 0.5) or drop seeds")
        warnings.warn(notes[-1], SweepWarning, stacklevel=2)
    h = hashlib.sha256()
    key: dict[str, Any] = {"format": FORMAT, "base": base_json, "axes": [a.name for a in spec.axes],
                           "metrics": list(spec.metrics), "window": spec.window, "seeds": spec.seeds,
                           "converged": spec.converged,
                           "signals": sorted(signals) if signals else None}
    if spec.record is not None:  # only when set: the hash of a sweep that records every signal is unchanged
        key["record"] = list(spec.record)
    h.update(json.dumps(key, sort_keys=True).encode())
    for i, over in enumerate(overrides):
        h.update(json.dumps([over, seeds[i]], sort_keys=True).encode())
    return Plan(spec, pts, overrides, seeds, invalid, base_json, h.hexdigest()[:32], windows, notes)


DRY_RUN_FULL = 20000
"""`--dry-run` validates every point of a plan up to this many points, else `DRY_RUN_SAMPLE` of them."""


DRY_RUN_SAMPLE = 1000


@dataclass(frozen=True)
class Preview:
    """A plan's size and a validation of some of its points (`preview`), for ``--dry-run``."""

    spec: Spec
    n_points: int
    checked: int                 # points validated (all of them up to DRY_RUN_FULL)
    n_bad: int                   # of those, invalid
    first_error: Optional[str]   # the first invalid point, located

    @property
    def n_runs(self) -> int:
        """The number of runs: points × seeds."""
        return self.n_points * self.spec.n_seeds


def preview(spec: Spec, sample: int = DRY_RUN_SAMPLE) -> Preview:
    """The plan's size, computed from the spec's numbers, and ``sample`` of its points (the first, the
    last and others spread evenly between; every point of a smaller plan) validated as `make_plan`
    does: as fast for 10^6 points as for 10."""
    n = n_points(spec)
    idx = sorted({int(round(x)) for x in np.linspace(0, n - 1, min(n, sample))}) if n else []
    bd = spec.base.model_dump()
    bj = json.loads(spec.base.to_json())
    paths = {f: parse_path(f, bd, f"axis {a.name!r}") for a in spec.axes for f in a.fields}
    field_axis = {f: a for a in spec.axes for f in a.fields}
    n_bad, first = 0, None
    for i, pt in zip(idx, design_points(spec, idx)):
        _over, _cfg, msg = _check_point(spec, bd, bj, paths, pt)
        if msg is not None:
            n_bad += 1
            if first is None:
                first = f"{_where(msg, field_axis)}point {i + 1} of {n} ({_fmt_point(pt)}): {msg}"
    return Preview(spec, n, len(idx), n_bad, first)


SIGNAL_CHUNK_BYTES = 256 << 20
"""With ``--signals``, a chunk holds at most this many bytes of signals (8 per value, uncompressed), and at most
2^31 - 1 values per column (Arrow's list offsets): its number of runs is capped to fit."""


@dataclass(frozen=True)
class SignalEstimate:
    """What ``--signals`` stores (`signal_estimate`), before anything runs."""

    per_run_bytes: int     # the largest run's signals, uncompressed
    total_bytes: int       # every run's, uncompressed (zstd makes the files smaller)
    chunk_cap: int         # the most runs a chunk may hold


def signal_estimate(plan: Plan, names: Sequence[str]) -> SignalEstimate:
    """Bytes of the signals ``names`` (and t) per run and for the whole sweep, from each point's duration,
    output_dt or t_eval, and the chunk size cap that keeps a chunk within `SIGNAL_CHUNK_BYTES`."""
    from avservo.api import SIGNAL_LAYOUT

    width = 1 + sum(w for n, w in SIGNAL_LAYOUT if n in set(names))
    sol = plan.spec.base.solver
    per_point = []
    for over in plan.overrides:
        so = over.get("solver", {})
        te = so.get("t_eval", sol.t_eval)
        dur, dt = float(so.get("duration", sol.duration)), float(so.get("output_dt", sol.output_dt))
        per_point.append(len(te) if te is not None else int(dur / dt) + 1)
    n_max = max(per_point, default=1)
    per_run = 8 * width * n_max
    cap = max(1, min(SIGNAL_CHUNK_BYTES // per_run, (2**31 - 1) // max(n_max, 1)))
    return SignalEstimate(per_run, 8 * width * sum(per_point) * plan.spec.n_seeds, int(cap))
