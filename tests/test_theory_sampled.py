"""The sampled-loop analysis of avservo.theory (issue 17) against the core's simulation and against an
independent continuous-time derivation."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

import avservo
from avservo import theory as T

BASE = avservo.preset("default", {"sampling.mode": "sampled"})
K_P = T.camera_matrix(BASE)


def _held_theta_run(rate: float, frames: int, beta: float, predictor: bool, duration: float = 10.0) -> avservo.Result:
    """The core's sampled loop with theta held at scale 1, rotation beta (gamma = 0), a small Gamma (the
    inner loop near ideal), a constant reference and a 5 px initial image error; with ``predictor``, the
    variant's image predictor on exposure-latched encoders, the visual servo at every tick."""
    th = T.rotated_theta(K_P, beta)
    y_c0 = list(T.resolved_y_c0(BASE) + np.array([5.0, 0.0]))
    cfg = avservo.with_overrides(BASE, {
        "vision.rate": rate, "vision.latency": frames / rate, "control.gamma_1": 0.0, "control.gamma_2": 0.0,
        "control.Gamma": [0.2] * 5, "initial.theta_1": [th[0, 0], th[0, 1], 0.0], "initial.theta_2": list(th[1]),
        "reference": {"kind": "constant", "value": list(BASE.initial.y_cd)}, "camera.y_c0": y_c0,
        "solver.duration": duration})
    if predictor:
        cfg = avservo.with_overrides(cfg, {"compensation.predictor": True, "compensation.exposure_encoders": True,
                                           "sampling.vs_update": "every_tick"})
    return avservo.simulate(cfg, on_divergence="return")


# (rate, latency frames, beta, predictor): each pair straddles the predicted tolerated rotation
POINTS = [(30.0, 1, 0.3, False), (30.0, 1, 0.7, False), (60.0, 2, 0.35, False), (60.0, 2, 0.75, False),
          (60.0, 0, 0.7, False), (60.0, 0, 1.05, False),
          (30.0, 2, 0.5, True), (30.0, 2, 0.9, True), (60.0, 1, 1.1, True)]


@pytest.mark.parametrize("rate,frames,beta,predictor", POINTS)
def test_predicted_stability_matches_the_core(rate: float, frames: int, beta: float, predictor: bool) -> None:
    rho = T.sampled_loop(BASE, rate=rate, latency=frames / rate, beta=beta, predictor=predictor).rho
    res = _held_theta_run(rate, frames, beta, predictor)
    e = np.linalg.norm(res.e_c, axis=1)
    if rho < 1.0:
        assert res.completed and np.all(np.isfinite(e))
        assert e[-1] < 5.0                      # the 5 px start error did not grow
    else:
        assert not res.completed or e[-1] > 50.0
        # growth rate of the core's |e_c| (1 to 100 px) against ln(rho) per frame: a finite-difference
        # linearization of the simulated step map along its unstable mode
        ok = np.isfinite(e) & (res.t > 1.0) & (e < 100.0)
        slope = np.polyfit(res.t[ok], np.log(e[ok]), 1)[0]
        assert slope == pytest.approx(math.log(rho) * rate, rel=0.1)


def _continuous_tolerance(lc: float, l0: float) -> float:
    """The largest beta for which s^3 + (l0 + 2 lc) s^2 + g (lc^2 + 2 lc l0) s + g lc^2 l0 (g = e^{i beta})
    has its roots in the left half plane: the loop (15), (19)-(24), (28) with v = Theta omega - 2 lc zeta_v,
    y_c'' = K_p v and K_p Theta = R(beta) (continuous time, no delay)."""
    def stable(b: float) -> bool:
        g = cmath.exp(1j * b)
        return bool(np.all(np.real(np.roots([1.0, l0 + 2 * lc, g * (lc * lc + 2 * lc * l0), g * lc * lc * l0])) < 0))
    lo, hi = 0.0, math.pi / 2
    while hi - lo > 1e-5:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def test_fast_camera_approaches_the_continuous_loop() -> None:
    cont = _continuous_tolerance(10.0, 10.0)
    fast = avservo.with_overrides(BASE, {"sampling.controller_rate": 20000.0})
    sampled = T.tolerated_rotation(fast, rate=20000.0)
    assert sampled == pytest.approx(cont, abs=2e-3)
    assert T.tolerated_rotation(BASE, rate=60.0) < cont    # sampling only takes margin away


def test_paper_theta0_is_outside_the_stable_region() -> None:
    beta, scale = T.theta_error(K_P, BASE.initial.theta_1, BASE.initial.theta_2)
    assert beta == pytest.approx(1.0, abs=1e-9)
    assert T.sampled_loop(BASE, rate=1000.0).rho > 1.0
    assert beta > _continuous_tolerance(10.0, 10.0)


def test_bandwidth_rule_with_lambda_0_tied() -> None:
    """The probe's rule lambda_c,max T (1 + d) ~ 1.1 holds when lambda_0 = lambda_c (1.07-1.25)."""
    for frames in (0, 1, 2, 3):
        lmax = T.lambda_c_max(BASE, rate=60.0, latency=frames / 60.0, tie_lambda_0=True)
        assert 1.05 < lmax * (1 + frames) / 60.0 < 1.26


def test_predictor_with_a_true_camera_removes_the_latency_limit() -> None:
    plain = T.tolerated_rotation(BASE, rate=30.0, latency=2 / 30.0)
    pred = T.tolerated_rotation(BASE, rate=30.0, latency=2 / 30.0, predictor=True)
    assert plain < 0.2 < 0.7 < pred


def test_inner_loop_limit_is_gain_equal_damping() -> None:
    q0 = BASE.initial.q
    qdd = (60.0, 60.0)
    d = T.inner_loop(BASE, q0, qdd).damping
    gammas = np.geomspace(0.05, 50.0, 200)
    rho = np.array([T.inner_loop(BASE, q0, qdd, Gamma=[g] * 5).rho for g in gammas])
    gains = np.array([T.inner_loop(BASE, q0, qdd, Gamma=[g] * 5).gain for g in gammas])
    first_unstable = int(np.argmax(rho > 1.0))
    assert rho[0] < 1.0 < rho[-1]
    assert gains[first_unstable] == pytest.approx(d, rel=0.25)
    # the implicit step (RC9) keeps it stable at the largest gain
    assert T.inner_loop(BASE, q0, qdd, Gamma=[50.0] * 5, implicit=True).rho < 1.0
