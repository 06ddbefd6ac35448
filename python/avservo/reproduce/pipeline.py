"""The body of `avservo reproduce` as the steps of the command skeleton (`avservo.output.skeleton`):
load, the main run, its metrics, the studies, the checks, the data, the figures, the report and the
summary, each a method of `Reproduce`.
"""
# long: one class, a method per step of `avservo reproduce`, plus the studies' figures and captions
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

from avservo.output.progress import run_with_progress
from avservo.output.skeleton import Command

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray
    from rich.console import Console

    from avservo.api import Result
    from avservo.config import Config
    from avservo.output.document import Doc, Figure
    from avservo.reproduce.studies import Outcome, StudyPlan


class Reproduce(Command):
    """`avservo reproduce`: the main run of Section 6, the studies that settle the paper's ambiguities,
    the checks, and the report."""

    name = "reproduce"
    report_title = "avservo reproduction report"
    steps = ("metrics", "studies", "checks", "data", "figures")

    res: Result
    main_failed: Optional[str]
    wall_main: float
    T: float
    sig: dict[str, Any]
    K_p: NDArray[np.float64]
    sd: Any  # avservo.SDU of K_p
    u_sdu: float
    window: float
    met: dict[str, Any]
    bounds: dict[str, Any]
    a_bound: dict[str, Any]
    sdu_info: dict[str, Any]
    y_c0: NDArray[np.float64]
    ws: dict[str, Any]
    ws_alt: dict[str, Any]
    e0_alt: float
    filt0: dict[str, Any]
    plan: StudyPlan
    studies_doc: Optional[dict[str, Any]]
    outs: dict[str, Outcome]
    wall_studies: float
    maps_figs: dict[str, Figure]
    checks_doc: dict[str, Any]
    figs: dict[str, Figure]
    anim: Any

    def run(self) -> Optional[int]:
        """The main run under a progress bar; exit status 1 (nothing written) if it left too few samples."""
        cfg = self.cfg
        T = self.T = float(cfg.solver.duration)
        t0 = time.perf_counter()
        res, self.main_failed, t_fail = run_with_progress(self.console, cfg, f"{T:g} s")
        self.wall_main = time.perf_counter() - t0
        if self.main_failed is not None and (res is None or len(res.t) < 2):
            g1 = float(cfg.control.gamma_1)
            hint = (f"; gamma_1 = {g1:g} is far above the tractable range (see the gamma sweep of the default preset)"
                    if g1 > 1e-3 else "")
            print(f"avservo reproduce: error: main run stopped at t = {t_fail:g} s of {T:g} s: {self.main_failed}; "
                  f"too few samples to report, nothing written{hint}", file=sys.stderr)
            return 1
        self.res = res
        return None

    def metrics(self) -> None:
        """The main run's metrics, bounds, SDU and SPR certificate, workspace and filter start."""
        import numpy as np

        import avservo
        from avservo import metrics
        from avservo.reproduce import studies as reproduce_studies

        cfg, res, out = self.cfg, self.res, self.out
        (out / "figures").mkdir(exist_ok=True)
        sig = self.sig = reproduce_studies.signals_of(res)
        K_p = self.K_p = np.asarray(res.K_p, dtype=float)
        sd = self.sd = avservo.sdu(K_p)
        self.u_sdu = float(np.asarray(sd.U)[0, 1])
        window = self.window = min(10.0, 0.5 * float(sig["t"][-1])) if float(sig["t"][-1]) < 20.0 else 10.0
        self.met = metrics.summarize(sig, K_p=K_p, u_sdu=self.u_sdu, window=window)
        self.bounds = metrics.signal_bounds(sig, window)
        self.a_bound = metrics.a_tilde_bound(sig["a_hat"], np.asarray(res.a), np.asarray(cfg.control.Gamma),
                                             float(sig["V_r"][0]))
        spr = avservo.spr_certificate(np.asarray(sd.S), float(cfg.control.lambda_c))
        self.sdu_info = {
            "K_p": K_p.tolist(), "minors": np.asarray(sd.minors).tolist(), "sgn_d": np.asarray(sd.sgn_d).tolist(),
            "S": np.asarray(sd.S).tolist(), "D": np.asarray(sd.D).tolist(), "U": np.asarray(sd.U).tolist(),
            "spr_residual": float(spr.residual), "spr_hf_constant": float(spr.hf_margin),
            "spr_s_min_eig": float(spr.s_min_eig), "sgn_used": np.asarray(res.sgn_d).tolist()}
        y_c0 = self.y_c0 = np.asarray(res.y_c0, dtype=float)
        arm = cfg.arm
        self.ws = metrics.workspace_check(sig["y_cd"], y_c0, K_p, arm.l1, arm.l2)
        self.ws_alt = metrics.workspace_check(sig["y_cd"], np.zeros(2), K_p, arm.l1, arm.l2)
        self.e0_alt = float(np.linalg.norm(K_p @ sig["y"][0] - sig["y_cd"][0]))
        lc = float(cfg.control.lambda_c)
        self.filt0 = {"omega_f0_used": np.asarray(sig["omega_f"][0]).tolist() if "omega_f" in sig else None,
                      "omega_f0_r0minus": (lc * (sig["y_cd"][0] - sig["y_c"][0])).tolist(),
                      "omega_f0_r0": (lc * (sig["r"][0] - sig["y_c"][0])).tolist(), "r0": sig["r"][0].tolist()}

    def studies(self) -> None:
        """The studies (gamma sweep, filters, gamma = 10 probe, cascade, sign; the sensing study; the
        robustness maps), unless --no-studies."""
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        from avservo.reproduce import studies as reproduce_studies

        args, cfg, console, res = self.args, self.cfg, self.console, self.res
        self.studies_doc = None
        self.outs = {}
        self.wall_studies = 0.0
        plan = self.plan = reproduce_studies.StudyPlan.quick_plan() if args.quick else reproduce_studies.StudyPlan.full()
        self.maps_figs = {}  # robustness maps (python/avservo/reproduce/robustness.py)
        if args.no_studies:
            return
        n = len(reproduce_studies.build_configs(cfg, plan))
        with console.status(f"[bold]running {n} study runs in parallel[/] (gamma sweep, filters, gamma = 10 probe, "
                            "cascade, sign)"):
            self.outs, self.wall_studies = reproduce_studies.run_studies(cfg, plan, workers=args.workers)
        # the main run's wall time as the report shows it (the gamma = 10 probe's extrapolation uses it)
        studies = self.studies_doc = reproduce_studies.analyse(
            self.outs, plan, K_p=self.K_p, u_sdu=self.u_sdu, main_stats={**dict(res.stats), "wall_time_s": self.wall_main},
            main_duration=self.T, main_sig=None if self.main_failed else self.sig, window=self.window)
        console.print(f"studies: {n} runs in {self.wall_studies:.1f} s")
        if plan.sensing:
            from avservo.reproduce import sensing
            n_s = sensing.n_runs(cfg, plan)
            with Progress(TextColumn("[bold]sensing study[/] {task.description}"), BarColumn(),
                          TextColumn("{task.completed:.0f}/{task.total:.0f} runs"), TimeElapsedColumn(),
                          console=console, transient=False) as prog:
                stask = prog.add_task("(sampled loop)", total=n_s)
                s_runs, s_layout, wall_sensing = sensing.run_sensing(
                    cfg, plan, workers=args.workers, progress=lambda done, total: prog.update(stask, completed=done))
            studies["sensing"] = sensing.analyse_sensing(s_runs, s_layout, plan)
            studies["sensing"]["wall_s"] = wall_sensing
            del s_runs
            self.wall_studies += wall_sensing
            br = studies["sensing"]["breakage"]
            console.print(f"sensing study: {n_s} runs in {wall_sensing:.1f} s; {br['n_broken']} of "
                          f"{br['n_runs']} factor runs stopped")
        from avservo.reproduce import robustness
        n_maps, t_maps = (robustness.MapPlan.quick_plan() if args.quick else robustness.MapPlan()).n_runs(), time.perf_counter()
        with console.status(f"[bold]robustness maps[/] ({n_maps} runs: camera rotation x scale, a_hat(0) x gamma, "
                            "theta(0) x gamma)"):
            studies["robustness"], self.maps_figs = robustness.reproduce_maps(
                cfg, self.out, quick=args.quick, workers=args.workers, fmt=args.format, res_main=res)
        self.wall_studies += time.perf_counter() - t_maps
        console.print(f"robustness maps: {n_maps} runs in {time.perf_counter() - t_maps:.1f} s")

    def checks(self) -> None:
        """Peaks between output samples, the studies at tighter tolerances, the gamma = 10 probe's steps, the
        drift of a_hat."""
        import numpy as np

        from avservo.reproduce import checks as reproduce_checks

        cfg, sig, outs, studies = self.cfg, self.sig, self.outs, self.studies_doc
        with self.console.status("[bold]checks[/] (peaks between output samples"
                                 + (", studies at tighter tolerances)" if studies else ")")):
            checks, wall_checks = reproduce_checks.run_checks(cfg, sig, outs if studies else None,
                                                              self.plan if studies else None, workers=self.args.workers)
        checks["wall_s"] = wall_checks
        if studies:
            self.wall_studies += wall_checks
        lo_res = outs["long/main"].result if studies and "long/main" in outs else None
        checks["a_hat"] = reproduce_checks.a_hat_drift(sig, np.asarray(self.res.a), np.asarray(cfg.control.Gamma),
                                                       self.window, lo_res)
        self.checks_doc = checks

    def data(self) -> None:
        """config.toml, signals.npz and signals.csv.gz of the main run (both compressed: the committed reproduction
        output holds them, so that its numbers recompute from them)."""
        import numpy as np

        import avservo
        from avservo import atomic, metrics

        out, res, sig, files = self.out, self.res, self.sig, self.files
        atomic.write_text(out / "config.toml", avservo.dump_config(self.cfg))
        files.append(("config.toml", "the configuration used; `avservo reproduce --config config.toml` repeats the run"))
        atomic.savez_compressed(out / "signals.npz", **sig, K_p=self.K_p, y_c0=self.y_c0, sgn_d=np.asarray(res.sgn_d),
                     a=np.asarray(res.a), sdu_U=np.asarray(self.sd.U))
        files.append(("signals.npz", "all signals of the main run (numpy), plus K_p, y_c0, sgn_d, a, sdu_U"))
        names, data = metrics.flatten_columns(sig)
        atomic.write_csv(out / "signals.csv.gz", names, data)
        files.append(("signals.csv.gz", "the same signals as gzip-compressed CSV, one column per component "
                                        "(`avservo.metrics.load_csv`, `pandas.read_csv` and `numpy.loadtxt` read it as is)"))

    def figures(self) -> None:
        """Every figure (the main run's, the studies'), the animation, and the files the report lists."""
        from avservo.output import figfiles, figstyle
        from avservo.reproduce.animation import reproduce_animation

        fmt, out, files = self.args.format, self.out, self.files
        made, captions = self._made_figures()
        extra = () if fmt in figstyle.REPORT_FORMATS else (fmt,)  # every figure: a 300 dpi PNG and an SVG (+ --format pdf)
        figs: dict[str, Figure] = {}
        for stem, fig in made.items():
            figs[stem] = figfiles.report_figure(fig, out, stem, captions.get(stem, stem), extra)
            files.append(([figs[stem].path, *figs[stem].also], captions.get(stem, "")))
        self.figs = figs
        self.anim = reproduce_animation(self.res, out, files)
        files += [([f.path, *f.also], f.caption) for f in self.maps_figs.values()]  # robustness maps: their own section
        if self.maps_figs:
            files.append(("maps/", "the robustness maps as sweeps: maps/NAME/results.parquet, one row per run"))
        files.append(("metrics.json", "every number of the report (main run, bounds, studies)"))
        files += [("report.md", "this report"), ("report.html", "this report, self-contained (figures embedded)"),
                  ("manifest.json", "every file of this output with its size and SHA-256, written last")]

    def _made_figures(self) -> tuple[dict[str, Any], dict[str, str]]:
        """The matplotlib figures by stem, and their captions: the main run's, then the studies'."""
        import numpy as np

        from avservo import metrics
        from avservo.reproduce import figures

        sig, K_p, res = self.sig, self.K_p, self.res
        captions = dict(figures.FIG_TITLES)
        t1_main = figures.log_zero_start(sig["t"], metrics.err_norm(sig["e_c"]))
        captions["fig2_tracking_error"] += figures.zero_start_caption(t1_main)
        made = {
            "fig2_tracking_error": figures.fig_tracking_error(sig),
            "fig3_image_trajectory": figures.fig_image_trajectory(sig),
            "fig4_torques": figures.fig_torques(sig),
            "fig5_theta": figures.fig_theta(sig, K_p, self.u_sdu),
            "fig6_a_hat": figures.fig_a_hat(sig, np.asarray(res.a)),
            "fig7_lyapunov": figures.fig_lyapunov(sig),
        }
        if self.studies_doc:
            self._study_figures(made, captions)
        return made, captions

    def _study_figures(self, made: dict[str, Any], captions: dict[str, str]) -> None:
        """The studies' figures and captions, into ``made`` and ``captions``."""
        from avservo.reproduce import figures

        cfg, outs, sd = self.cfg, self.outs, self.sd
        studies = self.studies_doc
        assert studies is not None
        p = studies["plan"]
        gm = float(cfg.control.gamma_1)
        made["gamma_sweep"] = figures.fig_gamma_sweep(studies["gamma_sweep"], chosen=gm, window=p["window"],
                                                      duration=p["sweep_duration"])
        captions["gamma_sweep"] = (f"gamma sweep ({p['sweep_duration']:g} s per run): rms |e_c| in the last "
                                   f"{p['window']:g} s, peak |e_c|, and the time after which |e_c| stays below 1 px")
        stopped = {k: f"t = {outs[f'filters/{k}'].t_reached:.3g} s, {outs[f'filters/{k}'].reason}"
                   for k in ("zero", "steady_state") if outs[f"filters/{k}"].failed}
        made["filters"] = figures.fig_filters(outs["filters/zero"].result, outs["filters/steady_state"].result,
                                              p["filters_horizon"], stopped)
        captions["filters"] = ("initial filter states: \"zero\" (paper's nulls) against \"steady_state\""
                               + _zero_note([outs["filters/zero"].result, outs["filters/steady_state"].result]))

        def why(name: str) -> Optional[str]:
            o = outs[name]
            return f"t = {o.t_reached:.3g} s, {o.reason}" if o.failed else None

        def stops(pairs: Sequence[tuple[str, str]]) -> dict[str, Optional[str]]:
            return {lab: why(n) for n, lab in pairs if why(n)}

        la, lb = 'cascade = "consistent"', 'cascade = "literal"'
        made["cascade"] = figures.fig_compare(outs["cascade/consistent"].result, outs["cascade/literal"].result, la, lb,
                                              "Joint-space cascade: consistent against literal reading",
                                              stops([("cascade/consistent", la), ("cascade/literal", lb)]))
        captions["cascade"] = ("joint-space cascade readings, |e_c| on a log scale"
                               + _zero_note([outs["cascade/consistent"].result, outs["cascade/literal"].result]))
        la = f"sgn(d) = {tuple(int(x) for x in sd.sgn_d)} (from K_p)"
        lb = "sgn(d) = (+1, +1) (Table 1 as printed)"
        made["sign"] = figures.fig_compare(outs["sign/derived"].result, outs["sign/table1"].result, la, lb,
                                           "Sign of $d_i$ in the adaptation law",
                                           stops([("sign/derived", la), ("sign/table1", lb)]))
        captions["sign"] = ("sign of d_i: derived from K_p's leading minors against Table 1 as printed"
                            + _zero_note([outs["sign/derived"].result, outs["sign/table1"].result]))
        lo = studies["long"]
        if outs["long/main"].result is not None and lo.get("windows"):
            made["long"] = figures.fig_long(outs["long/main"].result, lo["window_s"])
            captions["long"] = (f"long-horizon check: the main configuration run for {lo['duration_s']:g} s, "
                                f"|e_c| and its rms per {lo['window_s']:g} s window"
                                + _zero_note([outs["long/main"].result]))
        se = studies.get("sensing")
        if se:
            _sensing_figures(se, made, captions)

    def report(self) -> Doc:
        """The reproduction report (`avservo.reproduce.report.build()`), with the robustness maps' section."""
        import avservo
        from avservo.reproduce import report
        from avservo.reproduce.params import parameter_rows

        cfg, base_name, studies = self.cfg, self.base, self.studies_doc
        ver = avservo.__version__
        prov_paper = avservo.provenance("paper")
        prov_base = avservo.provenance(base_name)
        params = parameter_rows(cfg, base_name, prov_base, prov_paper, avservo.preset(base_name), avservo.preset("paper"))
        wall_total = time.perf_counter() - self.t_start
        inp = report.ReportInputs(
            command=self.command_line, version=ver, cfg_source=self.source, cfg=cfg, main_failed=self.main_failed,
            main_t_reached=float(self.sig["t"][-1]), metrics=self.met, bounds=self.bounds, a_bound=self.a_bound,
            stats=dict(self.res.stats), sdu=self.sdu_info, workspace=self.ws, workspace_alt=self.ws_alt,
            y_c0=self.y_c0.tolist(), y_c0_alt_e0=self.e0_alt, filt0=self.filt0, params=params, figures=self.figs,
            files=self.files, studies=studies,
            wall={"main": self.wall_main, "studies": self.wall_studies if studies else None, "total": wall_total},
            gamma_used=(float(cfg.control.gamma_1), float(cfg.control.gamma_2)),
            filters_used=str(cfg.initial.filters), cascade_used=str(cfg.control.cascade), checks=self.checks_doc)
        maps_section = None
        if self.maps_figs:
            from avservo.reproduce import robustness
            assert studies is not None  # the maps are made with the studies
            maps_section = robustness.section(studies["robustness"], cfg, self.maps_figs)
        return report.build(inp, robustness=maps_section)

    def metrics_json(self, wall_total: float) -> dict[str, Any]:
        """Every number of the report (main run, bounds, studies), with the wall times."""
        return {"main": self.met, "bounds": self.bounds, "a_tilde_bound": self.a_bound, "stats": dict(self.res.stats),
                "main_failed": self.main_failed, "sdu": self.sdu_info, "animation": self.anim, "workspace": self.ws,
                "workspace_y_c0_zero": self.ws_alt, "y_c0": self.y_c0.tolist(), "filter_start": self.filt0,
                "checks": self.checks_doc, "studies": self.studies_doc,
                "wall_time_s": {"main": self.wall_main, "studies": self.wall_studies, "total": wall_total}}

    def summary(self) -> int:
        """The console table; exit status 1 if the main run stopped early, else 0."""
        _print_summary(self.console, self.met, self.studies_doc, self.shown, time.perf_counter() - self.t_start,
                       self.main_failed, self.cfg, self.checks_doc)
        return 1 if self.main_failed else 0


def _sensing_figures(se: Mapping[str, Any], made: dict[str, Any], captions: dict[str, str]) -> None:
    """The sensing study's figures and captions, into ``made`` and ``captions``."""
    from avservo.reproduce import figures

    cont = se["continuous"]["rms_e_c_last_px"]
    for f in ("noise", "rate", "latency", "drops"):
        stem = f"sensing_{f}"
        diag = se.get("diagnostic") if f == "latency" else None
        made[stem] = figures.fig_sensing_factor(f, se["factors"][f], se["window_s"], se["duration_s"], cont, diag,
                                                se["base_rate_hz"])
        captions[stem] = (f"sensing study, {se['factors'][f]['label']}: mean rms |e_c| over the last "
                          f"{se['window_s']:g} s of {se['duration_s']:g} s with the 95 % t-interval over "
                          f"the completed seeds (up to {se['seeds']} per cell; hollow: a cell without "
                          "randomness, run once); x at the top: every run of the cell stopped (k/n); "
                          "dashed: the continuous loop"
                          + (f"; purple: diagnostic with gamma_1, gamma_2 x {diag['gamma_factor']:g}" if diag else ""))
    made["sensing_convergence"] = figures.fig_convergence(se["convergence"])
    captions["sensing_convergence"] = ("convergence of the sampled loop (controller = camera period T, exact "
                                       "sensing) to the continuous loop: max |e_c difference| against T")
    made["sensing_vs_update"] = figures.fig_vs_update(se["vs_update"], cont)
    dflt = se.get("vs_default", "on_frame")
    captions["sensing_vs_update"] = (f"visual servo at every tick on the held frame (`every_tick`) against only at "
                                     f"frames (`on_frame`; default: `{dflt}`): rms |e_c| over the last "
                                     f"{se['vs_update']['window_s']:g} s against the camera rate; x at the top: "
                                     "every run stopped")


def _zero_note(results: Sequence[Any]) -> str:
    """Caption note when the |e_c| curves of a log plot start from their first nonzero sample."""
    from avservo import metrics
    from avservo.reproduce import figures

    starts = [figures.log_zero_start(r.t, metrics.err_norm(r.e_c)) for r in results if r is not None and len(r.t)]
    t1 = [x for x in starts if x is not None]
    return figures.zero_start_caption(max(t1)) if t1 else ""


def _print_summary(console: Console, met: Mapping[str, Any], studies: Optional[Mapping[str, Any]], out: Path, wall: float,
                   main_failed: Optional[str], cfg: Config, checks: Optional[Mapping[str, Any]] = None) -> None:
    from rich.table import Table

    from avservo.output.numbers import g, tsec
    T = met["t_end_s"]
    tb = Table(title="avservo reproduce: key metrics (main run)", show_header=True, header_style="bold")
    tb.add_column("metric")
    tb.add_column("value", justify="right")
    tb.add_row(f"rms |e_c|, last {g(met['window_s'])} s", f"{g(met['rms_e_c_last_px'])} px")
    tb.add_row("max |e_c| (whole run)", f"{g(met['max_e_c_px'])} px")
    for thr, v in met["time_below_px"].items():
        tb.add_row(f"|e_c| stays < {thr} px after", tsec(v, T))
    fp = (checks or {}).get("fine_peaks")
    if fp:
        tb.add_row("peak |tau_1|, |tau_2| (refined grid)", f"{g(fp['tau'][0]['peak'])}, {g(fp['tau'][1]['peak'])} N m")
    else:
        tb.add_row("peak |tau_1|, |tau_2| (output grid)", f"{g(met['peak_tau_Nm'][0])}, {g(met['peak_tau_Nm'][1])} N m")
    th = met["theta"]
    tb.add_row("|theta_2 - theta_2*|", f"{g(th['err_theta_2'])} m/px")
    tb.add_row("|theta_1 - theta_1*(u closest)|, entries 1-2", f"{g(th['err_theta_1_closest'])} m/px")
    tb.add_row("V_r range", f"[{g(met['V_r']['min'])}, {g(met['V_r']['max'])}]")
    tb.add_row("gamma_1, gamma_2 used", f"{g(cfg.control.gamma_1)}, {g(cfg.control.gamma_2)}")
    if studies:
        sw = studies["gamma_sweep"]
        ok = [r for r in sw if r["completed"] and r.get("rms_e_c_last_px") is not None]
        if ok:
            best = min(ok, key=lambda r: r["rms_e_c_last_px"])
            tb.add_row("gamma sweep: best rms (last window)", f"{g(best['rms_e_c_last_px'])} px at gamma = {g(best['gamma'])}")
        stopped = [g(r["gamma"]) for r in sw if not r["completed"]]
        tb.add_row("gamma sweep: stopped early", ", ".join(stopped) or "none")
        lo = studies.get("long") or {}
        if lo.get("windows"):
            tb.add_row(f"long run ({g(lo['duration_s'])} s): rms, last {g(lo['window_s'])} s",
                       f"{g(lo['windows'][-1]['rms'])} px")
            tb.add_row("long run: |e_c| stays < 0.1 px after", tsec(lo["time_below_px"].get("0.1"), lo["duration_s"]))
        pr = studies["gamma10_probe"]["dopri5"]
        tb.add_row("gamma = 10 probe", (f"stopped at t = {g(pr['t_reached_s'])} s" if not pr["completed"] else "completed")
                   + f", {g(pr['rhs_per_sim_s'])} RHS/sim. s")
    tb.add_row("command time (runs, figures, files)", f"{wall:.1f} s")
    console.print(tb)
    if main_failed:
        console.print(f"[bold red]main run stopped early:[/] {main_failed}")
    console.print(f"wrote {out}/ (report.html, report.md, figures/, animation.gif, signals.npz, signals.csv.gz, metrics.json, "
                  "config.toml, manifest.json)")
