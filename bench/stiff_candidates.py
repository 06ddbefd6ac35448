"""Methods for the mildly stiff regime (issue 12, item 3), measured before any goes into the core:
the marked section `stiff_candidates` of bench/results.md.

    .venv/bin/python bench/stiff_candidates.py           # about 1-2 min
    .venv/bin/python bench/stiff_candidates.py --quick   # 20 s horizon (smoke)

The loop and the error measure are those of bench/work_precision.py (100 s paper run, max |delta
e_c| [px] against avservo dopri5 at 1e-12 on the 0.01 s grid). What is counted is work, not time:
- scipy BDF (variable order 1-5, NDF, numba RHS, finite-difference Jacobian): RHS calls,
  Jacobians and LU factorizations; RHS-equivalents = RHS + 26 per Jacobian.
- RKC, the stabilized explicit Runge-Kutta-Chebyshev method of order 2 (Sommeijer, Shampine and
  Verwer, "RKC: an explicit solver for parabolic PDEs", J. Comput. Appl. Math. 88 (1997) 315-326):
  s stages with damping eps = 2/13 reach h rho <= 0.653 s^2 on the negative real axis, the regime
  where dopri5 is bounded by stability (Jacobian eigenvalues of the loop -175..-210 1/s). Written
  here from the method as the paper describes it (the three-term Chebyshev stage recursion, the
  error estimate 0.8 (y_n - y_n+1) + 0.4 h (F_n + F_n+1), s from the spectral
  radius by the nonlinear power method every 25 steps), in numba; not part of the core.
- every adaptive solver.method of avservo (the core's stats), for comparison.
For each, the RHS-equivalents to reach 1e-3, 1e-5 and 1e-7 px (interpolated log-log as in
bench/work_precision.py). This script reports numbers; it asserts nothing.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

import contenders as C  # noqa: E402
import work_precision as W  # noqa: E402

LEVELS = (1e-3, 1e-5, 1e-7)

if C.numba is not None:
    from numba import njit

    _rhs = C.rhs_numba

    @njit(cache=True)
    def _rho(t, y, fy, v, P, cnt):
        """Spectral radius of df/dy by the nonlinear power method (the paper's rkcrho), with its
        safety factor 1.2; returns (rho, eigenvector estimate)."""
        ynrm = math.sqrt(np.sum(y * y))
        dyn = math.sqrt(2.2e-16) * (ynrm if ynrm > 0 else 1.0)
        vn = math.sqrt(np.sum(v * v))
        if vn == 0.0:
            v = np.ones(y.size)
            vn = math.sqrt(y.size)
        z = y + v * (dyn / vn)
        sigma = 0.0
        for it in range(50):
            fz = _rhs(t, z, P)
            cnt[0] += 1
            dfn = math.sqrt(np.sum((fz - fy) ** 2))
            last = sigma
            sigma = dfn / dyn
            if it >= 1 and abs(sigma - last) <= 0.01 * max(sigma, 1e-30):
                break
            if dfn > 0.0:
                z = y + (fz - fy) * (dyn / dfn)
        return 1.2 * sigma, z - y

    @njit(cache=True)
    def rkc(P, y0, ts, rtol, atol, out, cnt):
        """Adaptive RKC over the grid ts (cubic Hermite output); cnt = [RHS, attempted steps]."""
        t, T, y = ts[0], ts[-1], y0.copy()
        fn = _rhs(t, y, P)
        cnt[0] += 1
        rho, v = _rho(t, y, fn, fn.copy(), P, cnt)
        h = min(T - t, 1.0 / rho) if rho > 0 else T - t
        out[0] = y
        k_out, nacc, since, err_old, h_old, rejected = 1, 0, 0, 0.0, 0.0, False
        while t < T and cnt[1] < 5_000_000:
            if since >= 25:
                rho, v = _rho(t, y, fn, v, P, cnt)
                since = 0
            h = min(h, T - t)
            s = max(2, 1 + int(math.sqrt(1.0 + 1.54 * h * rho)))
            w0 = 1.0 + 2.0 / (13.0 * s * s)
            a2 = w0 * w0 - 1.0
            sq = math.sqrt(a2)
            arg = s * math.log(w0 + sq)
            w1 = math.sinh(arg) * a2 / (math.cosh(arg) * s * sq - w0 * math.sinh(arg))
            bjm1 = 1.0 / (2.0 * w0) ** 2
            bjm2 = bjm1
            yjm2 = y
            mus = w1 * bjm1
            yjm1 = y + h * mus * fn
            thjm2, thjm1 = 0.0, mus
            zjm1, zjm2, dzjm1, dzjm2, d2zjm1, d2zjm2 = w0, 1.0, 1.0, 0.0, 0.0, 0.0
            yj = yjm1
            for j in range(2, s + 1):
                zj = 2.0 * w0 * zjm1 - zjm2
                dzj = 2.0 * w0 * dzjm1 - dzjm2 + 2.0 * zjm1
                d2zj = 2.0 * w0 * d2zjm1 - d2zjm2 + 4.0 * dzjm1
                bj = d2zj / dzj ** 2
                ajm1 = 1.0 - zjm1 * bjm1
                mu = 2.0 * w0 * bj / bjm1
                nu = -bj / bjm2
                mus = mu * w1 / w0
                fj = _rhs(t + h * thjm1, yjm1, P)
                cnt[0] += 1
                yj = mu * yjm1 + nu * yjm2 + (1.0 - mu - nu) * y + h * mus * (fj - ajm1 * fn)
                thj = mu * thjm1 + nu * thjm2 + mus * (1.0 - ajm1)
                yjm2, yjm1, thjm2, thjm1 = yjm1, yj, thjm1, thj
                bjm2, bjm1, zjm2, zjm1 = bjm1, bj, zjm1, zj
                dzjm2, dzjm1, d2zjm2, d2zjm1 = dzjm1, dzj, d2zjm1, d2zj
            fnew = _rhs(t + h, yj, P)
            cnt[0] += 1
            cnt[1] += 1
            wt = atol + rtol * np.maximum(np.abs(y), np.abs(yj))
            est = 0.8 * (y - yj) + 0.4 * h * (fn + fnew)
            err = math.sqrt(np.mean((est / wt) ** 2))
            if err <= 1.0:
                tn = t + h
                while k_out < ts.size and ts[k_out] <= tn:
                    th = (ts[k_out] - t) / h
                    out[k_out] = ((1 + 2 * th) * (1 - th) ** 2 * y + th * (1 - th) ** 2 * h * fn
                                  + th * th * (3 - 2 * th) * yj + th * th * (th - 1) * h * fnew)
                    k_out += 1
                fac = 0.8 * max(err, 1e-10) ** (-1.0 / 3.0)
                if nacc > 0 and err_old > 0:
                    fac = min(fac, 0.8 * (h / h_old) * err_old ** (1.0 / 3.0) / max(err, 1e-10) ** (2.0 / 3.0))
                fac = min(10.0, max(0.1, fac))
                if rejected:
                    fac = min(fac, 1.0)
                h_old, err_old = h, err
                t, y, fn = tn, yj, fnew
                nacc += 1
                since += 1
                rejected = False
                h *= fac
            else:
                h *= max(0.1, 0.8 * err ** (-1.0 / 3.0))
                rejected = True
                since = 25
        return nacc


def scan_bdf(pb, ref, tols, log):
    from scipy.integrate import solve_ivp
    f = lambda t, y: C.rhs_numba(t, y, pb.P)  # noqa: E731
    f(0.0, pb.x0)
    rows = []
    for tol in tols:
        t0 = time.perf_counter()
        s = solve_ivp(f, (0.0, pb.T), pb.x0, method="BDF", rtol=tol, atol=tol, t_eval=pb.ts)
        wall = time.perf_counter() - t0
        err = float(np.max(np.abs(pb.e_c(s.y.T) - ref.e_c))) if s.success else math.inf
        rows.append(dict(tol=tol, rhs=s.nfev, jac=s.njev, lu=s.nlu, eq=s.nfev + C.N * s.njev, err=err, wall=wall))
        log(f"  scipy BDF  tol={tol:.0e}: RHS {s.nfev}, Jacobians {s.njev}, LU {s.nlu}, err {err:.2e} px")
    return rows


def scan_rkc(pb, ref, tols, log):
    rows = []
    out = np.zeros((pb.ts.size, C.N))
    rkc(pb.P, pb.x0, pb.ts[:3], 1e-3, 1e-3, out[:3], np.zeros(2, np.int64))  # compile
    for tol in tols:
        cnt = np.zeros(2, np.int64)
        out[:] = np.nan
        t0 = time.perf_counter()
        nacc = rkc(pb.P, pb.x0, pb.ts, tol, tol, out, cnt)
        wall = time.perf_counter() - t0
        e = pb.e_c(out)
        err = float(np.max(np.abs(e - ref.e_c))) if np.all(np.isfinite(e)) else math.inf
        rows.append(dict(tol=tol, rhs=int(cnt[0]), eq=int(cnt[0]), steps=int(cnt[1]), acc=nacc, err=err, wall=wall))
        log(f"  RKC        tol={tol:.0e}: RHS {cnt[0]}, steps {cnt[1]}, err {err:.2e} px")
    return rows


def scan_avservo(pb, ref, method, tols, log):
    rows = []
    for tol in tols:
        r = C.run_avservo(method)(pb, tol)
        err = float(np.max(np.abs(r.e_c - ref.e_c)))
        rows.append(dict(tol=tol, rhs=r.n_rhs, eq=r.n_rhs, steps=r.steps, err=err, wall=r.wall))
        log(f"  avservo {method:7s} tol={tol:.0e}: RHS {r.n_rhs}, err {err:.2e} px")
    return rows


def at(rows, L):
    pts = [W.Point(value=r["tol"], err=r["err"], n_rhs=r["eq"]) for r in rows]
    v, flag = W.at_level(pts, L, "n_rhs")
    return v, flag


def fmt(v, flag):
    if not math.isfinite(v):
        return "–"
    return f"{flag}{v:,.0f}"


def measure(quick: bool, log) -> str:
    """The section's markdown (100 s run; 20 s with quick)."""
    if C.numba is None:
        raise SystemExit(f"numba is needed: {C.NUMBA_ERR}")
    T = 20.0 if quick else 100.0
    pb = C.Problem(W.config_dict(T, "paper"))
    log(f"stiff candidates: reference avservo dopri5 at rtol = atol = {W.TRUTH_TOL:g} over {T:g} s")
    ref = C.run_avservo("dopri5")(pb, W.TRUTH_TOL)
    half = [10.0 ** (-k / 2) for k in range(6, 27)]          # 1e-3 .. 1e-13
    bdf_name = f"scipy BDF (numba RHS; + {C.N} RHS per finite-difference Jacobian)"
    scans = {
        bdf_name: scan_bdf(pb, ref, [t for t in half if 1e-12 <= t <= 1e-5], log),
        "RKC, order 2 (Sommeijer et al. 1997; prototype, numba)": scan_rkc(pb, ref, [t for t in half if 1e-11 <= t <= 1e-3], log),
    }
    for m in C.avservo_methods():
        if C.avservo_knob(m, pb.d) == "tol":
            scans[f"avservo {m}"] = scan_avservo(pb, ref, m, [t for t in half if 1e-11 <= t <= 1e-4], log)
    lines = ["## Methods for the mildly stiff regime (bench/stiff_candidates.py, issue 12 item 3)", "",
             f"Command: `.venv/bin/python bench/stiff_candidates.py{' --quick' if quick else ''}` (or `bench/run.py`). "
             f"The {T:g} s paper run of the work-precision section; error: max |Δe_c| against avservo "
             f"dopri5 at {W.TRUTH_TOL:g}. Work in RHS-equivalents (RHS calls, plus {C.N} per "
             "finite-difference Jacobian) to reach each level, interpolated as in the work-precision "
             "section (≤: already the loosest point; >: never reached in the scan, the tightest point's count).", "",
             "| method | " + " | ".join(f"{L:g} px" for L in LEVELS) + " | tightest point: tol -> error, work |",
             "|---|" + "---|" * (len(LEVELS) + 1)]
    for name, rows in scans.items():
        cells = [fmt(*at(rows, L)) for L in LEVELS]
        last = rows[-1]
        extra = f", {last['lu']} LU" if "lu" in last else ""
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {last['tol']:.0e} -> {last['err']:.1e} px, {last['eq']:,}{extra} |")
    lines += ["", "BDF's LU factorizations and Jacobians at each tolerance (an implicit method in the core pays a "
              f"{C.N}x{C.N} LU for each, besides the RHS-equivalents): "
              + ", ".join(f"{r['tol']:.0e}: {r['lu']} / {r['jac']}" for r in scans[bdf_name]) + "."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 s horizon")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.md"))
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    text = measure(args.quick, lambda s: print(s, file=sys.stderr, flush=True))
    if args.no_write:
        print(text)
    else:
        from sections import replace_section
        replace_section(Path(args.out), "stiff_candidates", text)
        print(f"wrote the stiff_candidates section of {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
