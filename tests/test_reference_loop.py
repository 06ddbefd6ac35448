"""Package vs the independent numpy/scipy reference (tests/reference_loop.py)."""
import numpy as np
import pytest

import avservo
import reference_loop as R

TOL = 1e-10            # solver rtol = atol for trajectory comparisons
REL = 1e-6             # max|diff| <= REL * max|signal|
COMPARED = ("q", "e_c", "theta_1", "theta_2", "a_hat")
ALSO = ("qdot", "y_c", "y_cd", "tau", "v", "sigma", "V_r")


def paper_cfg(gamma=1e-5, filters="steady_state", cascade="consistent", duration=10.0,
              output_dt=0.01, tol=TOL, initial=None, motion="joint", K_D=(200.0, 20.0)):
    ini = {"filters": filters, **(initial or {})}
    return avservo.preset("paper", overrides={
        "control": {"gamma_1": gamma, "gamma_2": gamma, "cascade": cascade, "motion": motion, "K_D": K_D},
        "initial": ini,
        "solver": {"duration": duration, "rtol": tol, "atol": tol, "output_dt": output_dt}})


def ref_paper(gamma=1e-5, filters="steady_state", **initial):
    return R.params_from_config_dict(R.paper_config_dict(
        control=dict(gamma_1=gamma, gamma_2=gamma), initial=dict(filters=filters, **initial)))


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    return float(np.abs(a - b).max() / np.abs(b).max())


# ------------------------------------------------------------ reference alone
def test_reference_exact_parameters_keeps_e_c_zero():
    p = ref_paper(0.0)
    th1, th2 = R.theta_star(p["K_p"])
    for gamma in (0.0, 1e-5):
        p = ref_paper(gamma, theta_1=tuple(th1), theta_2=tuple(th2), a_hat_ratio=1.0)
        res = R.simulate_reference(p, rtol=TOL, atol=TOL)
        assert res["t"][-1] == pytest.approx(10.0)
        assert np.abs(res["e_c"]).max() < 1e-8
        assert np.abs(res["sigma"]).max() < 1e-8
        assert np.abs(res["theta_1"] - th1).max() < 1e-12


def test_reference_paper_run_V_r_and_e_c():
    res = R.simulate_reference(ref_paper(1e-5), rtol=TOL, atol=TOL)
    t, ec = res["t"], np.linalg.norm(res["e_c"], axis=1)
    assert ec[0] < 1e-9                                  # y_c0 auto: starts on y_cd(0)
    assert np.diff(res["V_r"]).max() <= 1e-12            # (13) with u_2 = 0
    assert res["V_r"][-1] < res["V_r"][0]
    early, late = ec[t <= 1.0].max(), ec[t >= 9.0].max()
    assert early > 10.0 and late < 0.15 * early          # transient, then shrinks
    assert np.isfinite(res["tau"]).all()


def test_reference_sdu_and_theta_star():
    K = ref_paper()["K_p"]
    S, D, U = R.sdu(K)
    assert np.allclose(S @ D @ U, K, rtol=0, atol=1e-10)
    assert np.allclose(S, S.T) and np.linalg.eigvalsh(S).min() > 0
    assert U[1, 0] == 0 and U[0, 0] == U[1, 1] == 1
    th1, th2 = R.theta_star(K)
    Ki = np.linalg.inv(K)
    wf = np.array([1.3, -0.7])
    vf2 = th2 @ wf
    assert vf2 == pytest.approx(Ki[1] @ wf)
    assert th1 @ np.r_[wf, vf2] == pytest.approx(Ki[0] @ wf)   # (38) matches K_p^{-1}


# ----------------------------------------------------------- helper functions
def test_package_helpers_match_reference():
    cfg = avservo.preset("paper")
    p = R.params_from_config_dict(cfg.model_dump())
    K = np.asarray(avservo.camera_matrix(cfg.camera))
    assert np.allclose(K, p["K_p"], rtol=1e-14, atol=0)
    assert np.allclose(avservo.arm_parameters(cfg.arm), p["a"], rtol=1e-14, atol=0)
    sdu = avservo.sdu(K)
    S, D, U = (np.asarray(x) for x in (sdu.S, sdu.D, sdu.U))
    D = np.diag(D) if D.ndim == 1 else D
    assert np.allclose(S @ D @ U, K, atol=1e-9)
    assert np.allclose(S, S.T) and np.linalg.eigvalsh(S).min() > 0
    assert np.allclose(np.tril(U, -1), 0) and np.allclose(np.diag(U), 1)
    assert np.array_equal(np.asarray(sdu.sgn_d), R.sgn_d(K))
    assert np.array_equal(np.sign(np.diag(D)), R.sgn_d(K))
    for u in (None, 2.0):
        uu = float(U[0, 1]) if u is None else u
        for a, b in zip(avservo.theta_star(K, u), R.theta_star(K, uu)):
            assert np.allclose(a, b, rtol=1e-12, atol=1e-18)
    rng = np.random.default_rng(0)
    a = p["a"]
    for _ in range(5):
        q, qd, qr, qdr = (rng.uniform(-2, 2, 2) for _ in range(4))
        m = avservo.arm_matrices(cfg.arm, q, qd)
        assert np.allclose(m["M"], R.mass_matrix(q, a), rtol=1e-13, atol=1e-15)
        assert np.allclose(m["C"], R.coriolis(q, qd, a), rtol=1e-13, atol=1e-15)
        assert np.allclose(m["g"], R.gravity(q, a), rtol=1e-13, atol=1e-15)
        assert np.allclose(m["J"], R.jacobian(q, p["l1"], p["l2"]), rtol=1e-13, atol=1e-15)
        assert np.allclose(m["Jdot"], R.jacobian_dot(q, qd, p["l1"], p["l2"]), rtol=1e-13, atol=1e-15)
        Y = avservo.regressor(q, qd, qr, qdr)
        assert np.allclose(Y, R.regressor(q, qd, qr, qdr), rtol=1e-13, atol=1e-15)
        # Y a = M qddot_r + C qdot_r + g
        lhs = R.regressor(q, qd, qr, qdr) @ a
        rhs = R.mass_matrix(q, a) @ qdr + R.coriolis(q, qd, a) @ qr + R.gravity(q, a)
        assert np.allclose(lhs, rhs, rtol=1e-13, atol=1e-13)


# ------------------------------------------------------ closed-loop trajectories
CASES = {
    "steady_state": dict(gamma=1e-5, filters="steady_state"),
    "literal": dict(gamma=1e-5, filters="steady_state", cascade="literal"),
    "cartesian": dict(gamma=1e-5, filters="steady_state", motion="cartesian", K_D=(2000.0, 2000.0)),
    # "zero" at gamma 1e-5 blows up near t ~ 0.054 s (both sides); compare before that
    "zero_short": dict(gamma=1e-5, filters="zero", duration=0.04, output_dt=0.001),
    "zero_gamma1e-8": dict(gamma=1e-8, filters="zero"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_package_matches_reference(name):
    kw = CASES[name]
    cfg = paper_cfg(**kw)
    res = avservo.simulate(cfg)
    dur, odt = kw.get("duration", 10.0), kw.get("output_dt", 0.01)
    n = int(round(dur / odt))
    assert np.allclose(res.t, np.linspace(0, dur, n + 1), rtol=0, atol=1e-12)
    p = R.params_from_config_dict(cfg.model_dump())
    assert p["cascade"] == kw.get("cascade", "consistent") and p["filters"] == kw["filters"]
    ref = R.simulate_reference(p, t_eval=res.t, rtol=TOL, atol=TOL)
    assert np.allclose(res.K_p, ref["K_p"], rtol=1e-14, atol=0)
    assert np.allclose(res.y_c0, ref["y_c0"], rtol=1e-12, atol=0)
    assert np.array_equal(res.sgn_d, ref["sgn_d"])
    errs = {k: rel_err(getattr(res, k), ref[k]) for k in COMPARED + ALSO}
    bad = {k: e for k, e in errs.items() if not e <= REL}
    assert not bad, f"relative errors above {REL}: {bad}"


def test_package_matches_reference_other_integrator():
    # same trajectory from a different scheme (DOP853): checks accuracy, not shared steps
    cfg = paper_cfg()
    res = avservo.simulate(cfg)
    ref = R.simulate_reference(R.params_from_config_dict(cfg.model_dump()), t_eval=res.t,
                               rtol=1e-11, atol=1e-11, method="DOP853")
    for k in COMPARED:
        assert rel_err(getattr(res, k), ref[k]) <= REL, k


@pytest.mark.parametrize("method", ["dopri5", "tsit5", "dop853", "bdf", "adams", "lsoda"])
def test_every_adaptive_method_matches_reference(method):
    # each pair of the core (and its multistep methods) against the reference loop integrated by scipy's DOP853
    cfg = avservo.with_overrides(paper_cfg(), {"solver": {"method": method}})
    assert cfg.solver.method == method
    res = avservo.simulate(cfg)
    ref = R.simulate_reference(R.params_from_config_dict(cfg.model_dump()), t_eval=res.t,
                               rtol=1e-11, atol=1e-11, method="DOP853")
    errs = {k: rel_err(getattr(res, k), ref[k]) for k in COMPARED}
    assert all(e <= REL for e in errs.values()), (method, errs)


def test_literal_and_consistent_cascades_differ():
    a = avservo.simulate(paper_cfg(cascade="consistent", duration=2.0))
    b = avservo.simulate(paper_cfg(cascade="literal", duration=2.0))
    assert rel_err(a.e_c, b.e_c) > 1e-3


# ------------------------------------------------------ exact parameters, package
@pytest.mark.parametrize("gamma", [0.0, 1e-5])
def test_package_exact_parameters_keeps_e_c_zero(gamma):
    cfg0 = avservo.preset("paper")
    th1, th2 = avservo.theta_star(avservo.camera_matrix(cfg0.camera))
    cfg = paper_cfg(gamma=gamma, initial={"theta_1": tuple(map(float, th1)),
                                          "theta_2": tuple(map(float, th2)), "a_hat_ratio": 1.0})
    res = avservo.simulate(cfg)
    assert res.t[-1] == pytest.approx(10.0) and len(res.t) == 1001
    assert np.allclose(res.a_hat[0], res.a, rtol=1e-15, atol=0)
    assert np.abs(res.e_c).max() < 1e-8
    assert np.abs(res.sigma).max() < 1e-8
    # same run, reference side
    ref = R.simulate_reference(R.params_from_config_dict(cfg.model_dump()), t_eval=res.t,
                               rtol=TOL, atol=TOL)
    assert np.abs(ref["e_c"]).max() < 1e-8
    assert rel_err(res.q, ref["q"]) <= REL
