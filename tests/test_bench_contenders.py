"""The work-precision contenders of bench/contenders.py simulate avservo's loop (issue 12).

Covered here: what scripts/setup installs (avservo, scipy, numba, python-control). Each of those
contenders runs a 1 s paper run at a tight tolerance and must agree with avservo dopri5 at 1e-12
to the accuracy it is run at; the numba RHS, the numbalsoda cfunc (called through ctypes, as
numbalsoda's C code calls it) and the array-style RHS written for diffrax (run on numpy) must
equal the plain-Python reference RHS. numbalsoda's and diffrax's own integrators are optional
(`bench/setup`); if they are installed, they are checked the same way (diffrax: Tsit5, the
model being one RHS for every diffrax solver); bench/work_precision.py reports every contender's
achieved accuracy on the 100 s run as well. No speed is asserted.
"""
import ctypes
import math
import sys
import typing
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "bench"), str(ROOT / "tests")]

import contenders as C  # noqa: E402
import reference_loop as RL  # noqa: E402
import work_precision as W  # noqa: E402

T_SHORT = 1.0
TOL = 1e-10          # every adaptive contender's rtol = atol
DT_FIXED = 2.5e-4    # fixed-step avservo methods
MAX_EC = 2e-6        # [px] allowed max |delta e_c| against avservo dopri5 at 1e-12
MAX_Q = 1e-9         # [rad]


def _config(**sections) -> dict:
    d = W.config_dict(T_SHORT)
    for sec, vals in sections.items():
        d[sec] = dict(d[sec], **vals)
    return d


def _states(d: dict, n: int = 40) -> list[tuple[float, np.ndarray]]:
    """(t, x) along a reference run and perturbed off it."""
    p = RL.params_from_config_dict(d)
    res = RL.simulate_reference(p, t_eval=np.linspace(0.0, T_SHORT, n), rtol=1e-8, atol=1e-8)
    rng = np.random.default_rng(12)
    out = []
    for t, x in zip(res["t"], res["x"]):
        out.append((float(t), x))
        out.append((float(t) + 0.1, x * (1 + 1e-2 * rng.standard_normal(x.size))))
    return out


@pytest.mark.parametrize("variant", [{}, {"control": {"cascade": "literal"}},
                                     {"control": {"motion": "cartesian"}}],
                         ids=["consistent-joint", "literal", "cartesian"])
def test_every_rhs_equals_the_reference_rhs(variant):
    d = _config(**variant)
    pb = C.Problem(d)
    f_ref = RL.make_rhs(pb.p)
    f_np = C.make_rhs_xp(pb.P, np)
    proto = ctypes.CFUNCTYPE(None, ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                             ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double))
    cf = proto(C.rhs_cfunc.address)
    P = pb.P.copy()
    dp = ctypes.POINTER(ctypes.c_double)
    states = _states(d)
    for t, x in states:
        want = np.array(f_ref(t, x))
        scale = np.maximum(np.abs(want), 1.0)
        got_nb = C.rhs_numba(t, x, P)
        got_np = f_np(t, x)
        xc, du = np.ascontiguousarray(x), np.empty(C.N)
        cf(t, xc.ctypes.data_as(dp), du.ctypes.data_as(dp), P.ctypes.data_as(dp))
        for name, got in (("numba", got_nb), ("cfunc", du), ("array-style (diffrax's, on numpy)", got_np)):
            assert np.all(np.abs(got - want) <= 1e-12 * scale), (name, t, np.max(np.abs(got - want) / scale))
    # both counters count their calls: rhs_numba once per state, the cfunc once per state
    assert P[C.N_P] == 2 * len(states)


def test_avservo_methods_come_from_the_config_literal():
    from avservo.config import Solver
    lit = [a for a in typing.get_args(Solver.model_fields["method"].annotation) if isinstance(a, str)]
    assert C.avservo_methods() == lit and "dopri5" in lit
    cs = C.contenders(_config())
    for m in lit:
        assert f"avservo {m}" in cs
    assert cs["avservo dopri5"].knob == "tol"
    if "rk4" in lit:
        assert cs["avservo rk4"].knob == "dt"


@pytest.fixture(scope="module")
def short_runs():
    """Every installed contender on the 1 s run at TOL (fixed-step: DT_FIXED), and the truth."""
    d = _config()
    pb = C.Problem(d)
    cs = C.contenders(d)
    cs = {n: c for n, c in cs.items() if c.family != "diffrax" or n == "diffrax Tsit5"}
    ref = C.run_avservo("dopri5")(pb, 1e-12)
    runs = {}
    for n, c in cs.items():
        if c.setup is not None:
            c.setup()
        runs[n] = c.run(pb, TOL if c.knob == "tol" else DT_FIXED)
    return pb, ref, runs, cs


def test_every_contender_agrees_with_avservo(short_runs):
    pb, ref, runs, cs = short_runs
    must = {"avservo dopri5", "python-control RK45"} | {
        f"scipy {m}, {k} RHS" for m in C.SCIPY_METHODS for k in ("Python", "numba")}
    assert must <= set(runs), sorted(must - set(runs))
    for n, r in runs.items():
        assert r.e_c.shape == ref.e_c.shape and np.allclose(r.t, ref.t, rtol=0, atol=1e-12), n
        ee, eq = W.max_err(r, ref)
        assert ee <= MAX_EC and eq <= MAX_Q, (n, ee, eq)


def test_same_method_same_steps(short_runs):
    """The numba RHS changes nothing but speed: scipy takes the same number of RHS evaluations as
    with the Python RHS; python-control takes exactly scipy RK45's (bench/work_precision.py
    relies on that to run it only where it matters)."""
    _, _, runs, _ = short_runs
    for m in C.SCIPY_METHODS:
        a, b = runs[f"scipy {m}, Python RHS"], runs[f"scipy {m}, numba RHS"]
        assert a.n_rhs == b.n_rhs and a.n_rhs > 0, (m, a.n_rhs, b.n_rhs)
    assert runs["python-control RK45"].n_rhs == runs["scipy RK45, Python RHS"].n_rhs
    # avservo's dopri5 and scipy's RK45 are the same pair with the same controller
    assert runs["avservo dopri5"].n_rhs == runs["scipy RK45, Python RHS"].n_rhs


def _pts(errs, walls):
    return [W.Point(value=10.0 ** -k, walls=[w], cpus=[w], err=e, n_rhs=int(1e4 * w))
            for k, (e, w) in enumerate(zip(errs, walls), start=3)]


def test_level_interpolation():
    # not monotone: the 3rd point is less accurate than the 2nd; 1e-5 is reached from the 4th on
    pts = _pts([1e-2, 2e-6, 1e-4, 1e-6, 1e-8], [1.0, 2.0, 3.0, 4.0, 8.0])
    v, f = W.at_level(pts, 1e-5)
    assert f == "" and math.isclose(v, 3.0 * (4.0 / 3.0) ** 0.5)   # halfway in log error
    v, f = W.at_level(pts, 1e-1)
    assert (v, f) == (1.0, "<=")
    v, f = W.at_level(pts, 1e-9)
    assert (v, f) == (8.0, ">")
    v, f = W.at_level(pts, 1e-5, "n_rhs")
    assert f == "" and math.isclose(v, 1e4 * 3.0 * (4.0 / 3.0) ** 0.5, rel_tol=1e-3)
    assert W.ratio(2.0, 1.0, ">", "") == "> 2x" and W.ratio(2.0, 1.0, "", "") == "2x"
    assert W.fused_rhs_ns("  fused (the limit)                    88.621 ns  [min ...") == 88.621
