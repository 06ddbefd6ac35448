"""The --config file of `avservo compare`: base, grid and variants, parsed and dumped.
"""
from __future__ import annotations

import math
from dataclasses import fields, replace
from typing import Any, Mapping, Optional

from avservo import sweep
from avservo.compare.cases import CELL_FIELDS, CONTROLLERS, Grid, PAPER, Variants
from avservo.sweep import spec


_DOC_KEYS = ("base", "grid", "variants")


def _number(v: Any, where: str, lo: Optional[float] = None, lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise sweep.SpecError(f"{where}: expected a finite number, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise sweep.SpecError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}, got {v!r}")
    return float(v)


def _integer(v: Any, where: str, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise sweep.SpecError(f"{where}: expected an integer, got {v!r}")
    if v < lo:
        raise sweep.SpecError(f"{where}: must be >= {lo}, got {v}")
    return v


def _level_list(v: Any, where: str, lo: Optional[float] = None, lo_open: bool = False) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        raise sweep.SpecError(f"{where}: expected a non-empty list of numbers, got {v!r}")
    out = tuple(_number(x, f"{where}[{i}]", lo, lo_open) for i, x in enumerate(v))
    if len(set(out)) != len(out):
        raise sweep.SpecError(f"{where}: a level appears twice in {list(out)}")
    return out


def _drop_levels(v: Any, where: str) -> tuple[tuple[str, float], ...]:
    """[grid] drops: a non-empty list of [model, rate] pairs, model "bernoulli" or "gilbert", 0 <= rate < 1."""
    if not isinstance(v, list) or not v:
        raise sweep.SpecError(f"{where}: expected a non-empty list of [model, rate] pairs, got {v!r}")
    out = []
    for i, x in enumerate(v):
        if not (isinstance(x, list) and len(x) == 2 and x[0] in ("bernoulli", "gilbert")):
            raise sweep.SpecError(f"{where}[{i}]: expected [\"bernoulli\" or \"gilbert\", rate], got {x!r}")
        r = _number(x[1], f"{where}[{i}] rate", 0.0)
        if r >= 1.0:
            raise sweep.SpecError(f"{where}[{i}] rate: must be < 1, got {r:g}")
        out.append((str(x[0]), r))
    if len({(m, r) if r > 0 else r for m, r in out}) != len(out):
        raise sweep.SpecError(f"{where}: a level appears twice in {v!r}")
    return tuple(out)


_BOUNDS = {"rate": (0.0, True), "latency": (0.0, False), "noise": (0.0, False), "scale_error": (-1.0, True),
           "phi_error": (None, False), "a_hat_ratio": (0.0, True)}


def parse_doc(doc: Mapping[str, Any], base_dir: Any = None, quick: bool = False) -> tuple[Any, str, Grid, Variants]:
    """The base config, its description, the grid and the variants of an `avservo compare --config` document
    (docs/compare.md). Keys it omits keep their defaults (those of ``Grid.quick_grid()`` with ``quick``).
    Unknown keys and bad values raise avservo.study.SpecError (a ValueError) naming the key."""
    if not isinstance(doc, Mapping):
        raise sweep.SpecError(f"expected a table, got {doc!r}")
    spec._unknown(doc, _DOC_KEYS, "config")
    base, source = sweep.parse_base(doc.get("base", {"preset": "default"}), base_dir)
    grid = Grid.quick_grid() if quick else Grid()
    gd = doc.get("grid", {})
    if not isinstance(gd, Mapping):
        raise sweep.SpecError(f"[grid]: expected a table, got {gd!r}")
    spec._unknown(gd, [f.name for f in fields(Grid) if f.name != "quick"], "[grid]")
    upd: dict[str, Any] = {}
    for k, v in gd.items():
        w = f"[grid] {k}"
        if k in ("duration", "window"):
            upd[k] = _number(v, w, 0.0, True)
        elif k == "seeds":
            upd[k] = _integer(v, w, 2)
            if upd[k] > spec.MAX_RUNS:
                raise sweep.SpecError(f"{w}: {upd[k]} is more than {spec.MAX_RUNS:,}, the most runs of one sweep")
        elif k == "max_steps_per_s":
            upd[k] = _integer(v, w, 1)
        elif k == "controllers":
            if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
                raise sweep.SpecError(f"{w}: expected a non-empty list of names, got {v!r}")
            bad = [x for x in v if x not in CONTROLLERS]
            if bad:
                raise sweep.SpecError(f"{w}: unknown controller {bad[0]!r}; valid: {', '.join(CONTROLLERS)}")
            if len(set(v)) != len(v):
                raise sweep.SpecError(f"{w}: a controller is listed twice")
            if PAPER not in v:
                raise sweep.SpecError(f"{w}: must include {PAPER!r} (the verdict compares every other controller with it)")
            upd[k] = tuple(x for x in CONTROLLERS if x in v)
        elif k == "drops":
            upd[k] = _drop_levels(v, w)
        elif k == "burst_length":
            upd[k] = _number(v, w, 1.0)
        elif k == "nominal":
            if not isinstance(v, Mapping):
                raise sweep.SpecError(f"{w}: expected a table of {', '.join(CELL_FIELDS)}, got {v!r}")
            spec._unknown(v, (*CELL_FIELDS, "drop_model", "drop_rate"), w)
            nv: dict[str, Any] = {kk: _number(vv, f"{w}.{kk}", *_BOUNDS[kk]) for kk, vv in v.items()
                                  if kk in CELL_FIELDS}
            if "drop_model" in v:
                if v["drop_model"] not in ("bernoulli", "gilbert"):
                    raise sweep.SpecError(f"{w}.drop_model: expected 'bernoulli' or 'gilbert', got {v['drop_model']!r}")
                nv["drop_model"] = str(v["drop_model"])
            if "drop_rate" in v:
                nv["drop_rate"] = _number(v["drop_rate"], f"{w}.drop_rate", 0.0)
                if nv["drop_rate"] >= 1.0:
                    raise sweep.SpecError(f"{w}.drop_rate: must be < 1, got {nv['drop_rate']:g}")
            upd[k] = replace(grid.nominal, **nv)
        else:  # a factor's levels
            upd[k] = _level_list(v, w, *_BOUNDS[k])
    grid = replace(grid, **upd)
    if grid.window > grid.duration:
        raise sweep.SpecError(f"[grid] window = {grid.window:g} s is longer than the run (duration = {grid.duration:g} s)")
    vd = doc.get("variants", {})
    if not isinstance(vd, Mapping):
        raise sweep.SpecError(f"[variants]: expected a table, got {vd!r}")
    spec._unknown(vd, [f.name for f in fields(Variants)], "[variants]")
    vu: dict[str, Any] = {}
    for k, v in vd.items():
        w = f"[variants] {k}"
        if k == "leakage":
            if v not in ("sigma", "e1"):
                raise sweep.SpecError(f"{w}: expected 'sigma' or 'e1', got {v!r}")
            vu[k] = v
        elif k == "box_factor":
            vu[k] = _number(v, w, 1.0, True)
        else:
            vu[k] = _number(v, w, 0.0)
    return base, source, grid, replace(Variants(), **vu)


def dump_doc(grid: Grid, var: Variants, base_file: str = "config.toml") -> str:
    """The --config document that repeats this comparison: [base] config = the saved base config, and every key
    of [grid] and [variants]."""
    import tomli_w
    gd = {k: v for k, v in grid.as_dict().items() if k != "quick"}
    head = ("# avservo compare --config: the grid and the variant rules of this comparison (docs/compare.md).\n"
            "# `avservo compare --config compare.toml --out DIR` repeats it.\n")
    return head + tomli_w.dumps({"base": {"config": base_file}, "grid": gd, "variants": var.as_dict()})
