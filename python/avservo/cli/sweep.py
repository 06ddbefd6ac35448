"""Command line: `avservo sweep SPEC.toml --out DIR` (argparse glue around avservo.study).

Exit status: 0 every run of the sweep is done (diverged runs are results, counted in the table);
1 a chunk failed outside the simulation (a crashed worker; what finished is kept); 2 a bad option, spec,
point or output directory (nothing run); 130 stopped by Ctrl-C (what finished is kept: re-run the same
command to run the rest).
"""
from __future__ import annotations

import argparse
import json
import shlex
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence, TypeVar, Union

from avservo.cli.options import ParagraphsFormatter, add_force, add_format, add_out, add_workers
from avservo.cli.options import workers as _workers
from avservo.output.errors import UsageError, one_line
from avservo.sweep.progress import run_with_progress

if TYPE_CHECKING:
    import pyarrow as pa
    from rich.console import Console

    from avservo.sweep.execute import ExecStats
    from avservo.sweep.plan import Plan
    from avservo.sweep.runners import DaskRunner, ThreadRunner
    from avservo.sweep.spec import Spec
    from avservo.sweep.store import Store

    _Runner = Union[ThreadRunner, DaskRunner]


_P = TypeVar("_P", bound=argparse.ArgumentParser)


DEFAULT_OUT = "avservo-sweep"


SPEC_EXAMPLE = """\
[base]
preset = "default"
set = { "solver.duration" = 20.0 }

[[axis]]
field = "camera.phi"
linspace = [-1.4, 1.4, 15]

[[axis]]
name = "gamma"
field = ["control.gamma_1", "control.gamma_2"]
logspace = [1e-7, 1e-4, 7]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px"]
"""


def register(sub: argparse._SubParsersAction[_P]) -> _P:
    """Add the `sweep` subcommand to the subparsers of ``avservo``."""
    from avservo.sweep.metrics import DEFAULT_METRICS, METRICS

    s = sub.add_parser(
        "sweep", help="run a parameter study from a TOML spec (resumable; in-process or on a Dask cluster)",
        formatter_class=ParagraphsFormatter,
        description=(
            ("Run every point of a sweep spec and store one row per run in DIR/results.parquet: the swept values, the "
            "seed, the status (ok, diverged with the reason, config_error), the metrics, the wall time. Every point "
            "is validated before anything runs. Results are written as each chunk of runs finishes (DIR/parts/, each "
            "file written to a temporary name, then renamed), so re-running the same command after a crash, a kill "
            "or Ctrl-C runs only what is missing.  At the end: a summary table (also DIR/summary.md and "
            "summary.json) and figures (one axis: line plots; two: heatmaps; failed runs marked).") + "\n\n"
            "A spec:\n\n" + "\n".join("    " + ln for ln in SPEC_EXAMPLE.splitlines()) + "\n\n"
            + ("Axes: field = a dotted config path (e.g. camera.phi, control.gamma_1, initial.q[1]) or a list of paths "
            "set to the same value; values = [...], linspace = [start, stop, num] or logspace = [start, stop, num] "
            "(endpoints are values, not exponents). [sweep]: design = \"grid\" (product, last axis fastest), "
            "\"random\" or \"lhs\" (Latin hypercube) with samples = N and seed = S, the axes then give range = "
            "[lo, hi] (scale = \"log\" for log-uniform) or a set of values; seeds = N (or a list) noise seeds per "
            "point, set as sampling.seed (sampled mode; a warning for points without noise, drops or outliers); converged = "
            "{rms_e_c_last = 2.0, peak_tau = 1000.0} (the default), the thresholds of the converged column beside "
            "status; window = S, the metrics window (default min(10 s, half the "
            "run)); invalid = \"error\" (default) or \"record\" (keep invalid points as config_error rows).") + "\n\n"
            f"Metrics (default: {', '.join(DEFAULT_METRICS)}):\n"
            + "\n".join(f"  {m.name:<16} [{m.unit}] {m.doc}" for m in METRICS.values())),
        epilog=(
            "examples:  avservo sweep study.toml --out study  |  avservo sweep study.toml --out study --dask local "
            "--workers 2  |  avservo sweep study.toml --out study --scheduler tcp://127.0.0.1:8786  |  "
            "avservo sweep study.toml --dry-run.  Exit status: 0 done, 1 a chunk failed outside the simulation, "
            "2 bad option, spec, point or directory (nothing run), 130 interrupted (re-run to resume)."))
    s.add_argument("spec", metavar="SPEC.toml", help="the sweep spec (TOML); see above")
    add_out(s, DEFAULT_OUT, f"output directory (default: {DEFAULT_OUT}). New or empty: the sweep starts; holding "
            "this same sweep: it resumes; holding another one: refused unless --force")
    eng = s.add_mutually_exclusive_group()
    eng.add_argument("--dask", metavar="local", choices=("local",), default=None,
                     help="run on a dask.distributed LocalCluster started here (N worker processes, one thread "
                     "each); needs the optional dependencies: pip install 'avservo[dask]'")
    eng.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                     help="run on an existing Dask cluster (every worker must have the same avservo installed)")
    add_workers(s, "in-process threads or LocalCluster worker processes (default: one per CPU core); not with "
                "--scheduler")
    s.add_argument("--signals", metavar="NAMES", nargs="?", const="all", default=None,
                   help="also store each run's signals (DIR/signals/, zstd-compressed Parquet, one row per run, one "
                   "list column per component: t, e_c_1, e_c_2, ...): all of them, or a comma-separated list such as "
                   "e_c,tau. Read one back with avservo.study.load_signals(DIR, run_id)")
    s.add_argument("--chunk-size", metavar="N", type=_workers, default=None,
                   help="runs per chunk (default: about 1 s of work per chunk from the measured cost per run)")
    add_force(s, "start over: remove the sweep files of DIR (sweep.json, parts/, signals/, results.parquet, "
              "summary, figures/) and run everything again")
    s.add_argument("--dry-run", action="store_true", help="validate every point and print the plan; run nothing")
    add_format(s)
    s.add_argument("--no-figures", action="store_true", help="write no figures")
    s.set_defaults(func=cmd_sweep)
    return s


def _signal_names(arg: Optional[str]) -> Optional[list[str]]:
    if arg is None:
        return None
    from avservo.api import SIGNAL_NAMES
    if arg == "all":
        return list(SIGNAL_NAMES)
    names = [x.strip() for x in arg.split(",") if x.strip()]
    bad = [n for n in names if n not in SIGNAL_NAMES]
    if bad or not names:
        raise UsageError(f"--signals: unknown signal {bad[0] if bad else arg!r}; signals: {', '.join(SIGNAL_NAMES)}")
    return list(dict.fromkeys(names))


# long: the sweep's stages (spec, plan, store, runner, execute, outputs) with their exit statuses in one place
def cmd_sweep(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo sweep`: validate the spec, run (or resume) the sweep, write the summary and figures; the exit status."""
    from rich.console import Console

    from avservo import sweep

    t_start = time.perf_counter()
    console = Console(highlight=False, stderr=False)
    err = Console(stderr=True, highlight=False)
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers applies to the in-process pool and --dask local; a scheduler's cluster has its "
                         "own workers")
    sig = _signal_names(args.signals)
    try:
        spec = sweep.load_spec(args.spec)
    except FileNotFoundError as e:
        raise UsageError(one_line(e)) from None
    except ValueError as e:  # SpecError, ConfigError
        raise UsageError(f"spec file '{args.spec}': {one_line(e)}") from None
    if spec.base_outside:
        console.print(f"note: the base config is '{spec.base_file}', outside the working directory (recorded in "
                      "sweep.json with its SHA-256)", soft_wrap=True)
    from avservo.sweep import plan as sweep_plan
    n_pts = sweep_plan.n_points(spec)
    if args.dry_run and n_pts > sweep_plan.DRY_RUN_FULL:  # a sample of the points: instant at any size
        pre = sweep_plan.preview(spec)
        if pre.first_error is not None and spec.invalid == "error":
            raise UsageError(f"spec file '{args.spec}': {pre.first_error} ({pre.n_bad} invalid of {pre.checked} points "
                             "checked)")
        _print_plan(console, spec, pre.n_points, f"{pre.checked} of {pre.n_points} points checked (spread over the "
                    "plan; a run checks every point before it starts)"
                    + (f", {pre.n_bad} of them kept as config_error rows" if pre.n_bad else ", all valid"))
        return 0
    try:
        with warnings.catch_warnings():  # the plan's warnings are printed below and kept in the summary
            warnings.simplefilter("ignore", sweep.SweepWarning)
            if n_pts > 20000:
                with console.status(f"validating {n_pts} points"):
                    plan = sweep.make_plan(spec, signals=sig)
            else:
                plan = sweep.make_plan(spec, signals=sig)
    except ValueError as e:
        raise UsageError(f"spec file '{args.spec}': {one_line(e)}") from None
    for note in plan.notes:
        err.print(f"avservo sweep: warning: {note}", soft_wrap=True, markup=False)

    if sig:  # before anything runs: how much --signals stores, and chunks capped to fit in memory
        est = sweep_plan.signal_estimate(plan, sig)
        console.print(f"--signals: about {_bytes(est.per_run_bytes)} per run, {_bytes(est.total_bytes)} for the "
                      f"{plan.n_runs} runs (uncompressed; zstd-compressed in signals/), chunks of at most "
                      f"{est.chunk_cap} run{'s' if est.chunk_cap != 1 else ''}", soft_wrap=True)
        free = _free_bytes(Path(args.out))
        if free is not None and est.total_bytes > free:
            err.print(f"avservo sweep: warning: --signals may need more than the {_bytes(free)} free where --out "
                      f"'{args.out}' is (about {_bytes(est.total_bytes)} before compression); a full disk stops the "
                      "sweep, keeping what finished", soft_wrap=True)
    if args.dry_run:
        _print_plan(console, spec, plan.n_points, "every point valid"
                    + (f" except {len(plan.invalid)} kept as config_error rows" if plan.invalid else ""))
        return 0

    out = Path(args.out)
    from avservo.output.outdir import OutputError, check_writable
    try:
        check_writable(out)  # before anything runs: not a file, not under one, writable
    except OutputError as e:
        raise UsageError(str(e)) from None
    store = sweep.Store(out)
    prev = None
    if out.is_dir():
        try:
            prev = store.existing()
        except sweep.StoreError as e:
            if not args.force:
                raise UsageError(str(e)) from None
        if prev is None and not store.only_ours() and not args.force:
            raise UsageError(f"output directory '{out}' is not empty and holds no sweep; use --force to write into "
                             "it anyway, or choose another --out")
        if prev is not None and prev.get("fingerprint") != plan.fingerprint and not args.force:
            what = _difference(prev, plan, sig)
            raise UsageError(f"output directory '{out}' holds another sweep ({what}); use --force to discard it and "
                             "start over, or choose another --out")
    runner: Optional[_Runner] = None
    if prev is None or args.force:
        # a fresh sweep: start or reach the cluster before anything is written (a bad --scheduler leaves no trace)
        runner = _runner(args, console)
    try:
        store.lock()
    except (sweep.StoreError, OSError) as e:
        if runner is not None:
            runner.close()
        raise UsageError(str(e) if isinstance(e, sweep.StoreError) else f"cannot write to --out '{out}': {e}") from None
    try:
        if args.force and out.is_dir():
            store.clear()
            prev = None
        if prev is None:
            store.start(plan, signals=sig, command="avservo " + shlex.join(list(argv)))
        elif not (out / "base.toml").exists():
            store.write_copies(plan)
        done = store.done_ids(plan=plan)
        for f, why in store.set_aside:  # a damaged or inconsistent part: renamed *.bad, its runs run again
            console.print(f"set aside '{f}' ({why}); its runs run again", soft_wrap=True)
        n_invalid = sweep.record_invalid(plan, store, done)
        todo = [i for i in range(plan.n_runs) if i not in done]
        resumed = len(done) - n_invalid if prev is not None else 0
        if prev is not None:
            console.print(f"resuming '{out}': {len(done)} of {plan.n_runs} runs already done"
                          + (f", {len(todo)} to run" if todo else ", nothing to run"), soft_wrap=True)
        ex: Optional[ExecStats] = None
        wall_exec = 0.0
        if todo:
            runner = runner or _runner(args, console)
            console.print(f"running {len(todo)} of {plan.n_runs} runs ({plan.n_points} points x {plan.spec.n_seeds} "
                          f"seed{'s' if plan.spec.n_seeds != 1 else ''}) on {runner.describe()}", soft_wrap=True)
            ex, status = run_with_progress(console, plan, store, runner, todo, done, sig, args.chunk_size)
            # a second Ctrl-C (130) or a crashed chunk (1) returns no ExecStats: exit with the status
            if status is not None or ex is None:
                return status if status is not None else 1
            wall_exec = ex.wall_s
        tab = store.merge(plan)
        summ = sweep.summarize(tab, plan.spec.metrics)
        summ["session"] = {"runs": ex.ran if ex else 0, "wall_s": wall_exec,
                           "runs_per_s": (ex.ran / wall_exec) if ex and wall_exec > 0 else None,
                           "chunks": ex.chunks if ex else 0,
                           "chunk_sizes": _range(ex.chunk_sizes) if ex else None,
                           "resumed_from": resumed, "engine": runner.describe() if runner else None,
                           "total_s": None}
        figs: dict[str, Path] = {}
        if not args.no_figures:
            figs = _figures(tab, plan, out, args.format, err)
        summ["session"]["total_s"] = time.perf_counter() - t_start
        _write_summary(out, plan, summ, figs, args)
        _print_summary(console, plan, summ, out, figs)
        return 0
    except sweep.StoreError as e:
        raise UsageError(str(e)) from None
    except OSError as e:  # a full disk while writing the table, summary or manifest: the parts are kept
        raise UsageError(f"cannot write to --out '{out}' ({e.strerror or e}); the finished runs are kept in "
                         f"'{out / 'parts'}': free space and re-run the same command") from None
    finally:
        if runner is not None:
            runner.close()
        store.unlock()


def _free_bytes(out: Path) -> Optional[int]:
    """Free bytes on the file system of --out (or of its nearest existing parent), None if unknown."""
    import shutil
    p = out
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return int(shutil.disk_usage(p).free)
    except OSError:
        return None


def _bytes(n: int) -> str:
    for unit, k in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= k:
            return f"{n / k:.3g} {unit}"
    return f"{n} bytes"


def _range(xs: Sequence[int]) -> Optional[list[int]]:
    return [int(min(xs)), int(max(xs))] if xs else None


def _difference(prev: dict[str, Any], plan: Plan, sig: Optional[Sequence[str]]) -> str:
    sp = plan.spec
    if prev.get("n_runs") != plan.n_runs:
        return f"{prev.get('n_runs')} runs there, {plan.n_runs} in this spec"
    if [a.get("name") for a in prev.get("axes", [])] != [a.name for a in sp.axes]:
        return "other axes"
    if prev.get("metrics") != list(sp.metrics):
        return "other metrics"
    if (prev.get("signals") or None) != (list(sig) if sig else None):
        return "started " + ("with --signals " + ",".join(prev["signals"]) if prev.get("signals") else "without --signals")
    return "other values, base config or avservo version"


def _runner(args: argparse.Namespace, console: Console) -> _Runner:
    from avservo import sweep
    if args.dask or args.scheduler:
        try:
            import dask  # noqa: F401
            import distributed  # noqa: F401
        except ImportError:
            raise UsageError("--dask and --scheduler need dask and distributed: pip install 'avservo[dask]'") from None
        try:
            if args.scheduler:
                with console.status(f"connecting to {args.scheduler}"):
                    r = sweep.DaskRunner.connect(args.scheduler)
                    r.check_workers()
                return r
            with console.status("starting a Dask LocalCluster"):
                r = sweep.DaskRunner.local(args.workers)
                r.check_workers()  # also imports avservo in every worker before the first chunk
                return r
        except sweep.StoreError:
            raise
        except OSError as e:
            raise UsageError(f"--scheduler {args.scheduler}: cannot connect ({one_line(e)})") from None
        except Exception as e:  # noqa: BLE001 - e.g. TimeoutError, a bad address
            where = f"--scheduler {args.scheduler}" if args.scheduler else "--dask local"
            raise UsageError(f"{where}: {one_line(e)}") from None
    return sweep.ThreadRunner(args.workers)


def _figures(tab: pa.Table, plan: Plan, out: Path, fmt: str, err: Console) -> dict[str, Path]:
    from avservo import sweep
    from avservo.sweep import figures as sweep_figures
    try:
        figs = sweep_figures.sweep_figures(tab, plan, sweep.METRICS)
        paths = sweep_figures.save_all(figs, out / "figures", fmt)
        return {stem: p for stem, p in zip(figs, paths)}
    except Exception as e:  # noqa: BLE001 - the table is the result; a figure problem must not lose it
        err.print(f"avservo sweep: warning: figures not drawn: {one_line(e)}")
        return {}


def _fmt(x: Any) -> str:
    from avservo.output.numbers import g
    return g(x, 4) if isinstance(x, (int, float)) or x is None else str(x)


def _summary_rows(plan: Plan, summ: Mapping[str, Any]) -> list[tuple[str, str]]:
    from avservo import sweep
    rows = [("runs", f"{summ['n_runs']} ({plan.n_points} points x {plan.spec.n_seeds} seeds)")]
    for k, v in summ["by_status"].items():
        rows.append((f"status {k}", str(v)))
    if summ.get("n_converged") is not None:
        rows.append(("converged", f"{summ['n_converged']} of {summ['n_runs']} "
                                  f"({sweep.describe_converged(plan.spec.converged)})"))
    for note in plan.notes:
        rows.append(("warning", note))
    for r, n in summ["reasons"].items():
        rows.append(("  stop reason", f"{n} x {r}"))
    for m, d in summ["metrics"].items():
        unit = sweep.METRICS[m].unit
        if d["n"]:
            rows.append((f"{m} [{unit}]", f"min {_fmt(d['min'])}, median {_fmt(d['median'])}, max {_fmt(d['max'])} "
                                          f"(over {d['n']} ok runs)"))
        else:
            rows.append((f"{m} [{unit}]", "no value"))
    se = summ["session"]
    if se["runs"]:
        rows.append(("this session", f"{se['runs']} runs in {se['wall_s']:.2f} s, {se['runs_per_s']:.0f} runs/s, "
                                     f"{se['chunks']} chunks of {se['chunk_sizes'][0]}-{se['chunk_sizes'][1]} runs, "
                                     f"{se['engine']}"))
    return rows


def _write_summary(out: Path, plan: Plan, summ: Mapping[str, Any], figs: Mapping[str, Path],
                   args: argparse.Namespace) -> None:
    from avservo import atomic
    from avservo import metrics as M
    sp = plan.spec
    lines = [f"# Sweep `{sp.name}`", "",
             f"Base: {sp.base_source}. Design: {sp.design}" + (f" ({sp.samples} samples, seed {sp.design_seed})"
                                                               if sp.design != "grid" else "")
             + f"; {plan.n_points} points x {sp.n_seeds} seed{'s' if sp.n_seeds != 1 else ''} = {plan.n_runs} runs.",
             "", "Axes:", ""]
    for a in sp.axes:
        vals = (f"{len(a.values)} values from {_fmt(a.values[0])} to {_fmt(a.values[-1])} ({a.source})"
                if a.values is not None  # no values: the axis has a range
                else f"range [{_fmt(a.range[0])}, {_fmt(a.range[1])}] ({a.scale})")  # type: ignore[index]
        lines.append(f"- `{a.name}`: " + ", ".join(f"`{f}`" for f in a.fields) + f"; {vals}")
    lines += ["", "| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {v.replace('|', chr(92) + '|')} |" for k, v in _summary_rows(plan, summ)]  # |sin q2| in a cell
    lines += ["", "Table: `results.parquet` (one row per run; metrics null where undefined: a run that stopped early "
              "keeps only the peaks up to the stop)."]
    if figs:
        lines += ["", "## Figures", ""] + [f"![{k}](figures/{p.name})" for k, p in figs.items()]
    atomic.write_text(out / "summary.md", "\n".join(lines) + "\n")
    atomic.write_text(out / "summary.json", json.dumps(M.json_safe(summ), indent=1))


def _print_summary(console: Console, plan: Plan, summ: Mapping[str, Any], out: Path,
                   figs: Mapping[str, Path]) -> None:
    from rich.table import Table
    tb = Table(title=f"avservo sweep: {plan.spec.name}", show_header=True, header_style="bold")
    tb.add_column("quantity")
    tb.add_column("value")
    from rich.markup import escape
    for k, v in _summary_rows(plan, summ):
        tb.add_row(escape(k), escape(v))
    console.print(tb)
    console.print(f"wrote {out}/ (results.parquet, summary.md, summary.json, sweep.json, parts/"
                  + (", signals/" if (out / "signals").is_dir() else "") + (", figures/)" if figs else ")"),
                  soft_wrap=True)


def _print_plan(console: Console, sp: Spec, n_points: int, checked: str) -> None:
    from rich.markup import escape
    from rich.table import Table
    tb = Table(title=f"avservo sweep --dry-run: {sp.name}", show_header=True, header_style="bold")
    tb.add_column("axis")
    tb.add_column("fields")
    tb.add_column("values")
    for a in sp.axes:
        vals = (", ".join(_fmt(v) for v in a.values[:8]) + (f", ... ({len(a.values)})" if len(a.values) > 8 else "")
                if a.values is not None  # no values: the axis has a range
                else f"[{_fmt(a.range[0])}, {_fmt(a.range[1])}] {a.scale}")  # type: ignore[index]
        tb.add_row(escape(a.name), escape(", ".join(a.fields)), escape(vals))
    console.print(tb)
    console.print(f"{n_points} points x {sp.n_seeds} seed{'s' if sp.n_seeds != 1 else ''} = {n_points * sp.n_seeds} runs; "
                  f"base: {sp.base_source}; metrics: {', '.join(sp.metrics)}; {checked}", soft_wrap=True)
