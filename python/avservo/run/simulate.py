"""The `avservo simulate` tool: one run, continuous or sampled, written out with its signals, config,
metrics, figures and a report whose every sentence is computed from the run.

The loop comes from the config (`[sampling] mode = "continuous" | "sampled"`). `Simulate` fills
in the steps of the command skeleton (`avservo.output.skeleton`); the command line
(`avservo.cli.simulate`) builds it from the parsed arguments.
"""
# long: the tool's steps and its report, whose every sentence is computed from the run (sampled and continuous)
from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Optional

from avservo.output.errors import UsageError, one_line
from avservo.output.numbers import pct
from avservo.output.params import same, value_text
from avservo.output.progress import run_with_progress
from avservo.output.skeleton import Command, config_from_args, save_figures

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray
    from rich.console import Console

    from avservo.api import Result
    from avservo.config import Config
    from avservo.output.document import Doc, FileEntry
    from avservo.output.document import Figure as ReportFigure

    _Arrays = dict[str, NDArray[Any]]
    _Events = list[tuple[float, str, float]]

DEFAULT_OUT = "avservo-sim"
FIG_STEMS = ("tracking_error", "image_trajectory", "torques", "theta", "a_hat", "lyapunov")
FRAMES_STEM = "frames_events"
FRAME_KEYS = ("t_exposure", "t_delivery", "dropped", "noise", "outlier", "y_c_true", "y_c_meas")
STOP_CAUSES = ("hold_expired", "singular", "nonfinite_torque")
FIG_CAPTIONS = {
    "tracking_error": "image tracking error e_c = y_c - y_cd (whole run, after the first transient, |e_c| on a log scale)",
    "image_trajectory": "camera-plane trajectory y_c against the desired y_cd",
    "torques": "joint torques tau_1, tau_2 (the first seconds and the rest of the run)",
    "theta": "visual-servo parameters theta_1, theta_2 against the matching family theta∗",
    "a_hat": "robot parameter estimates a_hat / a",
    "lyapunov": "V_r of eq. (11)",
    FRAMES_STEM: "camera frames y_c_meas (dots) against the true y_c, measurement error, supervisor events",
}


class Simulate(Command):
    """`avservo simulate`: the steps of the command skeleton for one run of one config."""

    name = "simulate"
    report_title = "avservo simulate report"

    res: Result
    failed: Optional[str]
    t_fail: float
    wall_run: float
    mode: str
    T: float
    sig: _Arrays
    K_p: NDArray[np.float64]
    u_sdu: float
    frames: _Arrays
    events: _Events
    run_info: dict[str, Any]
    met: Optional[dict[str, Any]]
    bounds: Optional[dict[str, dict[str, float]]]
    a_bound: Optional[dict[str, Any]]
    samp: Optional[dict[str, Any]]
    t_reached: float
    metrics_doc: dict[str, Any]
    figs: dict[str, ReportFigure]
    fig_skipped: list[str]
    fig_failed: dict[str, str]

    def load(self) -> tuple[Config, str, str]:
        """The config file or the preset, with --duration; a directory given as the config is refused."""
        args = self.args
        if args.config is None and args.preset is None:
            raise UsageError("give a config file CONFIG.toml or --preset NAME")
        if args.config is not None:
            p = Path(args.config)
            if p.is_dir():
                hint = f" (e.g. '{p / 'config.toml'}')" if (p / "config.toml").is_file() else ""
                raise UsageError(f"config '{p}' is a directory; expected a TOML file{hint}")
        return config_from_args(argparse.Namespace(config=args.config, preset=args.preset, duration=args.duration))

    def run(self) -> Optional[int]:
        """The run under a progress bar; exit status 1 (nothing written) if it left no output sample."""
        cfg = self.cfg
        self.mode = str(cfg.sampling.mode)
        T = self.T = float(cfg.solver.duration)
        t0 = time.perf_counter()
        try:
            res, self.failed, self.t_fail = run_with_progress(self.console, cfg, f"{T:g} s ({self.mode})")
        except ValueError as e:  # ConfigError the core raises at run time
            raise UsageError(one_line(e)) from None
        self.wall_run = time.perf_counter() - t0
        if res is None or len(res.t) == 0:
            print(f"avservo simulate: error: the run stopped at t = {self.t_fail:g} s of {T:g} s: {_flat(self.failed)}; "
                  "no output sample, nothing written", file=sys.stderr)
            return 1
        self.res = res
        return None

    def data(self) -> None:
        """config.toml, signals.npz, signals.csv; in sampled mode also frames.csv and events.csv."""
        import numpy as np

        import avservo
        from avservo import atomic
        from avservo import metrics as M

        out, res, cfg, files = self.out, self.res, self.cfg, self.files
        sig = self.sig = {"t": np.asarray(res.t, dtype=float), **{k: np.asarray(v) for k, v in res.signals.items()}}
        K_p = self.K_p = np.asarray(res.K_p, dtype=float)
        sd = avservo.sdu(K_p)
        self.u_sdu = float(np.asarray(sd.U)[0, 1])
        sampled = self.mode == "sampled"
        frames = self.frames = ({k: np.asarray(res.frames[k]) for k in FRAME_KEYS if k in (res.frames or {})}
                                if sampled else {})
        events = self.events = [(float(e[0]), str(e[1]), float(e[2])) for e in (res.events or [])] if sampled else []

        header = (f"# written by avservo simulate; `avservo simulate config.toml --out DIR` repeats this run exactly\n"
                  f"preset = \"{self.base}\"\n")
        atomic.write_text(out / "config.toml", header + avservo.dump_config(cfg))
        files.append(("config.toml", "the configuration used; `avservo simulate config.toml --out DIR` repeats the run"))
        extra = {"K_p": K_p, "y_c0": np.asarray(res.y_c0, dtype=float), "sgn_d": np.asarray(res.sgn_d, dtype=float),
                 "a": np.asarray(res.a, dtype=float), "sdu_U": np.asarray(sd.U, dtype=float)}
        if sampled:
            extra.update({f"frames_{k}": v for k, v in frames.items()})
            extra["events_t"] = np.array([e[0] for e in events], dtype=float)
            extra["events_kind"] = np.array([e[1] for e in events], dtype=str) if events else np.zeros(0, dtype="<U1")
            extra["events_value"] = np.array([e[2] for e in events], dtype=float)
        atomic.savez(out / "signals.npz", **sig, **extra)
        files.append(("signals.npz", "all signals and t (numpy), plus K_p, y_c0, sgn_d, a, sdu_U"
                      + ("; frames_* (one row per exposure) and events_t, events_kind, events_value" if sampled else "")))
        names, data = M.flatten_columns(sig)
        atomic.write_csv(out / "signals.csv", names, data)
        files.append(("signals.csv", "the same signals as CSV, one column per component"))
        if sampled:
            fnames, fdata = _frames_columns(frames)
            atomic.write_csv(out / "frames.csv", fnames, fdata)
            files.append(("frames.csv", "one row per camera exposure: times, dropped (0/1), noise, outlier offset, true "
                          "and measured image point"))
            atomic.write_text(out / "events.csv", _events_csv(events))
            files.append(("events.csv", "supervisor events: t [s], kind, value (frames or ticks missed, |sin q2|; nan: none)"))

    def metrics(self) -> None:
        """The run's metrics, bounds and, in sampled mode, the frames, events and safe stop."""
        import numpy as np

        res, cfg, sig, failed, t_fail = self.res, self.cfg, self.sig, self.failed, self.t_fail
        n = int(sig["t"].size)
        t_end = float(sig["t"][-1])
        run_info = self.run_info = {
            "mode": self.mode, "completed": failed is None, "stopped_reason": failed,
            "stopped_at_s": None if failed is None else t_fail, "duration_s": self.T, "t_end_s": t_end,
            "n_samples": n, "config_source": self.source, "preset_base": self.base}
        self.met = self.bounds = self.a_bound = None
        if n >= 2:
            self.met, self.bounds, self.a_bound = _summary(sig, self.K_p, self.u_sdu, np.asarray(res.a),
                                                           np.asarray(cfg.control.Gamma))
            run_info["controller_signals_from_s"] = self.met.get("controller_signals_from_s", float(sig["t"][0]))
        # the simulation reached t_fail >= the last output sample when it stopped early; frames and events run to it
        # (a finished run with a non-finite signal is reported at that signal's first time: the run reached t_end)
        t_reached = self.t_reached = max(t_fail, t_end) if (failed is not None and math.isfinite(t_fail)) else t_end
        run_info["t_reached_s"] = t_reached
        self.samp = _sampled_metrics(cfg, res, self.frames, self.events, t_reached) if self.mode == "sampled" else None
        self.metrics_doc = {"run": run_info, "main": self.met, "bounds": self.bounds, "a_tilde_bound": self.a_bound,
                            "sampled": self.samp, "stats": dict(res.stats), "K_p": self.K_p.tolist(),
                            "y_c0": np.asarray(res.y_c0).tolist(), "sgn_d": np.asarray(res.sgn_d).tolist(),
                            "simulation_time_s": self.wall_run}

    def figures(self) -> None:
        """The figures of the run (none with --no-figures or fewer than two samples); the files the report lists."""
        self.figs, self.fig_skipped, self.fig_failed = {}, [], {}
        if int(self.sig["t"].size) >= 2 and not self.args.no_figures:
            assert self.met is not None  # set by the metrics step when n >= 2
            self.figs = self._figures(self.met.get("controller_signals_from_s") is not None)
        self.metrics_doc["figures"] = {"written": sorted(self.figs), "skipped_controller_never_ran": self.fig_skipped,
                                       "failed": self.fig_failed}
        self.files.append(("metrics.json", "every number of the report"))
        self.files += [("report.md", "this report"), ("report.html", "this report, self-contained (figures embedded)"),
                       ("manifest.json", "every file of this output with its size and SHA-256, written last")]

    def _figures(self, controller_ran: bool) -> dict[str, ReportFigure]:
        import numpy as np

        from avservo.reproduce import figures

        sig, K_p, res, frames, cfg = self.sig, self.K_p, self.res, self.frames, self.cfg
        (self.out / "figures").mkdir(exist_ok=True)
        builders: dict[str, Callable[[], Any]] = {
            "tracking_error": lambda: figures.fig_tracking_error(sig),
            "image_trajectory": lambda: figures.fig_image_trajectory(sig),
            "torques": lambda: figures.fig_torques(sig),
        }
        if controller_ran:  # theta, a_hat and V_r are NaN until the controller's first step (sampled mode)
            builders.update({
                "theta": lambda: figures.fig_theta(sig, K_p, self.u_sdu),
                "a_hat": lambda: figures.fig_a_hat(sig, np.asarray(res.a)),
                "lyapunov": lambda: figures.fig_lyapunov(sig),
            })
        else:
            self.fig_skipped.extend(("theta", "a_hat", "lyapunov"))
        if frames:
            stopped_at = self.t_fail if self.failed is not None else None
            builders[FRAMES_STEM] = lambda: figures.fig_frames_events(
                sig, frames, self.events, latency=float(cfg.vision.latency), t_end=self.t_reached, stopped_at=stopped_at)
        return save_figures(self.name, self.out, self.args.format, builders, FIG_CAPTIONS, self.files, self.fig_failed)

    def report(self) -> Doc:
        """The report of the run (`_report()`)."""
        import avservo

        return _report(cfg=self.cfg, command=self.command_line, version=avservo.__version__, source=self.source,
                       run=self.run_info, met=self.met, bounds=self.bounds, a_bound=self.a_bound, samp=self.samp,
                       stats=dict(self.res.stats), wall=self.wall_run, figs=self.figs, fig_skipped=self.fig_skipped,
                       fig_failed=self.fig_failed, files=self.files, changed=_changed(self.cfg, self.base),
                       base=self.base, out=self.out)

    def metrics_json(self, wall_total: float) -> dict[str, Any]:
        """Every number of the report, with the command time (the whole command so far: the run, figures, files)."""
        self.metrics_doc["command_time_s"] = wall_total
        return self.metrics_doc

    def summary(self) -> int:
        """The console table; exit status 1 if the run stopped early (a warning after a safe stop), else 0."""
        run_info, samp, shown = self.run_info, self.samp, self.shown
        _print_summary(self.console, run_info, self.met, samp, shown, (self.wall_run, time.perf_counter() - self.t_start),
                       bool(self.figs))
        if self.failed is not None:
            print(f"avservo simulate: error: {_stopped(run_info)}; "
                  f"{'partial ' if run_info['t_end_s'] <= self.t_fail else ''}result "
                  f"({_n(run_info['n_samples'], 'output sample')}) written to {shown}/", file=sys.stderr)
            return 1
        if samp and samp["safe_stop"]["happened"]:
            ss = samp["safe_stop"]
            print(f"avservo simulate: warning: the supervisor made a safe stop at t = {ss['t_s']:.6g} s "
                  f"(cause: {ss['cause'] or 'unknown'}); results written to {shown}/", file=sys.stderr)
        return 0


def _n(k: int, noun: str) -> str:
    return f"{k} {noun}" + ("" if k == 1 else "s")


def _flat(s: Optional[str]) -> str:
    return " ".join(str(s).split()) if s else "unknown reason"


def _stopped(run: Mapping[str, Any]) -> str:
    """How a run that did not complete ended: stopped early at t, or (a non-finite signal found after the
    integration, which the core reports at the signal's first non-finite time) reached its end with it."""
    from avservo.output.numbers import g
    t, end, T, why = run["stopped_at_s"], run["t_end_s"], run["duration_s"], _flat(run["stopped_reason"])
    if end > t:
        return f"the run reached t = {g(end)} s of {g(T)} s, but {why.replace(' (', f' from t = {g(t)} s on (', 1)}"
    return f"the run stopped early at t = {g(t)} s of {g(T)} s: {why}"


# ---------------------------------------------------------------- data helpers

def _summary(sig: _Arrays, K_p: NDArray[np.float64], u_sdu: float, a: NDArray[Any], Gamma: NDArray[Any]
             ) -> tuple[dict[str, Any], dict[str, dict[str, float]], Optional[dict[str, Any]]]:
    """M.summarize, M.signal_bounds and M.a_tilde_bound of the run, as `avservo reproduce` computes them.

    In sampled mode the controller's signals (r, v, sigma, theta, a_hat, V_r, x_r, omega_f, y_c_meas) are NaN
    before its first step with a frame (docs/architecture.md). The statistics of those signals are taken from
    the first output row where they are defined ("controller_signals_from_s"; None: never); e_c, y_c, q and
    tau are finite throughout and use every row.
    """
    import numpy as np

    from avservo import metrics as M
    t = sig["t"]
    t_end = float(t[-1])
    window = min(10.0, 0.5 * t_end) if t_end < 20.0 else 10.0
    met = M.summarize(sig, K_p=K_p, u_sdu=u_sdu, window=window)
    bounds = M.signal_bounds({k: v for k, v in sig.items() if k != "y_c_meas"}, window)
    fin = np.isfinite(np.asarray(sig["V_r"], dtype=float))
    if not fin.any():
        met["controller_signals_from_s"] = None
        return met, bounds, None
    i0 = int(np.argmax(fin))
    met["controller_signals_from_s"] = float(t[i0])
    later = {k: np.asarray(v)[i0:] for k, v in sig.items()}
    if i0 > 0:
        met["V_r"] = M.lyapunov_stats(later["t"], later["V_r"])
        met["peak_v_m_s2"] = M.peak_abs(later["v"])
        if later["t"].size >= 1:
            w = min(window, float(later["t"][-1] - later["t"][0])) or window
            lb = M.signal_bounds({k: v for k, v in later.items() if k != "y_c_meas"}, w)
            for k, v in bounds.items():
                if not (math.isfinite(v["sup"]) and math.isfinite(v["sup_last"])):
                    bounds[k] = {"sup": lb[k]["sup"], "sup_last": v["sup_last"] if math.isfinite(v["sup_last"])
                                 else lb[k]["sup_last"]}
    a_bound = M.a_tilde_bound(later["a_hat"], a, Gamma, float(later["V_r"][0]))
    return met, bounds, a_bound


def _frames_columns(frames: _Arrays) -> tuple[list[str], NDArray[Any]]:
    import numpy as np

    from avservo import metrics as M
    cols = {k: np.asarray(v, dtype=float) for k, v in frames.items()}
    if not cols:
        return list(FRAME_KEYS), np.zeros((0, len(FRAME_KEYS)))
    return M.flatten_columns(cols)


def _events_csv(events: _Events) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", "kind", "value"])
    for t, k, v in events:
        w.writerow([f"{t:.17g}", k, f"{v:.17g}"])
    return buf.getvalue()


def _runs(mask: Iterable[object]) -> int:
    """Longest run of True in a boolean sequence."""
    best = cur = 0
    for x in mask:
        cur = cur + 1 if x else 0
        best = max(best, cur)
    return best


def _sampled_metrics(cfg: Config, res: Result, frames: _Arrays, events: _Events, t_end: float) -> dict[str, Any]:
    import numpy as np

    from avservo.reproduce import figures
    te = np.asarray(frames.get("t_exposure", []), dtype=float)
    td = np.asarray(frames.get("t_delivery", []), dtype=float)
    dropped = np.asarray(frames.get("dropped", np.zeros(te.size, bool)), dtype=bool)
    meas = np.asarray(frames.get("y_c_meas", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
    true = np.asarray(frames.get("y_c_true", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
    outl = np.any(np.asarray(frames.get("outlier", np.zeros((0, 2))), dtype=float).reshape(-1, 2) != 0.0, axis=1)
    eps = 1e-12 * max(1.0, abs(t_end))
    arrived = td <= t_end + eps
    good = (~dropped) & arrived
    err = np.sqrt(np.sum((meas - true) ** 2, axis=1))
    err_good = err[good & np.isfinite(err)]
    gd = np.sort(td[good])
    gaps = np.diff(np.concatenate([[0.0], gd, [t_end]])) if gd.size else np.array([t_end])
    by_kind = dict(sorted(Counter(k for _, k, _ in events).items()))
    first: dict[str, float] = {}
    for t, k, _ in events:
        first.setdefault(k, t)
    stop_i = next((i for i, e in enumerate(events) if e[1] == "safe_stop"), None)
    cause = None
    if stop_i is not None:
        ts = events[stop_i][0]
        prior = [e for e in events[:stop_i] if e[1] in STOP_CAUSES and abs(e[0] - ts) <= 1e-9]
        cause = prior[-1][1] if prior else None
    cause_value = None
    if stop_i is not None and cause is not None:
        cause_value = next(e[2] for e in reversed(events[:stop_i]) if e[1] == cause)
    sat = figures.saturation_intervals(events, t_end)
    n_exp = int(te.size)
    v = cfg.vision
    return {
        "controller_rate_hz": float(cfg.sampling.controller_rate), "vision_rate_hz": float(v.rate),
        "latency_s": float(v.latency), "vs_update": str(cfg.sampling.vs_update), "seed": int(cfg.sampling.seed),
        "ticks": int(res.ticks),
        "frames": {
            "exposed": n_exp, "dropped": int(dropped.sum()),
            "drop_fraction": (float(dropped.sum()) / n_exp) if n_exp else None,
            "delivered": int(good.sum()), "in_flight_at_end": int(((~dropped) & ~arrived).sum()),
            "outliers": int((outl & ~dropped).sum()),
            "max_consecutive_dropped": _runs(dropped.tolist()),
            "first_delivery_s": float(gd[0]) if gd.size else None,
            "longest_gap_s": float(gaps.max()) if gaps.size else None,
            "meas_error_rms_px": float(np.sqrt(np.mean(err_good ** 2))) if err_good.size else None,
            "meas_error_max_px": float(err_good.max()) if err_good.size else None,
        },
        "events": {"total": len(events), "by_kind": by_kind, "first_s_by_kind": first},
        "safe_stop": {"happened": stop_i is not None, "t_s": events[stop_i][0] if stop_i is not None else None,
                      "cause": cause, "cause_value": cause_value},
        "saturation": {"intervals": len(sat), "time_s": float(sum(b - a for a, b in sat)),
                       "first_s": sat[0][0] if sat else None},
    }


def _changed(cfg: Config, base_name: str) -> list[tuple[str, Any, Any]]:
    """(field, value used, preset value) for every value that differs from the base preset."""
    import avservo
    from avservo.config import flatten
    try:
        base = flatten(avservo.preset(base_name))
    except Exception:  # noqa: BLE001
        return []
    used = flatten(cfg)
    return [(k, v, base.get(k)) for k, v in used.items() if not same(v, base.get(k))]




# ---------------------------------------------------------------- report

def _loop_sentence(g: Callable[..., str], cfg: Config, stats: dict[str, Any], samp: Optional[dict[str, Any]], T: float,
                   wall: float) -> str:
    sv = cfg.solver
    integ = (f"{sv.method} (rtol {g(sv.rtol)}, atol {g(sv.atol)})" if sv.method != "rk4" else
             f"{sv.method} (dt = {g(sv.dt)} s)")
    if samp is None:
        return (f"Continuous loop (`sampling.mode = \"continuous\"`): the closed loop is one ODE, integrated with "
                f"{integ}; {g(T)} s requested, {g(stats.get('n_accepted'))} steps, {g(stats.get('n_rhs'))} "
                f"right-hand-side evaluations, {g(wall)} s simulation time (the integration alone; the command's "
                f"time, figures and files included, is in metrics.json).")
    v, en, ac, su = cfg.vision, cfg.encoder, cfg.actuator, cfg.supervisor
    cam = [f"{g(v.rate)} Hz", f"latency {g(1e3 * v.latency)} ms"]
    cam.append(f"noise std {g(v.noise_std)} px" if v.noise_std > 0 else "no noise")
    if v.drop_rate > 0:
        cam.append(f"drop rate {g(v.drop_rate)} ({v.drop_model}"
                   + (f", mean burst {g(v.burst_length)} frames)" if v.drop_model == "gilbert" else ")"))
    else:
        cam.append("no drops")
    cam.append(f"outlier rate {g(v.outlier_rate)} (std {g(v.outlier_std)} px)" if v.outlier_rate > 0 else "no outliers")
    cam.append(f"quantized to {g(v.quantization)} px" if v.quantization > 0 else "not quantized")
    enc = ("exact joint angles" if en.counts_per_rev == 0 else f"{en.counts_per_rev} counts/rev")
    enc += (", exact velocity" if en.velocity == "exact" else
            ", velocity by difference" + (f" low-passed at {g(en.velocity_cutoff)} Hz" if en.velocity_cutoff > 0 else ""))
    act = []
    act.append(f"|tau| <= {g(list(ac.tau_max))} N m" if ac.tau_max is not None else "no saturation")
    act.append(f"rate <= {g(list(ac.tau_rate_max))} N m/s" if ac.tau_rate_max is not None else "no rate limit")
    if cfg.sampling.plant_rk4_step > 0:
        integ = f"classic RK4 (steps of at most {g(cfg.sampling.plant_rk4_step)} s, `sampling.plant_rk4_step`)"
    vs = ("at every tick on the newest frame, held" if cfg.sampling.vs_update == "every_tick" else
          "only at ticks with a new frame")
    return (f"Sampled-data loop (`sampling.mode = \"sampled\"`, docs/architecture.md): controller at "
            f"{g(cfg.sampling.controller_rate)} Hz ({g(samp['ticks'])} ticks), visual servo updated {vs}; camera: "
            f"{', '.join(cam)} (seed {cfg.sampling.seed}); encoders: {enc}; actuator: {', '.join(act)}; supervisor: "
            f"holds up to {su.hold_frames} lost frames, safe stop below |sin q2| = {g(su.sin_q2_min)}. Between events "
            f"the arm is integrated with {integ}: {g(stats.get('n_accepted'))} steps, {g(stats.get('n_rhs'))} "
            f"right-hand-side evaluations, {g(wall)} s simulation time for {g(T)} s requested (the loop alone; the "
            "command's time, figures and files included, is in metrics.json).")


def _verdict(g: Callable[..., str], tsec: Callable[..., str], run: dict[str, Any], met: dict[str, Any],
             samp: Optional[dict[str, Any]]) -> str:
    w = met["windows"]
    first = w[0]["rms"] if w else float("nan")
    W, T = met["window_s"], met["t_end_s"]
    last = met["rms_e_c_last_px"]
    t1, t01 = met["time_below_px"].get("1"), met["time_below_px"].get("0.1")
    nums = (f"rms |e_c| {g(first)} px over the first {g(w[0]['t1'] - w[0]['t0']) if w else 'n/a'} s and {g(last)} px "
            f"over the last {g(W)} s; peak {g(met['max_e_c_px'])} px, final {g(met['final_e_c_px'])} px. ")
    settle = (f"|e_c| stays below 1 px from t = {tsec(t1, T)}" if t1 is not None else
              f"|e_c| does not stay below 1 px within the {g(T)} s")
    settle += (f" and below 0.1 px from t = {tsec(t01, T)}." if t01 is not None else
               ("; it does not stay below 0.1 px." if t1 is not None else "."))
    ss = (samp or {}).get("safe_stop") or {}
    if not run["completed"]:
        if run["t_end_s"] <= run["stopped_at_s"]:
            return (f"**Tracking: no verdict, the run stopped early** at t = {g(run['stopped_at_s'])} s of "
                    f"{g(run['duration_s'])} s ({_flat(run['stopped_reason'])}). Up to the stop: " + nums + settle)
        return f"**Tracking: no verdict**: {_stopped(run)}. Up to the end: " + nums + settle
    if ss.get("happened"):
        return (f"**Tracking: ended by the supervisor's safe stop** at t = {g(ss['t_s'])} s (cause: "
                f"{ss.get('cause') or 'unknown'}); from then on the controller is frozen and the arm is only damped. "
                + nums + settle)
    conv = bool(w) and t1 is not None and last < 0.1 * max(first, 1e-300)
    if conv:
        return ("**Tracking: |e_c| converged by this report's criterion** (it stays below 1 px before the end and "
                "the rms over the last window is below a tenth of the first window's): " + nums + settle)
    if last < first:
        return (f"**Tracking: |e_c| decreased but did not converge by this report's criterion** (stay below 1 px and "
                f"fall below a tenth of the first window's rms; the last window's rms is {g(last / first)} of the "
                "first's): " + nums + settle)
    return ("**Tracking: |e_c| did not decrease** (the last window's rms is not below the first's): " + nums + settle)


# long: the report's sections in order, each sentence computed from the run (moved unchanged from the command)
def _report(*, cfg: Config, command: str, version: str, source: str, run: dict[str, Any],
            met: Optional[dict[str, Any]], bounds: Optional[dict[str, dict[str, float]]],
            a_bound: Optional[dict[str, Any]], samp: Optional[dict[str, Any]], stats: dict[str, Any], wall: float,
            figs: dict[str, ReportFigure], fig_skipped: list[str], fig_failed: dict[str, str],
            files: list[FileEntry], changed: list[tuple[str, Any, Any]], base: str, out: Path) -> Doc:
    from avservo.reproduce import figures
    from avservo.output import numbers
    from avservo.output import document
    g, tsec = numbers.g, numbers.tsec
    d: Doc = document.Doc()
    T = run["duration_s"]
    d.h(1, "avservo simulate report")
    d.p(f"Generated by `{command}` with avservo {version}. Configuration: {source}, saved as `config.toml` "
        "(`avservo simulate config.toml --out DIR` repeats exactly this run).")
    if not run["completed"]:
        head = ("**The run stopped early** at t = " + f"{g(run['stopped_at_s'])} s of {g(T)} s: {_flat(run['stopped_reason'])}"
                if run["t_end_s"] <= run["stopped_at_s"] else f"**The run did not complete**: {_stopped(run)}")
        d.p(f"{head}. "
            f"The files hold the part that was computed ({_n(run['n_samples'], 'output sample')} up to "
            f"t = {g(run['t_end_s'])} s; frames and events up to the stop).")
    d.p(_loop_sentence(g, cfg, stats, samp, T, wall))

    d.h(2, "Result")
    if met is None:
        d.p(f"Only {_n(run['n_samples'], 'output sample')} {'was' if run['n_samples'] == 1 else 'were'} recorded, "
            "too few for metrics or figures.")
    else:
        assert bounds is not None  # computed together with met
        items = [_verdict(g, tsec, run, met, samp)]
        W = met["window_s"]
        items.append(f"Peak |τ|: {g(met['peak_tau_Nm'])} N m (joints 1, 2) over the run; over the last {g(W)} s the "
                     f"peak is {g(bounds['tau']['sup_last'])} N m.")
        V = met["V_r"]
        cs = met.get("controller_signals_from_s")
        th = met["theta"]
        if cs is None:
            items.append("The controller never ran within the run (it starts at the first tick with a good frame, and "
                         "not after a safe stop), so V_r, θ and â are undefined (NaN in the signals). The arm kept "
                         f"|sin q2| ≥ {g(met['min_abs_sin_q2'])}.")
        else:
            since = (f" (from t = {g(cs)} s, the first output sample after the controller started)"
                     if cs > met["windows"][0]["t0"] else "")
            vtxt = (f"V_r of eq. (11){since} ranged over [{g(V['min'])}, {g(V['max'])}]; its largest rise between "
                    f"successive samples was {g(V['max_rise'])} ({g(V['max_rise_rel'])} of its maximum)")
            if samp is None and run["completed"] and a_bound is not None:
                vtxt += (", consistent with Theorem 2's dV_r/dt ≤ 0 to integration accuracy." if V["max_rise_rel"] < 1e-6
                         else ", more than integration error would explain: Theorem 2's dV_r/dt ≤ 0 is not borne out "
                         "here.")
                vtxt += (f" The largest |â_i - a_i| was {g(max(a_bound['max_abs_a_tilde']))}, "
                         + ("within" if a_bound["holds"] else "**outside**")
                         + f" the bound (2Γ_i V_r(0))^½ = {g(max(a_bound['bound']))} that a non-increasing V_r implies.")
            elif samp is not None:
                vtxt += " (Theorem 2's dV_r/dt ≤ 0 is proved for the continuous loop only)."
            else:
                vtxt += "."
            items.append(vtxt)
            items.append(f"The arm kept |sin q2| ≥ {g(met['min_abs_sin_q2'])} (q2 = 0 or π is the Jacobian "
                         f"singularity). Final visual-servo parameters: |θ₂ - θ₂∗| = {g(th['err_theta_2'])} m/px "
                         f"({g(100 * th['rel_err_theta_2'])} % of |θ₂∗|); entries 1-2 of θ₁ differ from the closest "
                         f"member of the matching family by {g(th['err_theta_1_closest'])} m/px.")
        d.ul(items)
        d.table(["metric", "value"], [
            (f"rms |e_c|, last {g(W)} s", f"{g(met['rms_e_c_last_px'])} px"),
            ("peak |e_c| / final |e_c|", f"{g(met['max_e_c_px'])} / {g(met['final_e_c_px'])} px"),
            *[(f"|e_c| stays < {thr} px after", tsec(v, met["t_end_s"])) for thr, v in met["time_below_px"].items()],
            ("peak |τ_1|, |τ_2|", f"{g(met['peak_tau_Nm'][0])}, {g(met['peak_tau_Nm'][1])} N m"),
            ("rms |e_c| per window", ", ".join(f"[{g(x['t0'])}, {g(x['t1'])}] s: {g(x['rms'])}" for x in met["windows"])
             + " px"),
        ])

    if samp is not None:
        _sampled_section(d, g, samp, cfg, run)

    if figs or fig_skipped or fig_failed:
        d.h(2, "Figures")
        for f in figs.values():
            d.fig(f)
        if fig_skipped:
            d.p("Not drawn because the controller never ran (its signals are NaN): "
                + ", ".join(f"`{k}`" for k in fig_skipped) + ".")
        for k, why in fig_failed.items():
            d.p(f"Figure `{k}` could not be drawn: {why}.")

    d.h(2, "Configuration")
    if changed:
        d.p(f"Values that differ from preset `{base}` ({len(changed)}); every other value is the preset's "
            "(all of them are in `config.toml`):")
        d.table(["field", "value used", f"preset `{base}`"], [(f"`{k}`", value_text(v), value_text(b)) for k, v, b in changed])
    else:
        d.p(f"Every value is that of preset `{base}` (all of them are in `config.toml`).")

    d.h(2, "Files")
    d.ul([f"`{f}`" + (f": {desc}" if desc else "") for f, desc in files])
    return d




def _sampled_section(d: Doc, g: Callable[..., str], samp: dict[str, Any], cfg: Config,
                     run: dict[str, Any]) -> None:
    fr, ev, ss, sat = samp["frames"], samp["events"], samp["safe_stop"], samp["saturation"]
    d.h(2, "Sampled-data loop: frames and supervisor")
    items: list[str] = []
    if fr["exposed"]:
        txt = f"The camera exposed {fr['exposed']} frames; " + (
            f"{fr['dropped']} {'was' if fr['dropped'] == 1 else 'were'} dropped ({pct(fr['drop_fraction'])}; "
            f"configured drop rate {g(cfg.vision.drop_rate)}, {cfg.vision.drop_model})" if fr["dropped"] else
            f"none was dropped (configured drop rate {g(cfg.vision.drop_rate)})")
        txt += (f", at most {fr['max_consecutive_dropped']} in a row (the supervisor holds the last good frame for up "
                f"to {cfg.supervisor.hold_frames})" if fr["dropped"] else "")
        txt += f"; {fr['delivered']} {'was' if fr['delivered'] == 1 else 'were'} delivered"
        txt += (f" and {fr['in_flight_at_end']} {'was' if fr['in_flight_at_end'] == 1 else 'were'} still in flight at "
                "the end" if fr["in_flight_at_end"] else "")
        txt += "."
        if fr["first_delivery_s"] is not None:
            per = fr["longest_gap_s"] * cfg.vision.rate
            txt += (f" The first frame arrived at t = {g(fr['first_delivery_s'])} s"
                    + (" (until then the supervisor sends the stop torque)" if fr["first_delivery_s"] > 0 else "")
                    + f"; the longest time without a new good frame was {g(fr['longest_gap_s'])} s "
                    f"({g(per)} camera period{'' if abs(per - 1) < 1e-9 else 's'}).")
        else:
            txt += " No frame was delivered, so the controller never ran."
        items.append(txt)
        if fr["meas_error_rms_px"] is not None:
            if fr["meas_error_max_px"] == 0:
                items.append("Every delivered frame equals the true image point (no noise, outliers or quantization).")
            else:
                o = fr["outliers"]
                items.append(f"Delivered frames differ from the true image point by {g(fr['meas_error_rms_px'])} px rms "
                             f"and at most {g(fr['meas_error_max_px'])} px; "
                             + ("none carries an outlier." if o == 0 else
                                f"{o} of them {'carries' if o == 1 else 'carry'} an outlier."))
    else:
        items.append("The camera exposed no frame.")
    if ev["total"]:
        items.append(f"The supervisor logged {ev['total']} events: "
                     + ", ".join(f"{k} ×{n} (first at t = {g(ev['first_s_by_kind'][k])} s)" for k, n in
                                 sorted(ev["by_kind"].items(), key=lambda kv: ev["first_s_by_kind"][kv[0]]))
                     + ".")
    else:
        items.append("The supervisor logged no event.")
    if ss["happened"]:
        cv = ss.get("cause_value")
        extra = (f", |sin q2| = {g(cv)}" if ss.get("cause") == "singular" and cv is not None else
                 (f", value {g(cv)}" if cv is not None and math.isfinite(cv) else ""))
        items.append(f"**Safe stop at t = {g(ss['t_s'])} s** (cause: {ss.get('cause') or 'unknown'}{extra}); from "
                     "then on tau = -K_s q̇ and the controller's states, adaptation included, are frozen.")
    else:
        items.append("No safe stop" + (" before the run stopped." if not run["completed"] else "."))
    if sat["intervals"]:
        items.append(f"The actuator saturated in {sat['intervals']} interval{'s' if sat['intervals'] != 1 else ''}, "
                     f"{g(sat['time_s'])} s in total, the first from t = {g(sat['first_s'])} s.")
    elif cfg.actuator.tau_max is not None:
        items.append(f"The torque never reached the saturation limit {g(list(cfg.actuator.tau_max))} N m.")
    d.ul(items)


# ---------------------------------------------------------------- console

def _print_summary(console: Console, run: dict[str, Any], met: Optional[dict[str, Any]],
                   samp: Optional[dict[str, Any]], out: Path, times: tuple[float, float], figures: bool) -> None:
    from rich.table import Table

    from avservo.output.numbers import g, tsec
    tb = Table(title=f"avservo simulate: {run['mode']} run", show_header=True, header_style="bold")
    tb.add_column("metric")
    tb.add_column("value", justify="right")
    tb.add_row("simulated", f"{g(run['t_end_s'])} of {g(run['duration_s'])} s"
               + ("" if run["completed"] else " (stopped early)" if run["t_end_s"] <= run["stopped_at_s"]
                  else f" (a signal non-finite from t = {g(run['stopped_at_s'])} s)"))
    if met is not None:
        tb.add_row(f"rms |e_c|, last {g(met['window_s'])} s", f"{g(met['rms_e_c_last_px'])} px")
        tb.add_row("max |e_c|", f"{g(met['max_e_c_px'])} px")
        for thr, v in met["time_below_px"].items():
            tb.add_row(f"|e_c| stays < {thr} px after", tsec(v, met["t_end_s"]))
        tb.add_row("peak |tau_1|, |tau_2|", f"{g(met['peak_tau_Nm'][0])}, {g(met['peak_tau_Nm'][1])} N m")
    if samp is not None:
        fr = samp["frames"]
        tb.add_row("ticks / frames exposed / dropped", f"{samp['ticks']} / {fr['exposed']} / {fr['dropped']}")
        tb.add_row("supervisor events", ", ".join(f"{k} {n}" for k, n in samp["events"]["by_kind"].items()) or "none")
        ss = samp["safe_stop"]
        tb.add_row("safe stop", f"t = {g(ss['t_s'])} s ({ss['cause']})" if ss["happened"] else "none")
    tb.add_row("simulation time (the run)", f"{times[0]:.2f} s")
    tb.add_row("command time (run, figures, files)", f"{times[1]:.2f} s")
    console.print(tb)
    console.print(f"wrote {out}/ (report.html, report.md, metrics.json, signals.csv, signals.npz, config.toml"
                  + (", frames.csv, events.csv" if samp is not None else "") + (", figures/)" if figures else ")"))
