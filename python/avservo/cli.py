"""Command line: `avservo reproduce` (argparse glue around simulate, sweep, figures, report)."""
from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, NoReturn, Optional, Sequence

if TYPE_CHECKING:
    from types import ModuleType

    from rich.console import Console
    from rich.progress import Progress, TaskID

    from .config import Config

FORMATS = ("png", "svg", "pdf")
DEFAULT_OUT = "avservo-out"


class UsageError(Exception):
    """A bad option or config value: one line on stderr, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors on one line (no usage dump) with exit code 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _positive_seconds(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number; expected seconds > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected a finite number of seconds > 0")
    return v


MAX_WORKERS = 256  # as avservo.simulate_many


def _workers(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer; expected 1 to {MAX_WORKERS}") from None
    if not 1 <= v <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"{v} is out of range; expected 1 to {MAX_WORKERS}")
    return v


def _preset_names() -> tuple[str, ...]:
    try:
        import avservo
        return tuple(avservo.PRESETS)
    except Exception:  # noqa: BLE001 - help must work even if the extension is broken
        return ("paper", "default")


def _default_duration() -> str:
    try:
        import avservo
        return f", {avservo.preset('default').solver.duration:g} s in preset 'default'"
    except Exception:  # noqa: BLE001
        return ""


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="avservo", description=(
        "Adaptive visual servoing of a planar two-link arm without image velocity "
        "(Rust core, Python front end). Run 'avservo reproduce' to reproduce Section 6 of the paper."))
    try:
        from importlib.metadata import version
        ver = version("avservo")
    except Exception:  # noqa: BLE001
        ver = "unknown"
    p.add_argument("--version", action="version", version=f"avservo {ver}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    presets = _preset_names()
    r = sub.add_parser(
        "reproduce", help="simulate the paper's experiment and write figures, data, config and a report",
        description=(
            "Simulate the closed loop of Section 6, run the studies that settle the paper's ambiguities "
            "(gamma sweep, filter start, gamma = 10 probe, cascade reading, sign of d_i), and write into DIR: "
            "figures, an animation of the main run (animation.gif), signals (CSV and .npz), metrics.json, the config used "
            "(config.toml; pass it back with "
            "--config to repeat the run exactly), report.md and a self-contained report.html."),
        epilog=("examples:  avservo reproduce  |  avservo reproduce --out run2 --duration 300 --format svg  |  "
                "avservo reproduce --config avservo-out/config.toml --out rerun.  "
                "Exit status: 0 done, 1 the main run stopped early, 2 bad option or config value."))
    r.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output directory (default: {DEFAULT_OUT}); it must not exist or must be empty unless --force is given")
    r.add_argument("--force", action="store_true", help="write into DIR even if it already contains files: the "
                   "files of the earlier run there (as its manifest.json lists them) are replaced by the new set, "
                   "other files are left alone")
    src = r.add_mutually_exclusive_group()
    src.add_argument("--preset", metavar="NAME", choices=presets, default=None,
                     help=f"start from a named preset, one of: {', '.join(presets)}. 'paper' is Section 6 literally "
                     "(gamma = 10, filters start at zero; numerically intractable), 'default' is the paper with our "
                     "choices where it is silent or intractable (default: default)")
    src.add_argument("--config", metavar="FILE.toml", default=None,
                     help="read the configuration from a TOML file, e.g. the config.toml of an earlier run (keys it "
                     "omits come from the preset named by its top-level 'preset' key, default 'default'); cannot be "
                     "combined with --preset")
    r.add_argument("--duration", metavar="S", type=_positive_seconds, default=None,
                   help="simulated time of the main run in seconds, a finite number > 0 (default: solver.duration "
                   f"of the preset or config file{_default_duration()})")
    r.add_argument("--format", metavar="FMT", choices=FORMATS, default="png",
                   help=f"figure file format, one of: {', '.join(FORMATS)}. Every figure is always written as a "
                   "300 dpi PNG and an SVG (report.html embeds the PNGs); pdf adds a PDF of each (default: png)")
    r.add_argument("--quick", action="store_true",
                   help="shorten the studies to a few simulated seconds (smoke tests; numbers are not meaningful)")
    r.add_argument("--no-studies", action="store_true", help="skip the studies; the report covers the main run only")
    r.add_argument("--workers", metavar="N", type=_workers, default=None,
                   help="parallel workers for the studies (default: one per CPU core)")
    r.set_defaults(func=cmd_reproduce)
    from .simulate_cmd import register as _register_simulate  # `avservo simulate` (python/avservo/simulate_cmd.py)
    _register_simulate(sub)
    from .study_cmd import register as _register_sweep  # `avservo sweep` (python/avservo/study_cmd.py)
    _register_sweep(sub)
    from .mujoco_cmd import register as _register_mujoco  # `avservo mujoco` (python/avservo/mujoco_cmd.py)
    _register_mujoco(sub)
    from .compare_cmd import register as _register_compare  # `avservo compare` (python/avservo/compare_cmd.py)
    _register_compare(sub)
    from .animate_cmd import register as _register_animate  # `avservo animate` (python/avservo/animate_cmd.py)
    _register_animate(sub)
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors (already printed)
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        rc: int = args.func(args, argv)
        return rc
    except UsageError as e:
        print(f"avservo {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"avservo {args.command}: interrupted", file=sys.stderr)
        return 130
    except ImportError as e:  # an optional dependency the command needs: name its extra
        from ._extras import missing_optional
        msg = missing_optional(e, f"avservo {args.command}")
        if msg is None:
            raise
        print(f"avservo {args.command}: error: {msg}", file=sys.stderr)
        return 2


# ---------------------------------------------------------------- helpers

def _one_line(e: BaseException) -> str:
    try:
        from pydantic import ValidationError
    except Exception:  # noqa: BLE001
        ValidationError = ()  # type: ignore[assignment,misc]  # no pydantic: nothing to match
    if ValidationError and isinstance(e, ValidationError):  # type: ignore[truthy-function]  # () without pydantic
        errs = e.errors()
        parts = []
        for er in errs[:3]:
            loc = ".".join(str(x) for x in er.get("loc", ()))
            parts.append(f"{loc}: {er.get('msg')} (got {er.get('input')!r})")
        more = f" (+{len(errs) - 3} more)" if len(errs) > 3 else ""
        return "; ".join(parts) + more
    msg = " ".join(str(e).split())
    return msg or type(e).__name__


def _load_config(args: argparse.Namespace) -> tuple[Any, str, str]:
    """The config to run, a description of its source, and the preset it is compared against."""
    import avservo
    try:
        if args.config:
            path = Path(args.config)
            if not path.is_file():
                raise FileNotFoundError(f"config file '{path}' not found")
            cfg = avservo.load_config(str(path))
            # provenance base: the file's own `preset` key, as load_config reads it
            with open(path, "rb") as fh:
                base = str(tomllib.load(fh).get("preset", "default"))
            source = f"file `{path}`" + (f" (preset `{base}`)" if base != "default" else "")
        else:
            name = args.preset or "default"
            cfg = avservo.preset(name)
            source, base = f"preset `{name}`", name
        if args.duration is not None:
            cfg = avservo.with_overrides(cfg, {"solver": {"duration": args.duration}})
            source += f", `--duration {args.duration:g}`"
    except FileNotFoundError as e:
        raise UsageError(_one_line(e)) from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"config file '{args.config}' is not valid TOML: {_one_line(e)}") from None
    except ValueError as e:  # avservo.ConfigError, pydantic ValidationError, unknown preset
        where = f"config file '{args.config}': " if args.config else ""
        raise UsageError(where + _one_line(e)) from None
    return cfg, source, base


def _prepare_out(path: Path, force: bool) -> Path:
    """Check --out before anything is computed (a regular file, a path under one, an unwritable place,
    a non-empty directory without --force: UsageError); nothing is created. For a command that writes
    in place; the commands that write a whole output set use :func:`_output_set`."""
    from .outdir import OutputError, check_out, check_writable
    try:
        check_out(path, force)
        check_writable(path)
    except OutputError as e:
        raise UsageError(str(e)) from None
    return path


def _output_set(path: Path, force: bool) -> Any:
    """The output set of a command (avservo.outdir.OutputSet), checked as :func:`_prepare_out` does
    before anything is computed; write into it with :func:`_write_out`."""
    from .outdir import OutputError, OutputSet
    try:
        return OutputSet(path, force)
    except OutputError as e:
        raise UsageError(str(e)) from None


def _write_out(od: Any, body: Any, argv: Sequence[str]) -> int:
    """``od.run(body)``: the command's body writes into the staging directory it is given; its files
    then replace the output set in --out, manifest.json last. A failed write is a UsageError."""
    from .outdir import OutputError
    try:
        return int(od.run(body, "avservo " + shlex.join(argv)))
    except OutputError as e:
        raise UsageError(str(e)) from None


class _ProgressCallback:
    """simulate(progress=...) callback driving a rich progress bar (throttled)."""

    def __init__(self, progress: Progress, task: TaskID) -> None:
        self.p, self.task, self.last = progress, task, -1.0

    def __call__(self, frac: float) -> None:
        f = float(frac)
        if f - self.last >= 0.002 or f >= 1.0:
            self.last = f
            self.p.update(self.task, completed=min(max(f, 0.0), 1.0) * 1000)


def run_with_progress(console: Console, cfg: Config, label: str, **simulate_kw: Any) -> tuple[Any, Optional[str], float]:
    """avservo.simulate under a progress bar: (result or partial result, reason it stopped or None,
    time it stopped). A ConfigError raised at run time propagates."""
    import avservo
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    failed: Optional[str] = None
    t_fail = float("nan")
    with Progress(TextColumn("[bold]simulating[/] {task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                  TimeElapsedColumn(), console=console, transient=False) as prog:
        task = prog.add_task(label, total=1000)
        res: Optional[avservo.Result]
        try:
            res = avservo.simulate(cfg, progress=_ProgressCallback(prog, task), **simulate_kw)
        except avservo.DivergenceError as e:
            res = getattr(e, "partial", None)
            failed = str(getattr(e, "reason", e))
            t_fail = float(getattr(e, "t", float("nan")))
        if failed is None:
            prog.update(task, completed=1000)
    return res, failed, t_fail


# ---------------------------------------------------------------- reproduce

def cmd_reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    t_start = time.perf_counter()
    cfg, source, base_name = _load_config(args)
    od = _output_set(Path(args.out), args.force)
    return _write_out(od, lambda out: _reproduce(args, argv, t_start, cfg, source, base_name, out, od.path), argv)


def _reproduce(args: argparse.Namespace, argv: Sequence[str], t_start: float, cfg: Config, source: str, base_name: str, out: Path,
               shown: Path) -> int:
    """The body of `avservo reproduce`: everything is written into ``out`` (the staging directory);
    ``shown`` is --out, for messages."""
    import numpy as np
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    import avservo
    from . import figures as F
    from . import metrics as M
    from . import report as R
    from . import reproduce_checks as X
    from . import sweep as S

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
    sig = S.signals_of(res)
    K_p = np.asarray(res.K_p, dtype=float)
    sd = avservo.sdu(K_p)
    u_sdu = float(np.asarray(sd.U)[0, 1])
    window = min(10.0, 0.5 * float(sig["t"][-1])) if float(sig["t"][-1]) < 20.0 else 10.0
    met = M.summarize(sig, K_p=K_p, u_sdu=u_sdu, window=window)
    bounds = M.signal_bounds(sig, window)
    a_bound = M.a_tilde_bound(sig["a_hat"], np.asarray(res.a), np.asarray(cfg.control.Gamma), float(sig["V_r"][0]))
    spr = avservo.spr_certificate(np.asarray(sd.S), float(cfg.control.lambda_c))
    sdu_info = {"K_p": K_p.tolist(), "minors": np.asarray(sd.minors).tolist(), "sgn_d": np.asarray(sd.sgn_d).tolist(),
                "S": np.asarray(sd.S).tolist(), "D": np.asarray(sd.D).tolist(), "U": np.asarray(sd.U).tolist(),
                "spr_residual": float(spr.residual), "spr_hf_constant": float(spr.hf_margin),
                "spr_s_min_eig": float(spr.s_min_eig), "sgn_used": np.asarray(res.sgn_d).tolist()}
    y_c0 = np.asarray(res.y_c0, dtype=float)
    arm = cfg.arm
    ws = M.workspace_check(sig["y_cd"], y_c0, K_p, arm.l1, arm.l2)
    ws_alt = M.workspace_check(sig["y_cd"], np.zeros(2), K_p, arm.l1, arm.l2)
    e0_alt = float(np.linalg.norm(K_p @ sig["y"][0] - sig["y_cd"][0]))
    lc = float(cfg.control.lambda_c)
    filt0 = {"omega_f0_used": np.asarray(sig["omega_f"][0]).tolist() if "omega_f" in sig else None,
             "omega_f0_r0minus": (lc * (sig["y_cd"][0] - sig["y_c"][0])).tolist(),
             "omega_f0_r0": (lc * (sig["r"][0] - sig["y_c"][0])).tolist(), "r0": sig["r"][0].tolist()}

    # ---- studies
    studies = None
    outs: dict[str, S.Outcome] = {}
    wall_studies = 0.0
    plan = S.StudyPlan.quick_plan() if args.quick else S.StudyPlan.full()
    maps_figs: dict[str, R.Figure] = {}  # robustness maps (python/avservo/robustness.py)
    if not args.no_studies:
        n = len(S.build_configs(cfg, plan))
        with console.status(f"[bold]running {n} study runs in parallel[/] (gamma sweep, filters, gamma = 10 probe, "
                            "cascade, sign)"):
            outs, wall_studies = S.run_studies(cfg, plan, workers=args.workers)
        # the main run's wall time as the report shows it (the gamma = 10 probe's extrapolation uses it)
        studies = S.analyse(outs, plan, K_p=K_p, u_sdu=u_sdu, main_stats={**dict(res.stats), "wall_time_s": wall_main},
                            main_duration=T, main_sig=None if main_failed else sig, window=window)
        console.print(f"studies: {n} runs in {wall_studies:.1f} s")
        if plan.sensing:
            from . import sensing as SS
            n_s = SS.n_runs(cfg, plan)
            with Progress(TextColumn("[bold]sensing study[/] {task.description}"), BarColumn(),
                          TextColumn("{task.completed:.0f}/{task.total:.0f} runs"), TimeElapsedColumn(),
                          console=console, transient=False) as prog:
                stask = prog.add_task("(sampled loop)", total=n_s)
                s_runs, s_layout, wall_sensing = SS.run_sensing(
                    cfg, plan, workers=args.workers, progress=lambda done, total: prog.update(stask, completed=done))
            studies["sensing"] = SS.analyse_sensing(s_runs, s_layout, plan)
            studies["sensing"]["wall_s"] = wall_sensing
            del s_runs
            wall_studies += wall_sensing
            br = studies["sensing"]["breakage"]
            console.print(f"sensing study: {n_s} runs in {wall_sensing:.1f} s; {br['n_broken']} of "
                          f"{br['n_runs']} factor runs stopped")
        from . import robustness as RB  # robustness maps, run as sweeps (python/avservo/robustness.py)
        n_maps, t_maps = (RB.MapPlan.quick_plan() if args.quick else RB.MapPlan()).n_runs(), time.perf_counter()
        with console.status(f"[bold]robustness maps[/] ({n_maps} runs: camera rotation x scale, a_hat(0) x gamma, "
                            "theta(0) x gamma)"):
            studies["robustness"], maps_figs = RB.reproduce_maps(cfg, out, quick=args.quick, workers=args.workers,
                                                                 fmt=args.format, res_main=res)
        wall_studies += time.perf_counter() - t_maps
        console.print(f"robustness maps: {n_maps} runs in {time.perf_counter() - t_maps:.1f} s")

    # ---- checks: peaks between output samples, the studies at tighter tolerances, the gamma = 10 probe's steps
    with console.status("[bold]checks[/] (peaks between output samples"
                        + (", studies at tighter tolerances)" if studies else ")")):
        checks, wall_checks = X.run_checks(cfg, sig, outs if studies else None, plan if studies else None,
                                           workers=args.workers)
    checks["wall_s"] = wall_checks
    if studies:
        wall_studies += wall_checks
    lo_res = outs["long/main"].result if studies and "long/main" in outs else None
    checks["a_hat"] = X.a_hat_drift(sig, np.asarray(res.a), np.asarray(cfg.control.Gamma), window, lo_res)

    # ---- data
    files: list[R.FileEntry] = []
    from . import atomic as IO
    IO.write_text(out / "config.toml", avservo.dump_config(cfg))
    files.append(("config.toml", "the configuration used; `avservo reproduce --config config.toml` repeats the run"))
    IO.savez(out / "signals.npz", **sig, K_p=K_p, y_c0=y_c0, sgn_d=np.asarray(res.sgn_d), a=np.asarray(res.a),
             sdu_U=np.asarray(sd.U))
    files.append(("signals.npz", "all signals of the main run (numpy), plus K_p, y_c0, sgn_d, a, sdu_U"))
    names, data = M.flatten_columns(sig)
    IO.write_csv(out / "signals.csv", names, data)
    files.append(("signals.csv", "the same signals as CSV, one column per component"))

    # ---- figures
    fmt = args.format
    figs: dict[str, Any] = {}
    captions = dict(F.FIG_TITLES)
    t1_main = F.log_zero_start(sig["t"], M.err_norm(sig["e_c"]))
    captions["fig2_tracking_error"] += F.zero_start_caption(t1_main)
    made = {
        "fig2_tracking_error": F.fig_tracking_error(sig),
        "fig3_image_trajectory": F.fig_image_trajectory(sig),
        "fig4_torques": F.fig_torques(sig),
        "fig5_theta": F.fig_theta(sig, K_p, u_sdu),
        "fig6_a_hat": F.fig_a_hat(sig, np.asarray(res.a)),
        "fig7_lyapunov": F.fig_lyapunov(sig),
    }
    if studies:
        p = studies["plan"]
        gm = float(cfg.control.gamma_1)
        made["gamma_sweep"] = F.fig_gamma_sweep(studies["gamma_sweep"], chosen=gm, window=p["window"],
                                                duration=p["sweep_duration"])
        captions["gamma_sweep"] = (f"gamma sweep ({p['sweep_duration']:g} s per run): rms |e_c| in the last "
                                   f"{p['window']:g} s, peak |e_c|, and the time after which |e_c| stays below 1 px")
        stopped = {k: f"t = {outs[f'filters/{k}'].t_reached:.3g} s, {outs[f'filters/{k}'].reason}"
                   for k in ("zero", "steady_state") if outs[f"filters/{k}"].failed}
        made["filters"] = F.fig_filters(outs["filters/zero"].result, outs["filters/steady_state"].result,
                                        p["filters_horizon"], stopped)
        captions["filters"] = ("initial filter states: \"zero\" (paper's nulls) against \"steady_state\""
                               + _zero_note(F, M, [outs["filters/zero"].result, outs["filters/steady_state"].result]))
        def why(name: str) -> Optional[str]:
            o = outs[name]
            return f"t = {o.t_reached:.3g} s, {o.reason}" if o.failed else None

        def stops(pairs: Sequence[tuple[str, str]]) -> dict[str, Optional[str]]:
            return {lab: why(n) for n, lab in pairs if why(n)}

        la, lb = 'cascade = "consistent"', 'cascade = "literal"'
        made["cascade"] = F.fig_compare(outs["cascade/consistent"].result, outs["cascade/literal"].result, la, lb,
                                        "Joint-space cascade: consistent against literal reading",
                                        stops([("cascade/consistent", la), ("cascade/literal", lb)]))
        captions["cascade"] = ("joint-space cascade readings, |e_c| on a log scale"
                               + _zero_note(F, M, [outs["cascade/consistent"].result, outs["cascade/literal"].result]))
        la = f"sgn(d) = {tuple(int(x) for x in sd.sgn_d)} (from K_p)"
        lb = "sgn(d) = (+1, +1) (Table 1 as printed)"
        made["sign"] = F.fig_compare(outs["sign/derived"].result, outs["sign/table1"].result, la, lb,
                                     "Sign of $d_i$ in the adaptation law",
                                     stops([("sign/derived", la), ("sign/table1", lb)]))
        captions["sign"] = ("sign of d_i: derived from K_p's leading minors against Table 1 as printed"
                            + _zero_note(F, M, [outs["sign/derived"].result, outs["sign/table1"].result]))
        lo = studies["long"]
        if outs["long/main"].result is not None and lo.get("windows"):
            made["long"] = F.fig_long(outs["long/main"].result, lo["window_s"])
            captions["long"] = (f"long-horizon check: the main configuration run for {lo['duration_s']:g} s, "
                                f"|e_c| and its rms per {lo['window_s']:g} s window"
                                + _zero_note(F, M, [outs["long/main"].result]))
        se = studies.get("sensing")
        if se:
            cont = se["continuous"]["rms_e_c_last_px"]
            for f in ("noise", "rate", "latency", "drops"):
                stem = f"sensing_{f}"
                diag = se.get("diagnostic") if f == "latency" else None
                made[stem] = F.fig_sensing_factor(f, se["factors"][f], se["window_s"], se["duration_s"], cont, diag,
                                                  se["base_rate_hz"])
                captions[stem] = (f"sensing study, {se['factors'][f]['label']}: mean rms |e_c| over the last "
                                  f"{se['window_s']:g} s of {se['duration_s']:g} s with the 95 % t-interval over "
                                  f"the completed seeds (up to {se['seeds']} per cell; hollow: a cell without "
                                  "randomness, run once); x at the top: every run of the cell stopped (k/n); "
                                  "dashed: the continuous loop"
                                  + (f"; purple: diagnostic with gamma_1, gamma_2 x {diag['gamma_factor']:g}" if diag else ""))
            made["sensing_convergence"] = F.fig_convergence(se["convergence"])
            captions["sensing_convergence"] = ("convergence of the sampled loop (controller = camera period T, exact "
                                               "sensing) to the continuous loop: max |e_c difference| against T")
            made["sensing_vs_update"] = F.fig_vs_update(se["vs_update"], cont)
            dflt = se.get("vs_default", "on_frame")
            captions["sensing_vs_update"] = (f"visual servo at every tick on the held frame (`every_tick`) against only at "
                                             f"frames (`on_frame`; default: `{dflt}`): rms |e_c| over the last "
                                             f"{se['vs_update']['window_s']:g} s against the camera rate; x at the top: "
                                             "every run stopped")
    extra = () if fmt in F.REPORT_FORMATS else (fmt,)  # every figure: a 300 dpi PNG and an SVG (+ --format pdf)
    for stem, fig in made.items():
        figs[stem] = R.report_figure(fig, out, stem, captions.get(stem, stem), extra)
        files.append(([figs[stem].path, *figs[stem].also], captions.get(stem, "")))

    from .animate_cmd import reproduce_animation  # animation.gif of the main run (python/avservo/animate_cmd.py)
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
    try:
        from importlib.metadata import version
        ver = version("avservo")
    except Exception:  # noqa: BLE001
        ver = getattr(avservo, "__version__", "unknown")
    prov_paper = avservo.provenance("paper")
    prov_base = avservo.provenance(base_name)
    params = R.parameter_rows(cfg, base_name, prov_base, prov_paper, avservo.preset(base_name), avservo.preset("paper"))
    wall_total = time.perf_counter() - t_start
    inp = R.ReportInputs(
        command="avservo " + shlex.join(argv), version=ver, cfg_source=source, cfg=cfg, main_failed=main_failed,
        main_t_reached=float(sig["t"][-1]), metrics=met, bounds=bounds, a_bound=a_bound, stats=dict(res.stats), sdu=sdu_info,
        workspace=ws, workspace_alt=ws_alt, y_c0=y_c0.tolist(), y_c0_alt_e0=e0_alt, filt0=filt0, params=params,
        figures=figs,
        files=files, studies=studies, wall={"main": wall_main, "studies": wall_studies if studies else None,
                                            "total": wall_total},
        gamma_used=(float(cfg.control.gamma_1), float(cfg.control.gamma_2)),
        filters_used=str(cfg.initial.filters), cascade_used=str(cfg.control.cascade), checks=checks)
    doc = R.build(inp)
    if maps_figs:
        assert studies is not None  # the maps are made with the studies
        RB.insert_section(doc, studies["robustness"], cfg, maps_figs)
    R.write(doc, out)
    metrics_doc["wall_time_s"]["total"] = time.perf_counter() - t_start
    IO.write_text(out / "metrics.json", json.dumps(M.json_safe(metrics_doc), indent=1))

    _print_summary(console, met, studies, shown, time.perf_counter() - t_start, main_failed, cfg, checks)
    return 1 if main_failed else 0


def _zero_note(F: ModuleType, M: ModuleType, results: Sequence[Any]) -> str:
    """Caption note when the |e_c| curves of a log plot start from their first nonzero sample."""
    t1 = [F.log_zero_start(r.t, M.err_norm(r.e_c)) for r in results if r is not None and len(r.t)]
    t1 = [x for x in t1 if x is not None]
    note: str = F.zero_start_caption(max(t1)) if t1 else ""
    return note


def _print_summary(console: Console, met: Mapping[str, Any], studies: Optional[Mapping[str, Any]], out: Path, wall: float,
                   main_failed: Optional[str], cfg: Config, checks: Optional[Mapping[str, Any]] = None) -> None:
    from rich.table import Table

    from .report import g, tsec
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


if __name__ == "__main__":  # `python -m avservo.cli`: run the package's module, whose UsageError the commands raise
    from avservo.cli import main as _main
    sys.exit(_main())
