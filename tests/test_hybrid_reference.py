"""The core's sampled loop (mode = "sampled") vs the independent reference tests/reference_hybrid.py.

The reference is written from docs/architecture.md ("The sampling model"), not from the Rust code.
Both integrate with rtol = atol = 1e-12; signals must agree to REL relative to their own scale.
"""
import math

import numpy as np
import pytest
from scipy.linalg import expm

import avservo
import reference_hybrid as H
import reference_loop as R

TOL = 1e-12
REL = 1e-9
COMPARED = ("q", "qdot", "tau", "e_c", "y_cd", "a_hat", "theta_1", "theta_2", "v", "y_c_meas")



# ------------------------------------------------------------------ helpers
def merge(a, b):
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def core_cfg(duration=10.0, **sections):
    over = {"sampling": {"mode": "sampled"},
            "solver": {"duration": duration, "rtol": TOL, "atol": TOL, "output_dt": 0.01}}
    return avservo.preset("default", overrides=merge(over, sections))


def theta_star_initial(a_hat_ratio=1.0):
    """initial section with theta = theta* (SDU member) and a_hat = a_hat_ratio a."""
    d = avservo.preset("default").model_dump()
    c = d["camera"]
    K = R.camera_matrix(c["f"], c["Z"], c["alpha_1"], c["alpha_2"], c["phi"])
    th1, th2 = R.theta_star(K)
    return {"theta_1": [float(v) for v in th1], "theta_2": [float(v) for v in th2],
            "a_hat_ratio": a_hat_ratio}


def run_both(cfg, replay=False, **reading):
    res = avservo.simulate(cfg)
    frames = None
    if replay:
        frames = {k: np.asarray(res.frames[k]) for k in ("dropped", "noise", "outlier")}
    ref = H.simulate_hybrid(cfg.model_dump(), frames=frames, t_out=np.asarray(res.t),
                            rtol=TOL, atol=TOL, **reading)
    return res, ref


def rel(a, b):
    """max |a - b| / max |b| over the finite entries (NaN where both are NaN is equal)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.array_equal(np.isnan(a), np.isnan(b)), "NaN in different places"
    if np.isnan(b).all():
        return 0.0
    return float(np.nanmax(np.abs(a - b)) / max(np.nanmax(np.abs(b)), 1e-300))


def compare(res, ref, names=COMPARED, tol=REL):
    """Max relative differences; on failure the message names the first time of difference."""
    t = np.asarray(res.t)
    errs, msgs = {}, []
    for n in names:
        a, b = np.asarray(res[n], float), np.asarray(ref[n], float)
        errs[n] = rel(a, b)
        if not errs[n] <= tol:
            scale = np.nanmax(np.abs(b))
            bad = np.nonzero(np.nan_to_num(np.abs(a - b)).max(axis=1) > tol * scale)[0]
            i = bad[0]
            msgs.append(f"{n}: max rel {errs[n]:.3e}; first above {tol:g} at t = {t[i]:.6f} "
                        f"(core {a[i]}, ref {b[i]})")
    assert not msgs, "\n".join(msgs)
    return errs


def compare_events(res, ref, tol_t=1e-9):
    core = [(float(e.t), str(e.kind)) for e in res.events]
    mine = list(ref["events"])
    assert [k for _, k in core] == [k for _, k in mine], (core[:20], mine[:20])
    for (tc, kc), (tr, kr) in zip(core, mine):
        assert abs(tc - tr) <= tol_t, (kc, tc, tr)


# ------------------------------------------------------------ reference alone
def test_chacha_matches_rand_chacha_vectors():
    # ChaCha20 test vectors 1 and 5 of draft-nir-cfrg-chacha20-poly1305-04 (as in rand_chacha's tests)
    rng = H.ChaChaRng(bytes(32), double_rounds=10)
    words = [rng.next_u32() for _ in range(16)]
    assert words[:4] == [0xade0b876, 0x903df1a0, 0xe56a5d40, 0x28bd8653]
    assert words[-1] == 0x8665eeb2
    rng = H.ChaChaRng(bytes(32), stream=2 << (24 + 32), double_rounds=10)
    assert [rng.next_u32(), rng.next_u32()] == [0x374dc6c2, 0x3736d58c]


def test_schedule_rounding():
    assert H.round_half_away(1e9 / 60.0) == 16_666_667
    assert H.round_half_away(2.5) == 3 and H.round_half_away(-2.5) == -3
    cfg = H.with_defaults(R.paper_config_dict(), vision={"latency": 0.035})
    ticks, exposures, L, D = H.schedule(cfg)
    assert (L, D) == (35_000_000, 10_000_000_000)
    assert ticks[:3] == [0, 1_000_000, 2_000_000] and len(ticks) == 10_001
    assert exposures[:4] == [0, 16_666_667, 33_333_333, 50_000_000] and len(exposures) == 601
    assert exposures[-1] == 10_000_000_000


def test_zoh_formulas_against_expm():
    lc, h = 10.0, 1e-3
    y, yd, r = np.array([3.0, -1.0]), np.array([-7.0, 2.0]), np.array([5.0, 0.5])
    A = np.zeros((3, 3))
    A[0, 1], A[1, 0], A[1, 1], A[1, 2] = 1.0, -lc**2, -2 * lc, lc**2
    y1, yd1 = H.reference_model_advance(y, yd, r, lc, h)
    for i in range(2):
        ex = expm(A * h) @ [y[i], yd[i], r[i]]
        assert abs(ex[0] - y1[i]) < 1e-12 * abs(ex[0]) + 1e-14
        assert abs(ex[1] - yd1[i]) < 1e-12 * abs(ex[1]) + 1e-14
    l, x, u = 10.0, 2.0, 3.0
    B = np.array([[-l, 1.0], [0.0, 0.0]])
    assert abs(x + H.filter_gain(l, h) * (-l * x + u) - (expm(B * h) @ [x, u])[0]) < 1e-15


def test_reference_converges_to_continuous_loop():
    """Exact sensing, both periods -> 0: the sampled loop approaches tests/reference_loop.py (O(T))."""
    base = R.paper_config_dict(control=dict(gamma_1=3e-6, gamma_2=3e-6),
                               initial=dict(filters="steady_state"),
                               solver=dict(duration=1.0, output_dt=0.01))
    cont = R.simulate_reference(R.params_from_config_dict(base), rtol=TOL, atol=TOL, method="DOP853")
    errs = []
    for rate in (1000.0, 4000.0):
        cfg = H.with_defaults(base, sampling=dict(controller_rate=rate), vision=dict(rate=rate))
        out = H.simulate_hybrid(cfg, t_out=cont["t"])
        errs.append(rel(out["q"], cont["q"]))
        assert rel(out["e_c"], cont["e_c"]) < 0.05 * 1e3 / rate
    assert errs[0] < 2e-3 and 3.0 < errs[0] / errs[1] < 5.0   # first order in T


def test_reference_camera_stream_properties():
    vis = dict(H.DEFAULT_SECTIONS["vision"], noise_std=1.0, drop_rate=0.2, outlier_rate=0.1)
    e = H.camera_errors(vis, 7, 20000)
    assert abs(e["dropped"].mean() - 0.2) < 0.01
    assert np.abs(e["noise"].mean(axis=0)).max() < 0.03 and np.abs(e["noise"].std(axis=0) - 1).max() < 0.02
    assert abs((np.abs(e["outlier"]).sum(axis=1) > 0).mean() - 0.1) < 0.01
    g = H.camera_errors(dict(vis, drop_model="gilbert", burst_length=5.0), 7, 20000)["dropped"]
    assert abs(g.mean() - 0.2) < 0.03
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, g.astype(int), 0])))[::2]
    assert 4.0 < runs.mean() < 6.0                                   # mean burst length B


# ------------------------------------------------------------ core vs reference
def test_exact_sensing_60hz_camera_10s():
    """(a) exact sensing, 1 kHz controller, 60 Hz camera, 10 s, visual servo at every tick."""
    cfg = core_cfg(10.0, sampling={"vs_update": "every_tick"})
    res, ref = run_both(cfg)
    errs = compare(res, ref)
    print("exact sensing:", errs)
    compare_events(res, ref)
    fr = res.frames
    assert np.array_equal(np.asarray(fr["t_exposure"]), ref["frames"]["t_exposure"])
    assert rel(fr["y_c_true"], ref["frames"]["y_c_true"]) <= REL


@pytest.mark.parametrize("method", ["tsit5", "dop853"])
def test_exact_sensing_other_pairs(method):
    """(a) over 3 s with the arm integrated by another adaptive pair: same trajectory, events."""
    cfg = core_cfg(3.0, sampling={"vs_update": "every_tick"}, solver={"method": method})
    assert cfg.solver.method == method
    res, ref = run_both(cfg)
    compare(res, ref)
    compare_events(res, ref)


def test_exact_sensing_rk4_plant():
    """(a) over 1.5 s with the arm advanced by classic RK4 at 1 ms (sampling.plant_rk4_step): the same
    trajectory and events within the same REL as the adaptive pairs."""
    cfg = core_cfg(1.5, sampling={"vs_update": "every_tick", "plant_rk4_step": 1e-3})
    assert cfg.sampling.plant_rk4_step == 1e-3
    res, ref = run_both(cfg)
    errs = compare(res, ref)
    print("rk4 plant:", errs)
    compare_events(res, ref)
    assert res.stats["n_rhs"] == 4 * res.stats["n_accepted"]


def test_camera_stream_is_the_specified_chacha8():
    """The core's recorded per-exposure errors are the spec's ChaCha8 stream 1, six uniforms each."""
    cfg = core_cfg(2.0, vision={"noise_std": 0.5, "drop_rate": 0.1, "outlier_rate": 0.2,
                                "outlier_std": 2.0},
                   sampling={"seed": 3}, initial=theta_star_initial(),
                   control={"gamma_1": 0.0, "gamma_2": 0.0})
    try:
        res = avservo.simulate(cfg)
    except avservo.DivergenceError as e:      # the table up to the stop stands
        res = e.partial
    n = len(res.frames["dropped"])
    assert n > 60 and np.asarray(res.frames["dropped"]).any()
    assert (np.abs(np.asarray(res.frames["outlier"])).sum(axis=1) > 0).any()
    mine = H.camera_errors(cfg.model_dump()["vision"], 3, n)
    assert np.array_equal(np.asarray(res.frames["dropped"], bool), mine["dropped"])
    assert np.abs(np.asarray(res.frames["noise"]) - mine["noise"]).max() <= 1e-14
    assert np.abs(np.asarray(res.frames["outlier"]) - mine["outlier"]).max() <= 1e-12


# (b) The brief's sensor set. With the default adaptation (gamma = 3e-6, Gamma = 20) the reference
# diverges within 0.3-1 s under 35 ms latency or 4096-count encoders (see the report); the case
# runs the same sensors on theta = theta*, a_hat = a, gamma = 0, Gamma = 1, which stays bounded.
# With quantized sensors the loop is open between quantization steps, so differences of the two
# integrators grow like the open-loop arm's (measured: 1e-13 in q(0) -> 1e-7 in q at 10 s);
# hence a shorter run.
SENSORS = {"vision": {"noise_std": 0.5, "quantization": 0.1, "latency": 0.035, "drop_rate": 0.1,
                      "drop_model": "bernoulli"},
           "encoder": {"counts_per_rev": 4096, "velocity": "difference", "velocity_cutoff": 50.0}}


BURSTS = {"vision": {"drop_model": "gilbert", "drop_rate": 0.2, "burst_length": 3.0,
                     "outlier_rate": 0.05, "outlier_std": 2.0}}


@pytest.mark.parametrize("vs_update,extra", [("on_frame", {}), ("every_tick", {}),
                                             ("on_frame", BURSTS)],
                         ids=["on_frame", "every_tick", "gilbert_outliers"])
def test_sensor_errors_replayed_from_frames(vs_update, extra):
    """(b) noise, quantization, latency, drops, encoders; the reference replays res.frames."""
    cfg = core_cfg(3.0, sampling={"vs_update": vs_update}, initial=theta_star_initial(),
                   control={"gamma_1": 0.0, "gamma_2": 0.0, "Gamma": [1.0] * 5},
                   **merge(SENSORS, extra))
    res, ref = run_both(cfg, replay=True)
    fr = res.frames
    assert np.array_equal(np.asarray(fr["t_exposure"]), ref["frames"]["t_exposure"])
    assert np.array_equal(np.asarray(fr["t_delivery"]), ref["frames"]["t_delivery"])
    assert rel(fr["y_c_true"], ref["frames"]["y_c_true"]) <= REL
    assert np.abs(np.asarray(fr["y_c_meas"]) - ref["frames"]["y_c_meas"]).max() <= 1e-9
    errs = compare(res, ref, tol=1e-8)
    assert errs["tau"] <= REL          # the torque sequence itself agrees to rounding
    print("sensors", vs_update, errs)
    compare_events(res, ref)
    kinds = {k for _, k in ref["events"]}
    assert "frame_missing" in kinds and np.asarray(fr["dropped"]).any()


def test_on_frame_visual_servo_10s():
    """(c) vs_update = "on_frame"."""
    cfg = core_cfg(10.0, sampling={"vs_update": "on_frame"})
    res, ref = run_both(cfg)
    errs = compare(res, ref)
    print("on_frame:", errs)
    compare_events(res, ref)


# docs/architecture.md (supervisor, item 7): a tick at which the rate limit acted counts as
# "clipped"; with on_frame, theta holds at a visual-servo step if any tick since the previous one
# was clipped. These are the reference's defaults.

# (d) The default preset's transient does not survive a torque limit below its peak (104, 6.1) N m
# (it ends in a singular safe stop); from theta = theta* (a_hat = 0.9 a) the peak is (36, 3.9).
SATURATING = {
    "on_frame": {"tau_max": [35.0, 3.0], "tau_rate_max": [500.0, 50.0]},
    "every_tick": {"tau_max": [35.0, 3.0], "tau_rate_max": [2000.0, 200.0]},
}


@pytest.mark.parametrize("vs_update", ["on_frame", "every_tick"])
def test_actuator_saturation_rate_limit_and_freeze(vs_update):
    """(d) tau_max clips, the rate limit acts, freeze_on_saturation; events compared, 10 s."""
    cfg = core_cfg(10.0, sampling={"vs_update": vs_update}, initial=theta_star_initial(0.9),
                   actuator=SATURATING[vs_update], supervisor={"freeze_on_saturation": True})
    res, ref = run_both(cfg)
    kinds = [k for _, k in ref["events"]]
    assert "saturation_start" in kinds and "safe_stop" not in kinds
    assert ref["n_rate_limited"] > 0
    compare_events(res, ref)
    errs = compare(res, ref)
    print("saturation", vs_update, errs, len(kinds), "events,", ref["n_rate_limited"], "rate-limited ticks")


# (e) Safe stops: frames lost beyond hold_frames (Gilbert bursts) and the |sin q2| guard at the
# first tick. After the stop the arm is damped by -K_s qdot and the controller is frozen.
STOPS = {
    "hold_expired": {"vision": {"drop_model": "gilbert", "drop_rate": 0.3, "burst_length": 4.0},
                     "supervisor": {"hold_frames": 2}},
    "singular": {"initial": {"q": [-0.157, 0.3]}, "supervisor": {"sin_q2_min": 0.3}},
}


@pytest.mark.parametrize("cause", list(STOPS))
def test_safe_stop(cause):
    cfg = core_cfg(3.0, **STOPS[cause])
    res, ref = run_both(cfg, replay=True)
    kinds = [k for _, k in ref["events"]]
    assert kinds[-2:] == [cause, "safe_stop"]
    compare_events(res, ref)
    errs = compare(res, ref)
    print("safe stop", cause, errs)
