"""Robustness maps for the reproduction report, run as sweeps (avservo.study) around the main configuration.

Three maps and one close-up, all with the main config's arm, reference and gains, ``duration`` seconds each:

- ``phi_scale``: camera rotation phi across (-pi/2, pi/2) x camera scale s (alpha_1 = alpha_2 = s x the main
  config's alpha), with the theory's boundaries: the leading principal minor Delta_1 = -(f/Z) alpha_1 cos(phi)
  of K_p vanishes at phi = +-pi/2 (no SDU factorization K_p = S D U there), and beyond it sgn(d_1), sgn(d_2)
  flip; Delta_2 = det K_p = -(f/Z)^2 alpha_1 alpha_2 never vanishes. Also the reachability boundary of the
  desired image path (its pre-image K_p^-1 (y_cd - y_c0) inside the arm's annulus).
- ``phi_limit``: phi -> +-pi/2 at the main scale, against the distance pi/2 - |phi| (log), with the matching
  parameter u = U[0, 1] of the SDU factorization (|theta_1,3*| = |u|) that grows without bound there.
- ``ahat_gamma``: the initial arm-parameter error a_hat(0) = r a (initial.a_hat_ratio = r) x gamma_1 = gamma_2.
- ``theta_gamma``: the initial visual-servo parameter error theta_i(0) = (1 + eps) theta_i* (theta* the SDU
  member of the matching family) x gamma. At eps = -1 the estimate theta(0) is zero: the gain estimate
  K_p,hat = K_p / (1 + eps) it encodes has leading minors Delta_1 / (1 + eps) and Delta_2 / (1 + eps)^2, so
  for eps < -1 its sgn(d_1), sgn(d_2) are the opposite of the true ones (the controller keeps the true signs).

``run_maps`` runs them through `avservo.study.execute()` (in-process threads) and stores each as a sweep
(DIR/maps/NAME/results.parquet); ``figures`` draws them; ``section`` writes the report's section "Robustness
maps" from the template ``reproduce/templates/robustness.md.j2`` (the reproduction report places it in its slot
``robustness``, `avservo.reproduce.report.build()`); ``markdown`` is that section's text.
"""
# long: three maps and a close-up, each with its sweep spec, its theory boundaries, its figure and its section text
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

import numpy as np

from avservo import sweep

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.patheffects import AbstractPathEffect

    from avservo.output.document import Figure as ReportFigure
    from avservo.output.document import Section

HALF_PI = 0.5 * math.pi
RMS_OK_PX = 1.0       # a cell "tracks" when the rms |e_c| over the last window is below this


@dataclass(frozen=True)
class MapPlan:
    """Sizes of the maps. The default (355 runs of 20 s, about 6 s of `avservo reproduce` on 2 idle cores with
    the figures) keeps the default `avservo reproduce` well under 30 s; ``quick`` is for smoke tests."""
    duration: float = 20.0
    window: float = 5.0
    max_steps: int = 30_000          # step budget per run: stiff runs near phi = +-pi/2 stop instead of stalling
    phi_n: int = 17                  # cells tiling (-pi/2, pi/2)
    scales: tuple[float, ...] = tuple(float(x) for x in np.geomspace(0.25, 4.0, 11))
    near_deltas: tuple[float, ...] = (0.3, 0.1, 3e-2, 1e-2, 1e-3, 1e-4, 1e-6)
    ahat_ratios: tuple[float, ...] = tuple(float(x) for x in np.linspace(0.25, 1.75, 11))
    gammas: tuple[float, ...] = (1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4)
    theta_eps: tuple[float, ...] = tuple(float(x) for x in np.linspace(-2.5, 2.5, 11))
    quick: bool = False

    @classmethod
    def quick_plan(cls) -> "MapPlan":
        """The quick maps (`reproduce --quick`): a few cells, short runs."""
        return cls(duration=2.0, window=1.0, max_steps=5_000, phi_n=3, scales=(0.5, 1.0, 2.0),
                   near_deltas=(0.1, 1e-3), ahat_ratios=(0.5, 1.0, 1.5), gammas=(1e-6, 1e-5),
                   theta_eps=(-1.5, 0.0, 1.0), quick=True)

    def n_runs(self) -> int:
        """The number of runs of every map together."""
        return (self.phi_n * len(self.scales) + 2 * len(self.near_deltas)
                + len(self.ahat_ratios) * len(self.gammas) + len(self.theta_eps) * len(self.gammas))

    def as_dict(self) -> dict[str, Any]:
        """The plan as a plain dict (tuples as lists), for metrics.json."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class MapResult:
    """One robustness map: its name, the sweep plan, the results table and its columns, the wall time."""

    name: str
    plan: Any                 # avservo.study.Plan
    table: Any                # pyarrow.Table
    cols: dict[str, np.ndarray] = field(default_factory=dict)
    wall_s: float = 0.0


# ---------------------------------------------------------------- specs

def _base(cfg: Any, mp: MapPlan) -> Any:
    import avservo
    return avservo.with_overrides(cfg, {"solver": {"duration": mp.duration, "max_steps": mp.max_steps,
                                                   "t_eval": None}})


def phis(mp: MapPlan) -> list[float]:
    """Centres of phi_n equal cells that tile (-pi/2, pi/2) (so the map's cells end on the limits)."""
    out = [float(-HALF_PI + (k + 0.5) * math.pi / mp.phi_n) for k in range(mp.phi_n)]
    return [0.0 if abs(x) < 1e-12 else x for x in out]


def near_phis(mp: MapPlan) -> list[float]:
    """The camera rotations near ±π/2 the plan probes (π/2 - delta for each delta, both signs)."""
    return sorted([-(HALF_PI - d) for d in mp.near_deltas] + [HALF_PI - d for d in mp.near_deltas])


def theta_star(cfg: Any) -> tuple[np.ndarray, np.ndarray]:
    """theta*_1, theta*_2 of the config's camera matrix."""
    import avservo
    th1, th2 = avservo.theta_star(avservo.camera_matrix(cfg.camera))
    return np.asarray(th1, dtype=float), np.asarray(th2, dtype=float)


def build_specs(cfg: Any, mp: MapPlan) -> dict[str, sweep.Spec]:
    """The sweep spec of every map, by name."""
    base = _base(cfg, mp)
    alpha = float(cfg.camera.alpha_1)
    if abs(float(cfg.camera.alpha_2) - alpha) > 1e-9 * alpha:
        alpha2 = float(cfg.camera.alpha_2)
    else:
        alpha2 = alpha

    def scale(s: float) -> dict[str, Any]:
        return {"camera": {"alpha_1": alpha * s, "alpha_2": alpha2 * s}}

    th1, th2 = theta_star(cfg)

    def theta(eps: float) -> dict[str, Any]:
        return {"initial": {"theta_1": [float(x) for x in (1.0 + eps) * th1],
                            "theta_2": [float(x) for x in (1.0 + eps) * th2]}}

    common: dict[str, Any] = dict(metrics=("rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px", "rel_err_theta_2"),
                  window=mp.window, invalid="record")
    gam = sweep.Axis("gamma", ("control.gamma_1", "control.gamma_2"), tuple(mp.gammas), scale="log", source="values")
    return {
        "phi_scale": sweep.Spec(base=base, base_source="main config", name="phi_scale", axes=[
            sweep.Axis("camera.phi", ("camera.phi",), tuple(phis(mp))),
            sweep.Axis("scale", (), tuple(mp.scales), scale="log", derive=scale)], **common),
        "phi_limit": sweep.Spec(base=base, base_source="main config", name="phi_limit", axes=[
            sweep.Axis("camera.phi", ("camera.phi",), tuple(near_phis(mp)))],
            **{**common, "metrics": common["metrics"] + ("t_end",)}),
        "ahat_gamma": sweep.Spec(base=base, base_source="main config", name="ahat_gamma", axes=[
            sweep.Axis("initial.a_hat_ratio", ("initial.a_hat_ratio",), tuple(mp.ahat_ratios)), gam], **common),
        "theta_gamma": sweep.Spec(base=base, base_source="main config", name="theta_gamma", axes=[
            sweep.Axis("theta_eps", (), tuple(mp.theta_eps), derive=theta), gam], **common),
    }


def run_maps(cfg: Any, mp: MapPlan, out: Path, workers: Optional[int] = None,
             progress: Optional[Any] = None) -> dict[str, MapResult]:
    """Run every map (in-process, ``workers`` threads) into out/maps/NAME/ and return the tables."""
    specs = build_specs(cfg, mp)
    runner = sweep.ThreadRunner(workers)
    out = Path(out)
    res: dict[str, MapResult] = {}
    try:
        for name, sp in specs.items():
            t0 = time.perf_counter()
            plan = sweep.make_plan(sp)
            store = sweep.Store(out / "maps" / name)
            store.lock()
            try:
                store.clear()
                store.start(plan, signals=None, command="avservo reproduce (robustness maps)")
                done = store.done_ids()
                sweep.record_invalid(plan, store, done)
                todo = [i for i in range(plan.n_runs) if i not in done]
                sweep.execute(plan, store, runner, todo, on_chunk=progress)
                tab = store.merge(plan)
            finally:
                store.unlock()
            res[name] = MapResult(name, plan, tab, sweep.table_columns(tab), time.perf_counter() - t0)
    finally:
        runner.close()
    return res


# ---------------------------------------------------------------- theory

def minors(cfg: Any, phi: np.ndarray, s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Leading principal minors (Delta_1, Delta_2) of K_p = f/Z diag(-s alpha_1, s alpha_2) R(phi), eq. (2)."""
    c = cfg.camera
    k = c.f / c.Z
    phi = np.asarray(phi, dtype=float)
    return -k * s * c.alpha_1 * np.cos(phi), np.full_like(phi, -(k * s) ** 2 * c.alpha_1 * c.alpha_2)


def sgn_d(d1: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sgn(d_1) = sgn(Delta_1), sgn(d_2) = sgn(Delta_2 / Delta_1) (LDU of K_p)."""
    return np.sign(d1), np.sign(d2 / d1)


def u_of_phi(cfg: Any, phi: float) -> Optional[float]:
    """U[0, 1] of the SDU factorization at camera rotation phi (None where it does not exist)."""
    import avservo
    try:
        K = avservo.camera_matrix(cfg.camera.model_copy(update={"phi": float(phi)}))
        return float(np.asarray(avservo.sdu(K).U)[0, 1])
    except ValueError:
        return None


def reach_limit_scale(cfg: Any, res_main: Any = None, duration: float = 20.0) -> Optional[dict[str, Any]]:
    """Where the desired image path leaves the arm's reach, over camera rotation phi and scale s.

    With y_c0 = auto (the arm starts on y_cd(0)), the path's pre-image is y_m(t) = k(q0) + K_p^-1 (y_cd(t) -
    y_cd(0)), and K_p^-1 = R(phi)^T diag(-1/alpha_1, 1/alpha_2) / (s f/Z). It is reachable while
    |l1 - l2| < |y_m| < l1 + l2 along the whole path. y_cd(t) is the reference model's output in pixels, the
    same for every camera (taken from the main run over the maps' duration). Returns s_min(phi) on a fine
    phi grid (the smallest reachable scale) and the numbers at the main config."""
    import avservo
    from avservo import metrics as M
    try:
        r = res_main if res_main is not None else avservo.simulate(avservo.with_overrides(
            cfg, {"solver": {"duration": duration, "t_eval": None}}))
    except Exception:  # noqa: BLE001
        return None
    if cfg.camera.y_c0 is not None:
        return None  # a fixed offset: the pre-image does not follow the scale as simply
    t = np.asarray(r.t, dtype=float)
    yd = np.asarray(r.y_cd, dtype=float)[t <= duration + 1e-9]
    yd = yd[:: max(1, len(yd) // 150)]
    a = cfg.arm
    q0 = np.asarray(cfg.initial.q, dtype=float)
    k0 = np.array([a.l1 * np.cos(q0[0]) + a.l2 * np.cos(q0.sum()), a.l1 * np.sin(q0[0]) + a.l2 * np.sin(q0.sum())])
    c = cfg.camera
    dy = yd - yd[0]
    phi = np.linspace(-HALF_PI + 1e-6, HALF_PI - 1e-6, 181)
    ss = np.geomspace(0.05, 20.0, 240)
    smin = np.full(phi.size, np.nan)
    for i, p in enumerate(phi):
        co, si = math.cos(p), math.sin(p)
        Rt = np.array([[co, -si], [si, co]])          # R(phi)^T
        A = Rt @ np.diag([-1.0 / c.alpha_1, 1.0 / c.alpha_2]) / (c.f / c.Z)
        base = dy @ A.T                                   # y_m - k0 at s = 1
        rad = np.sqrt(((k0[None, None, :] + base[None, :, :] / ss[:, None, None]) ** 2).sum(axis=2))
        okr = (rad.max(axis=1) < a.l1 + a.l2) & (rad.min(axis=1) > abs(a.l1 - a.l2))
        if np.any(okr):
            smin[i] = ss[np.argmax(okr)]
    ws = M.workspace_check(np.asarray(r.y_cd), np.asarray(r.y_c0), np.asarray(r.K_p), a.l1, a.l2)
    return {"phi": phi.tolist(), "s_min": smin.tolist(), "radius_max_m": ws["radius_max_m"], "outer_m": ws["outer_m"],
            "s_min_main": float(np.interp(c.phi, phi, smin))}


# ---------------------------------------------------------------- figures

def _cells(r: MapResult, xname: str, yname: str, metric: str) -> dict[tuple[Any, ...], dict[str, float]]:
    from avservo.sweep.figures import cell_stats
    c = r.cols
    return cell_stats(c[xname], [c[xname], c[yname]], np.asarray(c[metric], dtype=float), c["status"] == "ok")


def _axes_vals(r: MapResult, name: str) -> list[Any]:
    return list(dict.fromkeys(r.cols[name].tolist()))


def fig_phi_scale(r: MapResult, cfg: Any, reach: Optional[dict[str, Any]] = None,
                  metrics: Sequence[str] = ("rms_e_c_last", "peak_e_c")) -> Figure:
    """Heatmaps over (phi, scale) with the SDU / sign boundaries and the reachability limit."""
    import matplotlib
    from matplotlib.patches import Rectangle

    from avservo.output.figstyle import RC, finish, legend_below
    from avservo.output.figstyle import new_figure
    from avservo.sweep.figures import heatmap

    fig, axs = new_figure(1, len(metrics), size=(6.4 * len(metrics), 5.2))
    xv, yv = _axes_vals(r, "camera.phi"), _axes_vals(r, "scale")
    ext = 0.28
    d1_in, d2_in = minors(cfg, np.array([0.0]))
    s_in = sgn_d(d1_in, d2_in)
    s_out = sgn_d(*minors(cfg, np.array([math.pi])))
    for ax, m in zip(axs[0], metrics):
        heatmap(ax, xv, yv, _cells(r, "camera.phi", "scale", m), ylog=True, zlog=True,
                label=f"{m} [{sweep.METRICS[m].unit}]", fig=fig)
        with matplotlib.rc_context(RC):
            ylo, yhi = ax.get_ylim()
            for side in (-1, 1):
                x0 = side * HALF_PI
                ax.add_patch(Rectangle((x0 if side > 0 else x0 - ext, ylo), ext, yhi - ylo, facecolor="none",
                                       edgecolor="0.45", hatch="///", lw=0, zorder=1))
                ax.axvline(x0, color="k", lw=1.6, ls="--", zorder=3,
                           label=("$\\Delta_1 = 0$ ($\\varphi = \\pm\\pi/2$): no SDU; beyond it sgn$(d)$ = "
                                  f"({int(s_out[0][0]):+d}, {int(s_out[1][0]):+d}) instead of "
                                  f"({int(s_in[0][0]):+d}, {int(s_in[1][0]):+d})") if side > 0 else None)
            if reach is not None:
                ax.plot(reach["phi"], reach["s_min"], color="w", lw=1.6, ls=":", zorder=3, path_effects=_outline(),
                        label="below this line the desired path leaves the arm's reach")
                ax.set_ylim(ylo, yhi)
            ax.plot([cfg.camera.phi], [1.0], "*", color="w", mec="k", ms=11, zorder=4, ls="none", label="main config")
            ax.set_xlim(-HALF_PI - ext, HALF_PI + ext)
            ax.set_xticks([-HALF_PI, -1.0, -0.5, 0.0, 0.5, 1.0, HALF_PI])
            ax.set_xticklabels(["$-\\pi/2$", "-1", "-0.5", "0", "0.5", "1", "$\\pi/2$"])
        finish(ax, xlabel="camera rotation $\\varphi$ [rad] (hatched: outside the allowed range)",
                ylabel="camera scale s ($\\alpha_i = s\\,\\alpha_{i,main}$)", title=m, legend=False)
        ax.grid(False)
    legend_below(axs[0, 0], ncol=1)
    fig.suptitle(f"Camera rotation x scale ({r.plan.spec.base.solver.duration:g} s runs; rms over the last "
                 f"{r.plan.spec.window:g} s)", fontsize=10)
    return fig


def _outline() -> list[AbstractPathEffect]:
    from matplotlib import patheffects
    return [patheffects.withStroke(linewidth=3.2, foreground="k")]


def fig_phi_limit(r: MapResult, cfg: Any) -> Figure:
    """phi -> +-pi/2 at the main scale, against pi/2 - |phi| (log): the peak |e_c| up to the end or the stop,
    the time reached and the integrator's cost; |u| = |theta_1,3*| dotted on the right."""
    import matplotlib

    from avservo.output.figstyle import RC, finish, c
    from avservo.output.figstyle import new_figure
    c_ = r.cols
    phi = np.asarray(c_["camera.phi"], dtype=float)
    ok = c_["status"] == "ok"
    t_end = np.asarray(c_["t_end"], dtype=float)
    nrhs = np.asarray(c_["n_rhs"], dtype=float)
    T = float(r.plan.spec.base.solver.duration)
    panels = (("peak_e_c", np.asarray(c_["peak_e_c"], dtype=float), "peak $|e_c|$ up to the end or the stop [px]"),
              ("t_end", t_end, f"time reached [s] (of {T:g} s)"),
              ("rhs", nrhs / np.maximum(t_end, 1e-9), "RHS evaluations per simulated second"))
    fig, axs = new_figure(1, 3, size=(14.0, 4.4))
    with matplotlib.rc_context(RC):
        for ax, (key, y, lab) in zip(axs[0], panels):
            for side, col, sl in ((1, c(1), "$\\varphi \\to +\\pi/2$"), (-1, c(2), "$\\varphi \\to -\\pi/2$")):
                sel = np.sign(phi) == side
                d = HALF_PI - np.abs(phi[sel])
                o = np.argsort(d)
                dd, yy, kk = d[o], y[sel][o], ok[sel][o]
                fin = np.isfinite(yy) & (yy > 0)
                ax.plot(dd[fin], yy[fin], "-", color=col, lw=1.0, alpha=0.7)
                ax.plot(dd[fin & kk], yy[fin & kk], "o", color=col, ms=5, ls="none", label=f"{sl}: completed")
                ax.plot(dd[fin & ~kk], yy[fin & ~kk], "x", color=col, ms=8, mew=2, ls="none",
                        label=f"{sl}: stopped early")
            ax.set_xscale("log")
            ax.set_yscale("log" if key != "t_end" else "linear")
            ax.invert_xaxis()
            ax2 = ax.twinx()
            dmin = max(float(np.min(HALF_PI - np.abs(phi))), 1e-12)
            dd = np.geomspace(dmin, HALF_PI * 0.999, 60)
            uu = [u_of_phi(cfg, HALF_PI - x) for x in dd]
            ax2.loglog(dd, [abs(u) if u else np.nan for u in uu], color="0.4", ls=":", lw=1.2)
            ax2.set_ylabel("$|u| = |U_{12}| = |\\theta^*_{1,3}|$ (dotted)", color="0.35")
            ax2.grid(False)
            finish(ax, xlabel="$\\pi/2 - |\\varphi|$ [rad] (log; the limit is to the right)", ylabel=lab,
                    legend=(key == "peak_e_c"), loc="upper left")
    fig.suptitle(f"Near the limit $\\varphi \\to \\pm\\pi/2$ (main scale, {T:g} s runs, step budget "
                 f"{r.plan.spec.base.solver.max_steps:g})", fontsize=10)
    return fig


def fig_gamma_map(r: MapResult, xname: str, xlabel: str, lines: Mapping[float, str],
                  metrics: Sequence[str] = ("rms_e_c_last", "peak_tau")) -> Figure:
    """Heatmaps over (x, gamma) with vertical reference lines {x: label}."""
    import matplotlib

    from avservo.output.figstyle import RC, finish, legend_below
    from avservo.output.figstyle import new_figure
    from avservo.sweep.figures import heatmap

    fig, axs = new_figure(1, len(metrics), size=(6.2 * len(metrics), 5.0))
    xv, yv = _axes_vals(r, xname), _axes_vals(r, "gamma")
    styles = ["--", ":", "-."]
    for ax, m in zip(axs[0], metrics):
        heatmap(ax, xv, yv, _cells(r, xname, "gamma", m), ylog=True, zlog=True,
                label=f"{m} [{sweep.METRICS[m].unit}]", fig=fig)
        with matplotlib.rc_context(RC):
            for k, (x, lab) in enumerate(lines.items()):
                ax.axvline(x, color="k" if k == 0 else "w", lw=1.5, ls=styles[k % 3], label=lab, zorder=3,
                           path_effects=None if k == 0 else _outline())
        finish(ax, xlabel=xlabel, ylabel="$\\gamma_1 = \\gamma_2$", title=m, legend=False)
        ax.grid(False)
    legend_below(axs[0, 0], ncol=1)
    fig.suptitle(f"{r.name} ({r.plan.spec.base.solver.duration:g} s runs; rms over the last "
                 f"{r.plan.spec.window:g} s)", fontsize=10)
    return fig


FIG_CAPTIONS = {
    "map_phi_scale": "robustness map: camera rotation φ × camera scale, with the SDU / sign boundary (φ = ±π/2) and "
                     "the reachability limit",
    "map_phi_limit": "near the limit φ → ±π/2: metrics against π/2 - |φ| and the matching parameter |u| (dotted)",
    "map_ahat_gamma": "robustness map: initial arm-parameter error (a_hat(0) = r a) × γ",
    "map_theta_gamma": "robustness map: initial visual-servo parameter error (θ(0) = (1 + ε) θ*) × γ",
}


def figures(maps: Mapping[str, MapResult], cfg: Any, reach: Optional[dict[str, Any]] = None) -> dict[str, Figure]:
    """The figure of every map that was run, by stem."""
    out: dict[str, Figure] = {}
    if "phi_scale" in maps:
        out["map_phi_scale"] = fig_phi_scale(maps["phi_scale"], cfg, reach)
    if "phi_limit" in maps:
        out["map_phi_limit"] = fig_phi_limit(maps["phi_limit"], cfg)
    if "ahat_gamma" in maps:
        out["map_ahat_gamma"] = fig_gamma_map(maps["ahat_gamma"], "initial.a_hat_ratio",
                                              "initial.a_hat_ratio r ($\\hat a(0) = r\\,a$)",
                                              {1.0: "r = 1: exact arm parameters at t = 0 (no SDU or sign "
                                                    "boundary crosses this map: K_p is fixed)"})
    if "theta_gamma" in maps:
        out["map_theta_gamma"] = fig_gamma_map(
            maps["theta_gamma"], "theta_eps", "$\\varepsilon$ ($\\theta(0) = (1+\\varepsilon)\\,\\theta^*$)",
            {-1.0: "$\\varepsilon = -1$: $\\theta(0) = 0$; for $\\varepsilon < -1$ the estimate's sgn$(\\hat d_i)$ "
                   "are flipped", 0.0: "$\\varepsilon = 0$: $\\theta(0) = \\theta^*$"})
    return out


# ---------------------------------------------------------------- numbers and text

def _fmt(x: Any) -> str:
    from avservo.output.numbers import g
    return g(x)


def analyse(maps: Mapping[str, MapResult], cfg: Any, mp: MapPlan, reach: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """Every number the section quotes (JSON-ready)."""
    out: dict[str, Any] = {"plan": mp.as_dict(), "rms_ok_px": RMS_OK_PX,
                           "reach": None if reach is None else {k: v for k, v in reach.items()
                                                                if k not in ("phi", "s_min")}}
    for name, r in maps.items():
        c = r.cols
        st = c["status"]
        rms = np.asarray(c["rms_e_c_last"], dtype=float)
        ok = st == "ok"
        d: dict[str, Any] = {"n_runs": int(len(st)), "ok": int(ok.sum()),
                             "diverged": int(np.sum(st == "diverged")), "config_error": int(np.sum(st == "config_error")),
                             "tracking": int(np.sum(ok & (rms < RMS_OK_PX))), "wall_s": r.wall_s,
                             "reasons": sweep.summarize(r.table, ["rms_e_c_last"])["reasons"]}
        if np.any(ok & np.isfinite(rms)):
            i = int(np.nanargmin(np.where(ok, rms, np.nan)))
            d["best"] = {a.name: _py(c[a.name][i]) for a in r.plan.spec.axes} | {"rms_e_c_last": float(rms[i])}
        out[name] = d
    if "phi_scale" in maps:
        c = maps["phi_scale"].cols
        phi, s = np.asarray(c["camera.phi"], dtype=float), np.asarray(c["scale"], dtype=float)
        rms = np.asarray(c["rms_e_c_last"], dtype=float)
        at1 = np.isclose(s, 1.0)
        row = []
        for p in sorted(set(phi[at1].tolist())):
            k = np.nonzero(at1 & (phi == p))[0][0]
            row.append({"phi": p, "status": str(c["status"][k]), "rms_e_c_last": _num(rms[k]),
                        "u": u_of_phi(cfg, p)})
        out["phi_scale"]["at_main_scale"] = row
        sc = {}
        for v in sorted(set(s.tolist())):
            m = s == v
            sc[f"{v:.4g}"] = {"ok": int(np.sum(c["status"][m] == "ok")), "n": int(m.sum()),
                             "singular": int(sum(1 for x in c["reason"][m] if x and "singular" in x))}
        out["phi_scale"]["by_scale"] = sc
    if "phi_limit" in maps:
        c = maps["phi_limit"].cols
        phi = np.asarray(c["camera.phi"], dtype=float)
        rows = []
        for k in np.argsort(HALF_PI - np.abs(phi))[::-1]:
            rows.append({"phi": float(phi[k]), "delta": float(HALF_PI - abs(phi[k])), "status": str(c["status"][k]),
                         "reason": c["reason"][k], "rms_e_c_last": _num(c["rms_e_c_last"][k]),
                         "peak_e_c": _num(c["peak_e_c"][k]), "u": u_of_phi(cfg, float(phi[k])),
                         "n_rhs": _num(c["n_rhs"][k]), "t_end": _num(c["t_end"][k]),
                         "rhs_per_sim_s": (_num(c["n_rhs"][k]) or 0) / max(_num(c["t_end"][k]) or 1e-9, 1e-9)})
        out["phi_limit"]["rows"] = rows
    for name, xname in (("ahat_gamma", "initial.a_hat_ratio"), ("theta_gamma", "theta_eps")):
        if name not in maps:
            continue
        c = maps[name].cols
        x, gm = np.asarray(c[xname], dtype=float), np.asarray(c["gamma"], dtype=float)
        rms = np.asarray(c["rms_e_c_last"], dtype=float)
        per = {}
        for gv in sorted(set(gm.tolist())):
            m = gm == gv
            okm = m & (c["status"] == "ok")
            trk = okm & (rms < RMS_OK_PX)
            per[f"{gv:g}"] = {"ok": int(okm.sum()), "n": int(m.sum()), "tracking": int(trk.sum()),
                             "x_tracking": [float(v) for v in sorted(x[trk])],
                             "median_rms": _num(np.nanmedian(rms[okm])) if np.any(okm) else None}
        out[name]["by_gamma"] = per
    return out


def _py(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _num(v: Any) -> Optional[float]:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _near_limit_reading(rows: Sequence[Mapping[str, Any]]) -> str:
    """The reading of the near-limit runs, stated only as far as the rows bear it out: the cost per simulated
    second grows towards the limit (10 times or more from the largest to the smallest distance) and runs there
    stop on the step budget."""
    if not rows:
        return ""
    far = [x["rhs_per_sim_s"] for x in rows if x["delta"] == rows[0]["delta"] and x.get("rhs_per_sim_s")]
    near = [x["rhs_per_sim_s"] for x in rows if x["delta"] == rows[-1]["delta"] and x.get("rhs_per_sim_s")]
    budget = [x for x in rows if x["status"] != "ok" and "step budget" in str(x.get("reason") or "")]
    if not (far and near and min(near) >= 10.0 * max(far) and budget):
        return ""
    return ("What happens there: the gain the visual servo has to learn grows like |u| while γ and θ(0) stay "
            "fixed, so the transient grows and the closed loop gets stiff: the evaluations per simulated second grow "
            f"from {_fmt(max(far))} at δ = {_fmt(rows[0]['delta'])} to {_fmt(min(near))} at δ = "
            f"{_fmt(rows[-1]['delta'])}, and {len(budget)} of the {len(rows)} runs stop on the step budget. ")


def _span(xs: Sequence[float]) -> str:
    if not xs:
        return "none"
    return f"{_fmt(min(xs))} to {_fmt(max(xs))}" if len(xs) > 1 else _fmt(xs[0])


def section(an: Mapping[str, Any], cfg: Any, figs: Mapping[str, "ReportFigure"]) -> "Section":
    """The report's section "Robustness maps", from the template ``reproduce/templates/robustness.md.j2``.

    Parameters
    ----------
    an : mapping
        The numbers of `analyse()`.
    cfg : avservo.Config
        The main configuration (its camera's f/Z and φ are quoted).
    figs : mapping of str to Figure
        The maps' figures by stem (`reproduce_maps()`); a map without its figure is written without it.

    Returns
    -------
    avservo.output.document.Section
        The section, to be placed in the report's ``robustness`` slot (`avservo.reproduce.report.build()`).
    """
    from avservo.output import templates
    g = _fmt
    keys = ("phi_scale", "phi_limit", "ahat_gamma", "theta_gamma")
    values: dict[str, Any] = {
        "mp": an["plan"], "rms_ok_px": an["rms_ok_px"], "figs": figs, "f_over_z": cfg.camera.f / cfg.camera.Z,
        "n": sum(an[k]["n_runs"] for k in keys if k in an), "wall": sum(an[k]["wall_s"] for k in keys if k in an),
        "phi_scale": None, "phi_limit": None, "near_limit_reading": "", "ahat_gamma": None, "theta_gamma": None}
    if "phi_scale" in an:
        ps = an["phi_scale"]
        items = [f"{ps['ok']} of {ps['n_runs']} runs completed and {ps['tracking']} track; "
                 + (f"best cell: φ = {g(ps['best']['camera.phi'])} rad, s = {g(ps['best']['scale'])} "
                    f"({g(ps['best']['rms_e_c_last'])} px)." if ps.get("best") else "none completed.")]
        row = ps.get("at_main_scale") or []
        if row:
            items.append("At the main scale (s = 1), rms |e_c| against φ: " + "; ".join(
                f"{g(x['phi'])}: " + (f"{g(x['rms_e_c_last'])} px" if x["status"] == "ok" else x["status"])
                for x in row) + ".")
        sing = [(s_, v) for s_, v in ps.get("by_scale", {}).items() if v["singular"]]
        reach = an.get("reach")
        if reach:
            items.append(f"Reachability: the desired path's pre-image y_m = K_p⁻¹(y_cd − y_c0) = k(q(0)) + "
                         "K_p⁻¹(y_cd − y_cd(0)) (y_c0 auto) moves away from the arm's start by 1/s; at s = 1 it "
                         f"reaches a radius of {g(reach['radius_max_m'])} m against l1 + l2 = {g(reach['outer_m'])} m; "
                         f"at φ = {g(cfg.camera.phi)} it leaves the annulus |l1 − l2| < |y_m| < l1 + l2, so that no "
                         f"arm can follow it, for s below ≈ {g(reach['s_min_main'])} (the dotted line is this limit "
                         "for every φ). Runs stopped at the singular arm"
                         + (": " + ", ".join(f"{v['singular']} of {v['n']} at s = {s_}" for s_, v in sing)
                            if sing else ": none") + ".")
        values["phi_scale"] = items
    if "phi_limit" in an:
        rows = an["phi_limit"].get("rows", [])
        values["phi_limit"] = "; ".join(
            f"δ = {g(x['delta'])} ({'+' if x['phi'] > 0 else '−'}): |u| = {g(abs(x['u'])) if x['u'] else 'n/a'}, "
            + (f"rms {g(x['rms_e_c_last'])} px, peak {g(x['peak_e_c'])} px" if x["status"] == "ok" else
               f"stopped at t = {g(x['t_end'])} s ({x['reason']}; peak {g(x['peak_e_c'])} px until then)")
            + f", {g(x['rhs_per_sim_s'])} RHS per simulated s" for x in rows)
        values["near_limit_reading"] = _near_limit_reading(rows)
    for name in ("ahat_gamma", "theta_gamma"):
        if name in an:
            d = an[name]
            values[name] = (f"{d['ok']} of {d['n_runs']} runs completed, {d['tracking']} track. Per γ, the values "
                            "that track: " + "; ".join(f"γ = {gk}: {_span(v['x_tracking'])} ({v['tracking']}/{v['n']})"
                                                      for gk, v in d["by_gamma"].items()) + ".")
    shown = [figs[f"map_{k}"] for k in keys if f"map_{k}" in figs and k in an]
    return templates.section("avservo.reproduce", "robustness.md.j2", shown, **values)


def markdown(an: Mapping[str, Any], cfg: Any, figs: Mapping[str, "ReportFigure"]) -> str:
    """The section "Robustness maps" as markdown: `section()`'s text.

    Parameters
    ----------
    an, cfg, figs
        As for `section()`.

    Returns
    -------
    str
        The section's markdown, with a final newline.
    """
    return section(an, cfg, figs).markdown() + "\n"


def reproduce_maps(cfg: Any, out: Path, *, quick: bool = False, workers: Optional[int] = None, fmt: str = "png",
                   res_main: Any = None) -> tuple[dict[str, Any], dict[str, ReportFigure]]:
    """Everything `avservo reproduce` needs: run the maps into out/maps/, draw their figures into out/figures/,
    and return (numbers for metrics.json, {stem: avservo.report.Figure} for the report)."""
    from avservo.output import figfiles

    mp = MapPlan.quick_plan() if quick else MapPlan()
    maps = run_maps(cfg, mp, Path(out), workers)
    reach = reach_limit_scale(cfg, res_main)
    an = analyse(maps, cfg, mp, reach)
    extra = () if fmt in ("png", "svg") else (fmt,)  # every figure is a 300 dpi PNG and an SVG
    figs = {stem: figfiles.report_figure(fig, out, stem, FIG_CAPTIONS.get(stem, stem), extra)
            for stem, fig in figures(maps, cfg, reach).items()}
    return an, figs
