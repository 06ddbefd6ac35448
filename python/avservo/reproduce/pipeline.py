"""The body of `avservo reproduce`: main run, studies, checks, data, figures, metrics.json, report.
"""
from __future__ import annotations
import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence
if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress
    from avservo.config import Config
from avservo.output.progress import run_with_progress


def reproduce(args: argparse.Namespace, argv: Sequence[str], t_start: float, cfg: Config, source: str, base_name: str, out: Path,
               shown: Path) -> int:
    """The body of `avservo reproduce`: everything is written into ``out`` (the staging directory);
    ``shown`` is --out, for messages."""
    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    import avservo
    from avservo.output import figstyle
    from avservo.reproduce import figures
    from avservo import metrics
    from avservo.output import document, figfiles
    from avservo.reproduce.params import parameter_rows
    from avservo.reproduce import report
    from avservo.reproduce import checks as reproduce_checks
    from avservo.reproduce import studies as reproduce_studies

    console = Console(highlight=False)

    # ---- main run
    T = float(cfg.solver.duration)
    t0 = time.perf_counter()
    res, main_failed, t_fail = run_with_progress(console, cfg, f"{T:g} s")
    wall_main = time.perf_counter() - t0
    if main_failed is not None and (res is None or len(res.t) < 2):
        g1 = float(cfg.control.gamma_1)
        hint = (f"; gamma_1 = {g1:g} is far above the tractable range (see the gamma sweep of the default preset)"
                if g1 > 1e-3 else "")
        print(f"avservo reproduce: error: main run stopped at t = {t_fail:g} s of {T:g} s: {main_failed}; "
              f"too few samples to report, nothing written{hint}", file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    sig = reproduce_studies.signals_of(res)
    K_p = np.asarray(res.K_p, dtype=float)
    sd = avservo.sdu(K_p)
    u_sdu = float(np.asarray(sd.U)[0, 1])
    window = min(10.0, 0.5 * float(sig["t"][-1])) if float(sig["t"][-1]) < 20.0 else 10.0
    met = metrics.summarize(sig, K_p=K_p, u_sdu=u_sdu, window=window)
    bounds = metrics.signal_bounds(sig, window)
    a_bound = metrics.a_tilde_bound(sig["a_hat"], np.asarray(res.a), np.asarray(cfg.control.Gamma), float(sig["V_r"][0]))
    spr = avservo.spr_certificate(np.asarray(sd.S), float(cfg.control.lambda_c))
    sdu_info = {"K_p": K_p.tolist(), "minors": np.asarray(sd.minors).tolist(), "sgn_d": np.asarray(sd.sgn_d).tolist(),
                "S": np.asarray(sd.S).tolist(), "D": np.asarray(sd.D).tolist(), "U": np.asarray(sd.U).tolist(),
                "spr_residual": float(spr.residual), "spr_hf_constant": float(spr.hf_margin),
                "spr_s_min_eig": float(spr.s_min_eig), "sgn_used": np.asarray(res.sgn_d).tolist()}
    y_c0 = np.asarray(res.y_c0, dtype=float)
    arm = cfg.arm
    ws = metrics.workspace_check(sig["y_cd"], y_c0, K_p, arm.l1, arm.l2)
    ws_alt = metrics.workspace_check(sig["y_cd"], np.zeros(2), K_p, arm.l1, arm.l2)
    e0_alt = float(np.linalg.norm(K_p @ sig["y"][0] - sig["y_cd"][0]))
    lc = float(cfg.control.lambda_c)
    filt0 = {"omega_f0_used": np.asarray(sig["omega_f"][0]).tolist() if "omega_f" in sig else None,
             "omega_f0_r0minus": (lc * (sig["y_cd"][0] - sig["y_c"][0])).tolist(),
             "omega_f0_r0": (lc * (sig["r"][0] - sig["y_c"][0])).tolist(), "r0": sig["r"][0].tolist()}

    # ---- studies
    studies = None
    outs: dict[str, reproduce_studies.Outcome] = {}
    wall_studies = 0.0
    plan = reproduce_studies.StudyPlan.quick_plan() if args.quick else reproduce_studies.StudyPlan.full()
    maps_figs: dict[str, document.Figure] = {}  # robustness maps (python/avservo/robustness.py)
    if not args.no_studies:
        n = len(reproduce_studies.build_configs(cfg, plan))
        with console.status(f"[bold]running {n} study runs in parallel[/] (gamma sweep, filters, gamma = 10 probe, "
                            "cascade, sign)"):
            outs, wall_studies = reproduce_studies.run_studies(cfg, plan, workers=args.workers)
        # the main run's wall time as the report shows it (the gamma = 10 probe's extrapolation uses it)
        studies = reproduce_studies.analyse(outs, plan, K_p=K_p, u_sdu=u_sdu, main_stats={**dict(res.stats), "wall_time_s": wall_main},
                            main_duration=T, main_sig=None if main_failed else sig, window=window)
        console.print(f"studies: {n} runs in {wall_studies:.1f} s")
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
            wall_studies += wall_sensing
            br = studies["sensing"]["breakage"]
            console.print(f"sensing study: {n_s} runs in {wall_sensing:.1f} s; {br['n_broken']} of "
                          f"{br['n_runs']} factor runs stopped")
        from avservo.reproduce import robustness
        n_maps, t_maps = (robustness.MapPlan.quick_plan() if args.quick else robustness.MapPlan()).n_runs(), time.perf_counter()
        with console.status(f"[bold]robustness maps[/] ({n_maps} runs: camera rotation x scale, a_hat(0) x gamma, "
                            "theta(0) x gamma)"):
            studies["robustness"], maps_figs = robustness.reproduce_maps(cfg, out, quick=args.quick, workers=args.workers,
                                                                 fmt=args.format, res_main=res)
        wall_studies += time.perf_counter() - t_maps
        console.print(f"robustness maps: {n_maps} runs in {time.perf_counter() - t_maps:.1f} s")

    # ---- checks: peaks between output samples, the studies at tighter tolerances, the gamma = 10 probe's steps
    with console.status("[bold]checks[/] (peaks between output samples"
                        + (", studies at tighter tolerances)" if studies else ")")):
        checks, wall_checks = reproduce_checks.run_checks(cfg, sig, outs if studies else None, plan if studies else None,
                                           workers=args.workers)
    checks["wall_s"] = wall_checks
    if studies:
        wall_studies += wall_checks
    lo_res = outs["long/main"].result if studies and "long/main" in outs else None
    checks["a_hat"] = reproduce_checks.a_hat_drift(sig, np.asarray(res.a), np.asarray(cfg.control.Gamma), window, lo_res)

    # ---- data
    files: list[document.FileEntry] = []
    from avservo import atomic
    atomic.write_text(out / "config.toml", avservo.dump_config(cfg))
    files.append(("config.toml", "the configuration used; `avservo reproduce --config config.toml` repeats the run"))
    atomic.savez(out / "signals.npz", **sig, K_p=K_p, y_c0=y_c0, sgn_d=np.asarray(res.sgn_d), a=np.asarray(res.a),
             sdu_U=np.asarray(sd.U))
    files.append(("signals.npz", "all signals of the main run (numpy), plus K_p, y_c0, sgn_d, a, sdu_U"))
    names, data = metrics.flatten_columns(sig)
    atomic.write_csv(out / "signals.csv", names, data)
    files.append(("signals.csv", "the same signals as CSV, one column per component"))

    # ---- figures
    fmt = args.format
    figs: dict[str, Any] = {}
    captions = dict(figures.FIG_TITLES)
    t1_main = figures.log_zero_start(sig["t"], metrics.err_norm(sig["e_c"]))
    captions["fig2_tracking_error"] += figures.zero_start_caption(t1_main)
    made = {
        "fig2_tracking_error": figures.fig_tracking_error(sig),
        "fig3_image_trajectory": figures.fig_image_trajectory(sig),
        "fig4_torques": figures.fig_torques(sig),
        "fig5_theta": figures.fig_theta(sig, K_p, u_sdu),
        "fig6_a_hat": figures.fig_a_hat(sig, np.asarray(res.a)),
        "fig7_lyapunov": figures.fig_lyapunov(sig),
    }
    if studies:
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
    extra = () if fmt in figstyle.REPORT_FORMATS else (fmt,)  # every figure: a 300 dpi PNG and an SVG (+ --format pdf)
    for stem, fig in made.items():
        figs[stem] = figfiles.report_figure(fig, out, stem, captions.get(stem, stem), extra)
        files.append(([figs[stem].path, *figs[stem].also], captions.get(stem, "")))

    from avservo.reproduce.animation import reproduce_animation
    anim = reproduce_animation(res, out, files)
    files += [([f.path, *f.also], f.caption) for f in maps_figs.values()]  # robustness maps: in their own section
    if maps_figs:
        files.append(("maps/", "the robustness maps as sweeps: maps/NAME/results.parquet, one row per run"))

    # ---- metrics.json
    metrics_doc = {"main": met, "bounds": bounds, "a_tilde_bound": a_bound, "stats": dict(res.stats), "main_failed": main_failed,
                   "sdu": sdu_info, "animation": anim, "workspace": ws, "workspace_y_c0_zero": ws_alt, "y_c0": y_c0.tolist(),
                   "filter_start": filt0,
                   "checks": checks,
                   "studies": studies,
                   "wall_time_s": {"main": wall_main, "studies": wall_studies}}
    files.append(("metrics.json", "every number of the report (main run, bounds, studies)"))
    files += [("report.md", "this report"), ("report.html", "this report, self-contained (figures embedded)"),
              ("manifest.json", "every file of this output with its size and SHA-256, written last")]

    # ---- report
    import avservo
    ver = avservo.__version__
    prov_paper = avservo.provenance("paper")
    prov_base = avservo.provenance(base_name)
    params = parameter_rows(cfg, base_name, prov_base, prov_paper, avservo.preset(base_name), avservo.preset("paper"))
    wall_total = time.perf_counter() - t_start
    inp = report.ReportInputs(
        command="avservo " + shlex.join(argv), version=ver, cfg_source=source, cfg=cfg, main_failed=main_failed,
        main_t_reached=float(sig["t"][-1]), metrics=met, bounds=bounds, a_bound=a_bound, stats=dict(res.stats), sdu=sdu_info,
        workspace=ws, workspace_alt=ws_alt, y_c0=y_c0.tolist(), y_c0_alt_e0=e0_alt, filt0=filt0, params=params,
        figures=figs,
        files=files, studies=studies, wall={"main": wall_main, "studies": wall_studies if studies else None,
                                            "total": wall_total},
        gamma_used=(float(cfg.control.gamma_1), float(cfg.control.gamma_2)),
        filters_used=str(cfg.initial.filters), cascade_used=str(cfg.control.cascade), checks=checks)
    maps_section = None
    if maps_figs:
        assert studies is not None  # the maps are made with the studies
        maps_section = robustness.section(studies["robustness"], cfg, maps_figs)
    document.write(report.build(inp, robustness=maps_section), out)
    metrics_doc["wall_time_s"]["total"] = time.perf_counter() - t_start
    atomic.write_text(out / "metrics.json", json.dumps(metrics.json_safe(metrics_doc), indent=1))

    _print_summary(console, met, studies, shown, time.perf_counter() - t_start, main_failed, cfg, checks)
    return 1 if main_failed else 0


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
    tb.add_row("wall time", f"{wall:.1f} s")
    console.print(tb)
    if main_failed:
        console.print(f"[bold red]main run stopped early:[/] {main_failed}")
    console.print(f"wrote {out}/ (report.html, report.md, figures/, animation.gif, signals.npz, signals.csv, metrics.json, "
                  "config.toml, manifest.json)")
