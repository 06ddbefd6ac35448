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
from avservo.sweep.spec import Axis, Spec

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

    from avservo._native import core as _core
    from avservo.config import Config, ConfigError, random_sources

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
    h.update(json.dumps({"format": FORMAT, "base": base_json, "axes": [a.name for a in spec.axes],
                         "metrics": list(spec.metrics), "window": spec.window, "seeds": spec.seeds,
                         "converged": spec.converged,
                         "signals": sorted(signals) if signals else None}, sort_keys=True).encode())
    for i, over in enumerate(overrides):
        h.update(json.dumps([over, seeds[i]], sort_keys=True).encode())
    return Plan(spec, pts, overrides, seeds, invalid, base_json, h.hexdigest()[:32], windows, notes)
