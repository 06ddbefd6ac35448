"""The cases of `avservo compare`: the controllers, the factors and cells of the grid, and the config of
each (controller, cell).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping, Optional

import numpy as np

from avservo import sweep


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
    "paper_designed": ("paper", "paper, designed for the camera", "the paper's scheme designed for the camera: the real-camera "
                       "variant (docs/real-camera.md) with the gains and options of avservo.design's default rules "
                       "for each cell's camera (docs/design.md)"),
}


PAPER = "paper"


DESIGNED = "paper_designed"


PAPER_VARIANTS = ("paper", "paper_sigma", "paper_deadzone", "paper_projection", DESIGNED)


BASELINES = ("kelly", "ibvs", "broyden", "adaptive_jacobian")


def label(name: str) -> str:
    """The report's label of controller ``name``."""
    return CONTROLLERS[name][1]


FACTORS: dict[str, dict[str, str]] = {
    "noise": {"label": "pixel noise", "unit": "px", "field": "vision.noise_std (Gaussian, per axis)"},
    "rate_latency": {"label": "frame rate × latency", "unit": "Hz × frames",
                     "field": "vision.rate, vision.latency = n / vision.rate"},
    "scale_error": {"label": "calibration: scale error", "unit": "",
                    "field": "calibration.scale_error (believed scale (1 + s) × true)"},
    "phi_error": {"label": "calibration: rotation error", "unit": "rad", "field": "calibration.phi_error"},
    "a_hat_ratio": {"label": "initial arm-parameter error", "unit": "× a",
                    "field": "initial.a_hat_ratio (a_hat(0) = r a: the adaptive start and the computed-torque model)"},
    "drops": {"label": "dropped frames", "unit": "",
              "field": "vision.drop_model (bernoulli: independent; gilbert: bursts of mean vision.burst_length "
                       "frames), vision.drop_rate"},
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
    drop_model: str = "bernoulli"     # vision.drop_model
    drop_rate: float = 0.0            # vision.drop_rate (0: no frame dropped)

    @property
    def key(self) -> str:
        """The cell as one string (every factor's value), part of a case id."""
        k = (f"rate={self.rate:g},lat={self.latency:g},noise={self.noise:g},scale={self.scale_error:g},"
             f"phi={self.phi_error:g},ahat={self.a_hat_ratio:g}")
        return k + (f",drops={self.drop_model}:{self.drop_rate:g}" if self.drop_rate > 0 else "")

    def as_dict(self) -> dict[str, float]:
        """The factors' values by name."""
        return asdict(self)


@dataclass(frozen=True)
class Grid:
    """The grid: levels of every factor, the nominal cell the others stay at, runs and seeds.

    Defaults: 31 cells x 9 controllers x 20 seeds = 5580 runs of 20 s (docs/compare.md)."""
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
    # (drop_model, drop_rate): none at the nominal cell, independent drops and bursts
    drops: tuple[tuple[str, float], ...] = (("bernoulli", 0.0), ("bernoulli", 0.05), ("bernoulli", 0.2),
                                            ("gilbert", 0.05), ("gilbert", 0.2))
    burst_length: float = 5.0         # vision.burst_length of the gilbert levels [frames]
    max_steps_per_s: int = 5000       # integrator budget: steps per simulated second (a run needs about 1040)
    quick: bool = False

    @classmethod
    def quick_grid(cls) -> "Grid":
        """--quick: 9 cells, still 20 seeds per cell, 8 s runs (rms over the last 4 s)."""
        return cls(duration=8.0, window=4.0, noise=(0.0, 0.5, 2.0), rate=(60.0, 250.0), latency=(0.0, 2.0),
                   scale_error=(0.0, 0.5), phi_error=(0.0, 0.5), a_hat_ratio=(0.5, 0.9),
                   drops=(("bernoulli", 0.0), ("gilbert", 0.2)), quick=True)

    def as_dict(self) -> dict[str, Any]:
        """The grid as a plain dict (tuples as lists, the nominal cell as a dict), as compare.toml holds it."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["nominal"] = self.nominal.as_dict()
        d["drops"] = [list(x) for x in self.drops]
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
        """The variant rules by name."""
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
        "drops": [((m, float(r)), n if float(r) == 0.0 else replace(n, drop_model=str(m), drop_rate=float(r)))
                  for m, r in grid.drops],
    }
    cells = [n]
    for levels in fac.values():
        for _, c in levels:
            if c not in cells:
                cells.append(c)
    return cells, fac


def factors_of(cell: Cell, fac: Mapping[str, list[tuple[Any, Cell]]]) -> list[str]:
    """The factors of ``fac`` among whose levels ``cell`` is."""
    return [f for f, levels in fac.items() if any(c == cell for _, c in levels)]


def prepared_base(base: Any, grid: Grid) -> Any:
    """The base config in sampled mode with the grid's duration; output rows at the controller ticks
    (output_dt = 1 / controller_rate) so that the torque chatter is that of the held torque."""
    import avservo
    return avservo.with_overrides(base, {
        "sampling": {"mode": "sampled"},
        "solver": {"duration": float(grid.duration), "t_eval": None,
                   "max_steps": max(1, int(grid.max_steps_per_s * grid.duration)),
                   "output_dt": 1.0 / float(base.sampling.controller_rate)}})


def cell_overrides(cell: Cell, burst_length: float = 5.0) -> dict[str, dict[str, Any]]:
    """The cell's settings. Drops are set only in a cell with dropped frames (the other cells keep the base
    config's vision.drop_*, none in the presets, so their runs are those of a grid without the drops factor)."""
    drops = ({"drop_model": cell.drop_model, "drop_rate": cell.drop_rate, "burst_length": float(burst_length)}
             if cell.drop_rate > 0 else {})
    return {"vision": {"rate": cell.rate, "latency": cell.latency / cell.rate, "noise_std": cell.noise, **drops},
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
    from avservo.config import Robust
    robust = Robust().model_dump()
    if name == "paper_sigma":
        robust.update(leakage=var.leakage, sigma_theta=var.sigma_theta, sigma_a=var.sigma_a)
    elif name == "paper_deadzone":
        robust.update(dead_zone_e=var.dead_zone_e_per_px * cell.noise,
                      dead_zone_sigma=var.dead_zone_sigma_per_px * cell.noise)
    elif name == "paper_projection":
        robust.update(projection_box(base, cell, var.box_factor))
    return {"controller": {"kind": CONTROLLERS[name][0]}, "robust": robust}


def designed_overrides(base: Any, grid: Grid, cell: Cell, var: Variants,
                       cache: Optional[dict[str, dict[str, dict[str, Any]]]] = None) -> dict[str, dict[str, Any]]:
    """The overrides of "paper, designed for the camera" in one cell: the cell's config for the paper's scheme
    (the prepared base, the cell, controller kind paper, no robust modification) designed by avservo.design's
    default rules, as the fields that differ from that config (section -> field -> value). The design does not
    read the calibration section (what the baselines believe), so cells that differ only there share one
    design (``cache``)."""
    import avservo
    from avservo.config import flatten
    from avservo.design import design
    cc = avservo.with_overrides(prepared_base(base, grid), {**cell_overrides(cell, grid.burst_length),
                                                            **controller_overrides(PAPER, cell, base, var)})
    key = avservo.with_overrides(cc, {"calibration": {"scale_error": 0.0, "phi_error": 0.0}}).model_dump_json()
    if cache is not None and key in cache:
        return cache[key]
    before, after = flatten(cc), flatten(design(cc))
    out: dict[str, dict[str, Any]] = {}
    for k, v in after.items():
        if before.get(k) != v:
            sec, f = k.split(".", 1)
            out.setdefault(sec, {})[f] = v
    if cache is not None:
        cache[key] = out
    return out


def case_id(name: str, cell: Cell) -> str:
    """The id of controller ``name`` in ``cell``."""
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
    """Every (controller, cell) of the grid in plan order, with its controller, cell and config overrides."""
    cells, fac = layout(grid)
    ids, ctrl, cel, over = [], {}, {}, {}
    cache: dict[str, dict[str, dict[str, Any]]] = {}
    for c in cells:
        co = cell_overrides(c, grid.burst_length)
        for name in grid.controllers:
            k = case_id(name, c)
            ids.append(k)
            ctrl[k], cel[k] = name, c
            over[k] = {**co, **controller_overrides(name, c, base, var)}
            if name == DESIGNED:
                for sec, vals in designed_overrides(base, grid, c, var, cache).items():
                    over[k][sec] = {**over[k].get(sec, {}), **vals}
    return Cases(ids, ctrl, cel, over, cells, fac)


METRIC_NAMES = ("rms_e_c_last", "rms_tau", "rms_tau_last", "chatter", "chatter_last", "peak_e_c", "peak_tau",
                "safe_stop_t", "n_nonfinite", "t_end")


def make_plan(base: Any, grid: Grid, var: Variants, base_source: str = "") -> tuple[Any, Cases]:
    """The study plan of the whole grid (every point validated; a bad one raises avservo.study.SpecError naming
    the case) and its cases."""
    pb = prepared_base(base, grid)
    cases = build_cases(base, grid, var)
    n = len(cases.ids) * grid.seeds
    if n > sweep.spec.MAX_RUNS:
        raise sweep.SpecError(f"[grid]: {n:,} runs ({len(cases.ids)} cases x {grid.seeds} seeds) is more than "
                              f"{sweep.spec.MAX_RUNS:,}, the most runs of one sweep; give fewer seeds or levels")
    axis = sweep.Axis("case", (), tuple(cases.ids), derive=lambda k: cases.overrides[k])
    spec = sweep.Spec(base=pb, base_source=base_source or "base config", axes=[axis], seeds=tuple(range(grid.seeds)),
                  metrics=METRIC_NAMES, window=float(grid.window), invalid="error", name="compare")
    return sweep.make_plan(spec), cases
