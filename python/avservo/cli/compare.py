"""Command line: `avservo compare [--config FILE] [--quick] [--out DIR]` (argparse glue around avservo.compare).

Exit status: 0 done (failed runs are results, counted in the report); 1 a chunk failed outside the simulation
(what finished is kept in DIR/store; the same command resumes); 2 a bad option, config file, grid point or
output directory (nothing run); 130 stopped by Ctrl-C (what finished is kept; the same command resumes).
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Sequence

from avservo.cli.options import FORMATS, ParagraphsFormatter, add_config, add_force, add_format, add_out, add_workers
from avservo.output.errors import UsageError, one_line

if TYPE_CHECKING:
    import pyarrow as pa
    from rich.console import Console

    from avservo.cli.options import Parser
    from avservo.compare.cases import Cases, Grid, Variants

DEFAULT_OUT = "avservo-compare"


CONFIG_EXAMPLE = """\
[base]                     # the base config, as in a sweep spec: preset = NAME or config = FILE, and set
preset = "default"
set = { "control.gamma_1" = 3e-6, "control.gamma_2" = 3e-6 }

[grid]                     # every key optional (defaults: docs/compare.md)
duration = 20.0            # s per run
window = 5.0               # rms over the last window [s]
seeds = 20                 # sampling.seed = 0 .. seeds - 1 in every cell
controllers = ["paper", "paper_sigma", "paper_deadzone", "paper_projection",
               "kelly", "ibvs", "broyden", "adaptive_jacobian", "paper_designed"]
noise = [0.0, 0.5, 1.0, 2.0]          # px
rate = [30.0, 60.0, 120.0, 250.0]     # Hz, crossed with latency
latency = [0.0, 1.0, 2.0]             # frames of the cell's rate
scale_error = [-0.5, -0.2, 0.0, 0.2, 0.5]
phi_error = [-0.5, -0.2, 0.0, 0.2, 0.5]   # rad
a_hat_ratio = [0.5, 0.7, 0.9, 1.2, 1.5]
drops = [["bernoulli", 0.0], ["bernoulli", 0.05], ["bernoulli", 0.2], ["gilbert", 0.05], ["gilbert", 0.2]]
burst_length = 5.0         # frames: the mean burst of the gilbert levels
max_steps_per_s = 5000
nominal = { rate = 60.0, latency = 0.0, noise = 0.5, scale_error = 0.0, phi_error = 0.0, a_hat_ratio = 0.9 }

[variants]                 # the robust variants of the paper's scheme
leakage = "sigma"          # paper_sigma: "sigma" or "e1"
sigma_theta = 0.02         # 1/s
sigma_a = 0.02             # 1/s
dead_zone_e_per_px = 3.0   # paper_deadzone: dead_zone_e = 3 x noise_std
dead_zone_sigma_per_px = 0.0
box_factor = 5.0           # paper_projection: the box around the initial values
"""


def register(sub: argparse._SubParsersAction[Parser]) -> argparse.ArgumentParser:
    """Add the `compare` subcommand to the subparsers of ``avservo``."""
    s = sub.add_parser(
        "compare", help="run every controller (the paper's, its robust variants, the baselines) over a grid of "
        "sensing and modelling factors and write figures, a runs table and a report with a verdict",
        formatter_class=ParagraphsFormatter,
        description=(
            ("Run the paper's scheme, three robust variants of it (sigma-modification, dead zone, projection), "
                 "four baselines (Kelly's image PD, calibrated IBVS, Broyden IBVS, adaptive Jacobian) and the paper's "
                 "scheme designed for each cell's camera (avservo.design's default rules) on the same "
                 "plant, reference and sampled camera model over a grid: pixel noise; frame rate x latency; "
                 "calibration scale and rotation error (they matter only for the calibrated schemes); the initial "
                 "arm-parameter error; dropped frames (independent and in bursts). One factor at a time around a nominal cell (60 Hz, no latency, 0.5 px), the "
                 "rate x latency factor as a full product; every cell with 20 seeds, in parallel through "
                 "avservo.simulate_many. Writes into DIR: runs.parquet and runs.csv (one row per run), "
                 "summary.json, figures/, report.md and a self-contained report.html with the verdict, config.toml "
                 "(the base config) and compare.toml (this grid: pass it back with --config to repeat), and "
                 "store/ (the runs as they finish; a run killed or stopped with Ctrl-C resumes when the same "
                 "command is given again).") + "\n\n"
            "A --config file (TOML; unknown keys are refused):\n\n"
            + "\n".join("    " + ln for ln in CONFIG_EXAMPLE.splitlines()) + "\n\n"
            + ("Default grid: 31 cells x 9 controllers x 20 seeds of 20 s (docs/compare.md gives the measured "
                   "wall time); --quick: 10 cells, 20 seeds, 8 s runs (rms over the last 4 s).")),
        epilog=("examples:  avservo compare  |  avservo compare --out cmp  |  avservo compare --quick --out cmp-quick  |  "
                "avservo compare --config cmp/compare.toml --out cmp2.  Exit status: 0 done, 1 a chunk failed "
                "outside the simulation, 2 bad option, config or directory (nothing run), 130 interrupted."))
    add_out(s, DEFAULT_OUT, f"output directory (default: {DEFAULT_OUT}): new or empty (or holding this same "
            "comparison, which then resumes); otherwise refused unless --force")
    add_config(s, "base config, grid and variant rules (see above); keys it omits keep their defaults")
    s.add_argument("--quick", action="store_true",
                   help="the quick grid (10 cells, 20 seeds, 8 s runs) as the defaults that --config overrides")
    add_force(s, "write into a non-empty DIR: its store of another comparison is discarded, files of the "
              "same name are overwritten, others are left alone")
    add_workers(s, "parallel threads (default: one per CPU core)")
    add_format(s, f"figure file format, one of: {', '.join(FORMATS)} (default: png; report.html always embeds "
               "the figures)")
    s.set_defaults(func=cmd_compare)
    return s


# ---------------------------------------------------------------- command

def _read_config(args: argparse.Namespace) -> tuple[Any, str, Grid, Variants]:
    import avservo.config
    from avservo import compare
    from avservo import sweep
    if args.config is None:
        try:
            return (*sweep.parse_base({"preset": "default"}), compare.Grid.quick_grid() if args.quick else compare.Grid(),
                    compare.Variants())
        except ValueError as e:
            raise UsageError(one_line(e)) from None
    p = Path(args.config)
    if not p.is_file():
        raise UsageError(f"config file '{p}' not found")
    try:
        doc = avservo.config.parse_toml(p.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as e:  # ConfigError: invalid TOML, or nested too deeply
        raise UsageError(f"config file '{p}' is not valid TOML: {one_line(e)}") from None
    try:
        base, source, grid, var = compare.parse_doc(doc, p.parent, quick=args.quick)
    except ValueError as e:
        raise UsageError(f"config file '{p}': {one_line(e)}") from None
    return base, f"{source} (from `{p}`)", grid, var


def _check_out(out: Path, force: bool, fingerprint: str) -> bool:
    """Refuse an unusable --out before anything runs; True when DIR holds this same comparison (resume)."""
    for parent in [out, *out.parents]:
        if parent.exists():
            if not parent.is_dir():
                what = "exists and is not a directory" if parent == out else f"is under '{parent}', a regular file"
                raise UsageError(f"--out '{out}' {what}")
            break
    from avservo.output.outdir import OutputError, check_writable
    try:
        check_writable(out)  # e.g. /proc/x, a read-only directory: one line, before anything runs
    except OutputError as e:
        raise UsageError(str(e)) from None
    if not out.is_dir() or not any(out.iterdir()):
        return False
    man = out / "store" / "sweep.json"
    if man.is_file():
        try:
            same = json.loads(man.read_text(encoding="utf-8")).get("fingerprint") == fingerprint
        except (OSError, ValueError):
            same = False
        if same:
            return True
    if not force:
        raise UsageError(f"output directory '{out}' is not empty and holds no run of this comparison; use --force to "
                         "write into it anyway, or choose another --out")
    return False


def cmd_compare(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo compare`: run (or resume) the comparison's runs, then write its outputs; the exit status."""
    from rich.console import Console

    from avservo import compare
    from avservo import sweep
    from avservo.sweep.progress import run_with_progress

    t_start = time.perf_counter()
    console = Console(highlight=False)
    base, source, grid, var = _read_config(args)
    try:
        with warnings.catch_warnings():  # the plan's warnings on one line each, as avservo sweep prints them
            warnings.simplefilter("ignore", sweep.SweepWarning)
            plan, cases = compare.make_plan(base, grid, var, source)
    except ValueError as e:  # SpecError (a bad grid point, named), ConfigError
        where = f"config file '{args.config}': " if args.config else ""
        raise UsageError(where + one_line(e)) from None
    out = Path(args.out)
    resume = _check_out(out, args.force, plan.fingerprint)
    for note in plan.notes:  # once --out is known good
        print(f"avservo compare: warning: {note}", file=sys.stderr)
    store = sweep.Store(out / "store")
    try:
        store.lock()
    except sweep.StoreError as e:
        raise UsageError(str(e)) from None
    runner = sweep.ThreadRunner(args.workers)
    try:
        if not resume:
            store.clear()
            store.start(plan, signals=None, command="avservo " + shlex.join(list(argv)))
        done = store.done_ids(plan=plan)
        for f, why in store.set_aside:  # a damaged or inconsistent part: renamed *.bad, its runs run again
            console.print(f"set aside '{f}' ({why}); its runs run again", soft_wrap=True)
        todo = [i for i in range(plan.n_runs) if i not in done]
        console.print(f"avservo compare: {plan.n_runs} runs ({len(cases.cells)} cells x {len(grid.controllers)} "
                      f"controllers x {grid.seeds} seeds, {grid.duration:g} s each) on {runner.describe()}"
                      + (f"; resuming, {len(done)} already done" if done else ""), soft_wrap=True)
        wall_runs, ran, engine = 0.0, 0, runner.describe()
        if todo:
            status: Optional[int]
            ex, status = run_with_progress(console, plan, store, runner, todo, done, None, None, command="compare")
            if status is not None or ex is None:
                return status if status is not None else 1
            wall_runs, ran = ex.wall_s, ex.ran
        tab = store.merge(plan)
    except sweep.StoreError as e:  # e.g. a part written by another comparison
        raise UsageError(str(e)) from None
    except OSError as e:  # a full disk while writing the table or the manifest: the parts are kept
        raise UsageError(f"cannot write to --out '{out}' ({e.strerror or e}); the finished runs are kept in "
                         f"'{out / 'store' / 'parts'}': free space and re-run the same command") from None
    finally:
        runner.close()
        store.unlock()
    try:
        _write_outputs(out, args, argv, base, source, grid, var, tab, cases, (wall_runs, ran, engine, t_start), console)
    except OSError as e:  # a full disk while writing the report: the runs are kept in the store
        raise UsageError(f"cannot write to --out '{out}' ({e.strerror or e}); the finished runs are kept in "
                         f"'{out / 'store' / 'parts'}': free space and re-run the same command") from None
    return 0


def _write_outputs(out: Path, args: argparse.Namespace, argv: Sequence[str], base: Any, source: str, grid: Grid,
                   var: Variants, tab: pa.Table, cases: Cases, timing: tuple[float, int, str, float],
                   console: Console) -> None:
    import avservo

    from avservo import atomic
    from avservo import compare
    from avservo.compare import figures as compare_figures
    from avservo.compare import report as compare_report
    from avservo import metrics as M
    from avservo.output import document, figfiles

    wall_runs, ran, engine, t_start = timing
    cols = compare.runs_table(tab, cases)
    an = compare.analyse(cols, cases, grid)
    compare.write_table(cols, out / "runs.parquet", out / "runs.csv")
    atomic.write_text(out / "config.toml", avservo.dump_config(base))
    atomic.write_text(out / "compare.toml", compare.dump_doc(grid, var, "config.toml"))
    captions = {
        "compare_noise": "rms |e_c| over the last window against the pixel noise, every controller: mean over the "
                         "completed seeds with the 95 % t-interval; x at the top: every run of the cell failed",
        "compare_scale_error": "rms |e_c| against the calibration scale error (what the calibrated schemes believe)",
        "compare_phi_error": "rms |e_c| against the calibration rotation error",
        "compare_a_hat_ratio": "rms |e_c| against the initial arm parameters a_hat(0) / a",
        "compare_rate_latency": "mean rms |e_c| over frame rate × latency, one panel per controller",
        "compare_effort": "control effort (rms |τ| over the run) and torque chatter (rms |Δτ/Δt| tick by tick, last "
                          "window) against the pixel noise",
        "compare_failures": "failure rate of every controller in every cell (number: failed runs)",
    }
    figs = {stem: figfiles.figure_file(fig, out, stem, args.format, captions.get(stem, stem))
            for stem, fig in compare_figures.figures(an).items()}
    files = [("report.md", "this report"), ("report.html", "this report, self-contained (figures embedded)"),
             ("runs.parquet", "every run: controller, cell (rate, latency, noise, scale_error, phi_error, "
              "a_hat_ratio), seed, status, failed, fail_kind, metrics, the core's wall time"),
             ("runs.csv", "the same table as CSV"), ("summary.json", "every number of the report"),
             ("config.toml", "the base config of the runs (before the grid's per-cell settings)"),
             ("compare.toml", "the grid and the variant rules; `--config compare.toml` repeats this comparison")]
    # DIR/store (the runs as the sweep machinery stored them, for resuming) is not part of the output set: not listed
    files += [(f.path, f.caption) for f in figs.values()]
    import avservo
    ver = avservo.__version__
    n_runs = len(cols["run_id"])
    meta = {"command": "avservo " + shlex.join(list(argv)), "version": ver, "base_source": source,
            "ran": ran, "run_wall_s": wall_runs, "runs_per_s": (ran / wall_runs) if wall_runs > 0 else None,
            "engine": engine, "files": files, "variants": var.as_dict(), "base": base,
            "wall_s": time.perf_counter() - t_start}
    doc = compare_report.build(an, meta, figs)
    document.write(doc, out, title="avservo compare")
    wall = time.perf_counter() - t_start
    summ = {"analysis": an, "wall_time_s": {"runs": wall_runs, "total": wall}, "runs_run": ran, "n_runs": n_runs,
            "runs_per_s": meta["runs_per_s"], "variants": var.as_dict(), "command": meta["command"]}
    atomic.write_text(out / "summary.json", json.dumps(M.json_safe(summ), indent=1))
    from rich.markup import escape
    console.print(escape(compare_report.markdown_summary(an).replace("**", "")), soft_wrap=True)
    rate = f", {ran / wall_runs:.0f} runs/s" if wall_runs > 0 else ""
    console.print(f"avservo compare: {ran} runs in {wall_runs:.1f} s{rate}; total wall time {wall:.1f} s; "
                  f"wrote {out}/ (report.html, report.md, runs.parquet, runs.csv, summary.json, figures/, config.toml, "
                  "compare.toml, store/)", soft_wrap=True)
