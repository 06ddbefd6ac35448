"""`avservo compare`: every controller on the same plant, reference and sampled camera model (docs/compare.md).

The grid is one factor at a time around a nominal cell (60 Hz camera, no latency, 0.5 px noise, exact
calibration, a_hat(0) = 0.9 a): pixel noise; frame rate x latency (a full product of the two);
calibration scale error; calibration rotation error; initial arm-parameter error a_hat(0) = r a. Every
controller runs every cell with the same seeds (the camera's random stream depends on the seed only, so the
controllers see the same noise sequence at the same rate).

Pieces, in the order the command uses them:

- :class:`Grid`, :class:`Variants`: the grid and the rules of the robust variants, with defaults
  (``Grid.quick_grid()`` for ``--quick``); :func:`parse_doc` reads them from a ``--config`` TOML document.
- :func:`make_plan`: every run as an :mod:`avservo.study` plan (one axis, ``case`` = controller @ cell,
  ``seeds`` seeds per case), each config validated before anything runs. The runs are executed by the
  sweep machinery (``avservo.study.execute``: chunks through ``avservo.simulate_many``, one Parquet part per
  chunk, resumable).
- :func:`runs_table`: one row per run (controller, the cell's factor values, seed, status, failure, metrics).
- :func:`analyse`: per controller and cell the failure rate and the mean of each metric over the completed
  runs with its 95 % t-interval; :func:`pair_outcome`, :func:`best_outcome` and :func:`verdict` turn them
  into the verdict (every sentence from these numbers; "wins" / "loses" only where the intervals separate).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from . import study as S

# ---------------------------------------------------------------- controllers

# name -> (controller.kind, short label for tables and figures, what it is)
CONTROLLERS: dict[str, tuple[str, str, str]] = {
    "paper": ("paper", "paper", "the paper's scheme as configured (Table 1, laws (10) and (41)), no modification"),
    "paper_sigma": ("paper", "paper + σ-mod.", "the paper's scheme with leakage on θ and â (σ-modification, "
                    "Ioannou and Sun 1996, Ch. 8)"),
    "paper_deadzone": ("paper", "paper + dead zone", "the paper's scheme with a dead zone on e_c in (41) (and on σ "
                       "in (10), none by default), sized from the cell's pixel noise"),
    "paper_projection": ("paper", "paper + projection", "the paper's scheme with θ and â projected onto a declared box "
                         "that keeps the sign of θ_1[0] and θ_2[1]"),
    "kelly": ("kelly", "Kelly", "Kelly (1996) image-based PD with gravity compensation, calibrated (docs/baselines.md §1)"),
    "ibvs": ("ibvs", "IBVS", "calibrated IBVS with a computed-torque velocity loop (docs/baselines.md §2)"),
    "broyden": ("broyden", "Broyden", "uncalibrated IBVS with a Broyden image-Jacobian estimate "
                "(docs/baselines.md §3)"),
    "adaptive_jacobian": ("adaptive_jacobian", "adaptive Jacobian", "Cheah, Liu and Slotine (2006) adaptive Jacobian "
                          "tracking with frame-difference image velocity (docs/baselines.md §4)"),
}
PAPER = "paper"
PAPER_VARIANTS = ("paper", "paper_sigma", "paper_deadzone", "paper_projection")
BASELINES = ("kelly", "ibvs", "broyden", "adaptive_jacobian")


def label(name: str) -> str:
    return CONTROLLERS[name][1]


# ---------------------------------------------------------------- factors and cells

FACTORS: dict[str, dict[str, str]] = {
    "noise": {"label": "pixel noise", "unit": "px", "field": "vision.noise_std (Gaussian, per axis)"},
    "rate_latency": {"label": "frame rate × latency", "unit": "Hz × frames",
                     "field": "vision.rate, vision.latency = n / vision.rate"},
    "scale_error": {"label": "calibration: scale error", "unit": "",
                    "field": "calibration.scale_error (believed scale (1 + s) × true)"},
    "phi_error": {"label": "calibration: rotation error", "unit": "rad", "field": "calibration.phi_error"},
    "a_hat_ratio": {"label": "initial arm-parameter error", "unit": "× a",
                    "field": "initial.a_hat_ratio (a_hat(0) = r a: the adaptive start and the computed-torque model)"},
}
CELL_FIELDS = ("rate", "latency", "noise", "scale_error", "phi_error", "a_hat_ratio")


@dataclass(frozen=True)
class Cell:
    """One setting of the factors. rate [Hz], latency [frames of this rate], noise [px], scale_error [-],
    phi_error [rad], a_hat_ratio [-]."""
    rate: float
    latency: float
    noise: float
    scale_error: float
    phi_error: float
    a_hat_ratio: float

    @property
    def key(self) -> str:
        return (f"rate={self.rate:g},lat={self.latency:g},noise={self.noise:g},scale={self.scale_error:g},"
                f"phi={self.phi_error:g},ahat={self.a_hat_ratio:g}")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Grid:
    """The grid: levels of every factor, the nominal cell the others stay at, runs and seeds.

    Defaults: 27 cells x 8 controllers x 20 seeds = 4320 runs of 20 s (docs/compare.md)."""
    duration: float = 20.0            # simulated seconds per run
    window: float = 5.0               # rms over the last window [s]
    seeds: int = 20                   # sampling.seed = 0 .. seeds - 1 in every cell
    controllers: tuple[str, ...] = tuple(CONTROLLERS)
    nominal: Cell = Cell(rate=60.0, latency=0.0, noise=0.5, scale_error=0.0, phi_error=0.0, a_hat_ratio=0.9)
    noise: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0)
    rate: tuple[float, ...] = (30.0, 60.0, 120.0, 250.0)
    latency: tuple[float, ...] = (0.0, 1.0, 2.0)
    scale_error: tuple[float, ...] = (-0.5, -0.2, 0.0, 0.2, 0.5)
    phi_error: tuple[float, ...] = (-0.5, -0.2, 0.0, 0.2, 0.5)
    a_hat_ratio: tuple[float, ...] = (0.5, 0.7, 0.9, 1.2, 1.5)
    max_steps_per_s: int = 5000       # integrator budget: steps per simulated second (a run needs about 1040)
    quick: bool = False

    @classmethod
    def quick_grid(cls) -> "Grid":
        """--quick: 9 cells, still 20 seeds per cell, 8 s runs (rms over the last 4 s)."""
        return cls(duration=8.0, window=4.0, noise=(0.0, 0.5, 2.0), rate=(60.0, 250.0), latency=(0.0, 2.0),
                   scale_error=(0.0, 0.5), phi_error=(0.0, 0.5), a_hat_ratio=(0.5, 0.9), quick=True)

    def as_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["nominal"] = self.nominal.as_dict()
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


@dataclass(frozen=True)
class Variants:
    """The robust variants of the paper's scheme (docs/baselines.md §5; rules in docs/compare.md)."""
    leakage: str = "sigma"            # paper_sigma: "sigma" or "e1"
    sigma_theta: float = 0.02         # [1/s]
    sigma_a: float = 0.02             # [1/s]
    dead_zone_e_per_px: float = 3.0   # paper_deadzone: dead_zone_e = this x noise_std [px]
    dead_zone_sigma_per_px: float = 0.0  # paper_deadzone: dead_zone_sigma = this x noise_std [rad/s]
    box_factor: float = 5.0           # paper_projection: the box (see projection_box)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def layout(grid: Grid) -> tuple[list[Cell], dict[str, list[tuple[Any, Cell]]]]:
    """The distinct cells (nominal first) and, per factor, its levels with their cells."""
    n = grid.nominal
    fac: dict[str, list[tuple[Any, Cell]]] = {
        "noise": [(v, replace(n, noise=float(v))) for v in grid.noise],
        "rate_latency": [((r, lat), replace(n, rate=float(r), latency=float(lat)))
                         for lat in grid.latency for r in grid.rate],
        "scale_error": [(v, replace(n, scale_error=float(v))) for v in grid.scale_error],
        "phi_error": [(v, replace(n, phi_error=float(v))) for v in grid.phi_error],
        "a_hat_ratio": [(v, replace(n, a_hat_ratio=float(v))) for v in grid.a_hat_ratio],
    }
    cells = [n]
    for levels in fac.values():
        for _, c in levels:
            if c not in cells:
                cells.append(c)
    return cells, fac


def factors_of(cell: Cell, fac: Mapping[str, list[tuple[Any, Cell]]]) -> list[str]:
    return [f for f, levels in fac.items() if any(c == cell for _, c in levels)]


# ---------------------------------------------------------------- configs

def prepared_base(base: Any, grid: Grid) -> Any:
    """The base config in sampled mode with the grid's duration; output rows at the controller ticks
    (output_dt = 1 / controller_rate) so that the torque chatter is that of the held torque."""
    import avservo
    return avservo.with_overrides(base, {
        "sampling": {"mode": "sampled"},
        "solver": {"duration": float(grid.duration), "t_eval": None,
                   "max_steps": max(1, int(grid.max_steps_per_s * grid.duration)),
                   "output_dt": 1.0 / float(base.sampling.controller_rate)}})


def cell_overrides(cell: Cell) -> dict[str, dict[str, Any]]:
    return {"vision": {"rate": cell.rate, "latency": cell.latency / cell.rate, "noise_std": cell.noise},
            "calibration": {"scale_error": cell.scale_error, "phi_error": cell.phi_error},
            "initial": {"a_hat": None, "a_hat_ratio": cell.a_hat_ratio}}


def projection_box(base: Any, cell: Cell, B: float) -> dict[str, list[float]]:
    """The declared box of paper_projection, from the initial values only (prior knowledge, not theta*):

    - theta_1[0] and theta_2[1] (they carry sgn(d_1), sgn(d_2)): [x0 / B, B x0] (ordered), so the box keeps
      their sign and excludes zero;
    - the other m/px entries of theta (theta_1[1], theta_2[0]): x0 +- B s, s = the largest |entry| of theta(0)
      in m/px; theta_1[2] (dimensionless): x0 +- B max(1, |x0|);
    - a_hat: [a_hat_i(0) / B, B a_hat_i(0)] for a_hat_i(0) > 0 (the arm's parameters are positive), else
      x0 +- B |x0|. a_hat(0) = a_hat_ratio a of the cell."""
    import avservo
    th = list(base.initial.theta_1) + list(base.initial.theta_2)
    s = max(abs(th[i]) for i in (0, 1, 3, 4)) or 1.0
    lo, hi = [], []
    for i, x0 in enumerate(th):
        if i in (0, 4):
            a, b = sorted((x0 / B, x0 * B))
        else:
            h = B * (max(1.0, abs(x0)) if i == 2 else s)
            a, b = x0 - h, x0 + h
        lo.append(a)
        hi.append(b)
    a0 = cell.a_hat_ratio * np.asarray(avservo.arm_parameters(base.arm), dtype=float)
    amin = [float(x / B) if x > 0 else float(x - B * abs(x)) for x in a0]
    amax = [float(x * B) if x > 0 else float(x + B * abs(x)) for x in a0]
    return {"theta_min": lo, "theta_max": hi, "a_min": amin, "a_max": amax}


def controller_overrides(name: str, cell: Cell, base: Any, var: Variants) -> dict[str, dict[str, Any]]:
    """controller.kind and the robust section of one controller in one cell (the baselines and the plain paper
    run without any robust modification, whatever the base config says)."""
    from .config import Robust
    robust = Robust().model_dump()
    if name == "paper_sigma":
        robust.update(leakage=var.leakage, sigma_theta=var.sigma_theta, sigma_a=var.sigma_a)
    elif name == "paper_deadzone":
        robust.update(dead_zone_e=var.dead_zone_e_per_px * cell.noise,
                      dead_zone_sigma=var.dead_zone_sigma_per_px * cell.noise)
    elif name == "paper_projection":
        robust.update(projection_box(base, cell, var.box_factor))
    return {"controller": {"kind": CONTROLLERS[name][0]}, "robust": robust}


def case_id(name: str, cell: Cell) -> str:
    return f"{name}@{cell.key}"


@dataclass
class Cases:
    """Every (controller, cell) of the grid, in plan order (cell-major), with its config overrides."""
    ids: list[str]
    controller: dict[str, str]
    cell: dict[str, Cell]
    overrides: dict[str, dict[str, Any]]
    cells: list[Cell]
    factors: dict[str, list[tuple[Any, Cell]]]


def build_cases(base: Any, grid: Grid, var: Variants) -> Cases:
    cells, fac = layout(grid)
    ids, ctrl, cel, over = [], {}, {}, {}
    for c in cells:
        co = cell_overrides(c)
        for name in grid.controllers:
            k = case_id(name, c)
            ids.append(k)
            ctrl[k], cel[k] = name, c
            over[k] = {**co, **controller_overrides(name, c, base, var)}
    return Cases(ids, ctrl, cel, over, cells, fac)


METRIC_NAMES = ("rms_e_c_last", "rms_tau", "rms_tau_last", "chatter", "chatter_last", "peak_e_c", "peak_tau",
                "safe_stop_t", "n_nonfinite", "t_end")


def make_plan(base: Any, grid: Grid, var: Variants, base_source: str = "") -> tuple[Any, Cases]:
    """The study plan of the whole grid (every point validated; a bad one raises avservo.study.SpecError naming
    the case) and its cases."""
    pb = prepared_base(base, grid)
    cases = build_cases(base, grid, var)
    axis = S.Axis("case", (), tuple(cases.ids), derive=lambda k: cases.overrides[k])
    spec = S.Spec(base=pb, base_source=base_source or "base config", axes=[axis], seeds=tuple(range(grid.seeds)),
                  metrics=METRIC_NAMES, window=float(grid.window), invalid="error", name="compare")
    return S.make_plan(spec), cases


# ---------------------------------------------------------------- the runs table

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
    cols = S.table_columns(tab)
    n = len(cols["run_id"])
    case = cols["case"]
    out: dict[str, Any] = {"run_id": np.asarray(cols["run_id"], dtype=np.int64),
                           "controller": np.array([cases.controller[k] for k in case], dtype=object),
                           "kind": np.array([CONTROLLERS[cases.controller[k]][0] for k in case], dtype=object),
                           "cell": np.array([cases.cell[k].key for k in case], dtype=object)}
    for f in CELL_FIELDS:
        out[f] = np.array([getattr(cases.cell[k], f) for k in case], dtype=float)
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

    from . import atomic as IO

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
    IO.write_with(path_parquet, lambda p: pq.write_table(t, p, compression="zstd"), suffix=".parquet")
    IO.write_with(path_csv, lambda p: pacsv.write_csv(t, p), suffix=".csv")


# ---------------------------------------------------------------- statistics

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
    from .sensing import t_interval
    m, lo, hi = t_interval([float(v) for v in x if math.isfinite(v)])
    return {"mean": m, "lo": lo, "hi": hi}


def cell_stats(rows: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Statistics of the runs of one controller in one cell (rows: columns of runs_table restricted to them).
    Failed runs are counted and excluded from every mean. Keys as avservo.sensing.cell_stats where they mean the
    same (n_runs, n_broken = failed runs, mean_rms_px, ci95_lo_px, ci95_hi_px)."""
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
        "n_runs": n, "n_broken": k, "n_completed": n - k,
        "failure_rate": k / n if n else None, "failure_lo": flo, "failure_hi": fhi,
        "fail_kinds": dict(Counter(fk)),
        "mean_rms_px": rms["mean"], "ci95_lo_px": rms["lo"], "ci95_hi_px": rms["hi"],
        "rms_per_seed_px": [float(v) if (not f and math.isfinite(v)) else None for v, f in zip(vals, failed)],
        "seeds": [int(s) for s in rows["seed"]],
        "rms_tau": _mean_ci(np.asarray(rows["rms_tau"], dtype=float)[ok]),
        "chatter_last": _mean_ci(np.asarray(rows["chatter_last"], dtype=float)[ok]),
        "chatter": _mean_ci(np.asarray(rows["chatter"], dtype=float)[ok]),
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


# ---------------------------------------------------------------- verdict

def pair_outcome(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict[str, Any]:
    """Scheme a against scheme b in one cell, from their cell statistics.

    outcome: "wins" / "loses" (a's rms |e_c| interval lies wholly below / above b's), "indistinguishable" (the
    intervals overlap, or one has fewer than two completed runs), "wins_b_failed" / "loses_a_failed" (only one
    of them completed any run), "both_failed". ratio = mean(a) / mean(b) where both have completed runs.
    fail: "less" / "more" when a's failure proportion's Wilson interval lies wholly below / above b's."""
    na, nb = a["n_completed"], b["n_completed"]
    out: dict[str, Any] = {"ratio": None, "fail": None}
    if na == 0 and nb == 0:
        out["outcome"] = "both_failed"
    elif na == 0:
        out["outcome"] = "loses_a_failed"
    elif nb == 0:
        out["outcome"] = "wins_b_failed"
    else:
        ma, mb = a["mean_rms_px"], b["mean_rms_px"]
        out["ratio"] = ma / mb if mb > 0 else (1.0 if ma == mb else math.inf)
        la, ha, lb, hb = a["ci95_lo_px"], a["ci95_hi_px"], b["ci95_lo_px"], b["ci95_hi_px"]
        if None in (la, ha, lb, hb):
            out["outcome"] = "indistinguishable"
            out["why"] = "fewer than two completed runs"
        elif ha < lb:
            out["outcome"] = "wins"
        elif la > hb:
            out["outcome"] = "loses"
        else:
            out["outcome"] = "indistinguishable"
            out["why"] = "the intervals overlap"
    if a["n_runs"] and b["n_runs"]:
        if a["failure_hi"] < b["failure_lo"]:
            out["fail"] = "less"
        elif a["failure_lo"] > b["failure_hi"]:
            out["fail"] = "more"
    return out


def best_outcome(by: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The controller with the lowest mean rms |e_c| in a cell, and the others whose interval overlaps its own
    (not distinguishable from it); controllers without a completed run are listed apart."""
    done = {k: v for k, v in by.items() if v["n_completed"]}
    none = [k for k, v in by.items() if not v["n_completed"]]
    if not done:
        return {"best": None, "tied": [], "all_failed": none}
    best = min(done, key=lambda k: done[k]["mean_rms_px"])
    b = done[best]
    tied = []
    for k, v in done.items():
        if k == best:
            continue
        if None in (b["ci95_hi_px"], v["ci95_lo_px"]) or not b["ci95_hi_px"] < v["ci95_lo_px"]:
            tied.append(k)
    return {"best": best, "tied": tied, "all_failed": none}


def _g(x: Any) -> str:
    from .report import g
    return g(x)


def interval_text(mean: Optional[float], lo: Optional[float], hi: Optional[float], unit: str = "",
                  none: str = "no completed run", one: str = "one completed run") -> str:
    """'1.2 px [1.1, 1.3]'; 'none' without a value, the mean and '(one)' without an interval."""
    if mean is None:
        return none
    u = f" {unit}" if unit else ""
    if lo is None:
        return f"{_g(mean)}{u}" + (f" ({one})" if one else "")
    return f"{_g(mean)}{u} [{_g(lo)}, {_g(hi)}]"


def _ci(c: Mapping[str, Any]) -> str:
    return interval_text(c["mean_rms_px"], c["ci95_lo_px"], c["ci95_hi_px"], "px")


def _fails(name: str, c: Mapping[str, Any]) -> str:
    return f"{label(name)} failed in {c['n_broken']} of {c['n_runs']} runs"


def pair_sentence(a_name: str, b_name: str, a: Mapping[str, Any], b: Mapping[str, Any],
                  o: Optional[Mapping[str, Any]] = None) -> str:
    """One sentence for a against b in a cell; every claim carries its numbers."""
    o = o or pair_outcome(a, b)
    A, B = label(a_name), label(b_name)
    k = o["outcome"]
    if k == "both_failed":
        s = f"{A} and {B} both failed in every run ({a['n_runs']} and {b['n_runs']})."
    elif k == "loses_a_failed":
        s = (f"**{A} loses** against {B}: {A} failed in all {a['n_runs']} runs, {B} completed {b['n_completed']} "
             f"of {b['n_runs']} (rms |e_c| {_ci(b)}).")
    elif k == "wins_b_failed":
        s = (f"**{A} wins** against {B}: {B} failed in all {b['n_runs']} runs, {A} completed {a['n_completed']} "
             f"of {a['n_runs']} (rms |e_c| {_ci(a)}).")
    else:
        nums = f"rms |e_c| {_ci(a)} against {_ci(b)}, ratio {A} / {B} = {_g(o['ratio'])}"
        if k == "wins":
            s = f"**{A} wins** against {B}: {nums} (the intervals separate)."
        elif k == "loses":
            s = f"**{A} loses** against {B}: {nums} (the intervals separate)."
        else:
            s = f"{A} and {B} are not distinguishable: {nums} ({o.get('why', 'the intervals overlap')})."
        parts = [_fails(n, c) for n, c in ((a_name, a), (b_name, b)) if c["n_broken"]]
        if parts:
            s = s[:-1] + "; " + " and ".join(parts) + " (excluded from the means)."
    if o.get("fail") in ("less", "more"):
        word = "less" if o["fail"] == "less" else "more"
        s += (f" {A} fails {word} often: {a['n_broken']} of {a['n_runs']} against {b['n_broken']} of {b['n_runs']} "
              f"(95 % Wilson intervals [{_g(a['failure_lo'])}, {_g(a['failure_hi'])}] and "
              f"[{_g(b['failure_lo'])}, {_g(b['failure_hi'])}] separate).")
    return s


def best_sentence(by: Mapping[str, Mapping[str, Any]], o: Optional[Mapping[str, Any]] = None) -> str:
    o = o or best_outcome(by)
    if o["best"] is None:
        return "Every controller failed in every run of this cell."
    b = o["best"]
    s = f"Lowest mean rms |e_c|: {label(b)}, {_ci(by[b])}"
    if not o["tied"]:
        s += "; its interval separates from every other controller's."
    else:
        s += "; not distinguishable from " + ", ".join(f"{label(k)} ({_ci(by[k])})" for k in o["tied"]) + "."
    if o["all_failed"]:
        s += " No completed run: " + ", ".join(f"{label(k)} ({by[k]['n_broken']} of {by[k]['n_runs']} failed)"
                                               for k in o["all_failed"]) + "."
    return s


WIN = ("wins", "wins_b_failed")
LOSE = ("loses", "loses_a_failed")


def level_name(factor: str, value: Any) -> str:
    if factor == "rate_latency":
        r, lat = value
        return f"{_g(float(r))} Hz, latency {_g(float(lat))} frame{'' if float(lat) == 1 else 's'}"
    unit = FACTORS[factor]["unit"]
    pre = {"noise": "noise", "scale_error": "scale error", "phi_error": "rotation error",
           "a_hat_ratio": "a_hat(0) ="}[factor]
    return f"{pre} {_g(float(value))}{(' ' + unit) if unit else ''}"


def cell_name(an: Mapping[str, Any], key: str) -> str:
    """The cell by the factor levels that define it ("nominal" for the nominal cell)."""
    if key == an["nominal"]:
        return "the nominal cell"
    names = []
    for f, fd in an["factors"].items():
        for lv in fd["levels"]:
            if lv["cell"] == key:
                names.append(level_name(f, tuple(lv["value"]) if isinstance(lv["value"], list) else lv["value"]))
    return " / ".join(dict.fromkeys(names)) or key


def _span(items: Sequence[tuple[Optional[float], str]]) -> str:
    """'ratio 0.31 at X to 0.8 at Y' for (ratio, cell name) pairs; one item: 'ratio 0.31 at X'."""
    fin = [(r, n) for r, n in items if r is not None and math.isfinite(r)]
    if not fin:
        return ""
    lo, hi = min(fin), max(fin)
    if lo == hi or len(fin) == 1:
        return f"ratio {_g(lo[0])} at {lo[1]}"
    return f"ratio {_g(lo[0])} at {lo[1]} to {_g(hi[0])} at {hi[1]}"


def _group(word: str, items: Sequence[tuple[Optional[float], str]], n_failed: int, who: str, of: str = "") -> str:
    extra = [x for x in (_span(items), f"in {n_failed} of them {who} failed in every run" if n_failed else "") if x]
    return f"**{word} in {len(items)}{of}**" + (f" ({'; '.join(extra)})" if extra else "")


def summary_sentence(a_name: str, b_name: str, res: Sequence[tuple[str, Mapping[str, Any]]],
                     an: Mapping[str, Any], words: tuple[str, str] = ("wins", "loses"), what: str = "") -> str:
    """Over the cells: where a wins against b, where it loses, by how much (ratios of the means, a / b).
    words/what: for another metric than rms |e_c| ("lower", "higher"; what names it); there a cell where one of
    the two completed no run is not compared."""
    A, B = label(a_name), label(b_name)
    n = len(res)
    rms = words == ("wins", "loses")
    win, lose = (WIN, LOSE) if rms else (("wins",), ("loses",))
    w = [(o.get("ratio"), cell_name(an, k)) for k, o in res if o["outcome"] in win]
    lo = [(o.get("ratio"), cell_name(an, k)) for k, o in res if o["outcome"] in lose]
    ind = sum(1 for _, o in res if o["outcome"] == "indistinguishable")
    wf = sum(1 for _, o in res if o["outcome"] == "wins_b_failed") if rms else 0
    lf = sum(1 for _, o in res if o["outcome"] == "loses_a_failed") if rms else 0
    parts = [_group(words[0], w, wf, B, f" of {n} cells") if w else f"{words[0]} in none of the {n} cells",
             _group(words[1], lo, lf, A) if lo else f"{words[1]} in none"]
    if ind:
        parts.append(f"{'is ' if rms else ''}not distinguishable in {ind}")
    if rms:
        both = sum(1 for _, o in res if o["outcome"] == "both_failed")
        if both:
            parts.append(f"both failed in every run in {both}")
    else:
        nc = sum(1 for _, o in res if o["outcome"] in ("wins_b_failed", "loses_a_failed", "both_failed"))
        if nc:
            parts.append(f"not compared in {nc} (no completed run of one of them)")
    return f"{what}{A} against {B}: " + ", ".join(parts) + "."


# the other metrics the verdict compares (the paper's scheme against the baselines): key of cell_stats, title
OTHER_METRICS = {"rms_tau": "Control effort (rms |τ|), ", "chatter_last": "Torque chatter (rms |dτ/dt|, last window), "}


def as_metric(st: Mapping[str, Any], key: str) -> dict[str, Any]:
    """A cell's statistics with another metric's mean and interval in the keys of the rms |e_c| (mean_rms_px,
    ci95_lo_px, ci95_hi_px), so that pair_outcome, best_outcome and the figures' series read it."""
    m = st[key]
    return {**st, "mean_rms_px": m["mean"], "ci95_lo_px": m["lo"], "ci95_hi_px": m["hi"]}


def verdict(an: Mapping[str, Any]) -> dict[str, Any]:
    """Per cell: the best controller and the outcome of the paper's scheme against each other controller; over
    the cells: a summary per baseline and per robust variant (docs/compare.md, "Verdict")."""
    ctrls = an["controllers"]
    per_cell: dict[str, Any] = {}
    for key, cd in an["cells"].items():
        by = cd["by_controller"]
        best = best_outcome(by)
        pairs, sents = {}, [best_sentence(by, best)]
        if PAPER in by:
            for other in ctrls:
                if other == PAPER:
                    continue
                a, b = (by[other], by[PAPER]) if other in PAPER_VARIANTS else (by[PAPER], by[other])
                an_, bn_ = (other, PAPER) if other in PAPER_VARIANTS else (PAPER, other)
                o = pair_outcome(a, b)
                pairs[other] = {**o, "a": an_, "b": bn_}
                sents.append(pair_sentence(an_, bn_, a, b, o))
        others = {m: {b: pair_outcome(as_metric(by[PAPER], m), as_metric(by[b], m)) for b in ctrls if b in BASELINES}
                  for m in OTHER_METRICS} if PAPER in by else {}
        per_cell[key] = {"best": best, "pairs": pairs, "sentences": sents, "other_metrics": others}
    summary = []
    if PAPER in ctrls:
        for other in ctrls:
            if other == PAPER:
                continue
            res = [(k, v["pairs"][other]) for k, v in per_cell.items()]
            a_, b_ = (other, PAPER) if other in PAPER_VARIANTS else (PAPER, other)
            summary.append({"a": a_, "b": b_, "sentence": summary_sentence(a_, b_, res, an),
                            "counts": dict(Counter(o["outcome"] for _, o in res))})
    other_summary = []
    if PAPER in ctrls:
        for m, what in OTHER_METRICS.items():
            for b in ctrls:
                if b in BASELINES:
                    res = [(k, v["other_metrics"][m][b]) for k, v in per_cell.items()]
                    other_summary.append({"metric": m, "a": PAPER, "b": b, "sentence": summary_sentence(
                        PAPER, b, res, an, ("lower", "higher"), what)})
    best_counts = Counter(v["best"]["best"] for v in per_cell.values() if v["best"]["best"] is not None)
    return {"cells": per_cell, "summary": summary, "other_summary": other_summary, "best_counts": dict(best_counts)}


# ---------------------------------------------------------------- --config

_DOC_KEYS = ("base", "grid", "variants")


def _number(v: Any, where: str, lo: Optional[float] = None, lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise S.SpecError(f"{where}: expected a finite number, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise S.SpecError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}, got {v!r}")
    return float(v)


def _integer(v: Any, where: str, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise S.SpecError(f"{where}: expected an integer, got {v!r}")
    if v < lo:
        raise S.SpecError(f"{where}: must be >= {lo}, got {v}")
    return v


def _level_list(v: Any, where: str, lo: Optional[float] = None, lo_open: bool = False) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        raise S.SpecError(f"{where}: expected a non-empty list of numbers, got {v!r}")
    out = tuple(_number(x, f"{where}[{i}]", lo, lo_open) for i, x in enumerate(v))
    if len(set(out)) != len(out):
        raise S.SpecError(f"{where}: a level appears twice in {list(out)}")
    return out


_BOUNDS = {"rate": (0.0, True), "latency": (0.0, False), "noise": (0.0, False), "scale_error": (-1.0, True),
           "phi_error": (None, False), "a_hat_ratio": (0.0, True)}


def parse_doc(doc: Mapping[str, Any], base_dir: Any = None, quick: bool = False) -> tuple[Any, str, Grid, Variants]:
    """The base config, its description, the grid and the variants of an `avservo compare --config` document
    (docs/compare.md). Keys it omits keep their defaults (those of ``Grid.quick_grid()`` with ``quick``).
    Unknown keys and bad values raise avservo.study.SpecError (a ValueError) naming the key."""
    if not isinstance(doc, Mapping):
        raise S.SpecError(f"expected a table, got {doc!r}")
    S._unknown(doc, _DOC_KEYS, "config")
    base, source = S.parse_base(doc.get("base", {"preset": "default"}), base_dir)
    grid = Grid.quick_grid() if quick else Grid()
    gd = doc.get("grid", {})
    if not isinstance(gd, Mapping):
        raise S.SpecError(f"[grid]: expected a table, got {gd!r}")
    S._unknown(gd, [f.name for f in fields(Grid) if f.name != "quick"], "[grid]")
    upd: dict[str, Any] = {}
    for k, v in gd.items():
        w = f"[grid] {k}"
        if k in ("duration", "window"):
            upd[k] = _number(v, w, 0.0, True)
        elif k == "seeds":
            upd[k] = _integer(v, w, 2)
        elif k == "max_steps_per_s":
            upd[k] = _integer(v, w, 1)
        elif k == "controllers":
            if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
                raise S.SpecError(f"{w}: expected a non-empty list of names, got {v!r}")
            bad = [x for x in v if x not in CONTROLLERS]
            if bad:
                raise S.SpecError(f"{w}: unknown controller {bad[0]!r}; valid: {', '.join(CONTROLLERS)}")
            if len(set(v)) != len(v):
                raise S.SpecError(f"{w}: a controller is listed twice")
            if PAPER not in v:
                raise S.SpecError(f"{w}: must include {PAPER!r} (the verdict compares every other controller with it)")
            upd[k] = tuple(x for x in CONTROLLERS if x in v)
        elif k == "nominal":
            if not isinstance(v, Mapping):
                raise S.SpecError(f"{w}: expected a table of {', '.join(CELL_FIELDS)}, got {v!r}")
            S._unknown(v, CELL_FIELDS, w)
            upd[k] = replace(grid.nominal, **{kk: _number(vv, f"{w}.{kk}", *_BOUNDS[kk]) for kk, vv in v.items()})
        else:  # a factor's levels
            upd[k] = _level_list(v, w, *_BOUNDS[k])
    grid = replace(grid, **upd)
    if grid.window > grid.duration:
        raise S.SpecError(f"[grid] window = {grid.window:g} s is longer than the run (duration = {grid.duration:g} s)")
    vd = doc.get("variants", {})
    if not isinstance(vd, Mapping):
        raise S.SpecError(f"[variants]: expected a table, got {vd!r}")
    S._unknown(vd, [f.name for f in fields(Variants)], "[variants]")
    vu: dict[str, Any] = {}
    for k, v in vd.items():
        w = f"[variants] {k}"
        if k == "leakage":
            if v not in ("sigma", "e1"):
                raise S.SpecError(f"{w}: expected 'sigma' or 'e1', got {v!r}")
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
