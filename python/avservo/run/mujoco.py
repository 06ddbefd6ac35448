"""The `avservo mujoco` tool: the paper's controller on the arm in MuJoCo, compared with the same
controller on avservo's own plant; with ``--render`` also on rendered camera frames (marker
detection), with a video of the camera view and a side view.

`Mujoco` fills in the steps of the command skeleton (`avservo.output.skeleton`); the
command line (`avservo.cli.mujoco`) builds it. This module imports without MuJoCo installed:
[`avservo.mujoco`][avservo.mujoco] is imported when the command loads. Every sentence of the report is computed
from the runs.
"""
# long: the steps of three runs, their figures, the camera video and the report of one command
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Callable, Optional, TypedDict

from avservo.output.errors import UsageError, one_line
from avservo.output.progress import progress_run
from avservo.output.skeleton import Command, config_from_args, save_figures

DEFAULT_OUT = "avservo-mujoco"
RENDER_DEFAULT_S = 10.0
VIDEO_FPS = 25.0
TASKS = ("tracking", "setpoint")
FIG_CAPTIONS = {
    "mujoco_vs_avservo": "MuJoCo against avservo's own plant, same controller and exact camera: |q difference| and "
                         "|e_c difference| (log scale)",
    "tracking": "|e_c| of every run (log scale)",
    "detection": "marker detection error per rendered frame (detected minus the analytic projection (1)-(2)) and "
                 "its distribution",
}

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.figure import Figure as MplFigure
    from numpy.typing import NDArray
    from rich.console import Console

    from avservo.api import Result
    from avservo.config import Config
    from avservo.mujoco import MujocoArm, RenderedArm
    from avservo.output.document import Doc, FileEntry, Figure


class _Run(TypedDict):
    """One run of the command, as `_progress_run()` returns it."""

    res: Optional[Result]  # the result, or the partial one of a stopped run
    failed: Optional[str]  # why it stopped early; None: completed
    t_fail: float
    wall_s: float


_Frames = dict[str, "NDArray[np.float64]"]


def _res(r: _Run) -> Result:
    """The run's result, which `_run()` has checked every run to have."""
    res = r["res"]
    assert res is not None
    return res


class Mujoco(Command):
    """`avservo mujoco`: the steps of the command skeleton for the runs on avservo's plant and on MuJoCo."""

    name = "mujoco"
    report_title = "avservo mujoco report"

    AM: ModuleType  # avservo.mujoco, imported by load
    T: float
    runs: dict[str, _Run]
    mj: MujocoArm
    rp: Optional[RenderedArm]
    frames: Optional[_Frames]
    plant_info: dict[str, Any]
    met: dict[str, Any]
    figs: dict[str, Figure]
    fig_failed: dict[str, str]

    def load(self) -> tuple[Config, str, str]:
        """avservo.mujoco (a UsageError naming the extra if it is missing), then the config (`_config()`)."""
        try:
            from avservo import mujoco as AM
        except ImportError as e:
            raise UsageError(f"avservo[mujoco] is not installed ({one_line(e)}); pip install 'avservo[mujoco]' or run "
                             "scripts/setup") from None
        self.AM = AM
        return _config(self.args)

    def run(self) -> Optional[int]:
        """The runs on avservo's plant, on MuJoCo and (--render) on rendered frames, each under a progress bar;
        exit status 1 (nothing written) if one left no output sample."""
        import avservo

        args, cfg, console, AM = self.args, self.cfg, self.console, self.AM
        T = self.T = float(cfg.solver.duration)
        W, H = args.resolution
        runs: dict[str, _Run] = {}
        runs["avservo"] = _progress_run(console, "avservo plant", T, lambda pg: avservo.simulate(cfg, progress=pg))
        mj = self.mj = AM.MujocoArm(cfg, timestep=args.timestep)
        runs["mujoco"] = _progress_run(console, "MuJoCo, exact camera", T,
                                       lambda pg: avservo.simulate(cfg, progress=pg, plant=mj))
        rp = self.rp = None
        if args.render:
            try:
                rp = self.rp = AM.RenderedArm(cfg, timestep=args.timestep, width=W, height=H)
            except RuntimeError as e:
                raise UsageError(one_line(e)) from None
            runs["rendered"] = _progress_run(console, f"MuJoCo, rendered {W}x{H}", T,
                                             lambda pg: avservo.simulate(cfg, progress=pg, plant=rp))
        self.runs = runs
        for k, plant in (("mujoco", mj), ("rendered", rp)):
            if plant is not None and plant.stopped is not None and (failed := runs[k]["failed"]) is not None:
                runs[k]["failed"] = failed + f" (MuJoCo plant at t = {plant.stopped[0]:.6g} s: {plant.stopped[1]})"
        for k, r in runs.items():
            if r["res"] is None or len(r["res"].t) == 0:
                print(f"avservo mujoco: error: the {k} run stopped at t = {r['t_fail']:g} s: {r['failed']}; no output "
                      "sample, nothing written", file=sys.stderr)
                return 1
        return None

    def data(self) -> None:
        """config.toml, model.xml, signals.npz, signals.csv; with --render also frames.csv."""
        import numpy as np

        import avservo
        from avservo import atomic
        from avservo import metrics as M

        args, cfg, out, AM, mj, rp, runs, files = (self.args, self.cfg, self.out, self.AM, self.mj, self.rp, self.runs,
                                                   self.files)
        W, H = args.resolution
        (out / "figures").mkdir(exist_ok=True)
        K_p = avservo.camera_matrix(cfg.camera)
        y_c0 = AM.resolved_y_c0(cfg)
        geo = AM.camera_geometry(cfg, W, H)
        self.plant_info = {
            "integrator": mj.integrator, "timestep_max_s": mj.timestep, "mujoco_version": AM.mujoco.__version__,
            "plant_calls": mj.n_calls, "mujoco_steps": mj.n_steps, "gl_backend": AM.GL_BACKEND if args.render else None,
            "resolution": [W, H] if args.render else None, "binning": list(geo.binning),
            "camera_pos_m": list(geo.pos), "camera_x_axis": list(geo.x_axis), "camera_y_axis": list(geo.y_axis)}
        frames: Optional[_Frames] = None
        if rp is not None:
            L = rp.log
            q = np.asarray(L["q"], dtype=float).reshape(-1, 2)
            frames = {"t": np.asarray(L["t"], dtype=float), "q": q,
                      "y_c_detected": np.asarray(L["y_c"], dtype=float).reshape(-1, 2),
                      "y_c_true": np.array([K_p @ AM.kinematics(cfg, qq) + y_c0 for qq in q]).reshape(-1, 2),
                      "render_s": np.asarray(L["render_s"]), "detect_s": np.asarray(L["detect_s"])}
        self.frames = frames

        header = ("# written by avservo mujoco; `avservo simulate config.toml` repeats the avservo-plant run, "
                  "`avservo mujoco --config config.toml` all of them\n" f"preset = \"{self.base}\"\n")
        atomic.write_text(out / "config.toml", header + avservo.dump_config(cfg))
        files.append(("config.toml", "the configuration run (sampled loop)"))
        atomic.write_text(out / "model.xml", mj.xml if rp is None else rp.xml)
        files.append(("model.xml", "the MJCF model MuJoCo ran (generated from the config by avservo.mujoco.mjcf)"))
        a = _res(runs["avservo"])
        sig: dict[str, Any] = {"t": np.asarray(a.t)}
        npz: dict[str, Any] = {"K_p": K_p, "y_c0": y_c0}
        for k, r in runs.items():
            res = _res(r)
            for s in ("q", "qdot", "e_c", "tau", "y_c", "y_cd", "y_c_meas"):
                npz[f"{k}_{s}"] = np.asarray(res[s])
            npz[f"{k}_t"] = np.asarray(res.t)
        n = min(len(_res(r).t) for r in runs.values())
        sig["t"] = np.asarray(a.t[:n])
        for k, r in runs.items():
            sig[f"{k}_q"] = np.asarray(_res(r).q[:n])
            sig[f"{k}_e_c"] = np.asarray(_res(r).e_c[:n])
            sig[f"{k}_tau"] = np.asarray(_res(r).tau[:n])
        sig["y_cd"] = np.asarray(a.y_cd[:n])
        if frames is not None:
            sig["rendered_y_c_meas"] = np.asarray(_res(runs["rendered"]).y_c_meas[:n])
            npz.update({f"frames_{k}": v for k, v in frames.items()})
        atomic.savez(out / "signals.npz", **npz)
        files.append(("signals.npz", "per run (avservo_, mujoco_" + (", rendered_" if frames else "") + "): t, q, qdot, "
                      "e_c, tau, y_c, y_cd, y_c_meas; K_p, y_c0"
                      + ("; frames_* (every exposure of the rendered run)" if frames else "")))
        names, data = M.flatten_columns(sig)
        atomic.write_csv(out / "signals.csv", names, data)
        files.append(("signals.csv", "t, q, e_c and tau of each run on the common output grid (and y_cd)"))
        if frames is not None:
            fn, fd = M.flatten_columns({k: frames[k] for k in ("t", "q", "y_c_detected", "y_c_true", "render_s",
                                                              "detect_s")})
            atomic.write_csv(out / "frames.csv", fn, fd)
            files.append(("frames.csv", "every exposure of the rendered run: t, q, detected and true y_c [px] (NaN: "
                          "marker not seen), render and detection times [s]"))

    def metrics(self) -> None:
        """The runs' statistics, MuJoCo against avservo's plant, and the rendered loop's verdict (`_metrics()`)."""
        self.met = _metrics(self.cfg, self.runs, self.T, self.plant_info, self.frames)

    def figures(self) -> None:
        """The figures, and with --render the last camera view and the video; the files the report lists."""
        runs, frames, met, rp, files = self.runs, self.frames, self.met, self.rp, self.files
        self.fig_failed = {}
        builders: dict[str, Callable[[], MplFigure]] = {"mujoco_vs_avservo": lambda: _fig_cross(runs),
                                                        "tracking": lambda: _fig_tracking(runs, met)}
        if frames is not None:
            builders["detection"] = lambda: _fig_detection(frames)
        self.figs = save_figures(self.name, self.out, self.args.format, builders, FIG_CAPTIONS, files, self.fig_failed)
        video = None
        if rp is not None:
            try:
                video = _camera_media(self.out, rp, _res(runs["rendered"]), self.cfg, self.args.video, files, self.figs)
            except Exception as e:  # noqa: BLE001 - a video must not cost the run's other files
                self.fig_failed["video"] = one_line(e)
                print(f"avservo mujoco: warning: video not written: {self.fig_failed['video']}", file=sys.stderr)
            rp.close()
        met["video"] = video
        met["figures"] = {"written": sorted(self.figs), "failed": self.fig_failed}
        files.append(("metrics.json", "every number of the report"))
        files += [("report.md", "this report"), ("report.html", "this report, self-contained (figures embedded)"),
                  ("manifest.json", "every file of this output with its size and SHA-256, written last")]

    def report(self) -> Doc:
        """The report of the runs (`_report()`)."""
        return _report(self.cfg, self.command_line, self.source, self.met, self.figs, self.fig_failed, self.files,
                       self.args)

    def metrics_json(self, wall_total: float) -> dict[str, Any]:
        """Every number of the report, with the total wall time."""
        self.met["wall_time_s"] = wall_total
        return self.met

    def summary(self) -> int:
        """The console table; exit status 1 if a run stopped early, else 0."""
        _print_summary(self.console, self.met, self.shown)
        runs = self.runs
        stopped = [k for k, r in runs.items() if r["failed"] is not None]
        if stopped:
            k = stopped[0]
            print(f"avservo mujoco: error: the {k} run stopped early at t = {runs[k]['t_fail']:.6g} s of {self.T:g} s: "
                  f"{' '.join(str(runs[k]['failed']).split())}; partial results written to {self.shown}/",
                  file=sys.stderr)
            return 1
        return 0


# ---------------------------------------------------------------- config

def r_at_zero(cfg: Config) -> tuple[float, float]:
    """The reference r(0) of the config's reference signal."""
    ref = cfg.reference
    k = ref.kind
    if ref.kind == "paper":
        return (ref.c2 + ref.c1 * math.sin(0.0) + ref.c4 * math.sin(0.0),
                ref.c3 + ref.c1 * math.sin(ref.c5) + ref.c4 * math.sin(ref.c5))
    if ref.kind == "constant":
        return float(ref.value[0]), float(ref.value[1])
    if ref.kind == "sinusoids":
        r0 = [float(ref.offset[i] + sum(tm.amplitude[i] * math.sin(tm.phase[i]) for tm in ref.terms)) for i in range(2)]
        return r0[0], r0[1]
    if ref.kind == "sampled":
        return float(ref.values[0][0]), float(ref.values[0][1])
    raise UsageError(f"reference.kind = {k!r}: no setpoint defined for it")


def _config(args: argparse.Namespace) -> tuple[Config, str, str]:
    import avservo

    duration = args.duration
    cfg, source, base = config_from_args(argparse.Namespace(config=args.config, preset=args.preset, duration=duration))
    over: dict[str, Any] = {"sampling": {"mode": "sampled"}}
    if args.render and duration is None and cfg.solver.duration > RENDER_DEFAULT_S:
        over["solver"] = {"duration": RENDER_DEFAULT_S}
        source += f", duration {RENDER_DEFAULT_S:g} s (--render default)"
    if args.task == "setpoint":
        r0 = r_at_zero(cfg)
        over["reference"] = {"kind": "constant", "value": r0}
        source += f", `--task setpoint` (reference held at r(0) = ({r0[0]:.6g}, {r0[1]:.6g}) px)"
    try:
        cfg = avservo.with_overrides(cfg, over)
    except ValueError as e:
        raise UsageError(one_line(e)) from None
    return cfg, source, base


# ---------------------------------------------------------------- runs

def _progress_run(console: Console, label: str, T: float,
                  fn: Callable[[Callable[[float], object]], Result]) -> _Run:
    """One run of the command under a progress bar (avservo.output.progress); a bad value is a UsageError."""
    t0 = time.perf_counter()
    try:
        res, failed, t_fail = progress_run(console, label, fn, title=label, description=f"{T:g} s")
    except ValueError as e:
        raise UsageError(one_line(e)) from None
    return {"res": res, "failed": failed, "t_fail": t_fail, "wall_s": time.perf_counter() - t0}


def _rms(x: NDArray[np.float64]) -> float:
    """rms of a signal, of its row norms for a 2-D one (avservo.metrics.rms)."""
    import numpy as np

    from avservo.metrics import rms
    x = np.asarray(x, dtype=float)
    return rms(np.sqrt(np.sum(x * x, axis=1)) if x.ndim == 2 else x)


def _run_info(r: _Run, T: float) -> dict[str, Any]:
    res = r["res"]
    n = 0 if res is None else len(res.t)
    return {"completed": r["failed"] is None, "stopped_reason": r["failed"],
            "stopped_at_s": None if r["failed"] is None else r["t_fail"], "n_samples": n,
            "t_end_s": float(res.t[-1]) if res is not None and n else None, "wall_s": r["wall_s"],
            "wall_per_simulated_s": r["wall_s"] / T,
            "events": [(e.t, e.kind, e.value) for e in (res.events if res is not None and n else [])]}


def _windows(t: np.ndarray, e: np.ndarray, T: float) -> tuple[float, list[dict[str, float]]]:
    import numpy as np

    from avservo import metrics as M
    W = 10.0 if T >= 50 else max(min(T / 5.0, 10.0), 0.2)
    return W, M.window_stats(np.asarray(t), M.err_norm(e), W)


def _metrics(cfg: Config, runs: dict[str, _Run], T: float, plant_info: dict[str, Any],
             frames: Optional[_Frames]) -> dict[str, Any]:
    import numpy as np

    from avservo import metrics as M
    out: dict[str, Any] = {"duration_s": T, "plant": plant_info,
                           "runs": {k: _run_info(r, T) for k, r in runs.items()}}
    a, b = runs["avservo"]["res"], runs["mujoco"]["res"]
    W = None
    for k, r in runs.items():
        res = r["res"]
        if res is None or len(res.t) < 2:
            continue
        W, ws = _windows(res.t, res.e_c, T)
        e = M.err_norm(res.e_c)
        out["runs"][k].update({"window_s": W, "windows": ws, "rms_e_c_first_px": ws[0]["rms"],
                               "rms_e_c_last_px": ws[-1]["rms"], "max_e_c_px": float(np.max(e)),
                               "final_e_c_px": float(e[-1])})
    n = min(len(a.t), len(b.t)) if a is not None and b is not None else 0
    if a is not None and b is not None and n:
        dq = np.abs(a.q[:n] - b.q[:n])
        de = np.abs(a.e_c[:n] - b.e_c[:n])
        dt = np.abs(a.tau[:n] - b.tau[:n])
        i = int(np.argmax(dq.max(axis=1)))
        out["cross"] = {"n_samples": n, "t_end_s": float(a.t[n - 1]), "max_abs_dq_rad": float(dq.max()),
                        "max_abs_dq_at_s": float(a.t[i]), "max_abs_de_c_px": float(de.max()),
                        "max_abs_dtau_Nm": float(dt.max()), "max_abs_q_rad": float(np.abs(a.q[:n]).max()),
                        "events_equal": out["runs"]["avservo"]["events"] == out["runs"]["mujoco"]["events"]}
    if frames is not None:
        det = frames["y_c_detected"] - frames["y_c_true"]
        ok = np.all(np.isfinite(det), axis=1)
        nrm = np.sqrt(np.sum(det[ok] ** 2, axis=1))
        fr = {"exposed": int(len(det)), "detected": int(ok.sum()), "lost": int((~ok).sum()),
              "first_lost_s": float(frames["t"][~ok][0]) if (~ok).any() else None}
        if ok.any():
            fr.update({"error_mean_px": det[ok].mean(axis=0).tolist(), "error_std_px": det[ok].std(axis=0).tolist(),
                       "error_rms_px": float(np.sqrt(np.mean(nrm ** 2))), "error_p95_px": float(np.percentile(nrm, 95)),
                       "error_max_px": float(nrm.max())})
        fr["render_ms_mean"] = 1e3 * float(np.mean(frames["render_s"])) if len(det) else None
        fr["detect_ms_mean"] = 1e3 * float(np.mean(frames["detect_s"])) if len(det) else None
        fr["render_s_total"] = float(np.sum(frames["render_s"]) + np.sum(frames["detect_s"]))
        out["frames"] = fr
        c = runs["rendered"]["res"]
        m = min(len(b.t), len(c.t)) if c is not None and b is not None else 0
        if m >= 2 and W is not None and b is not None and c is not None:
            t = np.asarray(c.t[:m])
            last = t >= t[-1] - W + 1e-9
            d = c.e_c[:m] - b.e_c[:m]
            out["rendered_vs_exact"] = {"window_s": W, "rms_diff_last_px": _rms(d[last]), "max_diff_px": float(np.max(np.sqrt(np.sum(d * d, axis=1)))),
                                        "rms_rendered_last_px": _rms(c.e_c[:m][last]),
                                        "rms_exact_last_px": _rms(b.e_c[:m][last])}
            out["verdict"] = _verdict(out)
    return out


def _verdict(met: dict[str, Any]) -> dict[str, bool]:
    """Three findings about the rendered loop, over the last window:
    - converged: its rms |e_c| is below a tenth of the first window's;
    - at_detector_noise: its rms |e_c| is at most twice the detector's rms error;
    - follows_exact: it differs from the same loop with the exact camera (1)-(2) by at most twice
      the detector's rms error, and its rms |e_c| is at most the exact-camera loop's plus that.
    "Converged to the detector's noise level" is converged and at_detector_noise, no frame lost."""
    rv, fr = met["rendered_vs_exact"], met["frames"]
    rr = met["runs"]["rendered"]
    det = fr.get("error_rms_px", math.nan)
    conv = bool(rr["completed"]) and rr["rms_e_c_last_px"] < 0.1 * rr["rms_e_c_first_px"]
    at_noise = rv["rms_rendered_last_px"] <= 2.0 * det
    follows = rv["rms_diff_last_px"] <= 2.0 * det and rv["rms_rendered_last_px"] <= rv["rms_exact_last_px"] + 2.0 * det
    ok = fr["lost"] == 0
    return {"converged": conv, "at_detector_noise": at_noise, "follows_exact_within_detector_noise": follows,
            "no_frame_lost": ok, "converged_to_detector_noise": bool(conv and at_noise and ok)}


def _fig_cross(runs: dict[str, _Run]) -> MplFigure:
    from avservo.output import figstyle
    from avservo.reproduce import figures
    import numpy as np
    a, b = _res(runs["avservo"]), _res(runs["mujoco"])
    n = min(len(a.t), len(b.t))
    fig: MplFigure
    fig, axs = figstyle.new_figure(1, 1, size=(7.4, 3.6))
    ax = axs[0, 0]
    t = np.asarray(a.t[:n])
    ax.semilogy(t, figures._log_floor(np.abs(a.q[:n] - b.q[:n]).max(axis=1), 1e-17), color=figstyle.c(1), label="max_i |q_i diff| [rad]")
    ax.semilogy(t, figures._log_floor(np.sqrt(np.sum((a.e_c[:n] - b.e_c[:n]) ** 2, axis=1)), 1e-17), color=figstyle.c(2),
                label="|e_c diff| [px]")
    figstyle.finish(ax, xlabel="t [s]", ylabel="difference (log)", title="MuJoCo against avservo's plant (exact camera)")
    return fig


def _fig_tracking(runs: dict[str, _Run], met: dict[str, Any]) -> MplFigure:
    from avservo.output import figstyle
    from avservo.reproduce import figures
    import numpy as np

    from avservo import metrics as M
    fig: MplFigure
    fig, axs = figstyle.new_figure(1, 1, size=(7.4, 3.8))
    ax = axs[0, 0]
    labels = {"avservo": ("avservo plant", figstyle.c(1), "-"), "mujoco": ("MuJoCo, exact camera", figstyle.c(2), "--"),
              "rendered": ("MuJoCo, rendered frames", figstyle.c(4), "-")}
    es, ts = [], []
    for k, r in runs.items():
        res = _res(r)
        lab, col, ls = labels[k]
        e = M.err_norm(res.e_c)
        ax.semilogy(res.t, figures._log_floor(e, 1e-6), color=col, ls=ls, lw=1.1, label=lab)
        es.append(e)
        ts.append(np.asarray(res.t))
    figures._log_ylim(ax, np.concatenate(es), np.concatenate(ts), decades=4.0)
    fr = met.get("frames") or {}
    if fr.get("error_rms_px"):
        ax.axhline(fr["error_rms_px"], color=figstyle.GREY, ls=":", lw=1.0, label=f"detector rms error {fr['error_rms_px']:.3g} px")
    figstyle.finish(ax, xlabel="t [s]", ylabel="$|e_c|$ [px] (log)", title="image tracking error")
    return fig


def _fig_detection(frames: _Frames) -> MplFigure:
    from avservo.output import figstyle
    import numpy as np
    det = frames["y_c_detected"] - frames["y_c_true"]
    ok = np.all(np.isfinite(det), axis=1)
    fig: MplFigure
    fig, axs = figstyle.new_figure(1, 2, size=(8.6, 3.4))
    ax = axs[0, 0]
    ax.plot(frames["t"][ok], det[ok, 0], ".", ms=2.5, color=figstyle.c(1), label="u (y_c1)")
    ax.plot(frames["t"][ok], det[ok, 1], ".", ms=2.5, color=figstyle.c(2), label="v (y_c2)")
    if (~ok).any():
        ax.plot(frames["t"][~ok], np.zeros((~ok).sum()), "x", color=figstyle.c(4), label="marker not seen")
    figstyle.finish(ax, xlabel="t [s]", ylabel="detected - true [px]", title="detection error per frame")
    ax = axs[0, 1]
    if ok.any():
        lim = max(float(np.abs(det[ok]).max()), 1e-3)
        bins = np.linspace(-lim, lim, 31)
        ax.hist(det[ok, 0], bins=bins, alpha=0.6, color=figstyle.c(1), label="u")
        ax.hist(det[ok, 1], bins=bins, alpha=0.6, color=figstyle.c(2), label="v")
    figstyle.finish(ax, xlabel="error [px]", ylabel="frames", title="distribution")
    return fig


# ---------------------------------------------------------------- camera view, side view, video

def _mark(img: NDArray[np.uint8], u: float, v: float, rgb: tuple[int, int, int], kind: str, r: int = 6) -> None:
    """Draw a cross (kind 'x') or a square outline (kind 'o') centred on pixel coordinates (u, v)."""
    import numpy as np
    h, w = img.shape[:2]
    if not (math.isfinite(u) and math.isfinite(v)):
        return
    j, i = int(round(u - 0.5)), int(round(v - 0.5))
    col = np.array(rgb, dtype=np.uint8)
    pts: tuple[tuple[int, int], ...]
    for d in range(-r, r + 1):
        if kind == "x":
            pts = ((i, j + d), (i + d, j))
        else:
            pts = ((i - r, j + d), (i + r, j + d), (i + d, j - r), (i + d, j + r))
        for (ii, jj) in pts:
            if 0 <= ii < h and 0 <= jj < w:
                img[ii, jj] = col


def _composite(rp: RenderedArm, res: Result, k: int,
               trail: int = 0) -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.uint8]]:
    """Camera view (desired point green cross, detected point blue square, desired path dots) beside the side view."""
    import numpy as np

    from avservo import mujoco as AM
    d = rp.data
    d.qpos[:] = res.q[k]
    d.qvel[:] = res.qdot[k]
    AM.mujoco.mj_kinematics(rp.model, d)
    cam = rp.views.render(d, "camera").copy()
    b1, b2 = rp.geometry.binning
    for kk in range(max(0, k - trail), k, 4):
        yd = res.y_cd[kk]
        _mark(cam, yd[0] / b1, yd[1] / b2, (60, 170, 60), "x", r=0)
    yd, ym = res.y_cd[k], res.y_c_meas[k]
    sz = max(3, round(cam.shape[1] / 53))  # overlay size grows with the resolution (6 px at 320 wide)
    _mark(cam, yd[0] / b1, yd[1] / b2, (0, 200, 0), "x", r=sz)
    _mark(cam, ym[0] / b1, ym[1] / b2, (30, 60, 255), "o", r=sz - 1)
    side = rp.views.render(d, "side").copy()
    return np.concatenate([cam, side], axis=1), cam, side


def _camera_media(out: Path, rp: RenderedArm, res: Result, cfg: Config, fmt: str, files: list[FileEntry],
                  figs: dict[str, Figure]) -> Optional[dict[str, Any]]:
    import numpy as np

    from avservo import atomic
    from avservo.output import document, numbers
    t = np.asarray(res.t)
    k_last = len(t) - 1
    frame, cam, side = _composite(rp, res, k_last, trail=200)
    import imageio.v3 as iio
    png = iio.imwrite("<bytes>", frame, extension=".png")
    atomic.write_bytes(out / "camera_frame.png", png)
    cap = (f"t = {t[k_last]:.3g} s: the camera view ({rp.geometry.width}x{rp.geometry.height}, marker red; desired point "
           "y_cd green cross, its recent path green dots; the frame the controller used blue square) and a side view")
    figs["camera_frame"] = document.Figure("camera_frame.png", cap, png, "image/png")
    files.append(("camera_frame.png", "the last rendered camera view with overlays, beside the side view"))
    if fmt == "none":
        return None
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    step = max(1, int(round(1.0 / (VIDEO_FPS * dt))))
    fps = 1.0 / (step * dt)
    idx = list(range(0, len(t), step))
    t0 = time.perf_counter()
    h, w = frame.shape[:2]
    h2, w2 = h - h % 2, w - w % 2
    if fmt == "mp4":
        import imageio_ffmpeg  # type: ignore[import-untyped]  # ships no type hints

        def writer(p: Path) -> None:
            gen = imageio_ffmpeg.write_frames(str(p), (w2, h2), fps=fps, codec="libx264", quality=7, macro_block_size=2,
                                              output_params=["-f", "mp4"], ffmpeg_log_level="error")
            gen.send(None)
            for k in idx:
                gen.send(np.ascontiguousarray(_composite(rp, res, k, trail=100)[0][:h2, :w2]))
            gen.close()
        name = "camera.mp4"
    else:
        def writer(p: Path) -> None:
            imgs = [_composite(rp, res, k, trail=100)[0][::2, ::2] for k in idx]
            iio.imwrite(p, np.stack(imgs), extension=".gif", duration=1000.0 / fps, loop=0)
        name = "camera.gif"
    atomic.write_with(out / name, writer)
    files.append((name, f"video of the rendered run: camera view with the desired (green) and detected (blue) points, "
                  f"beside a side view; {len(idx)} frames at {fps:.3g} fps, real time"))
    return {"file": name, "frames": len(idx), "fps": fps, "wall_s": time.perf_counter() - t0}


# ---------------------------------------------------------------- report

def _report(cfg: Config, command: str, source: str, met: dict[str, Any], figs: dict[str, Figure],
            fig_failed: dict[str, str], files: list[FileEntry], args: argparse.Namespace) -> Doc:
    from avservo.output import numbers
    from avservo.output import document
    g: Callable[[Any], str] = numbers.g
    d: Doc = document.Doc()
    T = met["duration_s"]
    pl = met["plant"]
    runs = met["runs"]
    d.h(1, "avservo mujoco report")
    import avservo
    ver = avservo.__version__
    d.p(f"Generated by `{command}` with avservo {ver} and MuJoCo {pl['mujoco_version']}. Configuration: {source}, saved "
        "as `config.toml`; the MJCF model MuJoCo ran is `model.xml`.")
    v = cfg.vision
    d.p(f"The same sampled loop (controller at {g(cfg.sampling.controller_rate)} Hz, camera at {g(v.rate)} Hz, latency "
        f"{g(1e3 * v.latency)} ms, supervisor; docs/architecture.md) ran {len(runs)} times for {g(T)} s: on avservo's own "
        "plant (Dopri5), on the arm in MuJoCo with the exact camera (1)-(2)"
        + (", and on MuJoCo with camera frames rendered offscreen and the marker detected in the pixels" if "rendered" in runs
           else "") + f". MuJoCo integrated with {pl['integrator']} at steps of at most {g(pl['timestep_max_s'])} s, "
        f"cut to land on every event ({pl['plant_calls']} plant calls, {pl['mujoco_steps']} steps in the exact-camera run); "
        "it computes M, C and g itself from the masses, centres of mass, inertias and lengths.")

    d.h(2, "MuJoCo against avservo's plant")
    cr = met.get("cross")
    items = []
    if cr:
        items.append(f"Over {g(cr['t_end_s'])} s ({cr['n_samples']} output samples) the joint angles differ by at most "
                     f"{g(cr['max_abs_dq_rad'])} rad (at t = {g(cr['max_abs_dq_at_s'])} s; |q| reaches "
                     f"{g(cr['max_abs_q_rad'])} rad), e_c by at most {g(cr['max_abs_de_c_px'])} px and the torques by at "
                     f"most {g(cr['max_abs_dtau_Nm'])} N m.")
        items.append("The supervisor logged the same events on both plants." if cr["events_equal"] else
                     "The supervisor's events differ between the two plants (see metrics.json).")
    for k, lab in (("avservo", "avservo's plant"), ("mujoco", "MuJoCo, exact camera"), ("rendered", "MuJoCo, rendered frames")):
        if k not in runs:
            continue
        r = runs[k]
        if "window_s" in r:
            s = (f"{lab}: rms |e_c| {g(r['rms_e_c_first_px'])} px over the first {g(r['window_s'])} s and "
                 f"{g(r['rms_e_c_last_px'])} px over the last; peak {g(r['max_e_c_px'])} px, final {g(r['final_e_c_px'])} px")
        else:
            s = f"{lab}: too few samples for statistics"
        s += ("." if r["completed"] else f"; **stopped early** at t = {g(r['stopped_at_s'])} s: "
              f"{' '.join(str(r['stopped_reason']).split())}.")
        items.append(s)
    d.ul(items)
    if "rendered" in runs:
        _rendered_section(d, g, met, cfg)
    d.h(2, "Time")
    d.table(["run", "wall time", "per simulated second", "real-time factor"],
            [(k, f"{g(r['wall_s'])} s", f"{g(r['wall_per_simulated_s'])} s", f"{g(1.0 / r['wall_per_simulated_s'])}x")
             for k, r in runs.items()])
    fr = met.get("frames")
    if fr and fr.get("render_ms_mean") is not None:
        share = fr["render_s_total"] / max(runs["rendered"]["wall_s"], 1e-12)
        d.p(f"Rendering and detection took {g(fr['render_ms_mean'])} ms and {g(fr['detect_ms_mean'])} ms per frame "
            f"({g(100 * share)} % of the rendered run's wall time; MUJOCO_GL = {pl['gl_backend']}).")
    if figs or fig_failed:
        d.h(2, "Figures")
        for f in figs.values():
            d.fig(f)
        for k, why in fig_failed.items():
            d.p(f"`{k}` could not be written: {why}.")
    d.h(2, "Files")
    d.ul([f"`{f}`" + (f": {desc}" if desc else "") for f, desc in files])
    return d


def _rendered_section(d: Doc, g: Callable[[Any], str], met: dict[str, Any], cfg: Config) -> None:
    fr, pl = met["frames"], met["plant"]
    d.h(2, "Rendered camera")
    W, H = pl["resolution"]
    b1, b2 = pl["binning"]
    items = [f"The camera (1)-(2) is a MuJoCo pinhole at {g(abs(cfg.camera.Z))} m from the arm's plane (|Z|), image axes "
             f"at phi = {g(cfg.camera.phi)} rad, focal length f = {g(cfg.camera.f)} m on a sensor of "
             f"{g(b1 * W)}x{g(b2 * H)} paper pixels (alpha = {g(cfg.camera.alpha_1)}, {g(cfg.camera.alpha_2)} px/m), "
             f"rendered at {W}x{H} ({g(b1)}x{g(b2)} paper pixels per rendered pixel); its position in the plane realizes "
             "y_c0. The detector takes the sub-pixel centroid of the red marker's anti-aliased pixels."]
    if fr["detected"]:
        m, s = fr["error_mean_px"], fr["error_std_px"]
        items.append(f"Of {fr['exposed']} frames, {fr['detected']} showed the marker"
                     + (f" and {fr['lost']} did not (first at t = {g(fr['first_lost_s'])} s; the supervisor holds the "
                        "last good frame)" if fr["lost"] else "") +
                     f". Detected minus true y_c: mean ({g(m[0])}, {g(m[1])}) px, std ({g(s[0])}, {g(s[1])}) px, rms "
                     f"|error| {g(fr['error_rms_px'])} px, 95th percentile {g(fr['error_p95_px'])} px, max "
                     f"{g(fr['error_max_px'])} px.")
    else:
        items.append(f"None of the {fr['exposed']} frames showed the marker.")
    rv, vd = met.get("rendered_vs_exact"), met.get("verdict")
    if rv and vd:
        W_ = rv["window_s"]
        nums = (f"over the last {g(W_)} s the rendered loop's rms |e_c| is {g(rv['rms_rendered_last_px'])} px, the "
                f"exact-camera loop's {g(rv['rms_exact_last_px'])} px, and they differ by {g(rv['rms_diff_last_px'])} px "
                f"rms (at most {g(rv['max_diff_px'])} px over the run), against a detector rms error of "
                f"{g(fr.get('error_rms_px'))} px")
        rr = met["runs"]["rendered"]
        ex = met["runs"]["mujoco"]
        follows = (f" It follows the exact-camera loop to within the detector's error, so the residual is the "
                   f"controller's own (the exact-camera loop ends at {g(rv['rms_exact_last_px'])} px), not the detector's."
                   if vd["follows_exact_within_detector_noise"] else
                   " It does **not** follow the exact-camera loop to within twice the detector's error.")
        if vd["converged_to_detector_noise"]:
            items.append("**The rendered loop converged to the detector's noise level**: " + nums + "."
                         + ("" if vd["follows_exact_within_detector_noise"] else follows))
        elif vd["converged"]:
            items.append(f"**The rendered loop converged, to {g(rv['rms_rendered_last_px'])} px rms, above the detector's "
                         "noise level** (more than twice its rms error): " + nums + "." + follows)
        else:
            items.append(f"**The rendered loop did not converge within {g(met['duration_s'])} s** (its last window's rms "
                         f"|e_c| is {g(rr['rms_e_c_last_px'] / rr['rms_e_c_first_px'])} of the first's; the exact-camera "
                         f"loop's is {g(ex['rms_e_c_last_px'] / ex['rms_e_c_first_px'])}); " + nums + "." + follows)
    d.ul(items)


def _print_summary(console: Console, met: dict[str, Any], out: Path) -> None:
    from rich.table import Table

    from avservo.output.numbers import g
    tb = Table(title="avservo mujoco", show_header=True, header_style="bold")
    tb.add_column("metric")
    tb.add_column("value", justify="right")
    cr = met.get("cross")
    if cr:
        tb.add_row("max |dq| MuJoCo - avservo", f"{g(cr['max_abs_dq_rad'])} rad")
        tb.add_row("max |de_c| MuJoCo - avservo", f"{g(cr['max_abs_de_c_px'])} px")
    for k, r in met["runs"].items():
        if "rms_e_c_last_px" in r:
            tb.add_row(f"{k}: rms |e_c|, last {g(r['window_s'])} s", f"{g(r['rms_e_c_last_px'])} px")
        tb.add_row(f"{k}: wall per simulated s", f"{g(r['wall_per_simulated_s'])} s")
    fr = met.get("frames")
    if fr and fr.get("error_rms_px") is not None:
        tb.add_row("detector rms / max error", f"{g(fr['error_rms_px'])} / {g(fr['error_max_px'])} px")
        vd = met.get("verdict") or {}
        tb.add_row("converged to detector noise", g(bool(vd.get("converged_to_detector_noise"))))
        tb.add_row("follows exact camera within detector noise", g(bool(vd.get("follows_exact_within_detector_noise"))))
    console.print(tb)
    console.print(f"wrote {out}/ (report.html, report.md, metrics.json, signals.csv, signals.npz, model.xml, config.toml, "
                  "figures/" + (", frames.csv, camera_frame.png, video" if fr else "") + ")")
