"""The real-camera variant in the core (avservo.Controller) against the independent reference
tests/reference_realcam.py, written from docs/real-camera.md: the same inputs for 10 s, tau and
the controller's states agree to 1e-9 (relative to their scale)."""
import math

import numpy as np
import pytest

import avservo
import reference_realcam as RC

RATE_V, LAT = 60.0, 2.0 / 60.0

CASES = {
    # the preset: identification, predictor, time alignment, implicit, blend; frames carry q_exp
    "identify_predictor_aligned_implicit": {},
    # a guess, q_e from the history with a known latency, Euler, normalized, per-parameter gains
    "guess_history_latency_euler_normalized": {
        "start.theta0": "guess", "start.guess_phi": 0.8, "start.guess_scale": -850.0,
        "compensation.exposure_encoders": False, "compensation.latency": LAT,
        "adaptation.discretization": "euler", "adaptation.normalized": True, "adaptation.mu_theta": 1e-7,
        "adaptation.mu_a": 1e-3, "adaptation.gamma_theta_1": [1e-6, 2e-6, 5e-7], "adaptation.gamma_theta_2": [2e-6, 1e-6],
    },
    # identification without the predictor, frames' own timestamps, no time alignment
    "identify_timestamps_no_predictor": {"compensation.predictor": False, "compensation.time_aligned": False,
                                         "start.reference_blend": 1.0},
}


def _inputs(cfg, duration, seed=0):
    """q(t), qdot(t) of a smooth motion (open loop), and the frames of a 60 Hz camera 2 frames late."""
    P = RC.H.Params(cfg.model_dump())
    q0 = P.q0
    rng = np.random.default_rng(seed)

    def q_of(t):
        return q0 + np.array([0.1 * math.sin(1.3 * t) + 0.02 * math.sin(7 * t), 0.15 * math.sin(0.9 * t + 0.3) - 0.04])

    def qd_of(t):
        return np.array([0.13 * math.cos(1.3 * t) + 0.14 * math.cos(7 * t), 0.135 * math.cos(0.9 * t + 0.3)])

    n_frames = int(duration * RATE_V) + 2
    e = [round(j * 1e9 / RATE_V) for j in range(n_frames)]
    ys = [P.y_c(q_of(ej / 1e9)) + 0.5 * rng.standard_normal(2) for ej in e]
    return q_of, qd_of, e, ys


@pytest.mark.parametrize("case", sorted(CASES))
def test_core_agrees_with_the_reference(case):
    over = {"vision.rate": RATE_V, "vision.latency": LAT, **CASES[case]}
    cfg = avservo.preset("real_camera", over)
    ctrl = avservo.Controller(cfg)
    ref = RC.RealCam(cfg.model_dump())
    q_of, qd_of, e, ys = _inputs(cfg, 10.0)
    L_ns = round(LAT * 1e9)
    j_next, compared, max_err = 0, 0, 0.0
    for k in range(10_001):
        t_ns = k * 1_000_000
        t = t_ns / 1e9
        q, qd = q_of(t), qd_of(t)
        frame = None
        while j_next < len(e) and e[j_next] + L_ns <= t_ns:
            frame = j_next
            j_next += 1
        if frame is None:
            tau = ctrl.step(t, q, qd)
            tr = ref.step(t, q, qd, None)
        else:
            te, qe = e[frame] / 1e9, q_of(e[frame] / 1e9)
            tau = ctrl.step(t, q, qd, ys[frame], q_exposure=qe, t_exposure=te)
            tr = ref.step(t, q, qd, (ys[frame], te, qe))
        if tr is None:
            assert not ctrl.started
            continue
        scale = max(1.0, float(np.abs(tr).max()))
        err = float(np.abs(tau - tr).max()) / scale
        max_err = max(max_err, err)
        assert err < 1e-9, f"{case}: tau differs at t = {t}: {tau} vs {tr}"
        if ref.phase == "run":
            xs, xr = ctrl.state_vector(), ref.state_vector()
            # theta_* (indices 13-17) are of order 1e-3 m/px, every other state of order 1 or more
            floor = np.ones(xr.size)
            floor[13:18] = 1e-3
            bad = np.abs(xs - xr) > 1e-9 * (np.abs(xr) + floor)
            assert not bad.any(), f"{case}: state differs at t = {t}: index {np.flatnonzero(bad)}, {xs[bad]} vs {xr[bad]}"
            compared += 1
    assert compared > 9000, f"{case}: only {compared} steps compared"
    assert ref.phase == "run" and np.all(np.isfinite(ref.state_vector()))


def test_identification_start_recovers_the_camera():
    """(RC12)-(RC16) in the reference: exact frames along the motion give K_p and theta* back."""
    cfg = avservo.preset("real_camera", {"vision.rate": RATE_V, "vision.latency": LAT})
    P = RC.H.Params(cfg.model_dump())
    t0 = 0.0
    ident = RC.RealCam(cfg.model_dump())
    ident.t0, ident.q0, ident.samples = t0, P.q0, []
    for j in range(31):
        tj = j / 60.0
        if tj >= 0.5:
            break
        p = 2 * math.pi * tj / 0.5
        qd = P.q0 + 0.05 * np.array([(1 - math.cos(p)) / 2, (math.sin(p) - math.sin(2 * p) / 2) / 2])
        ident.add_sample(P.y_c(qd), qd)
    K = ident.k_identified()
    assert np.allclose(K, P.K, rtol=1e-6, atol=1e-6 * np.abs(P.K).max())
    t1, t2, sgn = RC.theta_from_k(K)
    assert np.allclose(RC.k_p_hat(t1, t2), P.K, rtol=1e-6)
    assert list(sgn) == [1.0, -1.0]
