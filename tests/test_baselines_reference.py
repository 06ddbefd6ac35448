"""The core's baseline controllers and robust modifications (docs/baselines.md) vs the independent
reference tests/reference_baselines.py, plus properties of the laws and the config checks.

The reference is written from docs/baselines.md and its sources, not from the Rust code. Both
integrate with rtol = atol = 1e-12; signals must agree to REL relative to their own scale (the
style of tests/test_hybrid_reference.py). The reference runs are slow (pure Python, one DOP853
step per event interval), so they are started once for the module, for the selected tests, in two
worker processes while the core runs.
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import avservo
import reference_baselines as B
import reference_hybrid as H
import reference_loop as R

TOL = 1e-12
REL = 1e-9
# a_hat: the adapted estimate (adaptive_jacobian, paper) or the constant nominal model (the others);
# sigma: s of (A3) for adaptive_jacobian, NaN for the other baselines (docs/api.md)
COMMON = ("q", "qdot", "tau", "e_c", "y_cd", "a_hat", "r", "y_c_meas")
PAPER_SIGNALS = COMMON + ("theta_1", "theta_2", "v")
SIGNALS = {"kelly": COMMON + ("sigma",), "ibvs": COMMON + ("sigma",), "broyden": COMMON + ("sigma",),
           "adaptive_jacobian": COMMON + ("sigma",), "paper": PAPER_SIGNALS}
BASELINES = ("kelly", "ibvs", "broyden", "adaptive_jacobian")


# ------------------------------------------------------------------ helpers
# merge, core_cfg and rel are the ones of the sampled-loop comparison
from test_hybrid_reference import compare_events, core_cfg, merge, rel  # noqa: E402


def compare(res, ref, names, tol=REL):
    """Max relative differences; on failure the message names the first time of difference."""
    t = np.asarray(res.t)
    errs, msgs = {}, []
    for n in names:
        a, b = np.asarray(res[n], float), np.asarray(ref[n], float)
        na, nb = np.isnan(a).reshape(len(t), -1), np.isnan(b).reshape(len(t), -1)
        if not np.array_equal(na, nb):
            i = np.nonzero((na != nb).any(axis=1))[0]
            msgs.append(f"{n}: NaN in different places, {i.size} rows from t = {t[i[0]]:.6f} "
                        f"(core {a[i[0]]}, ref {b[i[0]]})")
            continue
        errs[n] = rel(a, b)
        if not errs[n] <= tol:
            scale = np.nanmax(np.abs(b))
            bad = np.nonzero(np.nan_to_num(np.abs(a - b)).reshape(len(t), -1).max(axis=1)
                             > tol * scale)[0]
            i = bad[0]
            msgs.append(f"{n}: max rel {errs[n]:.3e}; first above {tol:g} at t = {t[i]:.6f} "
                        f"(core {a[i]}, ref {b[i]})")
    assert not msgs, "\n".join(msgs)
    return errs


def true_camera():
    c = avservo.preset("default").model_dump()["camera"]
    return R.camera_matrix(c["f"], c["Z"], c["alpha_1"], c["alpha_2"], c["phi"])


# ------------------------------------------------------------------ cases
# Robust modifications of the paper's laws, chosen on the default 10 s sampled run, where
# |e_c| is 0.7 / 1.3 px (median, per axis), |sigma| 0.004 rad/s (median), theta_1 in
# [4.9e-4, 2.1e-3] x [0, 1.1e-3] x [-4e-6, 6e-8], theta_2 in [0, 3.1e-3] x [-1.9e-3, -4.7e-4],
# a_hat in [2.12, 2.39] x [0.045, 0.118] x [0.052, 0.166] x [34.583, 34.663] x [1.643, 1.824]:
# every modification below acts (the tests check it) and the loop stays bounded.
THETA_BOX = {"theta_min": [0.8e-3, -0.5e-3, -1e-6, -1e-3, -1.5e-3],
             "theta_max": [1.5e-3, 0.5e-3, 1e-6, 1.5e-3, -0.5e-3]}
A_BOX = {"a_min": [2.0, 0.06, 0.08, 34.5, 1.6], "a_max": [2.2, 0.1, 0.12, 34.62, 1.7]}
ROBUST = {
    "leakage_sigma": {"leakage": "sigma", "sigma_theta": 0.5, "sigma_a": 0.5},
    "leakage_e1": {"leakage": "e1", "sigma_theta": 0.5, "sigma_a": 100.0},
    "dead_zone_e": {"dead_zone_e": 1.0},
    "dead_zone_sigma": {"dead_zone_sigma": 0.004},
    "projection_theta": THETA_BOX,
    "projection_a_hat": A_BOX,
}
CALIBRATION = {"scale_error": 0.2, "phi_error": 0.1}

CASES = {}
for _k in BASELINES:                                         # 10 s, noise free
    CASES[_k] = (_k, core_cfg(10.0, controller={"kind": _k}))
for _name, _rb in ROBUST.items():                            # the paper, 10 s
    CASES["paper_" + _name] = ("paper", core_cfg(10.0, robust=_rb))
for _k in BASELINES:                                         # believed camera != true camera
    CASES["calibration_" + _k] = (_k, core_cfg(3.0, controller={"kind": _k},
                                               calibration=CALIBRATION))
# Further cases, short: 35 ms latency (first step at the first delivered frame, stale frames),
# torque limits with freeze_on_saturation, Kelly without feedforward, every modification at once.
EXTRA = {}
for _k in BASELINES:
    EXTRA["latency_" + _k] = (_k, core_cfg(1.0, controller={"kind": _k}, vision={"latency": 0.035}))
# adaptive_jacobian saturated: 1.5 s, because after 2 s that loop amplifies a 1e-13 change of
# q(0) to 1e-8 in q at 3 s (measured with the reference alone; core - reference stays 8x below it).
for _k, _tm, _d in (("broyden", [30.0, 2.5], 3.0), ("adaptive_jacobian", [38.0, 18.0], 1.5)):
    EXTRA["saturation_" + _k] = (_k, core_cfg(_d, controller={"kind": _k},
                                              actuator={"tau_max": _tm, "tau_rate_max": [4000.0, 1000.0]},
                                              supervisor={"freeze_on_saturation": True}))
EXTRA["kelly_no_feedforward"] = ("kelly", core_cfg(3.0, controller={"kind": "kelly"},
                                                   kelly={"feedforward": False}))
EXTRA["paper_all_modifications"] = ("paper", core_cfg(3.0, robust={
    **ROBUST["leakage_e1"], **ROBUST["dead_zone_e"], **ROBUST["dead_zone_sigma"], **THETA_BOX, **A_BOX}))
CASES.update(EXTRA)


def _run_reference(cfg_dict, t_out):
    return B.simulate(cfg_dict, t_out=t_out, rtol=TOL, atol=TOL)


def _case_of(item):
    """The CASES entry a collected test item needs (None: it needs none)."""
    p = getattr(item, "callspec", None)
    if p is None:
        return None
    name = {"test_baseline_10s": lambda: p.params["kind"],
            "test_paper_robust_10s": lambda: "paper_" + p.params["name"],
            "test_calibration_error": lambda: "calibration_" + p.params["kind"],
            "test_further_cases": lambda: p.params["name"]}.get(item.originalname)
    return name() if name else None


@pytest.fixture(scope="module")
def runs(request):
    """name -> (kind, cfg, core Result, Future of the reference run), for the selected tests'
    cases: the core runs here, the reference runs in two worker processes meanwhile."""
    needed = []
    for item in request.session.items:
        c = _case_of(item)
        if c in CASES and c not in needed:
            needed.append(c)
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1), mp_context=ctx)
    out = {}
    try:
        for name in needed:
            kind, cfg = CASES[name]
            res = avservo.simulate(cfg)
            out[name] = (kind, cfg, res, pool.submit(_run_reference, cfg.model_dump(),
                                                     np.asarray(res.t)))
        yield out
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


@pytest.fixture(scope="module")
def paper_plain():
    """The unmodified paper, 10 s, core (the core matches the reference here:
    tests/test_hybrid_reference.py::test_on_frame_visual_servo_10s)."""
    return avservo.simulate(core_cfg(10.0))


def _both(runs, name):
    kind, cfg, res, fut = runs[name]
    assert res.completed, res.error
    return kind, cfg, res, fut.result()


def _differs(a, b, at_least=1e-4):
    """a differs from b by more than at_least relative (far above the REL agreement)."""
    return rel(a, b) > at_least


# ------------------------------------------------------------ core vs reference
@pytest.mark.parametrize("kind", BASELINES)
def test_baseline_10s(runs, kind):
    """Each baseline, noise free, 1 kHz controller, 60 Hz camera, 10 s."""
    _, cfg, res, ref = _both(runs, kind)
    assert "safe_stop" not in [k for _, k in ref["events"]]
    errs = compare(res, ref, SIGNALS[kind])
    print(kind, errs)
    compare_events(res, ref)
    if kind == "broyden":
        assert ref["n_updates"] > 10          # the Jacobian estimate was updated


@pytest.mark.parametrize("name", list(ROBUST))
def test_paper_robust_10s(runs, paper_plain, name):
    """The paper's controller with one robust modification, 10 s; the modification acts."""
    _, cfg, res, ref = _both(runs, "paper_" + name)
    errs = compare(res, ref, SIGNALS["paper"])
    print(name, errs)
    compare_events(res, ref)
    # it acted: the adaptation differs from the unmodified run far above the agreement
    assert _differs(ref["theta_2"], paper_plain["theta_2"]) or _differs(ref["a_hat"], paper_plain["a_hat"])
    assert _differs(ref["q"], paper_plain["q"], 1e-5)
    rb = cfg.model_dump()["robust"]
    th = np.hstack([ref["theta_1"], ref["theta_2"]])
    if name.startswith("dead_zone"):
        # the zone did not swallow the whole adaptation either
        key = "theta_2" if name == "dead_zone_e" else "a_hat"
        assert _differs(ref[key], np.broadcast_to(ref[key][:1], ref[key].shape))
    if name == "projection_theta":
        lo, hi = np.asarray(rb["theta_min"]), np.asarray(rb["theta_max"])
        assert (th >= lo).all() and (th <= hi).all()
        at = (th == lo) | (th == hi)
        assert at.any(axis=0).all(), "every entry of theta reaches a bound"
    if name == "projection_a_hat":
        lo, hi = np.asarray(rb["a_min"]), np.asarray(rb["a_max"])
        ah = ref["a_hat"]
        assert (ah >= lo).all() and (ah <= hi).all()
        assert ((ah == lo) | (ah == hi)).any(axis=0).sum() >= 3


@pytest.mark.parametrize("kind", BASELINES)
def test_calibration_error(runs, kind):
    """scale_error = 0.2, phi_error = 0.1 rad in the believed camera (B1), 3 s."""
    _, cfg, res, ref = _both(runs, "calibration_" + kind)
    errs = compare(res, ref, SIGNALS[kind])
    print(kind, errs)
    # the belief matters: not the same run as with the true camera
    plain = avservo.simulate(core_cfg(3.0, controller={"kind": kind}))
    assert _differs(res["tau"], plain["tau"])


@pytest.mark.parametrize("name", list(EXTRA))
def test_further_cases(runs, name):
    kind, cfg, res, ref = _both(runs, name)
    errs = compare(res, ref, SIGNALS[kind])
    print(name, errs)
    compare_events(res, ref)
    kinds = [k for _, k in ref["events"]]
    if name.startswith("saturation"):
        assert "saturation_start" in kinds and "safe_stop" not in kinds
    if name.startswith("latency"):
        assert np.isnan(ref["tau"][:4]).sum() == 0 and np.isnan(ref["r"][:4]).all()


# ------------------------------------------------------------ offset invariance
@pytest.mark.parametrize("kind", BASELINES)
def test_offset_error_enters_no_law(kind):
    """calibration.offset_error: bit-identical run (docs/baselines.md: it enters no law)."""
    over = dict(controller={"kind": kind}, calibration=CALIBRATION)
    a = avservo.simulate(core_cfg(2.0, **over))
    b = avservo.simulate(core_cfg(2.0, **merge(over, {"calibration": {"offset_error": [25.0, -40.0]}})))
    assert a.completed and b.completed
    for n in a.signals:
        assert np.array_equal(np.asarray(a[n]), np.asarray(b[n]), equal_nan=True), n


# ------------------------------------------------------------ Kelly's Lyapunov function (K3)
def kelly_regulation_cfg(rate=10_000.0, duration=3.0):
    """Constant reference r = y_cd(0), ydot_cd(0) = 0 (so ydot_cd = 0 throughout), the arm started
    30 / -20 px away from it (explicit camera.y_c0), exact nominal model, true camera."""
    d = avservo.preset("default").model_dump()
    y_cd = np.asarray(d["initial"]["y_cd"], float)
    q0 = np.asarray(d["initial"]["q"], float)
    y_c0 = y_cd - true_camera() @ R.kinematics(q0, d["arm"]["l1"], d["arm"]["l2"]) + [30.0, -20.0]
    return core_cfg(duration, controller={"kind": "kelly"},
                    sampling={"controller_rate": rate}, vision={"rate": rate},
                    reference={"kind": "constant", "value": [float(v) for v in y_cd]},
                    initial={"a_hat_ratio": 1.0, "ydot_cd": [0.0, 0.0]},
                    camera={"y_c0": [float(v) for v in y_c0]})


# V must not rise between output samples by more than V_SLACK V(0). Continuous time: dV/dt =
# -qdot' K_v qdot <= 0 exactly. The sampled loop differs by the zero-order hold, an O(T_c) error in
# the power balance; with the default gains the loop is overdamped, and every 10 ms sample
# decreases V by at least 1 % of V (measured: the core at 10 kHz, and the reference at 1 kHz, i.e.
# with 10 x the hold error). The slack therefore only covers rounding and the integrators' error
# (states at rtol = atol = 1e-12, V(0) = 1.41 J): 1e-10 V(0). With the image term's sign flipped V
# rises by 4 % of V(0) in the first 10 ms (test below).
V_SLACK = 1e-10


def lyapunov_ok(V):
    return bool((np.diff(V) <= V_SLACK * V[0]).all())


def test_kelly_lyapunov_decreases():
    cfg = kelly_regulation_cfg()
    res = avservo.simulate(cfg)
    assert res.completed
    d = cfg.model_dump()
    assert np.abs(np.asarray(res.y_cd) - np.asarray(d["initial"]["y_cd"])).max() < 1e-9
    V = B.kelly_lyapunov(d, res.q, res.qdot, res.e_c)
    assert np.abs(np.asarray(res.e_c)[0] - [30.0, -20.0]).max() < 1e-9
    rises = np.diff(V) / V[0]
    assert lyapunov_ok(V), f"V rises by up to {rises.max():.3e} V(0) at t = {res.t[1 + rises.argmax()]}"
    assert V[-1] < 1e-4 * V[0], (V[0], V[-1])


def test_kelly_lyapunov_check_fails_with_flipped_image_term():
    """The check above catches a wrong sign of the image term: the reference with it flipped."""
    cfg = kelly_regulation_cfg(rate=1000.0, duration=0.3).model_dump()
    good = B.simulate(cfg)
    bad = B.simulate(cfg, image_sign=-1.0)
    V_good = B.kelly_lyapunov(cfg, good["q"], good["qdot"], good["e_c"])
    V_bad = B.kelly_lyapunov(cfg, bad["q"], bad["qdot"], bad["e_c"])
    assert lyapunov_ok(V_good) and V_good[-1] < V_good[0]
    assert not lyapunov_ok(V_bad) and V_bad[-1] > V_bad[0]


# ------------------------------------------------------------ config errors
ERR_BASE = {"sampling": {"mode": "sampled"}, "solver": {"duration": 0.05}}

# (id, overrides, acceptable field paths: the message must contain one)
ERROR_CASES = [
    ("kelly.K_p[0]", {"controller": {"kind": "kelly"}, "kelly": {"K_p": [0.0, 2.0]}}, ("kelly.K_p[0]",)),
    ("kelly.K_p[1]", {"controller": {"kind": "kelly"}, "kelly": {"K_p": [2.0, -1.0]}}, ("kelly.K_p[1]",)),
    ("kelly.K_v[0]", {"controller": {"kind": "kelly"}, "kelly": {"K_v": [0.0, 20.0]}}, ("kelly.K_v[0]",)),
    ("kelly.K_v[1]", {"controller": {"kind": "kelly"}, "kelly": {"K_v": [200.0, -20.0]}}, ("kelly.K_v[1]",)),
    ("ibvs.lambda_=0", {"controller": {"kind": "ibvs"}, "ibvs": {"lambda_": 0.0}}, ("ibvs.lambda_",)),
    ("ibvs.lambda_<0", {"controller": {"kind": "ibvs"}, "ibvs": {"lambda_": -1.0}}, ("ibvs.lambda_",)),
    ("ibvs.K_v[0]", {"controller": {"kind": "ibvs"}, "ibvs": {"K_v": [0.0, 50.0]}}, ("ibvs.K_v[0]",)),
    ("ibvs.K_v[1]", {"controller": {"kind": "broyden"}, "ibvs": {"K_v": [50.0, -1.0]}}, ("ibvs.K_v[1]",)),
    ("broyden.alpha=0", {"controller": {"kind": "broyden"}, "broyden": {"alpha": 0.0}}, ("broyden.alpha",)),
    ("broyden.alpha>1", {"controller": {"kind": "broyden"}, "broyden": {"alpha": 1.5}}, ("broyden.alpha",)),
    ("broyden.alpha<0", {"controller": {"kind": "broyden"}, "broyden": {"alpha": -0.5}}, ("broyden.alpha",)),
    ("broyden.min_step=0", {"controller": {"kind": "broyden"}, "broyden": {"min_step": 0.0}}, ("broyden.min_step",)),
    ("broyden.min_step<0", {"controller": {"kind": "broyden"}, "broyden": {"min_step": -1e-3}}, ("broyden.min_step",)),
    ("aj.alpha", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"alpha": 0.0}}, ("adaptive_jacobian.alpha",)),
    ("aj.K_p[0]", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"K_p": [0.0, 2e-3]}}, ("adaptive_jacobian.K_p[0]",)),
    ("aj.K_v[1]", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"K_v": [2e-4, -1.0]}}, ("adaptive_jacobian.K_v[1]",)),
    ("aj.K[1]", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"K": [200.0, 0.0]}}, ("adaptive_jacobian.K[1]",)),
    ("aj.L_k", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"L_k": -1.0}}, ("adaptive_jacobian.L_k",)),
    ("aj.L_d[2]", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"L_d": [20.0, 20.0, -1.0, 20.0, 20.0]}}, ("adaptive_jacobian.L_d[2]",)),
    ("aj.velocity_cutoff", {"controller": {"kind": "adaptive_jacobian"}, "adaptive_jacobian": {"velocity_cutoff": -1.0}}, ("adaptive_jacobian.velocity_cutoff",)),
    ("calibration.scale_error=-1", {"controller": {"kind": "ibvs"}, "calibration": {"scale_error": -1.0}}, ("calibration.scale_error",)),
    ("calibration.scale_error<-1", {"controller": {"kind": "kelly"}, "calibration": {"scale_error": -2.0}}, ("calibration.scale_error",)),
    ("calibration.phi_error>", {"controller": {"kind": "kelly"}, "calibration": {"phi_error": 0.6}}, ("calibration.phi_error",)),
    ("calibration.phi_error<", {"controller": {"kind": "adaptive_jacobian"}, "calibration": {"phi_error": -2.6}}, ("calibration.phi_error",)),
    ("kind_continuous", {"controller": {"kind": "kelly"}, "sampling": {"mode": "continuous"}}, ("controller.kind",)),
    ("kind_unknown", {"controller": {"kind": "pid"}}, ("controller.kind",)),
    ("theta_min_alone", {"robust": {"theta_min": THETA_BOX["theta_min"]}}, ("robust.theta_max", "robust.theta_min")),
    ("a_max_alone", {"robust": {"a_max": A_BOX["a_max"]}}, ("robust.a_min", "robust.a_max")),
    ("theta_box_empty", {"robust": {"theta_min": [2e-3, -0.5e-3, -1e-6, -1e-3, -1.5e-3],
                                    "theta_max": [1.5e-3, 0.5e-3, 1e-6, 1.5e-3, -0.5e-3]}},
     ("robust.theta_min[0]", "robust.theta_max[0]")),
    ("theta_box_excludes_initial", {"robust": {"theta_min": [0.8e-3, 1e-4, -1e-6, -1e-3, -1.5e-3],
                                               "theta_max": THETA_BOX["theta_max"]}},
     ("robust.theta_min[1]",)),
    ("theta_box_excludes_initial_above", {"robust": {"theta_min": [0.8e-3, -0.5e-3, -1e-6, -1e-3, -1.5e-3],
                                                     "theta_max": [1.5e-3, 0.5e-3, 1e-6, -0.5e-3, -0.5e-3]}},
     ("robust.theta_max[3]",)),
    ("a_box_excludes_initial", {"robust": {"a_min": A_BOX["a_min"],
                                           "a_max": [2.2, 0.1, 0.12, 34.55, 1.7]}},
     ("robust.a_max[3]",)),
    ("theta_1[0]_box_contains_zero", {"robust": {"theta_min": [-1e-3, -0.5e-3, -1e-6, -1e-3, -1.5e-3],
                                                 "theta_max": THETA_BOX["theta_max"]}},
     ("robust.theta_min[0]", "robust.theta_max[0]")),
    ("theta_2[1]_box_contains_zero", {"robust": {"theta_min": THETA_BOX["theta_min"],
                                                 "theta_max": [1.5e-3, 0.5e-3, 1e-6, 1.5e-3, 1e-3]}},
     ("robust.theta_min[4]", "robust.theta_max[4]")),
    ("leakage_sigma_no_rate", {"robust": {"leakage": "sigma"}}, ("robust.sigma_theta", "robust.sigma_a", "robust.leakage")),
    ("leakage_e1_no_rate", {"robust": {"leakage": "e1"}}, ("robust.sigma_theta", "robust.sigma_a", "robust.leakage")),
    ("sigma_theta<0", {"robust": {"leakage": "sigma", "sigma_theta": -1.0, "sigma_a": 1.0}}, ("robust.sigma_theta",)),
    ("sigma_a<0", {"robust": {"leakage": "sigma", "sigma_theta": 1.0, "sigma_a": -1.0}}, ("robust.sigma_a",)),
    ("dead_zone_e<0", {"robust": {"dead_zone_e": -1.0}}, ("robust.dead_zone_e",)),
    ("dead_zone_sigma<0", {"robust": {"dead_zone_sigma": -1.0}}, ("robust.dead_zone_sigma",)),
]


def _mutated(over):
    """A valid base config, then `over` applied with model_construct (no pydantic: the core's check;
    model_copy validates)."""
    cfg = avservo.preset("default", ERR_BASE)
    updates = {}
    for sec, vals in over.items():
        vals = {k: tuple(v) if isinstance(v, list) else v for k, v in vals.items()}
        s = getattr(cfg, sec)
        updates[sec] = type(s).model_construct(**{**dict(s), **vals})
    return avservo.Config.model_construct(**{**dict(cfg), **updates})


def _attempt(route, over):
    if route == "preset":
        avservo.simulate(avservo.preset("default", merge(ERR_BASE, over)))
    else:
        avservo.simulate(_mutated(over))


# The "core" route skips pydantic (model_construct), so only the core's own check stands: serde's
# errors there carry the field path too (e.g. an unknown enum value).
ROUTED = [pytest.param(*c, r, id=f"{c[0]}-{r}") for c in ERROR_CASES for r in ("preset", "core")]


@pytest.mark.parametrize("case,over,fields,route", ROUTED)
def test_config_error_names_field(case, over, fields, route):
    with pytest.raises(avservo.ConfigError) as ei:
        _attempt(route, over)
    msg = str(ei.value)
    assert any(f in msg for f in fields), f"{case}: message names none of {fields}: {msg!r}"


# ------------------------------------------------------------ reference alone
def test_reference_robust_defaults_are_the_paper():
    """RobustPaper with every modification off is reference_hybrid's SampledPaper."""
    cfg = core_cfg(0.5).model_dump()
    a = H.simulate_hybrid(cfg)
    b = B.simulate(cfg)
    for n in ("q", "tau", "a_hat", "theta_1", "theta_2", "v"):
        assert rel(b[n], a[n]) < 1e-12, n


def test_reference_laws_pieces():
    assert B.dead_zone(3.0, 1.0) == 2.0 and B.dead_zone(-3.0, 1.0) == -2.0 and B.dead_zone(0.5, 1.0) == 0.0
    s = np.array([3.0, 4.0])
    assert np.allclose(B.dead_zone_vec(s, 1.0), s * 0.8) and not B.dead_zone_vec(s, 6.0).any()
    f = B.project_rate(np.array([1.0, 0.0, -1.0]), np.array([1.0, 1.0, -1.0]),
                       np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0]))
    assert f.tolist() == [0.0, 1.0, 0.0]
    # (B1) with no error is the true camera
    d = avservo.preset("default").model_dump()
    assert np.array_equal(B.believed_camera(d["camera"], d["calibration"]), true_camera())
