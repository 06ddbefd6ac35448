"""The sampled loop seen from Python: the sensor models against their definitions
(docs/architecture.md), determinism, the Result's frames and events, and the continuous loop
left as it was."""
import numpy as np
import pytest

import avservo


def _sampled(duration=2.0, **sections):
    ov = {"sampling": {"mode": "sampled"}, "solver": {"duration": duration}}
    for k, v in sections.items():
        ov.setdefault(k, {}).update(v)
    return avservo.preset("default", ov)


def _run(cfg):
    try:
        return avservo.simulate(cfg)
    except avservo.DivergenceError as e:
        return e.partial


def test_frames_follow_the_schedule_and_the_latency():
    res = avservo.simulate(_sampled(1.0, vision={"rate": 300.0, "latency": 0.0023}))
    f = res.frames
    j = np.arange(len(f["t_exposure"]))
    assert len(j) == 301  # exposures 0 .. 1 s inclusive
    assert np.array_equal(f["t_exposure"], np.round(j * 1e9 / 300) / 1e9)
    assert np.allclose(f["t_delivery"] - f["t_exposure"], 0.0023, atol=1e-12)
    # the controller uses the newest frame delivered by each tick
    assert np.all(np.isfinite(res.y_c_meas[1:]))
    assert res.ticks == 1001


def test_noise_and_quantization_match_their_definitions():
    res = _run(_sampled(10.0, vision={"rate": 1000.0, "noise_std": 0.7, "quantization": 0.25}))
    f = res.frames
    n = f["noise"]
    # Gaussian with the configured standard deviation (10,001 frames x 2 components)
    assert abs(n.std() / 0.7 - 1) < 0.03 and abs(n.mean()) < 0.03
    # measured = Q floor((true + noise) / Q + 1/2)
    Q = 0.25
    assert np.array_equal(f["y_c_meas"], Q * np.floor((f["y_c_true"] + n) / Q + 0.5))
    assert np.all(np.abs(np.round(f["y_c_meas"] / Q) - f["y_c_meas"] / Q) < 1e-9)


def test_bernoulli_drops_and_outliers_have_their_rates():
    res = _run(_sampled(20.0, vision={"rate": 1000.0, "drop_rate": 0.05, "outlier_rate": 0.02, "outlier_std": 3.0},
                        supervisor={"hold_frames": 1000}))
    f = res.frames
    k = len(f["dropped"])
    assert k > 5000  # the run may stop early; enough frames for the rates
    p = f["dropped"].mean()
    assert abs(p - 0.05) < 4 * np.sqrt(0.05 * 0.95 / k), p
    out = np.any(f["outlier"] != 0, axis=1)
    assert abs(out.mean() - 0.02) < 4 * np.sqrt(0.02 * 0.98 / k)
    assert abs(f["outlier"][out].std() / 3.0 - 1) < 0.1


def test_gilbert_drops_come_in_bursts_of_the_configured_mean_length():
    res = _run(_sampled(20.0, vision={"rate": 1000.0, "drop_rate": 0.1, "drop_model": "gilbert", "burst_length": 4.0},
                        supervisor={"hold_frames": 10_000}))
    d = res.frames["dropped"].astype(int)
    edges = np.diff(np.r_[0, d, 0])
    lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert abs(d.mean() - 0.1) < 0.03, d.mean()
    assert abs(lengths.mean() / 4.0 - 1) < 0.15, lengths.mean()


def test_events_of_the_supervisor_are_in_the_result():
    # 30 % drops at 60 Hz with frames held 2 periods: missing frames, then a safe stop
    res = _run(_sampled(5.0, vision={"drop_rate": 0.3}, supervisor={"hold_frames": 2}))
    kinds = [e.kind for e in res.events]
    assert "frame_missing" in kinds
    if "safe_stop" in kinds:
        i = kinds.index("safe_stop")
        assert kinds[i - 1] == "hold_expired" and res.events[i - 1].value > 2
    ts = [e.t for e in res.events]
    assert ts == sorted(ts) and all(isinstance(e, avservo.Event) for e in res.events)


def test_a_rerun_is_bit_identical_and_the_seed_matters():
    cfg = _sampled(2.0, vision={"rate": 250.0, "noise_std": 0.5, "drop_rate": 0.1, "outlier_rate": 0.01},
                   encoder={"counts_per_rev": 1 << 16, "velocity": "difference", "velocity_cutoff": 100.0})
    a, b = _run(cfg), _run(cfg)
    for name in ("q", "tau", "e_c", "theta_1", "y_c_meas"):
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.events == b.events
    c = _run(avservo.with_overrides(cfg, {"sampling": {"seed": 7}}))
    assert not np.array_equal(a.frames["noise"], c.frames["noise"])


def test_encoders_quantize_and_difference():
    # the recorded y_c_meas is the frame; the encoder model shows in the torque: compare two runs
    exact = _run(_sampled(1.0, vision={"rate": 1000.0}))
    coarse = _run(_sampled(1.0, vision={"rate": 1000.0}, encoder={"counts_per_rev": 2048, "velocity": "difference",
                                                                    "velocity_cutoff": 30.0}))
    assert not np.allclose(exact.tau, coarse.tau)
    assert np.all(np.isfinite(coarse.tau))


def test_continuous_mode_is_unchanged_by_the_new_sections():
    base = avservo.simulate(avservo.preset("default", {"solver": {"duration": 1.0}}))
    noisy = avservo.simulate(avservo.preset("default", {"solver": {"duration": 1.0}, "vision": {"noise_std": 5.0},
                                                        "actuator": {"tau_max": [1.0, 1.0]}}))
    assert np.array_equal(base.q, noisy.q)
    assert np.array_equal(base.y_c_meas, base.y_c)
    assert base.frames == {} or len(base.frames.get("t_exposure", [])) == 0
    assert base.events == [] and base.ticks == 0


def test_the_sampled_loop_records_held_controller_signals():
    res = _run(_sampled(0.5, vision={"rate": 1000.0}))
    # tau is constant over each tick: at 100 Hz output on 1 kHz ticks, each row is a tick
    assert res.tau.shape == (51, 2) and np.all(np.isfinite(res.tau))
    assert np.allclose(res.e_c, res.y_c - res.y_cd)
    assert np.all(np.isfinite(res.y_c_meas))
