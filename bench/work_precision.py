"""Work-precision against the strongest peers (issue 12): the marked section `work_precision` of
bench/results.md and the figure bench/work_precision.png (+ .svg).

    .venv/bin/python bench/work_precision.py            # full sizes (about 13 min on 2 shared cores)
    .venv/bin/python bench/work_precision.py --quick    # smoke sizes (< 1 min)
    .venv/bin/python bench/work_precision.py --quick --out /tmp/x.md   # figure beside --out
`bench/run.py` runs it too (after its own sections; `--no-work-precision` skips it). The optional
contenders (numbalsoda, diffrax) need `bench/setup` first; without it they are listed as not run.

The loop: bench/run.py's paper run (preset `paper`, control.gamma_1 = gamma_2 = 1e-5,
initial.filters = "steady_state", output every 0.01 s) over 100 s (`--preset default`: the
`default` preset instead). Contenders (bench/contenders.py): every solver.method avservo accepts
(adaptive ones over rtol = atol = tol, fixed-step ones over dt); scipy solve_ivp LSODA, DOP853,
Radau, RK45 with the plain-Python RHS of tests/reference_loop.py and with a numba @njit RHS;
numbalsoda's LSODA with the same RHS as a numba cfunc; diffrax Tsit5, Dopri5, Dopri8, Kvaerno5
under jax.jit on the CPU (compile time apart); python-control (bench/pycontrol_loop.py).

Accuracy: max over the output grid of |e_c - e_c_ref| [px] against avservo dopri5 at
rtol = atol = 1e-12, itself checked against scipy DOP853 (numba RHS) at 1e-13.

Scan: each contender runs the tolerances 1e-3, 10^-3.5, ..., 1e-12 (half decades; fixed-step
methods: dt = 0.01/k) from loose to tight, and stops after two consecutive points at or below the
smallest level (1e-7 px), or once one run took more than the cap. At each scan point the
contenders still scanning are timed in rounds that rotate their order (bench/run.py's
alternation): a second run unless the first took longer than `again`, a third while the total
stays under `budget`; the median wall time counts.

Time to reach a level L: errors need not fall monotonically with the tolerance (at 1e-7 dopri5 is
less accurate than at 1e-6 here), so a tolerance reaches L when it and every tighter one scanned
reach max |delta e_c| <= L. The time at L is interpolated log-log (log time against log error)
between that tolerance and the next looser scan point; "<=" marks a level the loosest point
already reaches (its time is an upper bound), ">" a level never reached (the tightest run's time
is a lower bound), "~" an estimate (below). RHS evaluations at L are interpolated the same way.

python-control takes exactly the steps of scipy's RK45 with the Python RHS (same pair, same
controller): it runs only at the tolerances that bracket a level for that contender (twice if a
run is shorter than `again`), and a point whose predicted time (the diagram's build time plus
RK45's RHS count times python-control's measured time per RHS) exceeds `follow_cap` is estimated
from that prediction instead of run ("~").

The limit at L: the fewest RHS evaluations any contender needs for L (interpolated; tools that
count them) times the fused RHS cost, the per-RHS thread CPU time of the hand-fused loop from
section 4 (a) of bench/results.md (`cargo run --release -p avservo-bench`).

Batch: simulate_many (workers = 1 and 2), numbalsoda in a numba prange loop (2 threads), and
diffrax Tsit5 (its fastest batch here; Dopri8 took 1.9x as long in a trial) under jax.vmap on one
CPU device and split over two (a thread per CPU device), on bench/run.py's section 3 batch (1,000
runs of 20 s, initial.a_hat_ratio over [0.85, 0.95]), all at rtol = atol = 1e-8; achieved
accuracy on the first and last run against avservo dopri5 at 1e-12.

This script reports numbers; it asserts nothing about speed.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "bench"), str(ROOT / "tests")]

import contenders as C  # noqa: E402

LEVELS = (1e-3, 1e-5, 1e-7)
TRUTH_TOL, CHECK_TOL = 1e-12, 1e-13
FOLLOW = {"python-control RK45": "scipy RK45, Python RHS"}
TARGETS = {"scipy-python": 200.0, "numba": 5.0, "diffrax": 1.0, "limit": 2.0, "batch": 1.0}

SIZES = {
    # T: horizon [s]; tols / dts: scan grids (loose to tight); rounds, again, budget: repeats
    # (see the docstring); cap: one run longer than this [s] ends a contender's scan;
    # diffrax: its solvers; batch_*: the batch section.
    "full": dict(T=100.0, tols=tuple(10 ** (-k / 2) for k in range(6, 25)),
                 dts=tuple(0.01 / k for k in (2, 4, 5, 8, 10, 16, 20, 25, 40, 50, 80, 100, 200)),
                 rounds=3, again=2.0, budget=1.5, cap=20.0, follow_cap=40.0,
                 diffrax=("Tsit5", "Dopri5", "Dopri8", "Kvaerno5"),
                 batch_n=1000, batch_T=20.0, batch_out_dt=0.1, batch_tol=1e-8, batch_rounds=3,
                 batch_diffrax=("Tsit5",), batch_devices=(1, 2)),
    "quick": dict(T=1.0, tols=(1e-3, 1e-6, 1e-9), dts=(5e-3, 1e-3, 2.5e-4),
                  rounds=1, again=0.5, budget=0.2, cap=2.0, follow_cap=2.0, diffrax=("Tsit5",),
                  batch_n=16, batch_T=1.0, batch_out_dt=0.1, batch_tol=1e-8, batch_rounds=1,
                  batch_diffrax=("Tsit5",), batch_devices=(1,)),
}


# ---------------------------------------------------------------- configs
def config_dict(T: float, preset: str = "paper", out_dt: float = 0.01, **initial) -> dict:
    """bench/run.py's paper run (preset 'paper', gamma 1e-5, steady-state filters), or the
    'default' preset, over T s (a plain dict; validated by avservo where it is importable)."""
    if preset == "paper":
        ov = {"control": {"gamma_1": 1e-5, "gamma_2": 1e-5}, "initial": {"filters": "steady_state"}}
    else:
        ov = {}
    ov.setdefault("initial", {}).update(initial)
    ov["solver"] = {"method": "dopri5", "duration": T, "rtol": 1e-8, "atol": 1e-8, "output_dt": out_dt}
    if C.avservo is not None:
        return C.avservo.preset(preset, overrides=ov).model_dump()
    if preset != "paper":
        raise RuntimeError("preset 'default' needs avservo")
    d = C.RL.paper_config_dict()
    for sec, vals in ov.items():
        d[sec].update(vals)
    return d


# ---------------------------------------------------------------- measurement
@dataclass
class Point:
    value: float                     # tol or dt
    walls: list = field(default_factory=list)
    cpus: list = field(default_factory=list)
    err: float = math.inf            # max |delta e_c| [px]
    err_q: float = math.inf          # max |delta q| [rad]
    n_rhs: int | None = None
    steps: int | None = None
    failed: str | None = None
    estimated: bool = False

    @property
    def wall(self) -> float:
        return statistics.median(self.walls) if self.walls else math.nan

    @property
    def cpu(self) -> float:
        return statistics.median(self.cpus) if self.cpus else math.nan


def max_err(run: C.Run, ref: C.Run) -> tuple[float, float]:
    if run.e_c.shape != ref.e_c.shape or not np.allclose(run.t, ref.t, rtol=0, atol=1e-9):
        raise RuntimeError("output grids differ")
    if not np.all(np.isfinite(run.e_c)):
        return math.inf, math.inf
    return float(np.max(np.abs(run.e_c - ref.e_c))), float(np.max(np.abs(run.q - ref.q)))


def reference(pb: C.Problem) -> tuple[C.Run, str, str]:
    """(truth, label, check line): avservo dopri5 at 1e-12 checked against scipy DOP853 with the
    numba RHS at 1e-13 (scipy DOP853 at 1e-12 is the truth if avservo is not importable)."""
    chk = C.run_scipy_numba("DOP853")(pb, CHECK_TOL) if C.numba is not None else \
        C.run_scipy_python("DOP853")(pb, CHECK_TOL)
    chk_label = f"scipy DOP853 ({'numba' if C.numba is not None else 'Python'} RHS) at rtol = atol = {CHECK_TOL:g}"
    if C.avservo is None:
        return chk, chk_label, "avservo not importable: no check"
    ref = C.run_avservo("dopri5")(pb, TRUTH_TOL)
    ee, eq = max_err(chk, ref)
    return ref, f"avservo dopri5 at rtol = atol = {TRUTH_TOL:g}", (
        f"Check of the reference: {chk_label} differs from it by {ee:.1e} px (e_c) and {eq:.1e} rad "
        f"(q) over {pb.T:g} s ({ref.n_rhs} and {chk.n_rhs} RHS): errors below about "
        f"{max(ee, 1e-12):.0e} px are not resolved.")


def measure_point(c: C.Contender, pb: C.Problem, value: float, ref: C.Run, pt: Point) -> None:
    try:
        r = c.run(pb, value)
    except Exception as e:  # noqa: BLE001 - a failed run is a data point
        pt.failed = f"{type(e).__name__}: {str(e)[:120]}"
        return
    pt.walls.append(r.wall)
    pt.cpus.append(r.cpu)
    pt.err, pt.err_q = max_err(r, ref)
    pt.n_rhs, pt.steps = r.n_rhs, r.steps


def scan(cs: dict, pb: C.Problem, ref: C.Run, S: dict, log) -> tuple[dict, dict]:
    """{name: [Point]} over the scan grids, alternating; and {name: why the scan ended}."""
    lo = min(LEVELS)
    names = [n for n in cs if n not in FOLLOW]
    pts = {n: [] for n in names}
    ended: dict = {}
    below = {n: 0 for n in names}

    def grid(n):
        return S["tols"] if cs[n].knob == "tol" else S["dts"]

    k = 0
    while True:
        act = [n for n in names if n not in ended and k < len(grid(n))]
        for n in names:
            if n not in ended and k >= len(grid(n)):
                ended[n] = "end of the scan grid"
        if not act:
            break
        cur = {n: Point(grid(n)[k]) for n in act}
        for r in range(S["rounds"]):
            sh = (r + k) % len(act)
            for n in act[sh:] + act[:sh]:
                p = cur[n]
                if p.failed or (r == 1 and p.walls[0] > S["again"]) or (r >= 2 and sum(p.walls) > S["budget"]):
                    continue
                measure_point(cs[n], pb, p.value, ref, p)
        for n in act:
            p = cur[n]
            pts[n].append(p)
            log(f"  {n:28s} {cs[n].knob}={p.value:.3g}: "
                + (f"FAILED {p.failed}" if p.failed else
                   f"{p.wall * 1e3:.1f} ms (n={len(p.walls)}), err {p.err:.2e} px, RHS {p.n_rhs}"))
            below[n] = below[n] + 1 if p.err <= lo else 0
            if below[n] >= 2:
                ended[n] = f"two points at or below {lo:g} px"
            elif p.walls and max(p.walls) > S["cap"]:
                ended[n] = f"a run took more than the cap ({S['cap']:g} s)"
        k += 1
    return pts, ended


def reach(points: list, L: float) -> int | None:
    """Index of the loosest scan point from which on every point reaches max |delta e_c| <= L."""
    j = None
    for i in range(len(points) - 1, -1, -1):
        if points[i].err <= L:
            j = i
        else:
            break
    return j


def at_level(points: list, L: float, attr: str = "wall") -> tuple[float, str]:
    """(value of attr at level L, flag): interpolated log-log between the reaching point and the
    next looser one; flags '' (interpolated), '<=', '>', '~' (estimate involved), 'n/a'."""
    def val(p):
        v = getattr(p, attr)
        return math.nan if v is None else float(v)
    ok = [p for p in points if not p.failed]
    if not ok:
        return math.nan, "n/a"
    j = reach(ok, L)
    if j is None:
        return val(ok[-1]), ">"
    b = ok[j]
    if j == 0 or not math.isfinite(ok[j - 1].err) or ok[j - 1].err <= 0 or b.err <= 0:
        return val(b), "<=" if j == 0 or not math.isfinite(ok[j - 1].err) else ""
    a = ok[j - 1]
    va, vb = val(a), val(b)
    if not (va > 0 and vb > 0):
        return math.nan, "n/a"
    f = (math.log(L) - math.log(a.err)) / (math.log(b.err) - math.log(a.err))
    f = min(max(f, 0.0), 1.0)
    flag = "~" if (a.estimated or b.estimated) else ""
    return math.exp(math.log(va) + f * (math.log(vb) - math.log(va))), flag


def follow(cs: dict, pts: dict, pb: C.Problem, ref: C.Run, S: dict, log) -> None:
    """Contenders that take their leader's steps: run them at the leader's bracketing points."""
    for name, lead in FOLLOW.items():
        if name not in cs or lead not in pts:
            continue
        lp = [p for p in pts[lead] if not p.failed]
        need = set()
        for L in LEVELS:
            j = reach(lp, L)
            if j is None:
                need.add(len(lp) - 1)
            else:
                need.update({j} if j == 0 else {j - 1, j})
        fixed = 0.0
        if name.startswith("python-control"):   # building the diagram: a fixed cost per run
            import pycontrol_loop
            fixed = timed(lambda: pycontrol_loop.build(pb.d))[0]
        out, per_rhs = [], []
        for i in sorted(need):
            p = Point(lp[i].value)
            pred = fixed + lp[i].n_rhs * statistics.median(per_rhs) if per_rhs else None
            if pred is not None and pred > S["follow_cap"]:
                p.walls, p.cpus = [pred], [pred]
                p.err, p.err_q, p.n_rhs, p.estimated = lp[i].err, lp[i].err_q, lp[i].n_rhs, True
                log(f"  {name:28s} tol={p.value:.3g}: estimated {pred:.1f} s (not run)")
            else:
                measure_point(cs[name], pb, p.value, ref, p)
                if p.walls and p.walls[0] < S["again"]:
                    measure_point(cs[name], pb, p.value, ref, p)
                if p.walls and p.n_rhs:
                    per_rhs.append(max(p.wall - fixed, 0.0) / p.n_rhs)
                log(f"  {name:28s} tol={p.value:.3g}: {p.wall:.2f} s, err {p.err:.2e} px, RHS {p.n_rhs} "
                    f"(leader: {lp[i].n_rhs})")
            out.append(p)
        pts[name] = out


# ---------------------------------------------------------------- fused RHS cost
def fused_rhs_ns(text: str) -> float | None:
    """Per-RHS thread CPU time of the hand-fused loop, from avservo-bench's section (a) output."""
    m = re.search(r"fused \(the limit\)\s+([\d.]+) ns", text)
    return float(m.group(1)) if m else None


# ---------------------------------------------------------------- formatting
def fmt_s(v: float, flag: str = "") -> str:
    if not math.isfinite(v):
        return "n/a"
    s = f"{v * 1e3:.3g} ms" if v < 1 else f"{v:.3g} s"
    return {"<=": "≤ ", ">": "> ", "~": "~", "": ""}.get(flag, "") + s


def fmt_n(v: float, flag: str = "") -> str:
    if not math.isfinite(v):
        return "–"
    return {"<=": "≤ ", ">": "> ", "~": "~", "": ""}.get(flag, "") + f"{v:,.0f}"


def ratio(a: float, b: float, fa: str = "", fb: str = "") -> str:
    """a / b with the direction a bound implies ('>' of a or '<=' of b: at least; ...)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return "n/a"
    r = a / b
    lo = fa == ">" or fb == "<="
    hi = fa == "<=" or fb == ">"
    pre = "~" if "~" in (fa, fb) else ""
    if lo and not hi:
        pre = "> " + pre
    elif hi and not lo:
        pre = "≤ " + pre
    elif lo and hi:
        pre = "? "
    return f"{pre}{r:.3g}x" if r < 10 else f"{pre}{r:.0f}x"


FAMILY_LABEL = {"avservo": "avservo", "scipy-python": "scipy, Python RHS", "numba": "numba RHS",
                "diffrax": "diffrax", "python-control": "python-control"}


def best(cs: dict, pts: dict, family: str, L: float, attr: str = "wall"):
    """(name, value, flag) of the fastest contender of a family at level L (reached levels first)."""
    cand = []
    for n, c in cs.items():
        if c.family == family and pts.get(n):
            v, f = at_level(pts[n], L, attr)
            if math.isfinite(v):
                cand.append((f == ">", v, n, f))
    if not cand:
        return None, math.nan, "n/a"
    cand.sort()
    _, v, n, f = cand[0]
    return n, v, f


def limit(cs: dict, pts: dict, L: float) -> tuple[str | None, float, str]:
    """Fewest RHS evaluations any contender needs for L: (name, count, flag)."""
    cand = []
    for n in cs:
        if pts.get(n) and all(p.n_rhs is not None for p in pts[n] if not p.failed):
            v, f = at_level(pts[n], L, "n_rhs")
            if math.isfinite(v) and f not in (">", "n/a"):
                cand.append((v, n, f))
    if not cand:
        return None, math.nan, "n/a"
    v, n, f = min(cand)
    return n, v, f


# ---------------------------------------------------------------- figure
STYLE = {"avservo": dict(ls="-", lw=2.4), "scipy-python": dict(ls="--", lw=1.2),
         "numba": dict(ls="-.", lw=1.4), "diffrax": dict(ls=":", lw=1.6),
         "python-control": dict(ls="--", lw=1.0, color="0.45")}


def figure(cs: dict, pts: dict, path_png: Path, title: str) -> list[Path]:
    """Wall time against achieved error, log-log, every contender; written atomically."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10.5, 6.2))
    markers = "os^vD<>ph*Xd"
    strong = iter(["black", "crimson", "darkorange", "purple", "saddlebrown", "teal", "olivedrab", "navy", "deeppink"])
    pale = iter(plt.cm.tab20(np.linspace(0, 1, 20)))
    for i, (n, c) in enumerate(cs.items()):
        ok = [p for p in pts.get(n, []) if not p.failed and math.isfinite(p.err) and p.err > 0]
        if not ok:
            continue
        st = dict(STYLE.get(c.family, {}))
        st.setdefault("color", next(strong, "black") if c.family == "avservo" else next(pale, "0.5"))
        ax.plot([p.err for p in ok], [p.wall for p in ok], marker=markers[i % len(markers)], ms=4,
                label=n + (" (~: estimated)" if any(p.estimated for p in ok) else ""), **st)
    for L in LEVELS:
        ax.axvline(L, color="0.8", lw=0.8, zorder=0)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.set_xlabel("achieved error: max |Δe_c| against the reference [px]  (more accurate →)")
    ax.set_ylabel("wall time of one run [s]")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    out = []
    for p in (path_png, path_png.with_suffix(".svg")):
        tmp = p.with_name(f".{p.stem}.tmp{p.suffix}")
        fig.savefig(tmp, format=p.suffix[1:], dpi=130)
        os.replace(tmp, p)  # readers never see a half-written figure
        out.append(p)
    plt.close(fig)
    return out


# ---------------------------------------------------------------- batch
def batch_section(S: dict, preset: str, lines: list, log) -> dict:
    n, T, tol = S["batch_n"], S["batch_T"], S["batch_tol"]
    lines += [f"### Batch: {n} runs of {T:g} s on {os.cpu_count()} cores", ""]
    ratios = np.linspace(0.85, 0.95, n)
    ds = [config_dict(T, preset, S["batch_out_dt"], a_hat_ratio=float(r)) for r in ratios]
    pbs = [C.Problem(d) for d in ds]
    X0 = np.stack([p.x0 for p in pbs])
    Ps = np.stack([p.P for p in pbs])
    ts = pbs[0].ts
    check = (0, n - 1)
    refs = {i: C.run_avservo("dopri5")(pbs[i], TRUTH_TOL) if C.avservo is not None else None for i in check}
    jobs: dict = {}   # name: (fn() -> (states or e_c per checked run, n_rhs total or None, failed), compile s)
    if C.avservo is not None:
        cfgs = [C.avservo.Config.model_validate(dict(d, solver=dict(d["solver"], rtol=tol, atol=tol))) for d in ds]

        def sm(w):
            def go():
                out = C.avservo.simulate_many(cfgs, workers=w)
                bad = sum(isinstance(o, Exception) for o in out)
                ec = {i: out[i].e_c for i in check if not isinstance(out[i], Exception)}
                nr = sum(o.stats["n_rhs"] for o in out if not isinstance(o, Exception))
                return ec, nr, bad
            return go
        jobs["avservo simulate_many, workers=2"] = (sm(2), None)
        jobs["avservo simulate_many, workers=1"] = (sm(1), None)
    if C.numbalsoda is not None and C.numba is not None:
        nb = C.numbalsoda_batch()
        t0 = time.perf_counter()
        nb(X0[:2].copy(), ts, Ps[:2].copy(), tol, tol)
        tc = time.perf_counter() - t0

        def go_nb():
            P2 = Ps.copy()
            X, ok = nb(X0, ts, P2, tol, tol)
            return {i: pbs[i].e_c(X[i]) for i in check}, int(P2[:, C.N_P].sum()), int((~ok).sum())
        jobs[f"numbalsoda LSODA, numba prange ({C.numba.get_num_threads()} threads)"] = (go_nb, tc)
    if C.diffrax is not None:
        ndev = len(C.jax.devices("cpu"))
        for s in S["batch_diffrax"]:
            for dev in sorted({min(k, ndev) for k in S["batch_devices"]}):
                if n % dev:
                    continue
                log(f"  compiling diffrax {s} batch on {dev} device(s)")
                b, tc = C.diffrax_batch(pbs[0], s, n, dev)
                k = C.diffrax_stages_per_step(s)

                def go_dx(b=b, k=k):
                    Y, ns, code = b(X0, tol, tol)
                    nr = int(k * ns.sum() + n) if k else None
                    return {i: pbs[i].e_c(Y[i]) for i in check}, nr, int((code != 0).sum())
                name = f"diffrax {s}, jax.vmap" + ("" if dev == 1 else f", split over {dev} CPU devices (a thread each)")
                jobs[name] = (go_dx, tc)
    names = list(jobs)
    walls = {m: [] for m in names}
    cpus = {m: [] for m in names}
    res: dict = {}
    load = OtherLoad()
    for r in range(S["batch_rounds"]):
        for m in names[r % len(names):] + names[:r % len(names)]:
            w, c, out = timed(jobs[m][0])
            walls[m].append(w)
            cpus[m].append(c)
            res[m] = out
            log(f"  {m}: {w:.2f} s")
    other = load.cores()
    lines += [f"Configs: the paper run above over {T:g} s, output every {S['batch_out_dt']} s, "
              f"initial.a_hat_ratio spread over [0.85, 0.95] (only a_hat(0) differs), rtol = atol = "
              f"{tol:g} for every contender; {S['batch_rounds']} rounds in rotating order; compile "
              "time apart. Accuracy: max |Δe_c| of the first and the last run against avservo dopri5 at "
              f"{TRUTH_TOL:g}.", "",
              "| contender | wall time, median [min – max] | CPU time | runs / s | simulate_many (2 workers) / this "
              "| failed runs | RHS evaluations (all runs) | max abs Δe_c [px] | compile |",
              "|---|---|---|---|---|---|---|---|---|"]
    med = {m: statistics.median(walls[m]) for m in names}
    base = "avservo simulate_many, workers=2"
    for m in names:
        ec, nr, bad = res[m]
        err = max((float(np.max(np.abs(ec[i] - refs[i].e_c))) for i in check if i in ec and refs[i] is not None),
                  default=math.nan)
        rel = f"{med[m] / med[base]:.2f}x" if base in med else "n/a"
        lines.append(f"| {m} | {fmt_t(walls[m])} | {statistics.median(cpus[m]):.3g} s | {n / med[m]:.0f} "
                     f"| {rel} | {bad} | {'–' if nr is None else f'{nr:,}'} | {err:.1e} "
                     f"| {'–' if jobs[m][1] is None else f'{jobs[m][1]:.1f} s'} |")
    lines += ["", f"Other processes used {other:.2f} CPU cores on average during the batch section "
              "(0 = quiet machine). CPU time above wall time means more than one core worked.", ""]
    dx = [m for m in names if m.startswith("diffrax")]
    out = {"runs_s": {m: n / med[m] for m in names}, "other": other}
    if base in med and dx:
        bd = min(dx, key=lambda m: med[m])
        r = med[bd] / med[base]
        out["vs_diffrax"] = (bd, r)
        lines += [f"Target: simulate_many's throughput at least diffrax's under vmap: {n / med[base]:.0f} "
                  f"against {n / med[bd]:.0f} runs/s ({bd}): {r:.2f}x, "
                  f"**{'met' if r >= TARGETS['batch'] else 'missed'}**.", ""]
    return out


# ---------------------------------------------------------------- helpers from bench/run.py
def timed(fn):
    import gc
    gc.collect()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


def fmt_t(walls: list) -> str:
    med = statistics.median(walls)
    if len(walls) == 1:
        return f"{med:.4g} s (n=1)"
    return f"{med:.4g} s [{min(walls):.4g} – {max(walls):.4g}] (n={len(walls)})"


def _cpu_busy_s() -> float:
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0.0
    return (sum(f[:3]) + sum(f[5:8])) / os.sysconf("SC_CLK_TCK")


class OtherLoad:
    """CPU cores used by other processes on average since construction (bench/run.py's)."""

    def __init__(self):
        t = os.times()
        self.t, self.busy, self.own = time.perf_counter(), _cpu_busy_s(), t.user + t.system

    def cores(self) -> float:
        t = os.times()
        wall = time.perf_counter() - self.t
        return max(0.0, (_cpu_busy_s() - self.busy) - (t.user + t.system - self.own)) / max(wall, 1e-9)


# ---------------------------------------------------------------- the section
def measure(quick: bool = False, preset: str = "paper", fused: tuple | None = None,
            fig_dir: Path | None = None, log=print) -> tuple[str, dict]:
    """Run everything; (markdown of the section, summary dict)."""
    S = SIZES["quick" if quick else "full"]
    t_start, load_all = time.perf_counter(), OtherLoad()
    d = config_dict(S["T"], preset)
    pb = C.Problem(d)
    cs = C.contenders(d)
    cs = {n: c for n, c in cs.items() if c.family != "diffrax" or n.split()[1] in S["diffrax"]}
    setup_s: dict = {}
    for n, c in cs.items():
        if c.family == "diffrax":
            log(f"  compiling {n}")
            setup_s[n] = C.diffrax_compiled(pb, n.split()[1])[1]
        elif c.setup is not None:
            t0 = time.perf_counter()
            c.setup()
            setup_s[n] = time.perf_counter() - t0
    log("reference")
    ref, ref_label, check_line = reference(pb)
    log("scan")
    load = OtherLoad()
    pts, ended = scan(cs, pb, ref, S, log)
    follow(cs, pts, pb, ref, S, log)
    other_scan = load.cores()
    lines = ["## Work-precision against the strongest peers (bench/work_precision.py, issue 12)", "",
             f"Command: `.venv/bin/python bench/work_precision.py{' --quick' if quick else ''}"
             f"{'' if preset == 'paper' else ' --preset ' + preset}` (or `bench/run.py`); optional "
             "contenders from `bench/setup`. "
             + ("**Quick smoke sizes: the numbers are not meaningful.** " if quick else "")
             + _versions(), ""]
    miss = C.unavailable()
    if miss:
        lines += ["Not run (tool not installed; `bench/setup` installs them): "
                  + "; ".join(f"{k} ({v})" for k, v in miss.items()) + ".", ""]
    loop = ("bench/run.py's paper run: preset `paper`, control.gamma_1 = gamma_2 = 1e-5, "
            "initial.filters = \"steady_state\"" if preset == "paper" else f"preset `{preset}`")
    lines += [f"Loop: {loop}, {S['T']:g} s, output every 0.01 s ({len(pb.ts)} points). Error: max over "
              f"the grid of |e_c - e_c_ref| against {ref_label}. {check_line}", "",
              "Each contender scans tolerances from loose to tight (half decades from 1e-3; fixed-step "
              "methods: dt = 0.01/k); the time to reach a level is interpolated log-log between the "
              "tolerance from which on every tighter one reaches it and the next looser point "
              "(≤: already the loosest point; >: never reached, the tightest run's time; ~: estimated). "
              "Ratios are the contender's time over avservo's best method's at the same level. "
              "Method and repeats: the docstring of `bench/work_precision.py`; every point: the "
              "table at the end of this section.", ""]
    av = [n for n, c in cs.items() if c.family == "avservo"]
    levels = {}
    for L in LEVELS:
        cand = [(at_level(pts[n], L), n) for n in av if pts.get(n)]
        cand = [((v, f), n) for (v, f), n in cand if math.isfinite(v)]
        cand.sort(key=lambda x: (x[0][1] == ">", x[0][0]))
        levels[L] = (cand[0][1], cand[0][0][0], cand[0][0][1]) if cand else (None, math.nan, "n/a")
    # ---- time table
    head = "| contender | " + " | ".join(f"{L:g} px: time (/ avservo best)" for L in LEVELS) + \
        " | tightest run: tol -> max abs Δe_c [px] | compile / setup | scan ended |"
    lines += ["### Wall time to reach an achieved accuracy", "", head,
              "|---|" + "---|" * (len(LEVELS) + 3)]
    for n, c in cs.items():
        cells = []
        for L in LEVELS:
            v, f = at_level(pts.get(n, []), L)
            _, bv, bf = levels[L]
            cells.append(f"{fmt_s(v, f)} ({ratio(v, bv, f, bf)})" if math.isfinite(v) else "n/a")
        ok = [p for p in pts.get(n, []) if not p.failed]
        last = ok[-1] if ok else None
        tight = f"{c.knob} {last.value:.3g} -> {last.err:.1e}" if last else "all failed"
        setup = f"{setup_s[n]:.1f} s" if n in setup_s else "–"
        why = ended.get(n, "follows " + FOLLOW[n] if n in FOLLOW else "")
        nf = sum(1 for p in pts.get(n, []) if p.failed)
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {tight} | {setup} | {why}"
                     + (f"; {nf} failed point(s)" if nf else "") + " |")
    # ---- targets
    fused_ns, fused_src = fused if fused else (None, "")
    lines += ["", "### Targets of issue 12 at equal achieved error", "",
              "| level | avservo best | best scipy, Python RHS (>= 200x) | best numba / numbalsoda (>= 5x) "
              "| best diffrax single run (> 1x) | the limit: fewest RHS x fused RHS cost (avservo within 2x) |",
              "|---|---|---|---|---|---|"]
    summ = {"levels": {}}
    for L in LEVELS:
        an, av_t, af = levels[L]
        row = [f"{L:g} px", f"{an} {fmt_s(av_t, af)}" if an else "n/a"]
        lv = {"avservo": (an, av_t, af)}
        for fam in ("scipy-python", "numba", "diffrax"):
            bn, bv, bf = best(cs, pts, fam, L)
            if bn is None:
                row.append("not run")
                continue
            rr = ratio(bv, av_t, bf, af)
            bc, bcf = at_level(pts[bn], L, "cpu")
            ac, acf = at_level(pts[an], L, "cpu")
            rr += f" (CPU {ratio(bc, ac, bcf, acf)})"
            met = _met(bv / av_t if av_t > 0 else math.nan, TARGETS[fam], bf, af, strict=fam == "diffrax")
            row.append(f"{bn} {fmt_s(bv, bf)}: {rr}, **{met}**")
            lv[fam] = (bn, bv, bf, met)
        ln, lnv, lf = limit(cs, pts, L)
        if ln is None or fused_ns is None:
            row.append("n/a" + ("" if fused_ns else " (no fused RHS cost: run bench/run.py)"))
        else:
            lt = lnv * fused_ns * 1e-9
            r = av_t / lt
            met = "met" if r <= TARGETS["limit"] and af != ">" else "missed"
            row.append(f"{fmt_n(lnv, lf)} RHS ({ln}) x {fused_ns:.1f} ns = {fmt_s(lt)}; avservo / limit "
                       f"{ratio(av_t, lt, af, '')}, **{met}**")
            lv["limit"] = (ln, lnv, lt, r, met)
        lines.append("| " + " | ".join(row) + " |")
        summ["levels"][L] = lv
    lines += ["", f"Fused RHS cost: {fused_src or 'not available'}. Other processes used "
              f"{other_scan:.2f} CPU cores on average during the scan (0 = quiet machine); wall times "
              "include that load, the scan's CPU times are in the table at the end.", ""]
    # ---- RHS counts
    lines += ["### RHS evaluations to reach an achieved accuracy", "",
              "| contender | " + " | ".join(f"{L:g} px" for L in LEVELS) + " | how counted | "
              "wall per RHS at the tightest run |", "|---|" + "---|" * (len(LEVELS) + 2)]
    for n, c in cs.items():
        ok = [p for p in pts.get(n, []) if not p.failed]
        if not ok or any(p.n_rhs is None for p in ok):
            lines.append(f"| {n} | " + " | ".join("–" for _ in LEVELS) + " | not given by the tool"
                         + (f" ({ok[-1].steps} steps at the tightest run)" if ok and ok[-1].steps else "")
                         + " | – |")
            continue
        cells = [fmt_n(*at_level(ok, L, "n_rhs")) for L in LEVELS]
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {c.rhs_note or '–'} "
                     f"| {1e6 * ok[-1].wall / ok[-1].n_rhs:.3g} us |")
    lines += [""]
    # ---- figure
    fig_dir = fig_dir or ROOT / "bench"
    figs = figure(cs, pts, fig_dir / "work_precision.png",
                  f"Work-precision, {loop.split(':')[0]}, {S['T']:g} s" + (" (quick sizes)" if quick else ""))
    rel = ", ".join(f"`{p.name}`" for p in figs)
    lines += [f"Figure ({rel}, beside this file): wall time of one run against achieved error, "
              "every contender, every scan point (estimated points included, marked in the legend).", "",
              f"![work-precision](work_precision.png)", ""]
    # ---- batch
    log("batch")
    summ["batch"] = batch_section(S, preset, lines, log)
    # ---- every point
    lines += ["<details><summary>Every scan point</summary>", "",
              "| contender | tol / dt | wall, median [min – max] (n) | CPU | RHS | steps | max abs Δe_c [px] "
              "| max abs Δq [rad] |", "|---|---|---|---|---|---|---|---|"]
    for n in cs:
        for p in pts.get(n, []):
            if p.failed:
                lines.append(f"| {n} | {p.value:.3g} | failed: {p.failed} | | | | | |")
                continue
            w = (f"~{p.wall:.4g} s (estimated)" if p.estimated else fmt_t(p.walls))
            lines.append(f"| {n} | {p.value:.3g} | {w} | {p.cpu:.4g} s | {p.n_rhs if p.n_rhs is not None else '–'} "
                         f"| {p.steps if p.steps is not None else '–'} | {p.err:.2e} | {p.err_q:.2e} |")
    wall = time.perf_counter() - t_start
    lines += ["", "</details>", "", f"Section time {wall:.0f} s; other processes used "
              f"{load_all.cores():.2f} CPU cores on average meanwhile (0 = quiet machine).", ""]
    summ["wall"] = wall
    return "\n".join(lines), summ


def _met(r: float, target: float, fc: str, fa: str, strict: bool = False) -> str:
    if not math.isfinite(r):
        return "n/a"
    ok = r > target if strict else r >= target
    # a bound that points the wrong way leaves the verdict open
    if ok and (fc == "<=" or fa == ">"):
        return "met (bound)"
    if not ok and (fc == ">" or fa == "<="):
        return "open (bound)"
    return "met" if ok else "missed"


def _versions() -> str:
    import platform
    v = [f"Python {platform.python_version()}", f"numpy {np.__version__}"]
    import scipy
    v.append(f"scipy {scipy.__version__}")
    if C.numba is not None:
        v.append(f"numba {C.numba.__version__}")
    if C.numbalsoda is not None:
        from importlib.metadata import version
        v.append(f"numbalsoda {version('numbalsoda')}")
    if C.diffrax is not None:
        v.append(f"jax {C.jax.__version__}, diffrax {C.diffrax.__version__}")
    if C.avservo is not None:
        v.append(f"avservo {getattr(C.avservo, '__version__', '?')} (methods: {', '.join(C.avservo_methods())})")
    return "; ".join(v) + f"; {os.cpu_count()} logical cores."


def summary_lines(summ: dict) -> list[str]:
    """Lines for bench/run.py's summary."""
    out = []
    for L, lv in summ.get("levels", {}).items():
        an, at, af = lv["avservo"]
        parts = [f"avservo best {an} {fmt_s(at, af)}"]
        for fam, lab in (("scipy-python", "scipy Python"), ("numba", "numba/numbalsoda"), ("diffrax", "diffrax")):
            if fam in lv:
                bn, bv, bf, met = lv[fam]
                parts.append(f"{lab} {ratio(bv, at, bf, af)} ({met})")
        if "limit" in lv:
            parts.append(f"limit {lv['limit'][3]:.2f}x ({lv['limit'][4]})")
        out.append(f"- work-precision at {L:g} px: " + ", ".join(parts))
    b = summ.get("batch", {})
    if "vs_diffrax" in b:
        out.append(f"- batch: simulate_many / best diffrax ({b['vs_diffrax'][0]}) {b['vs_diffrax'][1]:.2f}x wall")
    return out


@dataclass
class _Family:
    family: str


def family_of(name: str) -> str:
    """A contender's family from its name as the tables print it."""
    if name.startswith("avservo"):
        return "avservo"
    if name.startswith("python-control"):
        return "python-control"
    if name.startswith("diffrax"):
        return "diffrax"
    return "scipy-python" if name.endswith("Python RHS") else "numba"


def replot(out: Path) -> list[Path]:
    """The figure again from the "Every scan point" table of the work_precision section in `out`."""
    text = out.read_text()
    sec = text[text.index("<!-- work_precision:start -->"):text.index("<!-- work_precision:end -->")]
    loop = re.search(r"^Loop: (.*?):", sec, re.M).group(1)
    T = float(re.search(r", ([\d.]+) s, output every", sec).group(1))
    cs: dict = {}
    pts: dict = {}
    body = sec[sec.index("Every scan point"):]
    for ln in body.splitlines():
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        if len(cells) != 8 or cells[0] in ("contender", "---") or cells[0].startswith("-"):
            continue
        m = re.match(r"(~?)([\d.eE+-]+) s", cells[2])
        try:
            err = float(cells[6])
        except ValueError:
            continue
        if m is None:
            continue
        name = cells[0]
        cs.setdefault(name, _Family(family_of(name)))
        pts.setdefault(name, []).append(Point(value=float(cells[1]), walls=[float(m.group(2))], err=err,
                                              estimated=bool(m.group(1))))
    return figure(cs, pts, out.parent / "work_precision.png", f"Work-precision, {loop}, {T:g} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke sizes (< 1 min)")
    ap.add_argument("--preset", default="paper", choices=("paper", "default"),
                    help="paper: bench/run.py's paper run (gamma 1e-5); default: the default preset")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.md"),
                    help="markdown file whose marked section `work_precision` is replaced")
    ap.add_argument("--fused-ns", type=float, default=None,
                    help="fused RHS cost [ns] (default: from section 4 of bench/results.md)")
    ap.add_argument("--no-write", action="store_true", help="print the section only")
    ap.add_argument("--replot", action="store_true",
                    help="only redraw the figure from the scan points of the section in --out (no runs)")
    args = ap.parse_args(argv)
    if args.replot:
        for p in replot(Path(args.out)):
            print(f"wrote {p}", file=sys.stderr)
        return 0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.fused_ns is not None:
        fused = (args.fused_ns, "given on the command line")
    else:
        src = ROOT / "bench" / "results.md"
        v = fused_rhs_ns(src.read_text()) if src.exists() else None
        fused = (v, "section 4 (a) of bench/results.md as committed (thread CPU median, "
                    "`fused (the limit)`)") if v else None
    text, _ = measure(args.quick, args.preset, fused, out.parent,
                      log=lambda s: print(s, file=sys.stderr, flush=True))
    if args.no_write:
        print(text)
    else:
        from sections import replace_section
        replace_section(out, "work_precision", text)
        print(f"wrote the work_precision section of {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
