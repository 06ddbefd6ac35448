"""avservo benchmark: one command, writes bench/results.md.

    python bench/run.py            # full run (several minutes)
    python bench/run.py --quick    # CI smoke, tiny sizes (< 60 s)
    python bench/run.py --quick --out /tmp/x.md

Contenders, timed in this process in alternating order (each round rotates the order):
  avservo         avservo.simulate, dopri5 (Rust core)
  scipy-ref       tests/reference_loop.py simulate_reference, scipy solve_ivp RK45 (plain Python RHS)
  python-control  bench/pycontrol_loop.py, control.interconnect + input_output_response RK45
Accuracy is measured against avservo at rtol = atol = 1e-12 on the same output grid.

Sections 5-6 time the sampled loop: the hybrid 100 s run against the continuous one (both
avservo.simulate, alternating), and avservo.Controller.step called from Python once per tick on
the inputs of a hybrid run, against the same law as a numba @njit function
(bench/numba_controller.py, if numba is installed) and the numpy reference
(tests/reference_hybrid.py); every contender's tau is compared with the run's.
Then bench/work_precision.py (issue 12; skipped with --no-work-precision) writes its own marked
section `work_precision` of the same file and the figure work_precision.png (+ .svg) beside it:
work-precision of every avservo method against scipy (LSODA, DOP853, Radau, RK45; Python and numba
RHS), numbalsoda, diffrax and python-control, and the batch against diffrax's vmap and numbalsoda
in a numba prange loop. Its optional contenders need `bench/setup` (numbalsoda, jax, diffrax);
without it they are listed as not run. It reuses the fused RHS cost of section 4 (a).
With it, bench/stiff_candidates.py writes the section `stiff_candidates`: the work (RHS-equivalents,
LU factorizations) that scipy's BDF and an RKC prototype need against the core's adaptive pairs.
This script reports numbers; it asserts nothing about speed.
"""

from __future__ import annotations

import argparse
import gc
import glob
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "bench"), str(ROOT / "tests")]

import control  # noqa: E402
import scipy  # noqa: E402

import pycontrol_loop  # noqa: E402
import reference_loop  # noqa: E402

try:
    import avservo
    AVSERVO_ERR = None
except Exception as e:  # package not built: report it, run the rest
    avservo = None
    AVSERVO_ERR = f"{type(e).__name__}: {e}"

# Paper run of the benchmark (docs/api.md names).
BASE_OVERRIDES = {"control": {"gamma_1": 1e-5, "gamma_2": 1e-5},
                  "initial": {"filters": "steady_state"}}
OUTPUT_DT = 0.01
TRUTH_TOL = 1e-12

SIZES = {
    # T: horizon [s]; tols: rtol = atol values; rounds: alternating rounds; budget: seconds per
    # (contender, tol) after which a contender stops repeating (it still runs >= 2 times);
    # many_*: simulate_many batch.
    # hy_*: hybrid vs continuous run (section 5); cs_*: Controller.step (section 6): horizon of
    # the input run [s] (one call per 1 kHz tick), rounds, ticks given to the numpy reference.
    "full": dict(T=100.0, tols=(1e-6, 1e-8, 1e-10), rounds=5, budget=120.0,
                 many_n=1000, many_T=20.0, many_out_dt=0.1, many_rounds=3,
                 hy_T=100.0, hy_rounds=15, cs_T=100.0, cs_rounds=7, cs_numpy_ticks=3000),
    "quick": dict(T=1.0, tols=(1e-6, 1e-8, 1e-10), rounds=2, budget=2.0,
                  many_n=16, many_T=1.0, many_out_dt=0.1, many_rounds=1,
                  hy_T=2.0, hy_rounds=2, cs_T=1.0, cs_rounds=1, cs_numpy_ticks=100),
}
HEAD_TOL = 1e-8

# The hybrid run of sections 5-6: preset default, sampled loop (1 kHz controller, 60 Hz camera),
# camera noise 0.3 px and quantization 0.1 px (crates/avservo-bench: avservo_bench::hybrid_config).
HYBRID_OVERRIDES = {"sampling": {"mode": "sampled"},
                    "vision": {"noise_std": 0.3, "quantization": 0.1}}
HYBRID_RATIO_TARGET = 3.0
STEP_TARGET_NS = 2000.0


# ---------------------------------------------------------------- configs and contenders

def config_dict(T: float, tol: float, out_dt: float = OUTPUT_DT, **extra) -> dict:
    """Nested config dict (docs/api.md); validated by avservo when it is importable."""
    ov = {"control": dict(BASE_OVERRIDES["control"]),
          "initial": dict(BASE_OVERRIDES["initial"], **extra.get("initial", {})),
          "solver": {"method": "dopri5", "duration": T, "rtol": tol, "atol": tol,
                     "output_dt": out_dt}}
    if avservo is not None:
        return avservo.preset("paper", overrides=ov).model_dump()
    d = reference_loop.paper_config_dict()
    for sec, vals in ov.items():
        d[sec].update(vals)
    return d


def grid(T: float, dt: float = OUTPUT_DT) -> np.ndarray:
    n = int(round(T / dt))
    return np.linspace(0.0, n * dt, n + 1)


def timed(fn):
    """(wall s, process CPU s, fn()) after a gc pass."""
    gc.collect()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


def run_avservo(d: dict):
    cfg = avservo.Config.model_validate(d)
    wall, cpu, res = timed(lambda: avservo.simulate(cfg))
    return wall, cpu, {"t": res.t, "q": res.q, "e_c": res.e_c, "n_rhs": res.stats.get("n_rhs")}


def run_scipy(d: dict, method: str = "RK45"):
    p = reference_loop.params_from_config_dict(d)
    tol = d["solver"]["rtol"]
    t_eval = grid(d["solver"]["duration"], d["solver"]["output_dt"])
    wall, cpu, res = timed(lambda: reference_loop.simulate_reference(
        p, t_eval=t_eval, rtol=tol, atol=d["solver"]["atol"], method=method))
    return wall, cpu, {"t": res["t"], "q": res["q"], "e_c": res["e_c"], "n_rhs": res["nfev"]}


def run_pycontrol(d: dict):
    s = d["solver"]
    wall, cpu, res = timed(lambda: pycontrol_loop.simulate(
        d, t_eval=grid(s["duration"], s["output_dt"]), rtol=s["rtol"], atol=s["atol"],
        method="RK45"))
    return wall, cpu, {"t": res["t"], "q": res["q"], "e_c": res["e_c"], "n_rhs": res["n_rhs"]}


CONTENDERS = {"avservo": run_avservo, "scipy-ref": run_scipy, "python-control": run_pycontrol}


def available() -> list[str]:
    return [c for c in CONTENDERS if c != "avservo" or avservo is not None]


# ---------------------------------------------------------------- measurement

def truth(T: float, cache: dict) -> tuple[dict, str]:
    """High-accuracy trajectory: avservo at rtol = atol = 1e-12 (scipy DOP853 if avservo is absent)."""
    if T not in cache:
        d = config_dict(T, TRUTH_TOL)
        if avservo is not None:
            cache[T] = (run_avservo(d)[2], "avservo dopri5, rtol = atol = 1e-12")
        else:
            cache[T] = (run_scipy(d, "DOP853")[2], "scipy-ref DOP853, rtol = atol = 1e-12")
    return cache[T]


def errors(res: dict, ref: dict) -> tuple[float, float]:
    """max_t |q - q_ref| [rad] and max_t |e_c - e_c_ref| [px] on the common output grid."""
    if res["t"].shape != ref["t"].shape or not np.allclose(res["t"], ref["t"], rtol=0, atol=1e-9):
        raise RuntimeError("output grids differ")
    return (float(np.max(np.abs(res["q"] - ref["q"]))),
            float(np.max(np.abs(res["e_c"] - ref["e_c"]))))


def alternate(jobs: dict[str, dict], rounds: int, budget: float) -> dict[str, dict]:
    """Time each contender on its config, alternating; round k starts at contender k mod n.
    A contender stops repeating once its total time exceeds `budget` (at least two runs each)."""
    names = list(jobs)
    out = {n: {"walls": [], "cpus": [], "res": None} for n in names}
    for k in range(rounds):
        order = names[k % len(names):] + names[:k % len(names)]
        for n in order:
            if k >= 2 and sum(out[n]["walls"]) > budget:
                continue
            wall, cpu, res = CONTENDERS[n](jobs[n])
            out[n]["walls"].append(wall)
            out[n]["cpus"].append(cpu)
            out[n]["res"] = res
    return out


def fmt_time(walls: list[float]) -> str:
    med = statistics.median(walls)
    if len(walls) == 1:
        return f"{med:.4g} s (n=1)"
    return f"{med:.4g} s [{min(walls):.4g} – {max(walls):.4g}] (n={len(walls)})"


# ---------------------------------------------------------------- sections

def cpu_busy_s() -> float:
    """Busy CPU seconds of the whole machine since boot (/proc/stat), 0 if unavailable."""
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0.0
    return (sum(f[:3]) + sum(f[5:8])) / os.sysconf("SC_CLK_TCK")  # user nice system irq softirq steal


def own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class OtherLoad:
    """CPU cores used by other processes on average between start() and stop()."""

    def __init__(self):
        self.t, self.busy, self.own = time.perf_counter(), cpu_busy_s(), own_cpu_s()

    def cores(self) -> float:
        wall = time.perf_counter() - self.t
        return max(0.0, (cpu_busy_s() - self.busy) - (own_cpu_s() - self.own)) / max(wall, 1e-9)


def machine() -> list[str]:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass

    def cmd(args):
        try:
            return subprocess.run(args, capture_output=True, text=True, cwd=ROOT,
                                  timeout=30).stdout.strip() or "n/a"
        except (OSError, subprocess.SubprocessError):
            return "n/a"

    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    aff = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return [
        f"- CPU: {cpu}; logical cores: {os.cpu_count()} (usable by this process: {aff}); memory: {mem}",
        f"- OS: {platform.platform()}; load average at start (1/5/15 min): {load}",
        f"- Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"control {control.__version__}, avservo "
        f"{getattr(avservo, '__version__', 'n/a') if avservo else 'not importable: ' + AVSERVO_ERR}",
        f"- {cmd(['rustc', '--version'])}; git commit {cmd(['git', 'rev-parse', '--short', 'HEAD'])}",
    ]


def measure(S: dict, tcache: dict) -> tuple[dict, str]:
    """Work-precision measurements on the paper run: {(tol, contender): row}, truth label."""
    T = S["T"]
    ref, ref_label = truth(T, tcache)
    table: dict = {}
    for tol in S["tols"]:
        d = config_dict(T, tol)
        meas = alternate({n: d for n in available()}, S["rounds"], S["budget"])
        for n, m in meas.items():
            eq, ee = errors(m["res"], ref)
            table[(tol, n)] = dict(walls=m["walls"], cpus=m["cpus"], med=statistics.median(m["walls"]),
                                   cpu=statistics.median(m["cpus"]), eq=eq, ee=ee,
                                   n_rhs=m["res"]["n_rhs"])
    return table, ref_label


def rows(S: dict, table: dict, tols) -> list[str]:
    out = ["| contender | tol | wall time, median [min – max] | CPU time | RHS evals | us / RHS "
           "| max err q [rad] | max err e_c [px] | wall / avservo | CPU / avservo |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for tol in tols:
        base = table.get((tol, "avservo"))
        for n in available():
            r = table[(tol, n)]
            rw = f"{r['med'] / base['med']:.0f}x" if base else "n/a"
            rc = f"{r['cpu'] / base['cpu']:.0f}x" if base else "n/a"
            out.append(f"| {n} | {tol:g} | {fmt_time(r['walls'])} | {r['cpu']:.4g} s "
                       f"| {r['n_rhs']} | {1e6 * r['med'] / r['n_rhs']:.3g} | {r['eq']:.2e} "
                       f"| {r['ee']:.2e} | {rw} | {rc} |")
    return out


def section_headline(S: dict, table: dict, ref_label: str, lines: list[str]) -> None:
    T = S["T"]
    lines += [f"## 1. Paper run, {T:g} s, rtol = atol = {HEAD_TOL:g}", "",
              "Preset `paper` with control.gamma_1 = gamma_2 = 1e-5, initial.filters = "
              f"\"steady_state\", output grid every {OUTPUT_DT} s, all contenders on the full "
              "horizon. Wall time of the whole call (integration and output signals) over "
              "alternating rounds; CPU time is the process CPU time (less sensitive to other load).",
              ""] + rows(S, table, [HEAD_TOL]) + [
              "", f"Errors: max over the output grid against {ref_label} on the same horizon. "
              f"Other processes used {table['other_load']:.2f} CPU cores on average while "
              "sections 1-2 were measured.", ""]


def section_wp(S: dict, tcache: dict, table: dict, ref_label: str, lines: list[str]) -> None:
    T = S["T"]
    lines += ["## 2. Work-precision", "",
              f"Same run, {T:g} s, at rtol = atol = tol; errors against {ref_label}.", ""]
    lines += rows(S, table, S["tols"]) + [""]
    lines += [f"python-control resolves block outputs by fixed-point iteration: each block's output "
              f"function runs {pycontrol_loop.output_passes_per_rhs()} times per closed-loop RHS "
              "(one pass for the state-only outputs, one per feedthrough level mrac -> cascade -> "
              "slotine_li, one confirming pass).", ""]
    # Independent check of the high-accuracy reference itself.
    ref, _ = truth(T, tcache)
    chk = run_scipy(config_dict(T, TRUTH_TOL), "DOP853")[2]
    eq, ee = errors(chk, ref)
    lines += [f"Check of the reference: scipy-ref with DOP853 at rtol = atol = 1e-12 differs from it "
              f"by {eq:.1e} rad (q) and {ee:.1e} px (e_c) over {T:g} s.", ""]


def section_many(S: dict, lines: list[str]) -> None:
    n, T = S["many_n"], S["many_T"]
    lines += [f"## 3. Batch throughput: simulate_many, {n} runs of {T:g} s", ""]
    if avservo is None:
        lines += [f"Not run: avservo not importable ({AVSERVO_ERR}).", ""]
        return
    ratios = np.linspace(0.85, 0.95, n)
    cfgs = [avservo.Config.model_validate(
        config_dict(T, 1e-8, S["many_out_dt"], initial={"a_hat_ratio": float(r)})) for r in ratios]
    walls: dict[int, list[float]] = {1: [], 2: []}
    load = OtherLoad()
    failed = {}
    for k in range(S["many_rounds"]):
        for w in ((1, 2) if k % 2 == 0 else (2, 1)):
            wall, _, out = timed(lambda: avservo.simulate_many(cfgs, workers=w))
            walls[w].append(wall)
            failed[w] = sum(isinstance(o, Exception) for o in out)
            del out
    med = {w: statistics.median(v) for w, v in walls.items()}
    lines += [f"Configs: the section-1 paper run, rtol = atol = 1e-8, duration {T:g} s, output grid "
              f"every {S['many_out_dt']} s, initial.a_hat_ratio spread over [0.85, 0.95]. "
              f"Rounds alternate the worker order.", "",
              "| workers | wall time | runs / s | failed runs |", "|---|---|---|---|"]
    for w in (1, 2):
        lines.append(f"| {w} | {fmt_time(walls[w])} | {n / med[w]:.1f} | {failed[w]} |")
    lines += ["", f"Speed-up workers=2 / workers=1: {med[1] / med[2]:.2f}x "
              f"(machine has {os.cpu_count()} logical cores; other processes used "
              f"{load.cores():.2f} cores on average during this section).", ""]


def find_rust_benches() -> list[list[str]]:
    """cargo commands for the Rust benches: `benches/*.rs` targets, bench binaries, and
    binary crates named *bench* (e.g. crates/avservo-bench)."""
    cmds = []
    for f in sorted(glob.glob(str(ROOT / "crates/*/benches/*.rs"))):
        cmds.append(["cargo", "bench", "--bench", Path(f).stem])
    for f in sorted(glob.glob(str(ROOT / "crates/*/src/bin/*bench*.rs"))):
        cmds.append(["cargo", "run", "--release", "--bin", Path(f).stem])
    for f in sorted(glob.glob(str(ROOT / "crates/*bench*/src/main.rs"))):
        cmds.append(["cargo", "run", "--release", "-p", Path(f).parent.parent.name])
    return cmds


def section_rust(quick: bool, lines: list[str]) -> None:
    lines += ["## 4. Rust-side numbers (fused-limit per-RHS ratio, controller step, hybrid-run breakdown)", ""]
    cmds = find_rust_benches()
    if not cmds:
        lines += ["**TODO (lead):** no Rust bench found (looked for `crates/*/benches/*.rs`, "
                  "`crates/*/src/bin/*bench*.rs`, `crates/*bench*/src/main.rs`).", ""]
        return
    if quick:
        lines += ["Found: " + ", ".join(f"`{' '.join(c)}`" for c in cmds)
                  + ". Not run in --quick mode.", ""]
        return
    for args in cmds:
        try:
            p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=1800)
            out, rc = p.stdout.strip(), p.returncode
            err = p.stderr.strip()[-2000:] if rc else ""
        except (OSError, subprocess.SubprocessError) as e:
            out, rc, err = "", "n/a", str(e)
        lines += [f"`{' '.join(args)}` (exit {rc}):", ""]
        if not out and rc == 0:
            lines += ["**TODO (lead):** the bench ran and printed nothing (skeleton).", ""]
        else:
            lines += ["```", (out + ("\n" + err if err else ""))[-6000:], "```", ""]


# ---------------------------------------------------------------- sampled loop (sections 5-6)

def hybrid_configs(T: float):
    """(continuous, hybrid) configs: preset default over T s, the hybrid one sampled."""
    cont = avservo.preset("default", overrides={"solver": {"duration": T}})
    hy = avservo.preset("default", overrides={**HYBRID_OVERRIDES, "solver": {"duration": T}})
    return cont, hy


def simulate_kept(cfg):
    """avservo.simulate; a diverged run returns its partial Result (completed = False)."""
    try:
        return avservo.simulate(cfg)
    except avservo.DivergenceError as e:
        return e.partial


def loop_checks(res) -> dict:
    n = len(res.t)
    tail = res.e_c[n - max(1, n // 10):]
    finite = all(bool(np.isfinite(res[k]).all()) for k in ("q", "qdot", "tau", "e_c"))
    kinds = sorted({e.kind for e in res.events})
    return dict(completed=bool(res.completed) and finite, error=res.error, n_rhs=res.stats["n_rhs"],
                steps=res.stats["n_accepted"], rejected=res.stats["n_rejected"], ticks=res.ticks,
                frames=len(res.frames.get("t_exposure", [])), events=len(res.events), kinds=kinds,
                safe_stop="safe_stop" in kinds, ec_tail=float(np.max(np.abs(tail))), rows=n)


def section_hybrid(S: dict, lines: list[str]) -> dict:
    """Hybrid vs continuous run, alternating; returns the figures for the summary."""
    T = S["hy_T"]
    lines += [f"## 5. Hybrid (sampled) loop vs continuous loop, {T:g} s", ""]
    if avservo is None:
        lines += [f"Not run: avservo not importable ({AVSERVO_ERR}).", ""]
        return {}
    cfgs = dict(zip(("continuous", "hybrid"), hybrid_configs(T)))
    meas = {n: {"walls": [], "cpus": [], "res": None} for n in cfgs}
    load = OtherLoad()
    for k in range(S["hy_rounds"]):
        for n in (("continuous", "hybrid") if k % 2 == 0 else ("hybrid", "continuous")):
            wall, cpu, res = timed(lambda: simulate_kept(cfgs[n]))
            meas[n]["walls"].append(wall)
            meas[n]["cpus"].append(cpu)
            meas[n]["res"] = res
    other = load.cores()
    chk = {n: loop_checks(m["res"]) for n, m in meas.items()}
    med = {n: statistics.median(m["walls"]) for n, m in meas.items()}
    cmed = {n: statistics.median(m["cpus"]) for n, m in meas.items()}
    pw = [h / c for h, c in zip(meas["hybrid"]["walls"], meas["continuous"]["walls"])]
    pc = [h / c for h, c in zip(meas["hybrid"]["cpus"], meas["continuous"]["cpus"])]
    rw, rc = med["hybrid"] / med["continuous"], cmed["hybrid"] / cmed["continuous"]
    met = rw <= HYBRID_RATIO_TARGET and rc <= HYBRID_RATIO_TARGET
    lines += ["Preset `default` (dopri5, rtol = atol = 1e-8, output every 0.01 s). `hybrid`: the same "
              "with sampling.mode = \"sampled\" (controller 1 kHz, camera 60 Hz, no latency), "
              "vision.noise_std = 0.3 px, vision.quantization = 0.1 px, seed 0. Both through "
              f"`avservo.simulate` in this process, alternating, {S['hy_rounds']} rounds; wall time "
              "of the whole call, CPU time of the process.", "",
              "| loop | wall time, median [min – max] | CPU time | RHS evals | steps (rejected) "
              "| ticks | exposures | completed | supervisor events | max abs e_c, last 10 % [px] |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for n in cfgs:
        c = chk[n]
        lines.append(f"| {n} | {fmt_time(meas[n]['walls'])} | {cmed[n]:.4g} s | {c['n_rhs']} "
                     f"| {c['steps']} ({c['rejected']}) | {c['ticks']} | {c['frames']} "
                     f"| {'yes' if c['completed'] else 'NO: ' + str(c['error'])} "
                     f"| {c['events']}{' (' + ', '.join(c['kinds']) + ')' if c['kinds'] else ''} "
                     f"| {c['ec_tail']:.3g} |")
    h = chk["hybrid"]
    lines += ["", f"Ratio hybrid / continuous: **{rw:.2f}x wall, {rc:.2f}x CPU** (medians; per round "
              f"{statistics.median(pw):.2f}x [{min(pw):.2f} – {max(pw):.2f}] wall, "
              f"{statistics.median(pc):.2f}x [{min(pc):.2f} – {max(pc):.2f}] CPU). Target <= "
              f"{HYBRID_RATIO_TARGET:g}x: **{'met' if met else 'missed'}**. Other processes used "
              f"{other:.2f} CPU cores on average during this section.", "",
              f"The hybrid run integrates the arm alone (4 states) from event to event: "
              f"{h['n_rhs']} plant RHS evaluations in {h['steps']} Dopri5 steps over {h['ticks']} "
              f"ticks ({h['n_rhs'] / max(h['ticks'], 1):.2f} per tick: one FSAL re-evaluation after "
              "each torque change and 6 stages per step, about one step per segment between "
              "events), against the continuous loop's "
              f"{chk['continuous']['n_rhs']} RHS of the 26-state loop. Where its time goes: section 4 "
              "(d) and `bench/profile.md`.", ""]
    return dict(ratio_wall=rw, ratio_cpu=rc, met=met, completed=h["completed"], n_rhs=h["n_rhs"],
                ticks=h["ticks"], T=T)


def step_inputs(T: float):
    """Inputs of one Controller.step call per tick, from a hybrid run with rows at every tick:
    (config, t [s], q, qdot, frame or None, tau of the run)."""
    cfg = avservo.preset("default", overrides={**HYBRID_OVERRIDES,
                                               "solver": {"duration": T, "output_dt": 1e-3}})
    res = avservo.simulate(cfg)
    n = len(res.t)
    if res.ticks != n:
        raise RuntimeError(f"{res.ticks} ticks but {n} rows")
    tick_ns = np.array([round(t * 1e9) for t in res.t])
    ys: list = [None] * n
    fr = res.frames
    for td, dropped, y in zip(fr["t_delivery"], fr["dropped"], fr["y_c_meas"]):
        if not dropped:
            k = int(np.searchsorted(tick_ns, round(td * 1e9), side="left"))
            if k < n:
                ys[k] = np.array(y, dtype=float)
    qs = [np.array(x, dtype=float) for x in res.q]
    qds = [np.array(x, dtype=float) for x in res.qdot]
    return cfg, res.t.tolist(), qs, qds, ys, np.array(res.tau), [int(t) for t in tick_ns]


# One function per contender and way of timing, so that the timed expression is exactly the call.
def _pc_out(ctrl, ts, qs, qds, ys, taus):
    pn, out, d = time.perf_counter_ns, np.empty(2), [0] * len(ts)
    for k in range(len(ts)):
        t, q, qd, y = ts[k], qs[k], qds[k], ys[k]
        t0 = pn()
        ctrl.step(t, q, qd, y, out=out)
        t1 = pn()
        d[k] = t1 - t0
        taus[k] = out
    return d


def _pc_new(ctrl, ts, qs, qds, ys, taus):
    pn, d = time.perf_counter_ns, [0] * len(ts)
    for k in range(len(ts)):
        t, q, qd, y = ts[k], qs[k], qds[k], ys[k]
        t0 = pn()
        tau = ctrl.step(t, q, qd, y)
        t1 = pn()
        d[k] = t1 - t0
        taus[k] = tau
    return d


def _b_out(ctrl, ts, qs, qds, ys):
    out = np.empty(2)
    t0 = time.perf_counter()
    for t, q, qd, y in zip(ts, qs, qds, ys):
        ctrl.step(t, q, qd, y, out=out)
    return time.perf_counter() - t0


def _b_new(ctrl, ts, qs, qds, ys):
    t0 = time.perf_counter()
    for t, q, qd, y in zip(ts, qs, qds, ys):
        ctrl.step(t, q, qd, y)
    return time.perf_counter() - t0


def _pc_numba(st, ts, qs, qds, ys, taus):
    step, (P, S) = NUMBA.step, st
    pn, out, d = time.perf_counter_ns, np.empty(2), [0] * len(ts)
    for k in range(len(ts)):
        t, q, qd, y = ts[k], qs[k], qds[k], ys[k]
        t0 = pn()
        step(P, S, t, q, qd, y, out)
        t1 = pn()
        d[k] = t1 - t0
        taus[k] = out
    return d


def _b_numba(st, ts, qs, qds, ys):
    step, (P, S), out = NUMBA.step, st, np.empty(2)
    t0 = time.perf_counter()
    for t, q, qd, y in zip(ts, qs, qds, ys):
        step(P, S, t, q, qd, y, out)
    return time.perf_counter() - t0


def _pc_numpy(sup, ts, qs, qds, ys, taus):
    pn, d = time.perf_counter_ns, [0] * len(ts)
    for k in range(len(ts)):
        t, q, qd, y = ts[k], qs[k], qds[k], ys[k]
        t0 = pn()
        tau = sup.tick(t, q, qd, y)
        t1 = pn()
        d[k] = t1 - t0
        taus[k] = tau
    return d


def _b_numpy(sup, ts, qs, qds, ys):
    t0 = time.perf_counter()
    for t, q, qd, y in zip(ts, qs, qds, ys):
        sup.tick(t, q, qd, y)
    return time.perf_counter() - t0


def _b_empty(ts, qs, qds, ys):
    t0 = time.perf_counter()
    for t, q, qd, y in zip(ts, qs, qds, ys):
        pass
    return time.perf_counter() - t0


try:
    import numba_controller as NUMBA  # noqa: E402
    import numba  # noqa: E402
    NUMBA_ERR = None
except Exception as e:  # numba not installed: the row says so
    NUMBA, NUMBA_ERR = None, f"{type(e).__name__}: {e}"


def numpy_reference(d: dict):
    """The supervised sampled controller of tests/reference_hybrid.py for config dict d."""
    import reference_hybrid as RH
    ctrl = RH.SampledPaper(RH.Params(d), on_frame=d["sampling"]["vs_update"] == "on_frame")
    try:
        return RH.Supervised(d, ctrl)
    except TypeError:  # the earlier signature, with the periods in ns
        T_c, T_v, _, _ = RH.schedule(d)
        return RH.Supervised(d, ctrl, T_c, T_v)


def pct(d: list[int], p: float) -> float:
    return float(np.percentile(d, p))


def section_step(S: dict, lines: list[str]) -> dict:
    """avservo.Controller.step per call from Python, against numba and numpy."""
    T = S["cs_T"]
    lines += ["## 6. `avservo.Controller.step` from Python, one call per tick", ""]
    if avservo is None:
        lines += [f"Not run: avservo not importable ({AVSERVO_ERR}).", ""]
        return {}
    cfg, ts, qs, qds, ys, tau_run, tick_ns = step_inputs(T)
    n = len(ts)
    ql = [[float(v) for v in q] for q in qs]
    qdl = [[float(v) for v in q] for q in qds]
    yl = [None if y is None else [float(v) for v in y] for y in ys]
    d = cfg.model_dump()
    n_np = min(n, S["cs_numpy_ticks"])
    numba_note = ""
    if NUMBA is not None:
        t0 = time.perf_counter()
        NUMBA.warm_up(*NUMBA.make(d))
        numba_note = (f"numba {numba.__version__}; compiling (or loading the cache) took "
                      f"{time.perf_counter() - t0:.2f} s, outside the timings.")
    # name: (make state, per-call fn, batched fn, inputs, ticks)
    arr, lst = (ts, qs, qds, ys), (ts, ql, qdl, yl)
    jobs = {
        "avservo, arrays, out=": (lambda: avservo.Controller(cfg), _pc_out, _b_out, arr, n),
        "avservo, arrays": (lambda: avservo.Controller(cfg), _pc_new, _b_new, arr, n),
        "avservo, lists, out=": (lambda: avservo.Controller(cfg), _pc_out, _b_out, lst, n),
        "avservo, lists": (lambda: avservo.Controller(cfg), _pc_new, _b_new, lst, n),
    }
    if NUMBA is not None:
        jobs["numba @njit, arrays, out"] = (lambda: NUMBA.make(d), _pc_numba, _b_numba, arr, n)
    jobs["numpy reference (tests/reference_hybrid.py)"] = (
        lambda: numpy_reference(d), _pc_numpy, _b_numpy, (tick_ns, qs, qds, ys), n_np)
    names = list(jobs)
    per = {m: [] for m in names}
    bat = {m: [] for m in names}
    taus = {m: np.full((n, 2), np.nan) for m in names}
    empty, timer = [], []
    load = OtherLoad()
    for r in range(S["cs_rounds"]):
        for m in names[r % len(names):] + names[:r % len(names)]:
            make, pc, b, inp, k = jobs[m]
            sl = [x[:k] for x in inp]
            gc.collect()
            per[m] += pc(make(), *sl, taus[m])
            gc.collect()
            bat[m].append(b(make(), *sl) / k)
        empty.append(_b_empty(*arr) / n)
        pn = time.perf_counter_ns
        for _ in range(10000):
            t0 = pn()
            t1 = pn()
            timer.append(t1 - t0)
    other = load.cores()
    base = "avservo, arrays, out="
    mp = {m: statistics.median(per[m]) for m in names}
    mb = {m: statistics.median(bat[m]) for m in names}
    lines += [f"Inputs: a hybrid run of section 5 over {T:g} s with a row at every tick ({n} ticks): "
              "t [s], q and qdot (numpy float64 arrays of shape (2,), one per tick, as a driver "
              "hands them over), y_c the frame delivered since the previous tick or None. Every "
              "contender starts fresh and is stepped through all ticks (the numpy reference "
              f"through the first {n_np}); rounds rotate the order ({S['cs_rounds']} rounds). "
              "Per call: `time.perf_counter_ns()` before and after the call alone (the empty "
              f"timer pair costs {statistics.median(timer):.0f} ns, included). Batched: the loop "
              "`for t, q, qd, y in zip(...): ctrl.step(...)` over all ticks, total / calls "
              f"(the empty loop costs {1e9 * statistics.median(empty):.0f} ns per iteration, "
              "included). tau is compared with the `tau` the run recorded at each tick.", "",
              "| contender | calls | per call median [ns] | p90 | p99 | batched per call [ns] "
              "| per call / avservo | batched / avservo | max abs(tau - run's tau) [N m] |",
              "|---|---|---|---|---|---|---|---|---|"]
    diffs = {}
    for m in names:
        k = jobs[m][4]
        dd = float(np.max(np.abs(taus[m][:k] - tau_run[:k])))
        diffs[m] = dd
        lines.append(f"| {m} | {len(per[m])} | {mp[m]:.0f} | {pct(per[m], 90):.0f} "
                     f"| {pct(per[m], 99):.0f} | {1e9 * mb[m]:.0f} | {mp[m] / mp[base]:.2f}x "
                     f"| {mb[m] / mb[base]:.2f}x | {'0 (bit-identical)' if dd == 0 else f'{dd:.1e}'} |")
    if NUMBA is None:
        lines.append(f"| numba @njit | not run: {NUMBA_ERR} (pip install numba) | | | | | | | |")
    av = [m for m in names if m.startswith("avservo")]
    worst = max(mp[m] for m in av)
    met = worst <= STEP_TARGET_NS
    lines += ["", f"Target: median <= {STEP_TARGET_NS:.0f} ns per call including the numpy "
              f"conversion: **{'met' if met else 'missed'}** (avservo's slowest variant "
              f"{worst:.0f} ns, with `out=` {mp[base]:.0f} ns). Other processes used {other:.2f} "
              "CPU cores on average during this section.", ""]
    if NUMBA is not None:
        nb = "numba @njit, arrays, out"
        lines += [f"The numba contender (`bench/numba_controller.py`) is the same law and "
                  "supervisor written as one @njit function over float64 arrays (no event list), "
                  f"called the same way; {numba_note} avservo is {mp[nb] / mp[base]:.2f}x faster "
                  f"per call (median) and {mb[nb] / mb[base]:.2f}x in the batched loop.", ""]
    lines += ["The Rust step itself allocates nothing: `crates/avservo/tests/alloc_free.rs` "
              "(`sampled_controller_step_allocates_nothing`: 10,000 "
              "`Supervised<SampledPaper>::step` calls; `hybrid_run_allocates_nothing_after_setup`: "
              "a whole 1 s hybrid run). Without `out=` the binding allocates the returned array.", ""]
    return dict(median=mp[base], worst=worst, met=met, diffs=diffs,
                numba_ratio=(mp["numba @njit, arrays, out"] / mp[base]) if NUMBA is not None else None)


def summary(S: dict, table: dict, lines: list[str], hyb: dict | None = None,
            step: dict | None = None, wp: list[str] | None = None) -> None:
    if "avservo" not in available():
        return
    counts = {tol: {table[(tol, n)]["n_rhs"] for n in available()} for tol in S["tols"]}
    same = all(len(c) == 1 for c in counts.values())
    a = table[(HEAD_TOL, "avservo")]
    lines += ["## Summary", "",
              f"Paper run, {S['T']:g} s, rtol = atol = {HEAD_TOL:g}, median wall (CPU) time ratios:"]
    for n in available():
        if n != "avservo":
            r = table[(HEAD_TOL, n)]
            lines.append(f"- {n} / avservo: {r['med'] / a['med']:.0f}x wall, "
                         f"{r['cpu'] / a['cpu']:.0f}x CPU")
    lines += ["", "All contenders use the Dormand-Prince 5(4) pair (avservo dopri5, scipy RK45). "
              "Their RHS counts are "
              + ("identical at every tolerance: they take the same steps and reach the same "
                 "accuracy, so these are ratios at equal accuracy." if same else
                 f"not all equal ({counts}); compare accuracy in section 2."),
              ""]
    if hyb:
        lines.append(f"- hybrid (sampled) {hyb['T']:g} s run / continuous run: {hyb['ratio_wall']:.2f}x "
                     f"wall, {hyb['ratio_cpu']:.2f}x CPU (target <= {HYBRID_RATIO_TARGET:g}x: "
                     f"{'met' if hyb['met'] else 'missed'}); completed: "
                     f"{'yes' if hyb['completed'] else 'NO'}; {hyb['n_rhs']} plant RHS, {hyb['ticks']} ticks")
    if step:
        nb = (f"; numba @njit of the same law {step['numba_ratio']:.2f}x slower"
              if step.get("numba_ratio") else "")
        lines.append(f"- `avservo.Controller.step` from Python: median {step['median']:.0f} ns per call "
                     f"with numpy arrays and `out=`, slowest variant {step['worst']:.0f} ns (target "
                     f"<= {STEP_TARGET_NS:.0f} ns: {'met' if step['met'] else 'missed'}){nb}")
    if hyb or step:
        lines.append("")
    if wp:
        lines += wp + ["", "(Work-precision and batch against the strongest peers: the section "
                       "`work_precision` below and `bench/work_precision.png`.)", ""]
    lines += ["Targets, the profile and why the scipy target (200x) is missed: `bench/profile.md`.", ""]


def foreign_sections(old: str) -> str:
    """Sections other scripts keep in the same file between `<!-- NAME:start -->` and
    `<!-- NAME:end -->` (e.g. bench/sweep_bench.py): carried over unchanged when this script
    rewrites the file."""
    found = [m.group(0) for m in re.finditer(r"<!-- ([\w-]+):start -->.*?<!-- \1:end -->", old, flags=re.S)]
    return "\n".join(b + "\n" for b in found)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes for a CI smoke run")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.md"), help="markdown output")
    ap.add_argument("--no-work-precision", action="store_true",
                    help="skip bench/work_precision.py and bench/stiff_candidates.py (their sections are kept as they were)")
    args = ap.parse_args(argv)
    S = SIZES["quick" if args.quick else "full"]
    t_start, load_all = time.perf_counter(), OtherLoad()
    lines = ["# avservo benchmark results", "",
             f"Command: `python bench/run.py{' --quick' if args.quick else ''}` "
             f"({'quick smoke sizes: numbers are not meaningful' if args.quick else 'full sizes'}).",
             "", "## Machine", ""] + machine() + [""]
    if avservo is None:
        lines += [f"**avservo is not importable** ({AVSERVO_ERR}); its rows are missing and the "
                  "high-accuracy reference is scipy-ref DOP853.", ""]
    tcache: dict = {}
    body: list[str] = []
    load = OtherLoad()
    table, ref_label = measure(S, tcache)
    table["other_load"] = load.cores()
    section_headline(S, table, ref_label, body)
    section_wp(S, tcache, table, ref_label, body)
    section_many(S, body)
    tail: list[str] = []
    hyb = section_hybrid(S, tail)
    step = section_step(S, tail)
    # MuJoCo (issue 10) and sweeps keep their own marked sections in results.md:
    # `python bench/mujoco_bench.py --out bench/results.md`, `python bench/sweep_bench.py`
    section_rust(args.quick, body)
    wp_text, wp_lines, sc_text = None, None, None
    if not args.no_work_precision:
        import work_precision
        fused_ns = work_precision.fused_rhs_ns("\n".join(body))
        fused = (fused_ns, "section 4 (a) of this run (thread CPU median, `fused (the limit)`)")
        if fused_ns is None:  # --quick does not run the Rust benches: the committed figure
            old = ROOT / "bench" / "results.md"
            fused_ns = work_precision.fused_rhs_ns(old.read_text()) if old.exists() else None
            fused = (fused_ns, "section 4 (a) of bench/results.md as committed (not run with --quick)")
        out_dir = Path(args.out).parent
        out_dir.mkdir(parents=True, exist_ok=True)
        wp_text, wp_summ = work_precision.measure(
            args.quick, "paper", fused if fused_ns else None, out_dir,
            log=lambda m: print(m, file=sys.stderr, flush=True))
        wp_lines = work_precision.summary_lines(wp_summ)
        import stiff_candidates
        sc_text = stiff_candidates.measure(args.quick, lambda m: print(m, file=sys.stderr, flush=True))
    summary(S, table, lines, hyb, step, wp_lines)
    lines += body + tail
    wall = time.perf_counter() - t_start
    lines += [f"Total benchmark time: {wall:.0f} s. Other processes used {load_all.cores():.2f} CPU "
              "cores on average during the run (from /proc/stat; 0 = quiet machine).", ""]
    out = Path(args.out)
    text = "\n".join(lines)
    kept = foreign_sections(out.read_text() if out.exists() else "")
    if kept:
        text = text.rstrip() + "\n\n" + kept
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, out)  # readers never see a half-written file
    if wp_text is not None:
        from sections import replace_section
        replace_section(out, "work_precision", wp_text)
        replace_section(out, "stiff_candidates", sc_text)
    print(f"wrote {args.out} ({time.perf_counter() - t_start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
