"""The sampled paper controller behind the supervisor as one numba @njit function: the strongest
alternative a Python user has to avservo.Controller.step for a compiled per-step controller.

Written from docs/architecture.md ("The paper's controller, sampled", "Supervisor and actuator,
per tick") and the law of docs/choices.md; constants come from tests/reference_hybrid.py (Params,
itself written from the paper), not from avservo. It does not import avservo.

    P, S = make(cfg_dict)                           # constants, state (float64 arrays)
    step(P, S, t, q, qdot, y_c_or_None, out)        # -> out (tau, 2)

Scope: what the benchmark runs. Reference kind "paper"; cascade "consistent" or "literal"; motion
"joint" or "cartesian"; filters "steady_state" or "zero"; vs_update "on_frame" or "every_tick"; no
actuator limits (tau_max = tau_rate_max = None). The supervisor's guards (finite encoders and frames, frame
hold and hold_expired, |sin q2|, finite torque, latched safe stop with -K_s qdot) are all there;
its events are counted in S[EVENTS], not listed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from reference_hybrid import Params

# ---- constants P
(L1, L2, KD1, KD2, LAM, GAM0, LC, L0, G1, G2, SG1, SG2, WR, C1, C2, C3, C4, S5, K5, CONSIST,
 CART, STEADY, HOLD, SINMIN, KS1, KS2, RATEV, A0, TH10, TH20, YCD0, YDCD0, ONFRAME) = (
    0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
    24, 25, 26, 27, 28, 29, 30, 31, 36, 39, 41, 43, 45)
NP = 46
# ---- state S: controller state x (22) and its derivative f (22) in avservo's STATE_LAYOUT order
# after (q, qdot): a_hat 0:5, x_r 5:7, zeta_y 7:9, zeta_v 9:11, omega_f 11:13, theta_1 13:16,
# theta_2 16:18, y_cd 18:20, ydot_cd 20:22; then the step's and the supervisor's memory; on_frame:
# the visual servo's own derivative FVS, step time TVS, held output VH and pending freeze
X, F, RLAST, TLAST, STARTED, FROZEN = 0, 22, 44, 46, 47, 48
GQ, HASGQ, BADENC, FR, HASFR, TGOOD, MISSED, STOPPED, EVENTS = 49, 53, 54, 55, 57, 58, 59, 60, 61
FVS, TVS, VH, FROZENVS = 62, 84, 85, 87
NS = 88


def make(cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """(P, S) for a config dict (Config.model_dump() form)."""
    if cfg["reference"]["kind"] != "paper":
        raise NotImplementedError("reference kind 'paper' only")
    if cfg["actuator"]["tau_max"] is not None or cfg["actuator"]["tau_rate_max"] is not None:
        raise NotImplementedError("no actuator limits")
    p = Params(cfg)
    ref, sup = cfg["reference"], cfg["supervisor"]
    P = np.zeros(NP)
    P[L1], P[L2] = p.l1, p.l2
    P[KD1:KD2 + 1] = p.K_D
    P[LAM] = p.lam
    P[GAM0:GAM0 + 5] = p.Gamma
    P[LC], P[L0] = p.lc, p.l0
    P[G1], P[G2] = p.gamma
    P[SG1], P[SG2] = p.sgn_d
    P[WR], P[C1], P[C2], P[C3], P[C4] = ref["w_r"], ref["c1"], ref["c2"], ref["c3"], ref["c4"]
    P[S5], P[K5] = math.sin(ref["c5"]), math.cos(ref["c5"])
    P[CONSIST] = p.cascade == "consistent"
    P[CART] = p.motion == "cartesian"
    P[STEADY] = p.filters == "steady_state"
    P[HOLD], P[SINMIN] = sup["hold_frames"], sup["sin_q2_min"]
    P[KS1], P[KS2] = sup["stop_damping"]
    P[RATEV] = cfg["vision"]["rate"]
    P[ONFRAME] = cfg["sampling"]["vs_update"] == "on_frame"
    P[A0:A0 + 5] = p.a_hat0
    P[TH10:TH10 + 3], P[TH20:TH20 + 2] = p.theta_1_0, p.theta_2_0
    P[YCD0:YCD0 + 2], P[YDCD0:YDCD0 + 2] = p.y_cd0, p.ydot_cd0
    S = np.zeros(NS)
    S[TGOOD] = -1.0
    return P, S


@njit(cache=True, inline="always")
def _solve2(m00, m01, m10, m11, b0, b1):
    det = m00 * m11 - m01 * m10
    return (m11 * b0 - m01 * b1) / det, (m00 * b1 - m10 * b0) / det


@njit(cache=True, inline="always")
def _advance_vs(P, x, f, h, frozen):
    """Visual-servo states over h with derivative f: filters by (1 - e^{-l h}) / l, theta by h."""
    w0 = -math.expm1(-P[L0] * h) / P[L0]
    wc = -math.expm1(-P[LC] * h) / P[LC]
    for i in range(7, 11):
        x[i] += w0 * f[i]
    x[11] += wc * f[11]
    x[12] += wc * f[12]
    if not frozen:
        for i in range(13, 18):
            x[i] += h * f[i]


@njit(cache=True)
def _ctrl(P, S, t, q1, q2, w1, w2, y1, y2, new_frame, out):
    """SampledPaper.step: advance by the exact ZOH, evaluate the law; False: no output yet."""
    x, f, fvs = S[X:X + 22], S[F:F + 22], S[FVS:FVS + 22]
    on_frame = P[ONFRAME] != 0.0
    lc, l0, l1, l2 = P[LC], P[L0], P[L1], P[L2]
    s1, c1 = math.sin(q1), math.cos(q1)
    s2, c2 = math.sin(q2), math.cos(q2)
    s12, c12 = s1 * c2 + c1 * s2, c1 * c2 - s1 * s2
    j00, j01 = -l1 * s1 - l2 * s12, -l2 * s12
    j10, j11 = l1 * c1 + l2 * c12, l2 * c12
    if S[STARTED] == 0.0:
        if not new_frame:
            return False
        for i in range(5):
            x[i] = P[A0 + i]
        x[13], x[14], x[15] = P[TH10], P[TH10 + 1], P[TH10 + 2]
        x[16], x[17] = P[TH20], P[TH20 + 1]
        x[18], x[19], x[20], x[21] = P[YCD0], P[YCD0 + 1], P[YDCD0], P[YDCD0 + 1]
        for i in range(5, 13):
            x[i] = 0.0
        if P[STEADY] != 0.0:
            x[7], x[8] = y1 / l0, y2 / l0
            k = 2.0 * lc * l0 * l0
            m = lc * lc + 2.0 * lc * l0
            x[11] = (k * x[7] - m * y1 + lc * lc * P[YCD0]) / lc
            x[12] = (k * x[8] - m * y2 + lc * lc * P[YCD0 + 1]) / lc
            x[5], x[6] = j00 * w1 + j01 * w2, j10 * w1 + j11 * w2
        S[STARTED] = 1.0
        S[TVS] = t
    else:
        h = t - S[TLAST]
        frozen = S[FROZEN] != 0.0
        # motion part: a_hat, x_r (integrators), reference model (18) exactly with r held
        if not frozen:
            for i in range(5):
                x[i] += h * f[i]
        x[5] += h * f[5]
        x[6] += h * f[6]
        e = math.exp(-lc * h)
        lh = lc * h
        for i in range(2):
            z = x[18 + i] - S[RLAST + i]
            yd = x[20 + i]
            x[18 + i] = S[RLAST + i] + e * ((1.0 + lh) * z + h * yd)
            x[20 + i] = e * (-lc * lc * h * z + (1.0 - lh) * yd)
        # visual servo: at every tick, or (on_frame) at a frame over the time since the last one
        if not on_frame:
            _advance_vs(P, x, f, h, frozen)
        else:
            if frozen:
                S[FROZENVS] = 1.0
            if new_frame:
                _advance_vs(P, x, fvs, t - S[TVS], S[FROZENVS] != 0.0)
                S[FROZENVS] = 0.0
    S[FROZEN] = 0.0
    S[TLAST] = t
    # reference (48)-(49)
    sa, ca = math.sin(P[WR] * t), math.cos(P[WR] * t)
    sb, cb = math.sin(1.5 * P[WR] * t), math.cos(1.5 * P[WR] * t)
    r1 = P[C1] * sa + P[C2] + P[C4] * sb
    r2 = P[C1] * (sa * P[K5] + ca * P[S5]) + P[C3] + P[C4] * (sb * P[K5] + cb * P[S5])
    # visual servo (24)-(43): at every tick, or (on_frame) only at a frame, v held in between
    vs_now = (not on_frame) or new_frame
    if vs_now:
        e1, e2 = y1 - x[18], y2 - x[19]
        om1 = 2.0 * lc * l0 * l0 * x[7] - (lc * lc + 2.0 * lc * l0) * y1 + lc * lc * r1
        om2 = 2.0 * lc * l0 * l0 * x[8] - (lc * lc + 2.0 * lc * l0) * y2 + lc * lc * r2
        pf1, pf2 = x[11], x[12]
        vhf2 = x[16] * pf1 + x[17] * pf2
        g2 = -P[G2] * P[SG2] * e2
        dth21, dth22 = g2 * pf1, g2 * pf2
        vh2 = dth21 * pf1 + dth22 * pf2 + x[16] * om1 + x[17] * om2
        g1 = -P[G1] * P[SG1] * e1
        dth11, dth12, dth13 = g1 * pf1, g1 * pf2, g1 * vhf2
        vh1 = dth11 * pf1 + dth12 * pf2 + dth13 * vhf2 + x[13] * om1 + x[14] * om2 + x[15] * vh2
        v1, v2 = vh1 - 2.0 * lc * x[9], vh2 - 2.0 * lc * x[10]
        fv = fvs if on_frame else f
        fv[7], fv[8] = -l0 * x[7] + y1, -l0 * x[8] + y2
        fv[9], fv[10] = -l0 * x[9] + v1, -l0 * x[10] + v2
        fv[11], fv[12] = -lc * pf1 + om1, -lc * pf2 + om2
        fv[13], fv[14], fv[15] = dth11, dth12, dth13
        fv[16], fv[17] = dth21, dth22
        if on_frame:
            S[TVS] = t
            S[VH], S[VH + 1] = v1, v2
    else:
        v1, v2 = S[VH], S[VH + 1]
    # cascade (14)/(16)
    w12 = w1 + w2
    jd00 = -l1 * c1 * w1 - l2 * c12 * w12
    jd01 = -l2 * c12 * w12
    jd10 = -l1 * s1 * w1 - l2 * s12 * w12
    jd11 = -l2 * s12 * w12
    qr1, qr2 = _solve2(j00, j01, j10, j11, x[5], x[6])
    sg1, sg2 = w1 - qr1, w2 - qr2
    if P[CONSIST] != 0.0:
        dxr1 = v1 + P[LAM] * (j00 * sg1 + j01 * sg2)
        dxr2 = v2 + P[LAM] * (j10 * sg1 + j11 * sg2)
    else:
        dxr1, dxr2 = v1 + P[LAM] * sg1, v2 + P[LAM] * sg2
    qrr1, qrr2 = _solve2(j00, j01, j10, j11, dxr1 - (jd00 * qr1 + jd01 * qr2),
                         dxr2 - (jd10 * qr1 + jd11 * qr2))
    # Slotine-Li (9)-(10) with the regressor of Sec. 6
    y01 = c2 * (2.0 * qrr1 + qrr2) - s2 * (w2 * qr1 + w12 * qr2)
    y11 = c2 * qrr1 + s2 * w1 * qr1
    y12 = qrr1 + qrr2
    if P[CART] != 0.0:
        cs1 = P[KD1] * (j00 * sg1 + j01 * sg2)
        cs2 = P[KD2] * (j10 * sg1 + j11 * sg2)
        dmp1, dmp2 = j00 * cs1 + j10 * cs2, j01 * cs1 + j11 * cs2
    else:
        dmp1, dmp2 = P[KD1] * sg1, P[KD2] * sg2
    out[0] = qrr1 * x[0] + y01 * x[1] + qrr2 * x[2] + s1 * x[3] + s12 * x[4] - dmp1
    out[1] = y11 * x[1] + y12 * x[2] + s12 * x[4] - dmp2
    # derivatives for the next advance
    f[0] = -P[GAM0] * (qrr1 * sg1)
    f[1] = -P[GAM0 + 1] * (y01 * sg1 + y11 * sg2)
    f[2] = -P[GAM0 + 2] * (qrr2 * sg1 + y12 * sg2)
    f[3] = -P[GAM0 + 3] * (s1 * sg1)
    f[4] = -P[GAM0 + 4] * (s12 * sg1 + s12 * sg2)
    f[5], f[6] = dxr1, dxr2
    f[18], f[19] = x[20], x[21]
    f[20] = lc * lc * (r1 - x[18]) - 2.0 * lc * x[20]
    f[21] = lc * lc * (r2 - x[19]) - 2.0 * lc * x[21]
    S[RLAST], S[RLAST + 1] = r1, r2
    return True


@njit(cache=True)
def _stop(S):
    S[EVENTS] += 1.0
    if S[STOPPED] == 0.0:
        S[STOPPED] = 1.0
        S[EVENTS] += 1.0


@njit(cache=True)
def step(P, S, t, q, qdot, y_c, out):
    """One supervised tick at t [s]: q, qdot (2,), y_c (2,) or None (no new frame) -> out = tau."""
    tn = math.floor(t * 1e9 + 0.5)
    # 1. encoders
    if (math.isfinite(q[0]) and math.isfinite(q[1]) and math.isfinite(qdot[0])
            and math.isfinite(qdot[1])):
        S[GQ], S[GQ + 1], S[GQ + 2], S[GQ + 3] = q[0], q[1], qdot[0], qdot[1]
        S[HASGQ], S[BADENC] = 1.0, 0.0
    else:
        S[BADENC] += 1.0
        S[EVENTS] += 1.0
        if S[HASGQ] == 0.0 or S[BADENC] > P[HOLD]:
            _stop(S)
    q1, q2, w1, w2 = S[GQ], S[GQ + 1], S[GQ + 2], S[GQ + 3]
    # 2. frames
    if S[TGOOD] < 0.0:
        S[TGOOD] = tn
    t_good = S[TGOOD]
    new_frame = False
    if y_c is not None:
        if math.isfinite(y_c[0]) and math.isfinite(y_c[1]):
            S[FR], S[FR + 1], S[HASFR] = y_c[0], y_c[1], 1.0
            S[TGOOD], S[MISSED] = tn, 0.0
            new_frame = True
        else:
            S[EVENTS] += 1.0
    if not new_frame:
        m = math.floor((tn - t_good) * 1e-9 * P[RATEV] + 1e-6)
        if m > S[MISSED]:
            S[EVENTS] += m - S[MISSED]
            S[MISSED] = m
        if m > P[HOLD] and S[STOPPED] == 0.0:
            _stop(S)
    # 3. singularity
    if S[STOPPED] == 0.0 and abs(math.sin(q2)) < P[SINMIN]:
        _stop(S)
    # 4. the controller; 5. safe stop (and before the first frame)
    ok = False
    if S[STOPPED] == 0.0 and S[HASFR] != 0.0:
        ok = _ctrl(P, S, tn * 1e-9, q1, q2, w1, w2, S[FR], S[FR + 1], new_frame, out)
        if ok and not (math.isfinite(out[0]) and math.isfinite(out[1])):
            _stop(S)
            ok = False
    if not ok:
        out[0], out[1] = -P[KS1] * w1, -P[KS2] * w2
    return out


def warm_up(P: np.ndarray, S: np.ndarray) -> None:
    """Compile both specializations (y_c an array, y_c None) outside the timed region."""
    P2, S2, out = P.copy(), S.copy(), np.zeros(2)
    q = np.array([0.1, 1.0])
    step(P2, S2, 0.0, q, q, np.array([400.0, 350.0]), out)
    step(P2, S2, 0.001, q, q, None, out)


__all__ = ["make", "step", "warm_up"]
