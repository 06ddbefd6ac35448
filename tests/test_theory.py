"""Independent numpy checks of the theory helpers (camera_matrix, arm_parameters, arm_matrices,
regressor, sdu, spr_certificate, theta_star) against the paper's formulas written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest

import avservo
from avservo import ConfigError
from avservo.config import Arm, Camera

RNG_SEED = 20240611


@pytest.fixture
def rng():
    return np.random.default_rng(RNG_SEED)


# --------------------------------------------------------------- the paper, in numpy
def K_p_eq2(f, Z, a1, a2, phi):
    """Eq. (2): K_p = f/Z [[-alpha_1, 0], [0, alpha_2]] [[cos, sin], [-sin, cos]]."""
    return (f / Z) * np.array([[-a1, 0.0], [0.0, a2]]) @ np.array([[math.cos(phi), math.sin(phi)],
                                                                   [-math.sin(phi), math.cos(phi)]])


def a_sec6(m1, m2, l1, l2, lc1, lc2, I1, I2, g):
    """a1..a5 of Sec. 6."""
    return np.array([
        I1 + m1 * lc1**2 + I2 + m2 * lc2**2 + m2 * l1**2,
        m2 * l1 * lc2,
        I2 + m2 * lc2**2,
        g * (m1 * lc1 + m2 * l1),
        g * m2 * lc2,
    ])


def M_sec6(a, q):
    c2 = math.cos(q[1])
    return np.array([[a[0] + 2 * a[1] * c2, a[2] + a[1] * c2], [a[2] + a[1] * c2, a[2]]])


def C_sec6(a, q, qd):
    h = a[1] * math.sin(q[1])
    return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


def g_sec6(a, q):
    s12 = math.sin(q[0] + q[1])
    return np.array([a[3] * math.sin(q[0]) + a[4] * s12, a[4] * s12])


def k_46(q, l1, l2):
    return np.array([l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]), l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])])


PAPER_ARM = dict(m1=23.902, m2=3.88, l1=0.45, l2=0.55, lc1=0.091, lc2=0.048, I1=1.266, I2=0.093, g=9.8)
PAPER_CAM = dict(f=0.008, Z=-0.632, alpha_1=72727.0, alpha_2=72727.0, phi=1.0)


def _random_arm(rng) -> Arm:
    return Arm(m1=rng.uniform(0.5, 30), m2=rng.uniform(0.5, 10), l1=rng.uniform(0.1, 1), l2=rng.uniform(0.1, 1),
               lc1=rng.uniform(0, 0.5), lc2=rng.uniform(0, 0.5), I1=rng.uniform(0, 2), I2=rng.uniform(0.01, 1),
               g=rng.uniform(0, 10))


# ------------------------------------------------------------------------- camera
def test_camera_matrix_paper_values():
    K = avservo.camera_matrix(Camera(**PAPER_CAM))
    np.testing.assert_allclose(K, K_p_eq2(*PAPER_CAM.values()), rtol=1e-14)
    assert K.shape == (2, 2)
    # the paper camera: f/Z < 0, so K_p = -|f/Z| alpha [[-c, -s], [-s, c]] (symmetric, det < 0)
    np.testing.assert_allclose(K, K.T, rtol=1e-14)
    assert np.linalg.det(K) < 0 and K[0, 0] > 0
    # the same from a whole Config
    np.testing.assert_array_equal(avservo.camera_matrix(avservo.preset("paper")), K)


def test_camera_matrix_random(rng):
    for _ in range(200):
        p = dict(f=rng.uniform(1e-3, 0.1), Z=rng.choice([-1, 1]) * rng.uniform(0.1, 5), alpha_1=rng.uniform(1e3, 1e5),
                 alpha_2=rng.uniform(1e3, 1e5), phi=rng.uniform(-1.5, 1.5))
        K = avservo.camera_matrix(Camera(**p))
        np.testing.assert_allclose(K, K_p_eq2(*p.values()), rtol=1e-13, atol=0)
        # det K_p = (f/Z)^2 (-alpha_1 alpha_2): never zero in the valid ranges
        np.testing.assert_allclose(np.linalg.det(K), -(p["f"] / p["Z"]) ** 2 * p["alpha_1"] * p["alpha_2"], rtol=1e-10)


# ---------------------------------------------------------------------------- arm
def test_arm_parameters_paper():
    a = avservo.arm_parameters(Arm(**PAPER_ARM))
    np.testing.assert_allclose(a, a_sec6(**PAPER_ARM), rtol=1e-15)
    # written out by hand for the Kelly (1996) values
    np.testing.assert_allclose(a, [1.266 + 23.902 * 0.091**2 + 0.093 + 3.88 * 0.048**2 + 3.88 * 0.45**2,
                                   3.88 * 0.45 * 0.048, 0.093 + 3.88 * 0.048**2,
                                   9.8 * (23.902 * 0.091 + 3.88 * 0.45), 9.8 * 3.88 * 0.048], rtol=1e-15)
    np.testing.assert_array_equal(avservo.arm_parameters(avservo.preset("paper")), a)


def test_arm_parameters_random(rng):
    for _ in range(200):
        arm = _random_arm(rng)
        np.testing.assert_allclose(avservo.arm_parameters(arm), a_sec6(**arm.model_dump()), rtol=1e-14)


def test_arm_matrices_against_sec6(rng):
    for _ in range(300):
        arm = _random_arm(rng)
        a = a_sec6(**arm.model_dump())
        q, qd = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-5, 5, 2)
        m = avservo.arm_matrices(arm, q, qd)
        assert set(m) == {"M", "C", "g", "J", "Jdot"}
        np.testing.assert_allclose(m["M"], M_sec6(a, q), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(m["C"], C_sec6(a, q, qd), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(m["g"], g_sec6(a, q), rtol=1e-13, atol=1e-14)
        # J = dk/dq by central differences of (46)-(47)
        h = 1e-6
        Jfd = np.column_stack([(k_46(q + h * e, arm.l1, arm.l2) - k_46(q - h * e, arm.l1, arm.l2)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(m["J"], Jfd, rtol=1e-7, atol=1e-8)
        # Jdot = dJ/dt along qdot
        J = lambda qq: avservo.arm_matrices(arm, qq, qd)["J"]  # noqa: E731
        np.testing.assert_allclose(m["Jdot"], (J(q + h * qd) - J(q - h * qd)) / (2 * h), rtol=1e-6, atol=1e-7)
        # M symmetric positive definite
        assert np.all(np.linalg.eigvalsh(m["M"]) > 0)


def test_regressor_identity_1000_states(rng):
    """Y(q, qdot, qdot_r, qddot_r) a = M qddot_r + C qdot_r + g with our own M, C, g."""
    arms = [Arm(**PAPER_ARM)] + [_random_arm(rng) for _ in range(9)]
    avec = [a_sec6(**arm.model_dump()) for arm in arms]
    worst = 0.0
    for i in range(1000):
        a = avec[i % len(avec)]
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 2)
        qd, qdr, qddr = rng.uniform(-10, 10, 2), rng.uniform(-10, 10, 2), rng.uniform(-100, 100, 2)
        Y = avservo.regressor(q, qd, qdr, qddr)
        assert Y.shape == (2, 5)
        rhs = M_sec6(a, q) @ qddr + C_sec6(a, q, qd) @ qdr + g_sec6(a, q)
        err = np.abs(Y @ a - rhs).max() / (1 + np.abs(rhs).max())
        worst = max(worst, err)
    assert worst < 1e-13
    # the regressor does not depend on a: the columns are the responses to unit a_k
    q, qd, qdr, qddr = rng.normal(size=(4, 2))
    Y = avservo.regressor(q, qd, qdr, qddr)
    for k in range(5):
        e = np.eye(5)[k]
        np.testing.assert_allclose(Y[:, k], M_sec6(e, q) @ qddr + C_sec6(e, q, qd) @ qdr + g_sec6(e, q), atol=1e-14)


def test_Mdot_minus_2C_skew_symmetric(rng):
    arm = Arm(**PAPER_ARM)
    h = 1e-6
    for _ in range(200):
        q, qd = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-5, 5, 2)
        M = lambda qq: avservo.arm_matrices(arm, qq, qd)["M"]  # noqa: E731
        Mdot = (M(q + h * qd) - M(q - h * qd)) / (2 * h)
        C = avservo.arm_matrices(arm, q, qd)["C"]
        N = Mdot - 2 * C
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-7 * (1 + np.abs(N).max()))
        x = rng.normal(size=2)
        assert abs(x @ N @ x) < 1e-7 * (1 + np.abs(N).max()) * (x @ x)
        # and the analytic Mdot from our own M
        a = a_sec6(**PAPER_ARM)
        Mdot_exact = np.array([[-2 * a[1] * math.sin(q[1]) * qd[1], -a[1] * math.sin(q[1]) * qd[1]],
                               [-a[1] * math.sin(q[1]) * qd[1], 0.0]])
        np.testing.assert_allclose(Mdot, Mdot_exact, atol=1e-7)


# ---------------------------------------------------------------------------- SDU
def _random_well_conditioned(rng):
    while True:
        K = rng.normal(size=(2, 2)) * 10 ** rng.uniform(-3, 3)
        s = np.linalg.svd(K, compute_uv=False)
        if s[1] / s[0] > 0.05 and abs(K[0, 0]) > 0.05 * s[0]:
            return K


def test_sdu_500_random(rng):
    patterns = set()
    for _ in range(500):
        K = _random_well_conditioned(rng)
        f = avservo.sdu(K)
        S, d, U = f.S, f.D, f.U
        assert S.shape == (2, 2) and d.shape == (2,) and U.shape == (2, 2)
        np.testing.assert_allclose(S @ np.diag(d) @ U, K, rtol=1e-12, atol=1e-12 * np.abs(K).max())
        np.testing.assert_allclose(S, S.T, rtol=0, atol=1e-14 * np.abs(S).max())
        assert np.all(np.linalg.eigvalsh(S) > 0)
        assert U[1, 0] == 0.0 and U[0, 0] == 1.0 and U[1, 1] == 1.0
        assert np.all(np.abs(d) == 1.0)
        D1, D2 = K[0, 0], np.linalg.det(K)
        np.testing.assert_allclose(f.minors, [D1, D2], rtol=1e-12)
        expected = np.sign([D1, D2 / D1])
        np.testing.assert_array_equal(f.sgn_d, expected)
        np.testing.assert_array_equal(d, expected)
        patterns.add(tuple(expected))
    assert patterns == {(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)}


def test_sdu_paper_camera():
    K = avservo.camera_matrix(Camera(**PAPER_CAM))
    f = avservo.sdu(K)
    np.testing.assert_array_equal(f.sgn_d, [1.0, -1.0])
    np.testing.assert_allclose(f.S @ np.diag(f.D) @ f.U, K, rtol=1e-12)


@pytest.mark.parametrize("K", [[[0.0, 1.0], [2.0, 3.0]], [[1.0, 2.0], [3.0, 6.0]], [[2.0, -4.0], [-1.0, 2.0]],
                               [[1e-20, 1.0], [1.0, 1.0]]])
def test_sdu_refused_when_a_leading_minor_is_zero(K):
    with pytest.raises(ConfigError) as ei:
        avservo.sdu(K)
    assert "leading principal minor" in str(ei.value)


def test_sdu_scale_invariant_acceptance():
    K = np.array([[1.0, 2.0], [3.0, -4.0]])
    for s in (1e-100, 1e-10, 1.0, 1e10, 1e100):
        f = avservo.sdu(s * K)
        np.testing.assert_array_equal(f.sgn_d, [1.0, -1.0])
        np.testing.assert_allclose(f.S @ np.diag(f.D) @ f.U, s * K, rtol=1e-12)


# ---------------------------------------------------------------------------- SPR
def _random_spd(rng):
    A = rng.normal(size=(2, 2))
    return A @ A.T + 0.1 * np.eye(2)


@pytest.mark.parametrize("lc", [0.5, 1.0, 10.0, 37.0])
def test_spr_certificate(rng, lc):
    Ss = [avservo.sdu(_random_well_conditioned(rng)).S for _ in range(20)] + [_random_spd(rng) for _ in range(20)]
    w = np.r_[0.0, np.logspace(-4, 6, 400)]
    A, B, C = -lc * np.eye(2), lc**2 * np.eye(2), np.eye(2)
    for S in Ss:
        c = avservo.spr_certificate(S, lc)
        P, Q = c.P, c.Q
        # eq. (36) for the minimal realization {A, B, C} of W(s) S, checked here
        np.testing.assert_allclose(A.T @ P + P @ A, -2 * Q, rtol=1e-12, atol=1e-14 * np.abs(Q).max())
        np.testing.assert_allclose(S @ B.T @ P, C, rtol=0, atol=1e-10)
        for X in (P, Q):
            np.testing.assert_allclose(X, X.T, atol=1e-14 * np.abs(X).max())
            assert np.all(np.linalg.eigvalsh(X) > 0)
        assert 0 <= c.residual < 1e-9
        lmin = np.linalg.eigvalsh(S).min()
        np.testing.assert_allclose(c.s_min_eig, lmin, rtol=1e-10)
        np.testing.assert_allclose(c.hf_margin, lc**3 * lmin, rtol=1e-10)
        # SPR in the frequency domain: He(W(jw) S) > 0 on the grid, W = lc^2/(jw + lc)
        W = lc**2 / (1j * w + lc)
        He_min = np.array([np.linalg.eigvalsh(0.5 * (Wk * S + np.conj(Wk * S).T)).min() for Wk in W])
        assert np.all(He_min > 0)
        # Re W = lc^3/(w^2 + lc^2): the Hermitian part is Re(W) S exactly
        np.testing.assert_allclose(He_min, lc**3 / (w**2 + lc**2) * lmin, rtol=1e-9)
        # the high-frequency limit w^2 He(W S) -> lc^3 lambda_min(S)
        np.testing.assert_allclose(w[-1] ** 2 * He_min[-1], c.hf_margin, rtol=1e-6)


def test_spr_needs_spd():
    with pytest.raises(ConfigError):
        avservo.spr_certificate(np.array([[1.0, 0.0], [0.0, -2.0]]), 10.0)
    with pytest.raises(ConfigError):
        avservo.spr_certificate(np.array([[1.0, 0.5], [0.0, 1.0]]), 10.0)


# ------------------------------------------------------------------------ theta*
def _K_list(rng):
    Ks = [avservo.camera_matrix(Camera(**PAPER_CAM))]
    for _ in range(30):
        Ks.append(_random_well_conditioned(rng))
    return Ks


def test_theta_star_matching_family(rng):
    """For every u: theta_2*' w = (K_p^-1 w)[1] and theta_1*' [w; theta_2*' w] = (K_p^-1 w)[0]."""
    for K in _K_list(rng):
        Kinv = np.linalg.inv(K)
        for u in (None, 0.0, 1.0, -2.5, 17.0, float(rng.normal())):
            t1, t2 = avservo.theta_star(K, u=u)
            assert t1.shape == (3,) and t2.shape == (2,)
            np.testing.assert_allclose(t2, Kinv[1], rtol=1e-12, atol=1e-15 * np.abs(Kinv).max())
            uu = avservo.sdu(K).U[0, 1] if u is None else u
            assert t1[2] == pytest.approx(-uu, rel=1e-14, abs=1e-300)
            for _ in range(5):
                w = rng.normal(size=2) * 100
                v2 = t2 @ w
                target = Kinv @ w
                scale = np.abs(Kinv).max() * np.abs(w).max() * (1 + abs(uu))
                assert abs(v2 - target[1]) <= 1e-12 * scale
                assert abs(t1 @ np.r_[w, v2] - target[0]) <= 1e-12 * scale


def test_theta_star_sdu_identity(rng):
    """v_hat_f* = U theta*' omega_f + (I - U) v_hat_f for any v_hat_f, with U of the SDU of K_p
    and theta*' = K_p^{-1} (eq. (37)-(38)): row 1 is theta_1*' [omega_f; v_hat_f2]."""
    for K in _K_list(rng):
        f = avservo.sdu(K)
        U, Kinv = f.U, np.linalg.inv(K)
        t1, t2 = avservo.theta_star(K)
        np.testing.assert_allclose(t1[2], -U[0, 1], rtol=1e-14)
        for _ in range(5):
            wf, vf = rng.normal(size=2) * 50, rng.normal(size=2) * 50
            vstar = U @ Kinv @ wf + (np.eye(2) - U) @ vf
            scale = (1 + np.abs(U).max()) * (np.abs(Kinv).max() * np.abs(wf).max() + np.abs(vf).max())
            assert abs(t1 @ np.r_[wf, vf[1]] - vstar[0]) <= 1e-12 * scale
            assert abs(t2 @ wf - vstar[1]) <= 1e-12 * scale


def test_theta_star_default_u_is_sdu():
    K = avservo.camera_matrix(Camera(**PAPER_CAM))
    u = avservo.sdu(K).U[0, 1]
    a1, a2 = avservo.theta_star(K)
    b1, b2 = avservo.theta_star(K, u=u)
    np.testing.assert_array_equal(a1, b1)
    np.testing.assert_array_equal(a2, b2)


def test_theta_star_singular_refused():
    with pytest.raises(ConfigError) as ei:
        avservo.theta_star(np.array([[1.0, 2.0], [2.0, 4.0]]), u=0.0)
    assert "singular" in str(ei.value)
