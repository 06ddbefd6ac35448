"""Contenders of the work-precision benchmark (issue 12): the continuous closed loop of
docs/choices.md (26 states) written once per tool, by the usual means for that tool.

    Problem(d)              the loop of config dict d (Config.model_dump() form): constants,
                            x(0), output grid; e_c on the grid from the states
    rhs_numba(t, x, P)      numba @njit RHS over a float64 constant vector P (returns dx)
    rhs_cfunc               the same as a numba cfunc with numbalsoda's signature
                            void(double t, double *u, double *du, double *p); it counts its own
                            calls in p[N_P]
    make_rhs_xp(P, xp)      the loop in array style for jax.numpy (diffrax) or numpy (tests)
    CONTENDERS              name -> Contender(run(problem, tol) -> Run, family, ...)

Plain-Python RHS: `tests/reference_loop.py`'s `make_rhs` (scalar floats, the scipy-ref contender of
bench/run.py). python-control: `bench/pycontrol_loop.py`. Neither this module nor any contender
imports avservo, except the avservo contenders themselves.

Which avservo methods there are: read from the config's Literal (`avservo.config.Solver.method`),
so a method added to the core and to that Literal is benchmarked without a change here. A method
whose RHS count does not depend on rtol is run as a fixed-step method over `solver.dt`.

Optional tools (numbalsoda, jax + diffrax) are installed by `bench/setup`; a contender whose tool is
missing is listed by `unavailable()` with the reason, and left out.
"""
from __future__ import annotations

import gc
import math
import os
import sys
import time
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for _p in (ROOT / "bench", ROOT / "tests"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import reference_loop as RL  # noqa: E402

try:
    import numba
    from numba import carray, cfunc, njit, prange, types
    NUMBA_ERR = None
except Exception as e:  # pragma: no cover - numba is in scripts/setup
    numba, NUMBA_ERR = None, f"{type(e).__name__}: {e}"

N = 26

# ---------------------------------------------------------------- constants vector P
(K11, K12, K21, K22, YC01, YC02, A1, A2, A3, A4, A5, L1, L2, G1S, G2S, KD1, KD2,
 GA1, GA2, GA3, GA4, GA5, LAM, LC, L0, WR, C1, C2, C3, C4, C5, LITERAL, CART) = range(33)
N_P = 33          # P[N_P] counts the calls of rhs_cfunc
P_LEN = N_P + 1


def params_vector(p: dict) -> np.ndarray:
    """P for the flat params of reference_loop.params_from_config_dict (reference kind 'paper')."""
    ref = p["reference"]
    if ref["kind"] != "paper":
        raise NotImplementedError("the contenders implement reference kind 'paper' only")
    if p["cascade"] not in ("consistent", "literal") or p.get("motion", "joint") not in ("joint", "cartesian"):
        raise NotImplementedError(f"cascade {p['cascade']!r}, motion {p.get('motion')!r}")
    P = np.zeros(P_LEN)
    P[K11:K22 + 1] = np.asarray(p["K_p"], float).ravel()
    P[YC01:YC02 + 1] = p["y_c0"]
    P[A1:A5 + 1] = p["a"]
    P[L1], P[L2] = p["l1"], p["l2"]
    P[G1S], P[G2S] = p["gamma_1"] * p["sgn_d"][0], p["gamma_2"] * p["sgn_d"][1]
    P[KD1:KD2 + 1] = p["K_D"]
    P[GA1:GA5 + 1] = p["Gamma"]
    P[LAM], P[LC], P[L0] = p["lam"], p["lambda_c"], p["lambda_0"]
    P[WR], P[C1], P[C2], P[C3], P[C4], P[C5] = (float(ref[k]) for k in ("w_r", "c1", "c2", "c3", "c4", "c5"))
    P[LITERAL] = p["cascade"] == "literal"
    P[CART] = p.get("motion", "joint") == "cartesian"
    return P


# ---------------------------------------------------------------- numba RHS (scipy, numbalsoda)
if numba is not None:
    @njit(cache=True, inline="always")
    def _rhs_into(t, x, P, dx):
        """The closed loop of docs/choices.md, steps 1-6, into dx (26)."""
        q1, q2, qd1, qd2 = x[0], x[1], x[2], x[3]
        ah1, ah2, ah3, ah4, ah5 = x[4], x[5], x[6], x[7], x[8]
        xr1, xr2, zy1, zy2, zv1, zv2, wf1, wf2 = x[9], x[10], x[11], x[12], x[13], x[14], x[15], x[16]
        t11, t12, t13, t21, t22 = x[17], x[18], x[19], x[20], x[21]
        ycd1, ycd2, ydcd1, ydcd2 = x[22], x[23], x[24], x[25]
        l1, l2, lc, l0, lam = P[L1], P[L2], P[LC], P[L0], P[LAM]
        a1, a2, a3, a4, a5 = P[A1], P[A2], P[A3], P[A4], P[A5]
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
        y1 = l1 * c1 + l2 * c12
        y2 = l1 * s1 + l2 * s12
        J11, J12, J21, J22 = -y2, -l2 * s12, y1, l2 * c12
        w12 = qd1 + qd2
        Jd11 = -l1 * c1 * qd1 - l2 * c12 * w12
        Jd12 = -l2 * c12 * w12
        Jd21 = -l1 * s1 * qd1 - l2 * s12 * w12
        Jd22 = -l2 * s12 * w12
        yc1 = P[K11] * y1 + P[K12] * y2 + P[YC01]
        yc2 = P[K21] * y1 + P[K22] * y2 + P[YC02]
        w = P[WR]
        r1 = P[C1] * math.sin(w * t) + P[C2] + P[C4] * math.sin(1.5 * w * t)
        r2 = P[C1] * math.sin(w * t + P[C5]) + P[C3] + P[C4] * math.sin(1.5 * w * t + P[C5])
        lc2 = lc * lc
        two_lc = 2.0 * lc
        yddcd1 = lc2 * (r1 - ycd1) - two_lc * ydcd1
        yddcd2 = lc2 * (r2 - ycd2) - two_lc * ydcd2
        ec1, ec2 = yc1 - ycd1, yc2 - ycd2
        c_zy = 2.0 * lc * l0 * l0
        c_yc = lc2 + 2.0 * lc * l0
        om1 = c_zy * zy1 - c_yc * yc1 + lc2 * r1
        om2 = c_zy * zy2 - c_yc * yc2 + lc2 * r2
        vf2 = t21 * wf1 + t22 * wf2
        k2 = -P[G2S] * ec2
        dt21, dt22 = k2 * wf1, k2 * wf2
        vh2 = dt21 * wf1 + dt22 * wf2 + t21 * om1 + t22 * om2
        k1 = -P[G1S] * ec1
        dt11, dt12, dt13 = k1 * wf1, k1 * wf2, k1 * vf2
        vh1 = dt11 * wf1 + dt12 * wf2 + dt13 * vf2 + t11 * om1 + t12 * om2 + t13 * vh2
        v1 = vh1 - two_lc * zv1
        v2 = vh2 - two_lc * zv2
        detJ = l1 * l2 * s2
        qdr1 = (J22 * xr1 - J12 * xr2) / detJ
        qdr2 = (-J21 * xr1 + J11 * xr2) / detJ
        sg1, sg2 = qd1 - qdr1, qd2 - qdr2
        if P[LITERAL] != 0.0:
            dxr1, dxr2 = v1 + lam * sg1, v2 + lam * sg2
        else:
            dxr1 = v1 + lam * (J11 * sg1 + J12 * sg2)
            dxr2 = v2 + lam * (J21 * sg1 + J22 * sg2)
        b1 = dxr1 - (Jd11 * qdr1 + Jd12 * qdr2)
        b2 = dxr2 - (Jd21 * qdr1 + Jd22 * qdr2)
        qddr1 = (J22 * b1 - J12 * b2) / detJ
        qddr2 = (-J21 * b1 + J11 * b2) / detJ
        Y12 = 2.0 * c2 * qddr1 + c2 * qddr2 - s2 * qd2 * qdr1 - s2 * w12 * qdr2
        Y22 = c2 * qddr1 + s2 * qd1 * qdr1
        Y23 = qddr1 + qddr2
        if P[CART] != 0.0:
            sc1 = J11 * qd1 + J12 * qd2 - xr1
            sc2 = J21 * qd1 + J22 * qd2 - xr2
            dmp1 = J11 * P[KD1] * sc1 + J21 * P[KD2] * sc2
            dmp2 = J12 * P[KD1] * sc1 + J22 * P[KD2] * sc2
        else:
            dmp1, dmp2 = P[KD1] * sg1, P[KD2] * sg2
        tau1 = qddr1 * ah1 + Y12 * ah2 + qddr2 * ah3 + s1 * ah4 + s12 * ah5 - dmp1
        tau2 = Y22 * ah2 + Y23 * ah3 + s12 * ah5 - dmp2
        M11 = a1 + 2.0 * a2 * c2
        M12 = a3 + a2 * c2
        h2 = a2 * s2
        f1 = tau1 + h2 * qd2 * qd1 + h2 * w12 * qd2 - a4 * s1 - a5 * s12
        f2 = tau2 - h2 * qd1 * qd1 - a5 * s12
        detM = M11 * a3 - M12 * M12
        dx[0], dx[1] = qd1, qd2
        dx[2] = (a3 * f1 - M12 * f2) / detM
        dx[3] = (-M12 * f1 + M11 * f2) / detM
        dx[4] = -P[GA1] * qddr1 * sg1
        dx[5] = -P[GA2] * (Y12 * sg1 + Y22 * sg2)
        dx[6] = -P[GA3] * (qddr2 * sg1 + Y23 * sg2)
        dx[7] = -P[GA4] * s1 * sg1
        dx[8] = -P[GA5] * s12 * (sg1 + sg2)
        dx[9], dx[10] = dxr1, dxr2
        dx[11], dx[12] = -l0 * zy1 + yc1, -l0 * zy2 + yc2
        dx[13], dx[14] = -l0 * zv1 + v1, -l0 * zv2 + v2
        dx[15], dx[16] = -lc * wf1 + om1, -lc * wf2 + om2
        dx[17], dx[18], dx[19], dx[20], dx[21] = dt11, dt12, dt13, dt21, dt22
        dx[22], dx[23], dx[24], dx[25] = ydcd1, ydcd2, yddcd1, yddcd2

    @njit(cache=True)
    def rhs_numba(t, x, P):
        """dx/dt as a new array: the form scipy's solve_ivp calls (fun(t, y, *args)); counts its
        calls in P[N_P]."""
        P[N_P] += 1.0
        dx = np.empty(N)
        _rhs_into(t, x, P, dx)
        return dx

    # numbalsoda's signature (numbalsoda.lsoda_sig), spelled out so that the cfunc exists
    # without numbalsoda (the tests call it through ctypes).
    LSODA_SIG = types.void(types.double, types.CPointer(types.double), types.CPointer(types.double),
                           types.CPointer(types.double))

    @cfunc(LSODA_SIG, cache=True)
    def rhs_cfunc(t, u, du, p):
        x = carray(u, (N,))
        dx = carray(du, (N,))
        P = carray(p, (P_LEN,))
        P[N_P] += 1.0
        _rhs_into(t, x, P, dx)


# ---------------------------------------------------------------- array-style RHS (jax / numpy)
def make_rhs_xp(P: np.ndarray, xp) -> Callable:
    """f(t, x) -> dx for xp = jax.numpy (diffrax's ODETerm) or numpy; constants closed over as
    Python floats (folded by XLA)."""
    c = [float(v) for v in P]
    k11, k12, k21, k22, yc01, yc02 = c[K11], c[K12], c[K21], c[K22], c[YC01], c[YC02]
    a1, a2, a3, a4, a5 = c[A1:A5 + 1]
    l1, l2, g1s, g2s, kd1, kd2 = c[L1], c[L2], c[G1S], c[G2S], c[KD1], c[KD2]
    G = c[GA1:GA5 + 1]
    lam, lc, l0, w, C1_, C2_, C3_, C4_, C5_ = (c[LAM], c[LC], c[L0], c[WR], c[C1], c[C2], c[C3],
                                              c[C4], c[C5])
    literal, cart = c[LITERAL] != 0.0, c[CART] != 0.0
    lc2, two_lc, c_zy, c_yc = lc * lc, 2 * lc, 2 * lc * l0 * l0, lc * lc + 2 * lc * l0
    sin, cos = xp.sin, xp.cos

    def f(t, x):
        (q1, q2, qd1, qd2, ah1, ah2, ah3, ah4, ah5, xr1, xr2, zy1, zy2, zv1, zv2, wf1, wf2,
         t11, t12, t13, t21, t22, ycd1, ycd2, ydcd1, ydcd2) = (x[i] for i in range(N))
        s1, c1, s2, c2 = sin(q1), cos(q1), sin(q2), cos(q2)
        s12, c12 = sin(q1 + q2), cos(q1 + q2)
        y1, y2 = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
        J11, J12, J21, J22 = -y2, -l2 * s12, y1, l2 * c12
        w12 = qd1 + qd2
        Jd11, Jd12 = -l1 * c1 * qd1 - l2 * c12 * w12, -l2 * c12 * w12
        Jd21, Jd22 = -l1 * s1 * qd1 - l2 * s12 * w12, -l2 * s12 * w12
        yc1, yc2 = k11 * y1 + k12 * y2 + yc01, k21 * y1 + k22 * y2 + yc02
        r1 = C1_ * sin(w * t) + C2_ + C4_ * sin(1.5 * w * t)
        r2 = C1_ * sin(w * t + C5_) + C3_ + C4_ * sin(1.5 * w * t + C5_)
        yddcd1, yddcd2 = lc2 * (r1 - ycd1) - two_lc * ydcd1, lc2 * (r2 - ycd2) - two_lc * ydcd2
        ec1, ec2 = yc1 - ycd1, yc2 - ycd2
        om1, om2 = c_zy * zy1 - c_yc * yc1 + lc2 * r1, c_zy * zy2 - c_yc * yc2 + lc2 * r2
        vf2 = t21 * wf1 + t22 * wf2
        k2 = -g2s * ec2
        dt21, dt22 = k2 * wf1, k2 * wf2
        vh2 = dt21 * wf1 + dt22 * wf2 + t21 * om1 + t22 * om2
        k1 = -g1s * ec1
        dt11, dt12, dt13 = k1 * wf1, k1 * wf2, k1 * vf2
        vh1 = dt11 * wf1 + dt12 * wf2 + dt13 * vf2 + t11 * om1 + t12 * om2 + t13 * vh2
        v1, v2 = vh1 - two_lc * zv1, vh2 - two_lc * zv2
        detJ = l1 * l2 * s2
        qdr1, qdr2 = (J22 * xr1 - J12 * xr2) / detJ, (-J21 * xr1 + J11 * xr2) / detJ
        sg1, sg2 = qd1 - qdr1, qd2 - qdr2
        if literal:
            dxr1, dxr2 = v1 + lam * sg1, v2 + lam * sg2
        else:
            dxr1, dxr2 = v1 + lam * (J11 * sg1 + J12 * sg2), v2 + lam * (J21 * sg1 + J22 * sg2)
        b1, b2 = dxr1 - (Jd11 * qdr1 + Jd12 * qdr2), dxr2 - (Jd21 * qdr1 + Jd22 * qdr2)
        qddr1, qddr2 = (J22 * b1 - J12 * b2) / detJ, (-J21 * b1 + J11 * b2) / detJ
        Y12 = 2 * c2 * qddr1 + c2 * qddr2 - s2 * qd2 * qdr1 - s2 * w12 * qdr2
        Y22 = c2 * qddr1 + s2 * qd1 * qdr1
        Y23 = qddr1 + qddr2
        if cart:
            sc1, sc2 = J11 * qd1 + J12 * qd2 - xr1, J21 * qd1 + J22 * qd2 - xr2
            dmp1 = J11 * kd1 * sc1 + J21 * kd2 * sc2
            dmp2 = J12 * kd1 * sc1 + J22 * kd2 * sc2
        else:
            dmp1, dmp2 = kd1 * sg1, kd2 * sg2
        tau1 = qddr1 * ah1 + Y12 * ah2 + qddr2 * ah3 + s1 * ah4 + s12 * ah5 - dmp1
        tau2 = Y22 * ah2 + Y23 * ah3 + s12 * ah5 - dmp2
        M11, M12, h2 = a1 + 2 * a2 * c2, a3 + a2 * c2, a2 * s2
        f1 = tau1 + h2 * qd2 * qd1 + h2 * w12 * qd2 - a4 * s1 - a5 * s12
        f2 = tau2 - h2 * qd1 * qd1 - a5 * s12
        detM = M11 * a3 - M12 * M12
        return xp.stack([
            qd1, qd2, (a3 * f1 - M12 * f2) / detM, (-M12 * f1 + M11 * f2) / detM,
            -G[0] * qddr1 * sg1, -G[1] * (Y12 * sg1 + Y22 * sg2), -G[2] * (qddr2 * sg1 + Y23 * sg2),
            -G[3] * s1 * sg1, -G[4] * s12 * (sg1 + sg2), dxr1, dxr2,
            -l0 * zy1 + yc1, -l0 * zy2 + yc2, -l0 * zv1 + v1, -l0 * zv2 + v2,
            -lc * wf1 + om1, -lc * wf2 + om2, dt11, dt12, dt13, dt21, dt22,
            ydcd1, ydcd2, yddcd1, yddcd2])

    return f


# ---------------------------------------------------------------- the problem
def grid(T: float, dt: float) -> np.ndarray:
    n = int(round(T / dt))
    return np.linspace(0.0, n * dt, n + 1)


class Problem:
    """The loop of one config dict: flat params p, constants P, x0, output grid ts."""

    def __init__(self, d: dict):
        self.d = d
        self.p = RL.params_from_config_dict(d)
        self.P = params_vector(self.p)
        self.x0 = RL.initial_state(self.p)
        s = d["solver"]
        self.T = float(s["duration"])
        self.ts = grid(self.T, float(s["output_dt"]))

    def e_c(self, X: np.ndarray) -> np.ndarray:
        """e_c = K_p k(q) + y_c0 - y_cd on rows of states X (n, 26)."""
        P = self.P
        q1, q2 = X[:, 0], X[:, 1]
        y1 = P[L1] * np.cos(q1) + P[L2] * np.cos(q1 + q2)
        y2 = P[L1] * np.sin(q1) + P[L2] * np.sin(q1 + q2)
        return np.stack([P[K11] * y1 + P[K12] * y2 + P[YC01] - X[:, 22],
                         P[K21] * y1 + P[K22] * y2 + P[YC02] - X[:, 23]], axis=1)


@dataclass
class Run:
    """One timed run: output grid t, e_c and q on it, wall/CPU time of the call [s], RHS
    evaluations (None: the tool does not give them), steps (None: not given)."""
    t: np.ndarray
    e_c: np.ndarray
    q: np.ndarray
    wall: float
    cpu: float
    n_rhs: int | None = None
    steps: int | None = None
    note: str = ""


def _timed(fn):
    gc.collect()
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


@dataclass
class Contender:
    """name, family ('avservo', 'scipy-python', 'numba', 'diffrax', 'python-control'), the tool,
    run(problem, tol) -> Run; knob: 'tol' (rtol = atol = tol) or 'dt' (fixed step);
    rhs_counted: whether Run.n_rhs is the tool's own count."""
    name: str
    family: str
    tool: str
    run: Callable
    knob: str = "tol"
    rhs_note: str = ""
    setup: Callable | None = None     # one-off preparation (compilation), timed apart
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------- avservo
try:
    import avservo
    AVSERVO_ERR = None
except Exception as e:
    avservo, AVSERVO_ERR = None, f"{type(e).__name__}: {e}"


def avservo_methods() -> list[str]:
    """Every value of solver.method the installed avservo accepts (the config's Literal)."""
    from avservo.config import Solver
    ann = Solver.model_fields["method"].annotation
    vals = [a for a in typing.get_args(ann) if isinstance(a, str)]
    return vals or [Solver.model_fields["method"].default]


def avservo_config(d: dict, method: str, knob: str, value: float):
    s = dict(d["solver"], method=method)
    if knob == "tol":
        s.update(rtol=value, atol=value)
    else:
        s.update(dt=value, max_steps=max(int(s.get("max_steps", 0)), int(2 * s["duration"] / value) + 10))
    return avservo.Config.model_validate(dict(d, solver=s))


def run_avservo(method: str, knob: str = "tol"):
    def run(pb: Problem, value: float) -> Run:
        cfg = avservo_config(pb.d, method, knob, value)
        wall, cpu, res = _timed(lambda: avservo.simulate(cfg))
        st = res.stats
        steps = st.get("n_accepted")
        if steps is not None and st.get("n_rejected") is not None:
            steps += st["n_rejected"]
        return Run(res.t, res.e_c, res.q, wall, cpu, st.get("n_rhs"), steps)
    return run


def avservo_knob(method: str, d: dict) -> str:
    """'tol' if the method's RHS count moves with rtol (adaptive), else 'dt' (fixed step)."""
    d1 = dict(d, solver=dict(d["solver"], duration=min(1.0, d["solver"]["duration"])))
    try:
        n = [avservo.simulate(avservo_config(d1, method, "tol", tol)).stats.get("n_rhs") for tol in (1e-4, 1e-9)]
    except Exception:  # noqa: BLE001 - a method that fails here is scanned over tol, and fails there
        return "tol"
    return "tol" if n[0] != n[1] else "dt"


# ---------------------------------------------------------------- scipy
def run_scipy_python(method: str):
    from scipy.integrate import solve_ivp

    def run(pb: Problem, tol: float) -> Run:
        f = RL.make_rhs(pb.p)
        n = [0]

        def fun(t, x):
            n[0] += 1
            return f(t, x)

        def go():
            sol = solve_ivp(fun, (0.0, pb.T), pb.x0, method=method, t_eval=pb.ts, rtol=tol, atol=tol)
            if not sol.success:
                raise RuntimeError(sol.message)
            X = sol.y.T
            return X, pb.e_c(X), sol

        wall, cpu, (X, ec, sol) = _timed(go)
        return Run(sol.t, ec, X[:, :2], wall, cpu, n[0], None)
    return run


def run_scipy_numba(method: str):
    from scipy.integrate import solve_ivp

    def run(pb: Problem, tol: float) -> Run:
        P = pb.P.copy()

        def go():
            sol = solve_ivp(rhs_numba, (0.0, pb.T), pb.x0, method=method, t_eval=pb.ts, rtol=tol,
                            atol=tol, args=(P,))
            if not sol.success:
                raise RuntimeError(sol.message)
            X = sol.y.T
            return X, pb.e_c(X), sol

        wall, cpu, (X, ec, sol) = _timed(go)
        return Run(sol.t, ec, X[:, :2], wall, cpu, int(P[N_P]), None)
    return run


def warm_numba():
    x = np.zeros(N)
    x[1] = 1.0
    P = np.ones(P_LEN)
    rhs_numba(0.0, x, P)


# ---------------------------------------------------------------- numbalsoda
try:
    import numbalsoda
    NUMBALSODA_ERR = None if numba is not None else NUMBA_ERR
except Exception as e:
    numbalsoda, NUMBALSODA_ERR = None, f"{type(e).__name__}: {e}"


def run_numbalsoda(pb: Problem, tol: float) -> Run:
    P = pb.P.copy()
    ptr = rhs_cfunc.address

    def go():
        usol, ok = numbalsoda.lsoda(ptr, pb.x0, pb.ts, data=P, rtol=tol, atol=tol, mxstep=10**6)
        if not ok:
            raise RuntimeError("numbalsoda.lsoda failed")
        return usol, pb.e_c(usol)

    wall, cpu, (X, ec) = _timed(go)
    return Run(pb.ts, ec, X[:, :2], wall, cpu, int(P[N_P]), None)


def warm_numbalsoda():
    assert numbalsoda.lsoda_sig == LSODA_SIG, "numbalsoda's signature differs from LSODA_SIG"
    pb = Problem(_small_config())
    run_numbalsoda(pb, 1e-6)


def _small_config() -> dict:
    d = RL.paper_config_dict(control={"gamma_1": 1e-5, "gamma_2": 1e-5}, initial={"filters": "steady_state"},
                             solver={"duration": 0.1, "output_dt": 0.01})
    return d


# ---------------------------------------------------------------- diffrax
try:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        # two CPU devices, so that a batch can be split over both cores (diffrax_batch)
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                                   f" --xla_force_host_platform_device_count={os.cpu_count() or 1}").strip()
    import jax
    jax.config.update("jax_enable_x64", True)
    import diffrax
    import jax.numpy as jnp
    DIFFRAX_ERR = None
except Exception as e:
    jax = diffrax = jnp = None
    DIFFRAX_ERR = f"{type(e).__name__}: {e}"

DIFFRAX_SOLVERS = ("Tsit5", "Dopri5", "Dopri8", "Kvaerno5")
_DIFFRAX_CACHE: dict = {}


def diffrax_solve_fn(pb: Problem, solver_name: str, n_save: int | None = None):
    """solve(x0, rtol, atol) -> (ys, num_steps, num_accepted) over pb's grid (jit-able; the
    tolerances are traced, so one compilation serves every tolerance)."""
    f = make_rhs_xp(pb.P, jnp)
    term = diffrax.ODETerm(lambda t, y, args: f(t, y))
    solver = getattr(diffrax, solver_name)()
    ts = jnp.asarray(pb.ts)
    max_steps = 4_000_000 if n_save is None else 1_000_000

    def solve(x0, rtol, atol):
        sol = diffrax.diffeqsolve(
            term, solver, t0=0.0, t1=pb.T, dt0=None, y0=x0, saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            max_steps=max_steps, throw=False)
        return sol.ys, sol.stats["num_steps"], sol.stats["num_accepted_steps"], sol.result._value
    return solve


def diffrax_compiled(pb: Problem, solver_name: str):
    """(compiled solve, compile time [s]) for pb's horizon and grid, cached."""
    key = (solver_name, pb.T, len(pb.ts), pb.P.tobytes(), pb.d["solver"]["output_dt"])
    if key not in _DIFFRAX_CACHE:
        solve = diffrax_solve_fn(pb, solver_name)
        t0 = time.perf_counter()
        comp = jax.jit(solve).lower(jnp.asarray(pb.x0), 1e-6, 1e-6).compile()
        _DIFFRAX_CACHE[key] = (comp, time.perf_counter() - t0)
    return _DIFFRAX_CACHE[key]


def diffrax_stages_per_step(solver_name: str) -> int | None:
    """New RHS evaluations per step of an explicit diffrax solver (stages, less one if FSAL);
    None for implicit solvers (their Newton iterations are not counted)."""
    tab = getattr(getattr(diffrax, solver_name), "tableau", None)
    if tab is None or getattr(tab, "implicit", False):
        return None
    return tab.num_stages - (1 if tab.fsal else 0)


def run_diffrax(solver_name: str):
    def run(pb: Problem, tol: float) -> Run:
        comp, _ = diffrax_compiled(pb, solver_name)
        x0 = jnp.asarray(pb.x0)

        def go():
            ys, ns, na, code = comp(x0, tol, tol)
            ys = np.asarray(ys.block_until_ready())
            return ys, pb.e_c(ys), int(ns), int(na), int(code)

        wall, cpu, (X, ec, ns, na, code) = _timed(go)
        if code != 0:
            raise RuntimeError(f"diffrax {solver_name}: result code {code}")
        k = diffrax_stages_per_step(solver_name)
        n_rhs = None if k is None else k * ns + 1
        return Run(pb.ts, ec, X[:, :2], wall, cpu, n_rhs, ns)
    return run


# ---------------------------------------------------------------- python-control
def run_pycontrol(pb: Problem, tol: float) -> Run:
    import pycontrol_loop
    wall, cpu, res = _timed(lambda: pycontrol_loop.simulate(pb.d, t_eval=pb.ts, rtol=tol, atol=tol,
                                                             method="RK45"))
    return Run(res["t"], res["e_c"], res["q"], wall, cpu, res["n_rhs"], None)


# ---------------------------------------------------------------- the list
SCIPY_METHODS = ("LSODA", "DOP853", "Radau", "RK45")


def contenders(d: dict | None = None) -> dict[str, Contender]:
    """Every contender whose tool is installed, in a fixed order. d (a config dict) is used to
    tell adaptive from fixed-step avservo methods."""
    out: dict[str, Contender] = {}
    if avservo is not None:
        for m in avservo_methods():
            knob = avservo_knob(m, d) if d is not None else ("dt" if m == "rk4" else "tol")
            out[f"avservo {m}"] = Contender(f"avservo {m}", "avservo", "avservo (Rust core)",
                                            run_avservo(m, knob), knob, "core's stats")
    for m in SCIPY_METHODS:
        out[f"scipy {m}, Python RHS"] = Contender(
            f"scipy {m}, Python RHS", "scipy-python", "scipy solve_ivp", run_scipy_python(m),
            rhs_note="counted calls (incl. finite-difference Jacobian columns)")
    if numba is not None:
        for m in SCIPY_METHODS:
            out[f"scipy {m}, numba RHS"] = Contender(
                f"scipy {m}, numba RHS", "numba", "scipy solve_ivp + numba @njit RHS",
                run_scipy_numba(m), rhs_note="counted in the RHS (incl. finite-difference Jacobian columns)", setup=warm_numba)
    if numbalsoda is not None and numba is not None:
        out["numbalsoda LSODA"] = Contender("numbalsoda LSODA", "numba", "numbalsoda (LSODA in C) + numba cfunc",
                                            run_numbalsoda, rhs_note="counted in the cfunc",
                                            setup=warm_numbalsoda)
    if diffrax is not None:
        for s in DIFFRAX_SOLVERS:
            out[f"diffrax {s}"] = Contender(f"diffrax {s}", "diffrax", "diffrax (jax jit, CPU)",
                                            run_diffrax(s), rhs_note="stages x steps (FSAL)" if s != "Kvaerno5" else "")
    out["python-control RK45"] = Contender("python-control RK45", "python-control",
                                           "python-control input_output_response", run_pycontrol)
    return out


def unavailable() -> dict[str, str]:
    """Contender families left out, with the reason."""
    out = {}
    if avservo is None:
        out["avservo"] = AVSERVO_ERR
    if numba is None:
        out["scipy + numba RHS"] = NUMBA_ERR
    if numbalsoda is None or numba is None:
        out["numbalsoda"] = NUMBALSODA_ERR
    if diffrax is None:
        out["diffrax"] = DIFFRAX_ERR
    return out


# ---------------------------------------------------------------- batches (many initial states)
if numbalsoda is not None and numba is not None:
    _lsoda = numbalsoda.lsoda

    @njit(parallel=True)   # not cacheable: numbalsoda's lsoda is a ctypes pointer
    def _numbalsoda_batch(ptr, X0, ts, Ps, rtol, atol, out, ok):
        for i in prange(X0.shape[0]):
            usol, success = _lsoda(ptr, X0[i], ts, Ps[i], rtol, atol, 1000000)
            out[i] = usol
            ok[i] = success


def numbalsoda_batch():
    """batch(X0 (n, 26), ts, Ps (n, P_LEN), rtol, atol) -> (states (n, len(ts), 26), ok (n,)):
    numbalsoda.lsoda over the rows in a numba prange loop (numba's threads, one per core).
    Ps[i, N_P] counts run i's RHS calls."""
    def batch(X0, ts, Ps, rtol, atol):
        out = np.empty((X0.shape[0], len(ts), N))
        ok = np.zeros(X0.shape[0], dtype=np.bool_)
        _numbalsoda_batch(rhs_cfunc.address, X0, ts, Ps, rtol, atol, out, ok)
        return out, ok
    return batch


def diffrax_batch(pb: Problem, solver_name: str, n: int, devices: int = 1):
    """(batch(X0 (n, 26), rtol, atol) -> (states (n, len(ts), 26), steps (n,), codes (n,)),
    compile time [s]): diffrax under jax.jit(jax.vmap) on one CPU device, or split over `devices`
    CPU devices (XLA_FLAGS --xla_force_host_platform_device_count, set above), one Python thread
    per device, each running the compiled vmapped solve on its share of the rows."""
    import threading

    solve = diffrax_solve_fn(pb, solver_name, n_save=len(pb.ts))

    def one(x0, rtol, atol):
        ys, num_steps, _, code = solve(x0, rtol, atol)
        return ys, num_steps, code
    vm = jax.jit(jax.vmap(one, in_axes=(0, None, None)))
    devs = jax.devices("cpu")[:devices]
    if n % len(devs):
        raise ValueError(f"{n} runs do not split over {len(devs)} devices")
    m = n // len(devs)

    def shares(X0):
        return [jax.device_put(jnp.asarray(X0[i * m:(i + 1) * m]), d) for i, d in enumerate(devs)]

    t0 = time.perf_counter()
    comps = [vm.lower(h, 1e-8, 1e-8).compile() for h in shares(np.tile(pb.x0, (n, 1)))]  # one per device
    tc = time.perf_counter() - t0

    def batch(X0, rtol, atol):
        hs = shares(X0)
        out: list = [None] * len(hs)

        def work(i):
            ys, ns, code = comps[i](hs[i], rtol, atol)
            out[i] = (np.asarray(ys.block_until_ready()), np.asarray(ns), np.asarray(code))
        if len(hs) == 1:
            work(0)
        else:
            th = [threading.Thread(target=work, args=(i,)) for i in range(len(hs))]
            for t in th:
                t.start()
            for t in th:
                t.join()
        return tuple(np.concatenate([o[k] for o in out]) for k in range(3))
    return batch, tc
