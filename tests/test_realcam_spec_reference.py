"""The core's real-camera controller (avservo.Controller, preset real_camera and variants) against
the independent reference tests/reference_realcam_spec.py (written from docs/real-camera.md only).

Both are driven with the SAME inputs by a loop written here: the paper's arm (3) integrated by
RK4 (1 ms steps, split at the exposures), fed the core's torque; a camera (1)-(2) with 0.5 px of
noise exposed at e_j = round(j 1e9 / rate) ns, delivered after a latency of 0-2 frames at the first
tick at or after e_j + L, with its exposure time and the exact joint angles at exposure. The
torques at every tick and the named states every 10 ticks must agree to REL relative to their scale
over the run (absolute floor 1e-12 for signals that stay near 0), and the event lists must match.
"""
import math
from collections import deque

import numpy as np
import pytest

import avservo
import reference_loop as R
import reference_realcam_spec as S

REL = 1e-9
STATES = ("a_hat", "x_r", "zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2", "y_cd", "ydot_cd")


def merge(a, b):
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def config(**sections):
    return avservo.preset("real_camera", sections)


def drive(cfg, duration=10.0, latency_frames=0, noise=0.5, pass_exposure=True, seed=0):
    """Closed loop on the core's torque; the reference sees the same inputs. Returns arrays."""
    d = cfg.model_dump()
    arm, cam = d["arm"], d["camera"]
    a = R.arm_parameters(**arm)
    l1, l2 = arm["l1"], arm["l2"]
    K_p = R.camera_matrix(cam["f"], cam["Z"], cam["alpha_1"], cam["alpha_2"], cam["phi"])
    q0 = np.array(d["initial"]["q"], float)
    y_c0 = np.array(d["initial"]["y_cd"]) - K_p @ R.kinematics(q0, l1, l2)
    rate_c, rate_v = float(d["sampling"]["controller_rate"]), float(d["vision"]["rate"])
    L_ns = round(latency_frames * 1e9 / rate_v)
    rng = np.random.default_rng(seed)

    def f(x, tau):
        q, qd = x[:2], x[2:]
        qdd = np.linalg.solve(R.mass_matrix(q, a), tau - R.coriolis(q, qd, a) @ qd - R.gravity(q, a))
        return np.concatenate([qd, qdd])

    def rk4(x, tau, h):
        k1 = f(x, tau)
        k2 = f(x + 0.5 * h * k1, tau)
        k3 = f(x + 0.5 * h * k2, tau)
        k4 = f(x + h * k3, tau)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def integrate(x, tau, t0, t1, h_max=1e-3):
        n = max(1, math.ceil((t1 - t0) / h_max - 1e-9))
        for _ in range(n):
            x = rk4(x, tau, (t1 - t0) / n)
        return x

    core = avservo.Controller(cfg)
    ref = S.Supervised(d)
    n = round(duration * rate_c)
    x = np.concatenate([q0, d["initial"]["qdot"]])
    j = 0                                   # next exposure
    queue = deque()                         # (t_delivery_ns, t_exp, y, q_exp)
    taus_c, taus_r, st_c, st_r, t_st = [], [], {k: [] for k in STATES}, {k: [] for k in STATES}, []
    tau = np.zeros(2)
    t_prev = 0.0
    for k in range(n + 1):
        t_ns = round(k * 1e9 / rate_c)
        t = t_ns / 1e9
        # exposures in (t_prev, t] (and at 0), the plant advanced to each
        while round(j * 1e9 / rate_v) <= t_ns:
            e_ns = round(j * 1e9 / rate_v)
            e = e_ns / 1e9
            if e > t_prev:
                x = integrate(x, tau, t_prev, e)
                t_prev = e
            y = K_p @ R.kinematics(x[:2], l1, l2) + y_c0 + noise * rng.standard_normal(2)
            queue.append((e_ns + L_ns, e, y, x[:2].copy()))
            j += 1
        if t > t_prev:
            x = integrate(x, tau, t_prev, t)
            t_prev = t
        frame = None
        while queue and queue[0][0] <= t_ns:
            frame = queue.popleft()
        kw = {}
        y = None
        if frame is not None:
            y = frame[2]
            if pass_exposure:
                kw = dict(q_exposure=frame[3], t_exposure=frame[1])
        q, qd = x[:2].copy(), x[2:].copy()
        tau_c = np.array(core.step(t, q, qd, y, **kw))
        tau_r = ref.tick(t, q, qd, y, **kw)
        taus_c.append(tau_c)
        taus_r.append(tau_r)
        if k % 10 == 0:
            t_st.append(t)
            sc, sr = core.state, ref.ctrl.state
            for name in STATES:
                st_c[name].append(np.array(sc[name], float))
                st_r[name].append(sr[name])
        tau = tau_c
    return dict(tau_c=np.array(taus_c), tau_r=np.array(taus_r), t_state=np.array(t_st),
                st_c={k: np.array(v) for k, v in st_c.items()},
                st_r={k: np.array(v) for k, v in st_r.items()},
                ev_c=[(float(e.t), str(e.kind), e.value) for e in core.events],
                ev_r=list(ref.events), ref=ref, q=x[:2])


def rel(a, b, floor=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.array_equal(np.isnan(a), np.isnan(b)), "NaN in different places"
    if np.isnan(b).all():
        return 0.0, 0
    err = np.nan_to_num(np.abs(a - b))
    scale = max(float(np.nanmax(np.abs(b))), floor)
    i = int(np.argmax(err.max(axis=tuple(range(1, err.ndim))) > REL * scale)) if (err > REL * scale).any() else -1
    return float(err.max() / scale), i


def check(out, label):
    msgs, errs = [], {}
    e, i = rel(out["tau_c"], out["tau_r"])
    errs["tau"] = e
    if e > REL:
        msgs.append(f"tau: {e:.3e}, first at tick {i}: core {out['tau_c'][i]}, ref {out['tau_r'][i]}")
    for name in STATES:
        e, i = rel(out["st_c"][name], out["st_r"][name])
        errs[name] = e
        if e > REL:
            msgs.append(f"{name}: {e:.3e}, first at t = {out['t_state'][i]}: core "
                        f"{out['st_c'][name][i]}, ref {out['st_r'][name][i]}")
    print(label, {k: f"{v:.1e}" for k, v in errs.items()})
    assert [e[1] for e in out["ev_c"]] == [e[1] for e in out["ev_r"]], (out["ev_c"][:10], out["ev_r"][:10])
    for (tc, kind, vc), (tr, _, vr) in zip(out["ev_c"], out["ev_r"]):
        assert abs(tc - tr) < 1e-9, (kind, tc, tr)
        if kind == "adaptation_stiff":  # the value is rho of (RC8)
            assert abs(float(vc) - vr) <= REL * abs(vr), (tc, vc, vr)
    assert not msgs, label + "\n" + "\n".join(msgs)
    return errs


def guess_start(phi_err=0.25, scale_err=0.2):
    cam = avservo.preset("real_camera").camera
    s_true = cam.f * cam.alpha_1 / cam.Z
    return {"start": {"theta0": "guess", "guess_phi": cam.phi + phi_err,
                      "guess_scale": s_true * (1 + scale_err)}}


CASES = {
    # name: (overrides, latency frames, vision rate, pass exposure)
    "real_camera_60Hz_L1": ({}, 1, 60.0, True),
    "real_camera_30Hz_L2": ({}, 2, 30.0, True),
    "guess_start_L1": (guess_start(), 1, 60.0, True),
    "identify_euler_no_ta_no_pred_L0": (
        {"adaptation": {"discretization": "euler"},
         "compensation": {"time_aligned": False, "predictor": False}}, 0, 60.0, True),
    "identify_euler_ta_no_pred_normalized_L2": (
        {"adaptation": {"discretization": "euler", "normalized": True, "mu_theta": 1e-3, "mu_a": 0.1},
         "compensation": {"time_aligned": True, "predictor": False}}, 2, 60.0, True),
    "implicit_pred_no_ta_normalized_L2": (
        {"compensation": {"time_aligned": False, "predictor": True},
         "adaptation": {"normalized": True, "mu_theta": 1e-4, "mu_a": 0.5,
                        "gamma_theta_1": [2e-6, 1e-6, 5e-7], "gamma_theta_2": [1e-6, 3e-6]}},
        2, 60.0, True),
    "latency_known_no_exposure_data_L1": (
        {"compensation": {"exposure_encoders": False, "latency": 1 / 60}}, 1, 60.0, False),
    "no_exposure_encoders_history_L2": (
        {"compensation": {"exposure_encoders": False}}, 2, 60.0, True),
    "euler_stiff_warning_Gamma20_L1": (
        {"adaptation": {"discretization": "euler", "warn_ratio": 0.02},
         "control": {"Gamma": [20.0] * 5}}, 1, 60.0, True),
    "implicit_large_gains_L1": ({"control": {"Gamma": [20.0] * 5, "gamma_1": 3e-5, "gamma_2": 3e-5}},
                                1, 60.0, True),
    "config_theta_no_blend_L0": ({"start": {"theta0": "config", "reference_blend": 0.0}}, 0, 60.0, True),
    "on_frame_guess_L1": (merge(guess_start(0.1, -0.2), {"sampling": {"vs_update": "on_frame"}}),
                          1, 60.0, True),
}


@pytest.mark.parametrize("name", list(CASES))
def test_core_matches_the_spec_reference(name):
    over, lat, rate, pass_exp = CASES[name]
    cfg = config(**merge({"vision": {"rate": rate, "latency": lat / rate}}, over))
    out = drive(cfg, latency_frames=lat, pass_exposure=pass_exp)
    check(out, name)
    assert out["ref"].ctrl.mode == "running" and not out["ref"].stopped
    if "stiff" in name:  # the warning is exercised (events compared in check)
        assert any(e[1] == "adaptation_stiff" for e in out["ev_r"]), out["ev_r"][:5]
