"""The public API of docs/api.md: signals and shapes, config round trip, divergence, progress,
simulate_many, the rk4 method and the reference kinds."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo

SHORT = {"solver": {"duration": 0.5}}


def _cfg(name: str = "default", **over) -> avservo.Config:
    o = {"solver": {"duration": 0.5}}
    for sec, vals in over.items():
        o.setdefault(sec, {}).update(vals)
    return avservo.preset(name, o)


@pytest.fixture(scope="module")
def res() -> avservo.Result:
    return avservo.simulate(_cfg())


# Every signal named in docs/api.md with its width (None: 1-D).
DOC_SIGNALS = {
    "q": 2, "qdot": 2, "y": 2, "y_c": 2, "y_cd": 2, "e_c": 2, "r": 2, "tau": 2, "v": 2, "sigma": 2,
    "theta_1": 3, "theta_2": 2, "a_hat": 5, "V_r": None,
}


def _k(q, l1, l2):
    """Forward kinematics (46)-(47), rows of q."""
    q = np.atleast_2d(q)
    return np.c_[l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 0] + q[:, 1]),
                 l1 * np.sin(q[:, 0]) + l2 * np.sin(q[:, 0] + q[:, 1])]


def _paper_r(ref, t):
    """Eq. (48)-(49)."""
    a, b = ref.w_r * t, 1.5 * ref.w_r * t
    return np.c_[ref.c1 * np.sin(a) + ref.c2 + ref.c4 * np.sin(b),
                 ref.c1 * np.sin(a + ref.c5) + ref.c3 + ref.c4 * np.sin(b + ref.c5)]


# ------------------------------------------------------------------- signals and shapes
def test_every_documented_signal_present_with_shape(res):
    n = len(res.t)
    assert res.t.shape == (51,)
    np.testing.assert_allclose(res.t, np.arange(51) * 0.01, rtol=0, atol=1e-12)
    assert res.t[-1] == 0.5
    for name, w in DOC_SIGNALS.items():
        arr = getattr(res, name)
        assert isinstance(arr, np.ndarray), name
        assert arr.shape == ((n,) if w is None else (n, w)), (name, arr.shape)
        assert arr.dtype == np.float64
        assert np.all(np.isfinite(arr)), name
        assert res[name] is res.signals[name]
        np.testing.assert_array_equal(res[name], arr)
        assert name in res.names
    assert res["t"] is res.t
    # the extra signals of the layout
    assert res.x_r.shape == (n, 2) and res.omega_f.shape == (n, 2)
    assert set(DOC_SIGNALS) <= set(res.signals) and set(res.signals) == set(avservo.SIGNAL_NAMES)


def test_unknown_signal_names_the_signals(res):
    with pytest.raises(KeyError) as ei:
        res["nope"]
    assert "e_c" in str(ei.value) and "nope" in str(ei.value)
    with pytest.raises(AttributeError):
        res.nope


def test_run_attributes(res):
    cfg = res.config
    assert isinstance(cfg, avservo.Config) and cfg == _cfg()
    assert res.K_p.shape == (2, 2) and res.a.shape == (5,) and res.y_c0.shape == (2,) and res.sgn_d.shape == (2,)
    np.testing.assert_allclose(res.K_p, avservo.camera_matrix(cfg.camera), rtol=1e-15)
    np.testing.assert_allclose(res.a, avservo.arm_parameters(cfg.arm), rtol=1e-15)
    # y_c0 auto: y_cd(0) - K_p k(q(0))
    y0 = _k(cfg.initial.q, cfg.arm.l1, cfg.arm.l2)[0]
    np.testing.assert_allclose(res.y_c0, np.array(cfg.initial.y_cd) - res.K_p @ y0, rtol=1e-12, atol=1e-9)
    # sgn_d auto: from the leading minors of K_p; the paper camera gives (+1, -1)
    np.testing.assert_array_equal(res.sgn_d, avservo.sdu(res.K_p).sgn_d)
    np.testing.assert_array_equal(res.sgn_d, [1.0, -1.0])
    st = res.stats
    for k in ("method", "n_accepted", "n_rejected", "n_rhs", "h_min", "h_max", "wall_time_s"):
        assert k in st, k
    assert st["method"] == cfg.solver.method == "tsit5"  # the default preset's (docs/choices.md)
    assert st["n_accepted"] > 0 and 0 < st["h_min"] <= st["h_max"]
    assert st["n_rhs"] >= 6 * st["n_accepted"]
    assert res.completed and res.error is None


def test_signals_are_consistent(res):
    cfg = res.config
    # y [m] = k(q); y_c = K_p y + y_c0; e_c = y_c - y_cd
    np.testing.assert_allclose(res.y, _k(res.q, cfg.arm.l1, cfg.arm.l2), rtol=1e-13, atol=1e-14)
    assert np.all(np.linalg.norm(res.y, axis=1) <= cfg.arm.l1 + cfg.arm.l2 + 1e-12)
    np.testing.assert_allclose(res.y_c, res.y @ res.K_p.T + res.y_c0, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(res.e_c, res.y_c - res.y_cd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.r, _paper_r(cfg.reference, res.t), rtol=1e-13, atol=1e-10)
    # the arm starts on the desired image point, at the initial states of the config
    np.testing.assert_allclose(res.y_c[0], cfg.initial.y_cd, atol=1e-9)
    np.testing.assert_array_equal(res.q[0], cfg.initial.q)
    np.testing.assert_array_equal(res.theta_1[0], cfg.initial.theta_1)
    np.testing.assert_array_equal(res.theta_2[0], cfg.initial.theta_2)
    np.testing.assert_allclose(res.a_hat[0], 0.9 * res.a, rtol=1e-15)
    # V_r of eq. (11) with the package's M and Gamma
    G = np.array(cfg.control.Gamma)
    for k in range(0, len(res.t), 10):
        M = avservo.arm_matrices(cfg.arm, res.q[k], res.qdot[k])["M"]
        s, at = res.sigma[k], res.a_hat[k] - res.a
        np.testing.assert_allclose(res.V_r[k], 0.5 * s @ M @ s + 0.5 * np.sum(at * at / G), rtol=1e-10)
    # the states recorded for the same times
    np.testing.assert_array_equal(res.states["q"], res.q)
    np.testing.assert_array_equal(res.states["theta_1"], res.theta_1)


def test_output_grid_includes_duration_and_t_eval():
    r = avservo.simulate(_cfg(solver={"duration": 0.25, "output_dt": 0.1}))
    np.testing.assert_allclose(r.t, [0.0, 0.1, 0.2, 0.25], atol=1e-15)
    te = [0.0, 0.013, 0.1, 0.2]
    r2 = avservo.simulate(_cfg(solver={"duration": 0.25, "t_eval": te}))
    np.testing.assert_array_equal(r2.t, te)
    assert r2.e_c.shape == (4, 2)
    # the same trajectory at the shared output time 0.1 / 0.2
    np.testing.assert_allclose(r2.q[2:4], r.q[1:3], rtol=1e-7, atol=1e-9)


# ------------------------------------------------------------------ config round trip
ROUND_TRIP = {
    "default": ("default", {}),
    "paper": ("paper", {}),
    "explicit": ("default", {
        "camera": {"y_c0": (1.5, -2.25), "phi": 0.7},
        "control": {"sgn_d": (1.0, -1.0), "cascade": "literal", "K_D": (150.0, 15.5), "gamma_1": 3e-7},
        "initial": {"a_hat": (1.0, 0.1, 0.1, 20.0, 1.0), "q": (0.1, 1.2)},
        "solver": {"t_eval": [0.0, 0.1, 0.123456789, 0.3], "rtol": 1e-9},
        "reference": {"kind": "sinusoids", "offset": (300.0, 200.0),
                      "terms": [{"amplitude": (10.0, 20.0), "omega": 2.0, "phase": (0.1, 0.2)},
                                {"amplitude": (1.0 / 3.0, 0.0), "omega": 7.0, "phase": (0.0, math.pi)}]},
    }),
    "sampled": ("default", {"reference": {"kind": "sampled", "t": [0.0, 0.1, 0.35],
                                          "values": [[300.0, 200.0], [310.1, 190.0], [320.0, 205.5]]},
                            "solver": {"method": "rk4", "dt": 1e-3}}),
}


@pytest.mark.parametrize("case", list(ROUND_TRIP))
def test_config_round_trip_bit_identical(case, tmp_path):
    name, over = ROUND_TRIP[case]
    over = {**over, "solver": {**over.get("solver", {}), "duration": 0.3}}
    if name == "paper":
        over["solver"]["max_steps"] = 500  # the paper preset diverges: compare the partial runs
    cfg = avservo.preset(name, over)
    text = avservo.dump_config(cfg)
    assert isinstance(text, str) and "[camera]" in text
    p = tmp_path / "cfg.toml"
    p.write_text(text)
    back = avservo.load_config(p)
    assert back == cfg
    assert avservo.dump_config(back) == text

    def run(c):
        try:
            return avservo.simulate(c)
        except avservo.DivergenceError as e:
            return e.partial

    r1 = run(cfg)
    assert r1.config == cfg
    p2 = tmp_path / "res.toml"
    p2.write_text(avservo.dump_config(r1.config))
    r2 = run(avservo.load_config(p2))
    np.testing.assert_array_equal(r1.t, r2.t)
    for k in r1.signals:
        assert np.array_equal(r1.signals[k], r2.signals[k]), k
    assert r1.stats["n_accepted"] == r2.stats["n_accepted"]


def test_load_config_partial_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('preset = "paper"\n[solver]\nduration = 2.0\n[control]\ngamma_1 = 1e-5\n')
    assert avservo.load_config(p) == avservo.preset("paper", {"solver": {"duration": 2.0}, "control": {"gamma_1": 1e-5}})
    p.write_text("[camera]\nphi = 0.5\n")  # no preset key: 'default'
    assert avservo.load_config(p) == avservo.preset("default", {"camera": {"phi": 0.5}})
    with pytest.raises(FileNotFoundError):
        avservo.load_config(tmp_path / "missing.toml")


def test_with_overrides_and_model_validate():
    base = avservo.preset("default")
    c = avservo.with_overrides(base, {"solver": {"duration": 5.0}})
    assert c.solver.duration == 5.0 and base.solver.duration != 5.0
    assert avservo.Config.model_validate(c.model_dump()) == c
    assert c.model_copy(update={"solver": c.solver.model_copy(update={"duration": 1.0})}).solver.duration == 1.0


def test_presets_and_provenance():
    assert set(avservo.PRESETS) >= {"paper", "default"}
    paper, default = avservo.preset("paper"), avservo.preset("default")
    assert paper.control.gamma_1 == 10 and paper.control.gamma_2 == 10 and paper.initial.filters == "zero"
    assert 0 < default.control.gamma_1 < paper.control.gamma_1 and default.initial.filters == "steady_state"
    assert default.control.gamma_1 == default.control.gamma_2
    prov = avservo.provenance("paper")
    assert prov["camera.f"][0] == "paper"
    for sec, vals in paper.model_dump().items():
        for k in vals:
            assert f"{sec}.{k}" in prov or sec == "reference", f"{sec}.{k}"
    assert avservo.provenance("default")["control.gamma_1"][0] == "choice"


# ------------------------------------------------------------------------- divergence
def _paper_diverging(max_steps=2000):
    return avservo.preset("paper", {"solver": {"duration": 1.0, "max_steps": max_steps, "output_dt": 1e-4}})


def test_divergence_error_with_partial():
    cfg = _paper_diverging()
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(cfg)
    e = ei.value
    assert isinstance(e, RuntimeError)
    assert isinstance(e.reason, str) and "step budget" in e.reason and "2000" in e.reason
    assert isinstance(e.t, float) and 0.0 < e.t < 1.0
    assert f"{e.t:.6g}" in str(e)
    p = e.partial
    assert isinstance(p, avservo.Result) and not p.completed and e.reason in p.error
    assert p.config == cfg
    n = len(p.t)
    assert n >= 2
    # every output time reached, and only those: grid 0, 1e-4, ... up to e.t
    np.testing.assert_allclose(p.t, np.arange(n) * 1e-4, atol=1e-15)
    assert p.t[-1] <= e.t < p.t[-1] + 1e-4 + 1e-12
    for name, w in DOC_SIGNALS.items():
        assert p[name].shape == ((n,) if w is None else (n, w)), name
        assert np.all(np.isfinite(p[name])), name
    assert p.stats["n_accepted"] + p.stats["n_rejected"] == 2000


def test_partial_matches_a_shorter_run():
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(_paper_diverging())
    p = ei.value.partial
    short = avservo.simulate(avservo.preset("paper", {"solver": {"duration": 0.001, "max_steps": 2000, "output_dt": 1e-4}}))
    n = len(short.t)
    assert len(p.t) > n
    for k in ("q", "e_c", "tau", "theta_1", "a_hat"):
        np.testing.assert_allclose(p[k][: n - 1], short[k][: n - 1], rtol=1e-12, atol=1e-12)


def test_divergence_zero_filters_singular_jacobian():
    """Default gains with the paper's null filter states: the first command drives the arm
    towards the q2 = 0 singularity (assumption A2); singular_tol = 0.5 stops it early (cheaply)."""
    cfg = _cfg(initial={"filters": "zero"}, solver={"duration": 0.3, "singular_tol": 0.5})
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(cfg)
    e = ei.value
    assert "singular" in e.reason and "5.000e-1" in e.reason and 0 < e.t < 0.3
    p = e.partial
    assert p.t[-1] <= e.t < p.t[-1] + 0.01 and len(p.t) >= 2
    assert np.all(np.abs(np.sin(p.q[:, 1])) >= 0.5)
    # the steady-state start of the same config does not stop there
    ok = avservo.simulate(_cfg(solver={"duration": 0.1, "singular_tol": 0.5}))
    assert ok.completed


# --------------------------------------------------------------------------- progress
@pytest.mark.parametrize("method", ["dopri5", "rk4"])
def test_progress_increasing_to_one(method):
    fr: list[float] = []
    avservo.simulate(_cfg(solver={"duration": 0.5, "method": method, "dt": 1e-3}), progress=fr.append)
    assert len(fr) >= 10
    assert all(isinstance(f, float) for f in fr)
    assert np.all(np.diff(fr) > 0)
    assert 0 < fr[0] and fr[-1] == 1.0
    assert all(0 < f <= 1.0 for f in fr)


def test_progress_exception_propagates_and_stops_the_run():
    class Boom(Exception):
        pass

    calls: list[float] = []

    def cb(frac):
        calls.append(frac)
        if frac > 0.3:
            raise Boom("stop here")

    with pytest.raises(Boom, match="stop here"):
        avservo.simulate(_cfg(), progress=cb)
    assert calls[-1] > 0.3 and all(c <= 0.3 for c in calls[:-1])  # not called again after raising


# ---------------------------------------------------------------------- simulate_many
def _single(c):
    try:
        return avservo.simulate(c)
    except avservo.DivergenceError as e:
        return e


def _assert_same(a, b):
    if isinstance(a, avservo.DivergenceError):
        assert isinstance(b, avservo.DivergenceError) and a.reason == b.reason and a.t == b.t
        a, b = a.partial, b.partial
    np.testing.assert_array_equal(a.t, b.t)
    for k in a.signals:
        assert np.array_equal(a.signals[k], b.signals[k]), k
    assert a.config == b.config


def test_simulate_many_order_errors_and_identity():
    good = [
        _cfg(solver={"duration": 0.1}),
        _cfg(solver={"duration": 0.2}, control={"K_D": (100.0, 10.0)}),
        _cfg(solver={"duration": 0.3}, control={"lambda_": 5.0}),
    ]
    bad_dict = good[0].model_dump()
    bad_dict["camera"]["phi"] = 2.0                                          # refused in Python
    bad_core = avservo.Config.model_construct(**{**dict(good[0]), "solver": good[0].solver.model_construct(
        **{**dict(good[0].solver), "dt": -1.0})})                               # unvalidated: refused in the core
    diverging = _paper_diverging(500)
    batch = [good[0], bad_dict, good[1], diverging, bad_core, good[2]]
    out = avservo.simulate_many(batch, workers=2)
    assert len(out) == len(batch)
    # input order, told apart by duration and gains
    assert [o.t[-1] for o in (out[0], out[2], out[5])] == [0.1, 0.2, 0.3]
    assert out[2].config.control.K_D == (100.0, 10.0) and out[5].config.control.lambda_ == 5.0
    assert isinstance(out[1], avservo.ConfigError) and "camera.phi" in str(out[1])
    assert isinstance(out[4], avservo.ConfigError) and "solver.dt" in str(out[4])
    assert isinstance(out[3], avservo.DivergenceError) and "step budget" in out[3].reason
    assert len(out[3].partial.t) >= 1
    # identical to single runs
    for i in (0, 2, 3, 5):
        _assert_same(out[i], _single(batch[i]))


def test_simulate_many_workers_1_and_2_identical():
    cfgs = [_cfg(solver={"duration": 0.2 + 0.05 * k}, control={"K_D": (200.0 - 10 * k, 20.0)}) for k in range(5)]
    cfgs.append(_paper_diverging(300))
    a = avservo.simulate_many(cfgs, workers=1)
    b = avservo.simulate_many(cfgs, workers=2)
    c = avservo.simulate_many(cfgs)
    for x, y, z in zip(a, b, c):
        _assert_same(x, y)
        _assert_same(x, z)


def test_simulate_many_accepts_dicts_and_empty():
    assert avservo.simulate_many([]) == []
    d = _cfg(solver={"duration": 0.1}).model_dump()
    out = avservo.simulate_many([d])
    assert isinstance(out[0], avservo.Result) and out[0].config == avservo.Config.model_validate(d)


def test_simulate_many_singular_start_in_the_middle():
    """A config that passes the field checks but cannot start (q2 = 0) must come back as an
    exception object in its slot, not lose the other runs."""
    good = _cfg(solver={"duration": 0.1})
    with pytest.raises(avservo.ConfigError, match="initial.q"):  # model_copy validates ...
        good.model_copy(update={"initial.q": (0.1, 0.0)})
    singular = avservo.Config.model_construct(**{**dict(good), "initial": good.initial.model_construct(  # ... this does not
        **{**dict(good.initial), "q": (0.1, 0.0)})})
    try:
        out = avservo.simulate_many([good, singular, good], workers=2)
    except avservo.ConfigError as e:
        pytest.fail(f"the whole batch was lost: {e}")
    assert isinstance(out[0], avservo.Result) and isinstance(out[2], avservo.Result)
    assert isinstance(out[1], avservo.ConfigError) and "initial.q" in str(out[1])


# ------------------------------------------------------------------------------- rk4
def test_rk4_runs_and_agrees_with_dopri5():
    rk = avservo.simulate(_cfg(solver={"method": "rk4", "dt": 1e-3}))
    dp = avservo.simulate(_cfg())
    assert rk.stats["method"] == "rk4" and rk.stats["n_accepted"] == 500 and rk.stats["n_rejected"] == 0
    assert rk.stats["n_rhs"] == 4 * rk.stats["n_accepted"]
    assert rk.stats["h_max"] == pytest.approx(1e-3)
    np.testing.assert_array_equal(rk.t, dp.t)
    np.testing.assert_allclose(rk.q, dp.q, atol=1e-7)
    np.testing.assert_allclose(rk.e_c, dp.e_c, atol=1e-4)
    np.testing.assert_allclose(rk.tau, dp.tau, atol=1e-2)
    assert not np.array_equal(rk.q, dp.q)  # really another integrator


def test_rk4_converges_at_fourth_order():
    errs = []
    ref = avservo.simulate(_cfg(solver={"duration": 0.2, "rtol": 1e-12, "atol": 1e-12}))
    for dt in (4e-3, 2e-3):
        r = avservo.simulate(_cfg(solver={"duration": 0.2, "method": "rk4", "dt": dt}))
        errs.append(np.abs(r.q[-1] - ref.q[-1]).max())
    assert errs[1] < errs[0] / 8  # order 4 -> ratio 16


# ----------------------------------------------------------------------- reference kinds
def test_reference_constant():
    val = (310.0, 190.0)
    r = avservo.simulate(_cfg(reference={"kind": "constant", "value": val}))
    assert np.all(r.r == np.array(val))
    # y_cd = G_m r from rest at y_cd(0): y_cd(t) = r + (y0 - r)(1 + lc t) exp(-lc t)
    lc, y0 = r.config.control.lambda_c, np.array(r.config.initial.y_cd)
    t = r.t[:, None]
    expect = np.array(val) + (y0 - np.array(val)) * (1 + lc * t) * np.exp(-lc * t)
    np.testing.assert_allclose(r.y_cd, expect, rtol=0, atol=1e-5)


def test_reference_sinusoids():
    terms = [{"amplitude": (10.0, -5.0), "omega": 2.0, "phase": (0.3, -0.1)},
             {"amplitude": (1.0, 2.0), "omega": 5.0, "phase": (0.0, 1.0)}]
    r = avservo.simulate(_cfg(reference={"kind": "sinusoids", "offset": (300.0, 200.0), "terms": terms}))
    expect = np.tile([300.0, 200.0], (len(r.t), 1))
    for term in terms:
        expect += np.array(term["amplitude"]) * np.sin(term["omega"] * r.t[:, None] + np.array(term["phase"]))
    np.testing.assert_allclose(r.r, expect, rtol=1e-14, atol=1e-11)
    # no terms: a constant
    r0 = avservo.simulate(_cfg(reference={"kind": "sinusoids", "offset": (400.3, 355.7), "terms": []}, solver={"duration": 0.05}))
    assert np.all(r0.r == [400.3, 355.7])


def test_reference_sampled_matches_paper():
    cfg = _cfg(solver={"duration": 1.0})
    paper = avservo.simulate(cfg)
    ts = np.linspace(0.0, 1.0, 1001)
    vals = _paper_r(cfg.reference, ts)
    # off-grid output times: the interpolation is exercised, not just the samples
    te = np.sort(np.r_[0.0, np.random.default_rng(0).uniform(0.0, 1.0, 60), 1.0]).tolist()
    sampled = avservo.simulate(_cfg(reference={"kind": "sampled", "t": ts.tolist(), "values": vals.tolist()},
                                    solver={"duration": 1.0, "t_eval": te}))
    np.testing.assert_allclose(sampled.r, _paper_r(cfg.reference, np.array(te)), rtol=0, atol=5e-5)
    np.testing.assert_allclose(sampled.r, np.c_[np.interp(te, ts, vals[:, 0]), np.interp(te, ts, vals[:, 1])],
                               rtol=0, atol=1e-9)
    # on the sample times, the same run as the paper reference
    on_grid = avservo.simulate(_cfg(reference={"kind": "sampled", "t": ts.tolist(), "values": vals.tolist()},
                                    solver={"duration": 1.0}))
    np.testing.assert_allclose(on_grid.r, paper.r, rtol=0, atol=1e-9)
    np.testing.assert_allclose(on_grid.y_cd, paper.y_cd, rtol=0, atol=1e-3)
    np.testing.assert_allclose(on_grid.e_c, paper.e_c, rtol=0, atol=1e-3)


def test_reference_sampled_held_at_the_ends():
    ref = {"kind": "sampled", "t": [0.1, 0.3], "values": [[300.0, 200.0], [320.0, 180.0]]}
    r = avservo.simulate(_cfg(reference=ref, solver={"duration": 0.5, "output_dt": 0.05}))
    before, after = r.t <= 0.1 + 1e-12, r.t >= 0.3 - 1e-12
    assert np.all(r.r[before] == [300.0, 200.0]) and np.all(r.r[after] == [320.0, 180.0])
    mid = (r.t > 0.1) & (r.t < 0.3)
    w = (r.t[mid] - 0.1) / 0.2
    np.testing.assert_allclose(r.r[mid], np.c_[300 + 20 * w, 200 - 20 * w], atol=1e-9)
    # a single sample: a constant reference
    r1 = avservo.simulate(_cfg(reference={"kind": "sampled", "t": [0.2], "values": [[305.0, 210.0]]}, solver={"duration": 0.05}))
    assert np.all(r1.r == [305.0, 210.0])


def test_cascade_readings_differ():
    a = avservo.simulate(_cfg(solver={"duration": 0.3}))
    b = avservo.simulate(_cfg(solver={"duration": 0.3}, control={"cascade": "literal"}))
    assert a.config.control.cascade == "consistent" and b.config.control.cascade == "literal"
    assert not np.allclose(a.tau, b.tau)


# ------------------------------------------------------------------------- type stubs
def test_core_stub_matches_the_extension():
    """python/avservo/_core.pyi declares every function of the extension with its exact
    parameter names and defaults, and ConfigError."""
    import ast
    import inspect
    from pathlib import Path

    core = avservo._core
    tree = ast.parse((Path(avservo.__file__).parent / "_core.pyi").read_text())
    funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    classes = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
    assert {"ConfigError", "Controller"} <= classes
    public = {n for n in dir(core) if not n.startswith("_") and callable(getattr(core, n))} - classes
    assert set(funcs) == public
    for name, node in funcs.items():
        assert ast.get_docstring(node), name
        sig = inspect.signature(getattr(core, name))
        stub_args = [a.arg for a in node.args.args]
        assert stub_args == list(sig.parameters), name
        defaults = [ast.literal_eval(d) if not (isinstance(d, ast.Constant) and d.value is None) else None
                    for d in node.args.defaults]
        real = [p.default for p in sig.parameters.values() if p.default is not inspect.Parameter.empty]
        assert defaults == real, name


def test_divergence_non_finite_state_rk4_paper_gamma():
    """The paper's gamma = 10 with fixed-step RK4 at dt = 1e-4 s: the state goes non-finite within
    milliseconds; the run stops with that reason and keeps the finite samples before it."""
    cfg = avservo.preset("paper", {"solver": {"method": "rk4", "dt": 1e-4, "duration": 0.01, "output_dt": 1e-4}})
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(cfg)
    e = ei.value
    assert "non-finite" in e.reason and 0.0 < e.t < 0.01
    p = e.partial
    assert len(p.t) >= 2 and p.t[-1] <= e.t
    assert np.all(np.isfinite(p.e_c)) and np.all(np.isfinite(p.tau))



def test_importing_the_package_leaves_the_matplotlib_backend_alone():
    import subprocess
    import sys

    code = ("import matplotlib; before = matplotlib.rcParams['backend']; import avservo, avservo.figures, "
            "avservo.cli, avservo.report; assert matplotlib.rcParams['backend'] == before, "
            "(before, matplotlib.rcParams['backend']); print(before)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**__import__('os').environ,
                         "MPLBACKEND": "svg"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "svg"
