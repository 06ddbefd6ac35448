"""Independent reference of the adaptive visual servo loop (numpy/scipy only).

Written from the paper (Sec. 2-6, Table 1) and docs/choices.md; never imports avservo.
State layout (26): q(2) qdot(2) a_hat(5) x_r(2) zeta_y(2) zeta_v(2) omega_f(2)
theta_1(3) theta_2(2) y_cd(2) ydot_cd(2).
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

N_STATE = 26
SL_Q, SL_QD, SL_AH, SL_XR = slice(0, 2), slice(2, 4), slice(4, 9), slice(9, 11)
SL_ZY, SL_ZV, SL_WF = slice(11, 13), slice(13, 15), slice(15, 17)
SL_TH1, SL_TH2, SL_YCD, SL_YDCD = slice(17, 20), slice(20, 22), slice(22, 24), slice(24, 26)


# ---------------------------------------------------------------- camera, arm
def camera_matrix(f, Z, alpha_1, alpha_2, phi):
    """K_p, eq. (2)."""
    c, s = math.cos(phi), math.sin(phi)
    return (f / Z) * np.array([[-alpha_1, 0.0], [0.0, alpha_2]]) @ np.array([[c, s], [-s, c]])


def arm_parameters(m1, m2, l1, l2, lc1, lc2, I1, I2, g):
    """a1..a5, Sec. 6."""
    a1 = I1 + m1 * lc1**2 + I2 + m2 * lc2**2 + m2 * l1**2
    a2 = m2 * l1 * lc2
    a3 = I2 + m2 * lc2**2
    a4 = g * (m1 * lc1 + m2 * l1)
    a5 = g * m2 * lc2
    return np.array([a1, a2, a3, a4, a5])


def kinematics(q, l1, l2):
    """y = k(q) (46)-(47)."""
    return np.array([l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
                     l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])])


def jacobian(q, l1, l2):
    """J = dk/dq."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


def jacobian_dot(q, qdot, l1, l2):
    """dJ/dt along (q, qdot)."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    w1, w12 = qdot[0], qdot[0] + qdot[1]
    return np.array([[-l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12],
                     [-l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12]])


def mass_matrix(q, a):
    c2 = math.cos(q[1])
    return np.array([[a[0] + 2 * a[1] * c2, a[2] + a[1] * c2], [a[2] + a[1] * c2, a[2]]])


def coriolis(q, qdot, a):
    h2 = a[1] * math.sin(q[1])
    return np.array([[-h2 * qdot[1], -h2 * (qdot[0] + qdot[1])], [h2 * qdot[0], 0.0]])


def gravity(q, a):
    s1, s12 = math.sin(q[0]), math.sin(q[0] + q[1])
    return np.array([a[3] * s1 + a[4] * s12, a[4] * s12])


def regressor(q, qdot, qdot_r, qddot_r):
    """Y with Y a = M qddot_r + C qdot_r + g (Sec. 6 M, C, g)."""
    s1, s2, c2 = math.sin(q[0]), math.sin(q[1]), math.cos(q[1])
    s12 = math.sin(q[0] + q[1])
    r1, r2 = qdot_r
    b1, b2 = qddot_r
    return np.array([
        [b1, 2 * c2 * b1 + c2 * b2 - s2 * qdot[1] * r1 - s2 * (qdot[0] + qdot[1]) * r2, b2, s1, s12],
        [0.0, c2 * b1 + s2 * qdot[0] * r1, b1 + b2, 0.0, s12]])


# ------------------------------------------------------------ MRAC helpers
def leading_minors(K):
    K = np.asarray(K, float)
    return np.array([K[0, 0], K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]])


def sgn_d(K, tol=1e-12):
    """sgn(d_i), d_1 = D1, d_2 = D2/D1 (leading principal minors)."""
    D1, D2 = leading_minors(K)
    scale = max(1.0, float(np.abs(K).max()))
    if abs(D1) <= tol * scale or abs(D2) <= tol * scale**2:
        raise ValueError("a leading principal minor of K_p is ~0")
    return np.array([math.copysign(1.0, D1), math.copysign(1.0, D2 / D1)])


def sdu(K):
    """One K = S D U (Sec. 5.1): LDU K = L D0 U0, S = L|D0|L', D = sgn(D0), U = D L^-T D U0."""
    K = np.asarray(K, float)
    sgn = sgn_d(K)
    D1, D2 = leading_minors(K)
    D0 = np.array([D1, D2 / D1])
    L = np.array([[1.0, 0.0], [K[1, 0] / K[0, 0], 1.0]])
    U0 = np.array([[1.0, K[0, 1] / K[0, 0]], [0.0, 1.0]])
    S = L @ np.diag(np.abs(D0)) @ L.T
    D = np.diag(sgn)
    U = D @ np.linalg.inv(L).T @ D @ U0
    return S, D, U


def theta_star(K, u=None):
    """theta_2* = row 2 of K_p^{-1}; theta_1* = [K_p^{-1}[0] + u K_p^{-1}[1], -u] (37)-(38).

    u = U[0,1] of an SDU with S > 0 (default: sdu() above). Any u matches; only an
    SDU u (paper camera: u > K21/K11 = 1.557) carries the Lyapunov function (45).
    """
    if u is None:
        u = float(sdu(K)[2][0, 1])
    Ki = np.linalg.inv(np.asarray(K, float))
    return np.array([Ki[0, 0] + u * Ki[1, 0], Ki[0, 1] + u * Ki[1, 1], -u]), Ki[1].copy()


# ---------------------------------------------------------------- references
def make_reference(ref):
    """Return r(t) -> (r1, r2) as Python floats."""
    kind = ref["kind"]
    if kind == "paper":  # (48)-(49)
        w, c1, c2, c3 = float(ref["w_r"]), float(ref["c1"]), float(ref["c2"]), float(ref["c3"])
        c4, c5 = float(ref["c4"]), float(ref["c5"])
        sin = math.sin

        def r(t):
            return (c1 * sin(w * t) + c2 + c4 * sin(1.5 * w * t),
                    c1 * sin(w * t + c5) + c3 + c4 * sin(1.5 * w * t + c5))
        return r
    if kind == "constant":
        v1, v2 = (float(x) for x in ref["value"])
        return lambda t: (v1, v2)
    if kind == "sinusoids":
        o1, o2 = (float(x) for x in ref["offset"])
        terms = [(float(T["amplitude"][0]), float(T["amplitude"][1]), float(T["omega"]),
                  float(T["phase"][0]), float(T["phase"][1])) for T in ref["terms"]]

        def r(t):
            r1, r2 = o1, o2
            for A1, A2, w, p1, p2 in terms:
                r1 += A1 * math.sin(w * t + p1)
                r2 += A2 * math.sin(w * t + p2)
            return r1, r2
        return r
    if kind == "sampled":
        ts = np.asarray(ref["t"], float)
        vals = np.asarray(ref["values"], float)

        def r(t):
            return float(np.interp(t, ts, vals[:, 0])), float(np.interp(t, ts, vals[:, 1]))
        return r
    raise ValueError(f"unknown reference kind {kind!r}")


# -------------------------------------------------------------- parameters
def params_from_config_dict(d):
    """Flat params dict from the nested dict of docs/api.md (cfg.model_dump())."""
    cam, arm, ctl, ini = d["camera"], d["arm"], d["control"], d["initial"]
    sol = d.get("solver", {}) or {}
    K = camera_matrix(cam["f"], cam["Z"], cam["alpha_1"], cam["alpha_2"], cam["phi"])
    a = arm_parameters(arm["m1"], arm["m2"], arm["l1"], arm["l2"], arm["lc1"], arm["lc2"],
                       arm["I1"], arm["I2"], arm["g"])
    sd = sgn_d(K) if ctl.get("sgn_d") is None else np.asarray(ctl["sgn_d"], float)
    a_hat0 = (float(ini.get("a_hat_ratio", 0.9)) * a if ini.get("a_hat") is None
              else np.asarray(ini["a_hat"], float))
    p = dict(
        K_p=K, a=a, l1=float(arm["l1"]), l2=float(arm["l2"]), sgn_d=sd,
        y_c0=None if cam.get("y_c0") is None else np.asarray(cam["y_c0"], float),
        K_D=np.asarray(ctl["K_D"], float), lam=float(ctl["lambda_"]),
        Gamma=np.asarray(ctl["Gamma"], float), lambda_c=float(ctl["lambda_c"]),
        lambda_0=float(ctl["lambda_0"]), gamma_1=float(ctl["gamma_1"]),
        gamma_2=float(ctl["gamma_2"]), cascade=ctl.get("cascade", "consistent"),
        motion=ctl.get("motion", "joint"),
        reference=dict(d["reference"]),
        q0=np.asarray(ini["q"], float), qdot0=np.asarray(ini["qdot"], float),
        y_cd0=np.asarray(ini["y_cd"], float), ydot_cd0=np.asarray(ini["ydot_cd"], float),
        theta_1_0=np.asarray(ini["theta_1"], float), theta_2_0=np.asarray(ini["theta_2"], float),
        a_hat0=a_hat0, filters=ini.get("filters", "zero"),
        duration=float(sol.get("duration", 10.0)), output_dt=sol.get("output_dt"),
        t_eval=sol.get("t_eval"), rtol=sol.get("rtol"), atol=sol.get("atol"))
    p["y_c0"] = y_c0_of(p)
    return p


def y_c0_of(p):
    """y_c0 given, else y_cd(0) - K_p k(q(0)) (docs/choices.md)."""
    if p.get("y_c0") is not None:
        return np.asarray(p["y_c0"], float)
    return p["y_cd0"] - p["K_p"] @ kinematics(p["q0"], p["l1"], p["l2"])


def t_grid(p):
    if p.get("t_eval") is not None:
        return np.asarray(p["t_eval"], float)
    dt = p["output_dt"]
    n = int(round(p["duration"] / dt))
    return np.linspace(0.0, n * dt, n + 1)


def initial_state(p):
    """x(0) for filters "zero" (paper's nulls) or "steady_state"."""
    x = np.zeros(N_STATE)
    x[SL_Q], x[SL_QD], x[SL_AH] = p["q0"], p["qdot0"], p["a_hat0"]
    x[SL_TH1], x[SL_TH2] = p["theta_1_0"], p["theta_2_0"]
    x[SL_YCD], x[SL_YDCD] = p["y_cd0"], p["ydot_cd0"]
    if p["filters"] == "steady_state":
        lc, l0 = p["lambda_c"], p["lambda_0"]
        yc = p["K_p"] @ kinematics(p["q0"], p["l1"], p["l2"]) + p["y_c0"]
        zy = yc / l0
        # loop at rest before t = 0 with r(0-) = y_cd(0) (docs/choices.md); "r0": r(0) instead
        if p.get("omega_f_init", "rest") == "r0":
            r0 = np.array(make_reference(p["reference"])(0.0))
        else:
            r0 = np.asarray(p["y_cd0"], float)
        om0 = 2 * lc * l0**2 * zy - (lc**2 + 2 * lc * l0) * yc + lc**2 * r0  # (24)
        x[SL_ZY] = zy
        x[SL_ZV] = 0.0
        x[SL_WF] = om0 / lc
        x[SL_XR] = jacobian(p["q0"], p["l1"], p["l2"]) @ p["qdot0"]
    elif p["filters"] != "zero":
        raise ValueError(f"unknown filters {p['filters']!r}")
    return x


# --------------------------------------------------------------------- RHS
def make_rhs(p):
    """Closed-loop RHS as a closure over Python-float constants.

    Returns rhs(t, x, out=None) -> list of 26 derivatives; if out is a dict it is
    filled with the algebraic signals at (t, x).
    """
    K = p["K_p"]
    k11, k12, k21, k22 = (float(v) for v in K.ravel())
    yc01, yc02 = (float(v) for v in p["y_c0"])
    a1, a2, a3, a4, a5 = (float(v) for v in p["a"])
    l1, l2 = p["l1"], p["l2"]
    sd1, sd2 = (float(v) for v in p["sgn_d"])
    g1s, g2s = p["gamma_1"] * sd1, p["gamma_2"] * sd2
    kd1, kd2 = (float(v) for v in p["K_D"])
    G1, G2, G3, G4, G5 = (float(v) for v in p["Gamma"])
    lam, lc, l0 = p["lam"], p["lambda_c"], p["lambda_0"]
    lc2 = lc * lc
    c_zy = 2 * lc * l0 * l0
    c_yc = lc2 + 2 * lc * l0
    two_lc = 2 * lc
    literal = p["cascade"] == "literal"
    cartesian = p.get("motion", "joint") == "cartesian"
    if p.get("motion", "joint") not in ("joint", "cartesian"):
        raise ValueError(f"unknown motion {p['motion']!r}")
    if p["cascade"] not in ("literal", "consistent"):
        raise ValueError(f"unknown cascade {p['cascade']!r}")
    ref = make_reference(p["reference"])
    sin, cos = math.sin, math.cos

    def rhs(t, x, out=None):
        (q1, q2, qd1, qd2, ah1, ah2, ah3, ah4, ah5, xr1, xr2, zy1, zy2, zv1, zv2,
         wf1, wf2, t11, t12, t13, t21, t22, ycd1, ycd2, ydcd1, ydcd2) = x.tolist()
        # arm kinematics (46)-(47), J, Jdot
        s1, c1, s2, c2 = sin(q1), cos(q1), sin(q2), cos(q2)
        s12, c12 = sin(q1 + q2), cos(q1 + q2)
        y1 = l1 * c1 + l2 * c12
        y2 = l1 * s1 + l2 * s12
        J11, J12, J21, J22 = -y2, -l2 * s12, y1, l2 * c12
        w12 = qd1 + qd2
        Jd11 = -l1 * c1 * qd1 - l2 * c12 * w12
        Jd12 = -l2 * c12 * w12
        Jd21 = -l1 * s1 * qd1 - l2 * s12 * w12
        Jd22 = -l2 * s12 * w12
        # camera (1)
        yc1 = k11 * y1 + k12 * y2 + yc01
        yc2 = k21 * y1 + k22 * y2 + yc02
        # reference (48)-(49), model (18)
        r1, r2 = ref(t)
        yddcd1 = lc2 * (r1 - ycd1) - two_lc * ydcd1
        yddcd2 = lc2 * (r2 - ycd2) - two_lc * ydcd2
        ec1, ec2 = yc1 - ycd1, yc2 - ycd2
        # regressor (24)
        om1 = c_zy * zy1 - c_yc * yc1 + lc2 * r1
        om2 = c_zy * zy2 - c_yc * yc2 + lc2 * r2
        # filtered signals (39)-(40): Psi_2 = omega_f, Psi_1 = [omega_f; vhat_f2]
        vf2 = t21 * wf1 + t22 * wf2
        # adaptation (41), control (42)-(43); theta_2 first
        k2 = -g2s * ec2
        dt21, dt22 = k2 * wf1, k2 * wf2
        vh2 = dt21 * wf1 + dt22 * wf2 + t21 * om1 + t22 * om2
        k1 = -g1s * ec1
        dt11, dt12, dt13 = k1 * wf1, k1 * wf2, k1 * vf2
        vh1 = dt11 * wf1 + dt12 * wf2 + dt13 * vf2 + t11 * om1 + t12 * om2 + t13 * vh2
        # visual servo law (28)
        v1 = vh1 - two_lc * zv1
        v2 = vh2 - two_lc * zv2
        # cascade, joint-space form of Sec. 6
        detJ = l1 * l2 * s2
        qdr1 = (J22 * xr1 - J12 * xr2) / detJ
        qdr2 = (-J21 * xr1 + J11 * xr2) / detJ
        sg1, sg2 = qd1 - qdr1, qd2 - qdr2
        if literal:
            dxr1, dxr2 = v1 + lam * sg1, v2 + lam * sg2
        else:
            dxr1 = v1 + lam * (J11 * sg1 + J12 * sg2)
            dxr2 = v2 + lam * (J21 * sg1 + J22 * sg2)
        b1 = dxr1 - (Jd11 * qdr1 + Jd12 * qdr2)
        b2 = dxr2 - (Jd21 * qdr1 + Jd22 * qdr2)
        qddr1 = (J22 * b1 - J12 * b2) / detJ
        qddr2 = (-J21 * b1 + J11 * b2) / detJ
        # Slotine-Li (9)-(10) in joint space: Y columns for a1..a5
        Y12 = 2 * c2 * qddr1 + c2 * qddr2 - s2 * qd2 * qdr1 - s2 * w12 * qdr2
        Y22 = c2 * qddr1 + s2 * qd1 * qdr1
        Y23 = qddr1 + qddr2
        if cartesian:
            # (9) in Cartesian space: F = Ybar a_hat - K_D sigma_c, sigma_c = ydot - x_r; tau = J' F,
            # with J' Ybar = Y (Ybar = J^-T Y of (3))
            sc1 = J11 * qd1 + J12 * qd2 - xr1
            sc2 = J21 * qd1 + J22 * qd2 - xr2
            dmp1 = J11 * kd1 * sc1 + J21 * kd2 * sc2
            dmp2 = J12 * kd1 * sc1 + J22 * kd2 * sc2
        else:
            dmp1, dmp2 = kd1 * sg1, kd2 * sg2
        tau1 = qddr1 * ah1 + Y12 * ah2 + qddr2 * ah3 + s1 * ah4 + s12 * ah5 - dmp1
        tau2 = Y22 * ah2 + Y23 * ah3 + s12 * ah5 - dmp2
        dah1 = -G1 * qddr1 * sg1
        dah2 = -G2 * (Y12 * sg1 + Y22 * sg2)
        dah3 = -G3 * (qddr2 * sg1 + Y23 * sg2)
        dah4 = -G4 * s1 * sg1
        dah5 = -G5 * s12 * (sg1 + sg2)
        # arm (3), joint space: M qdd + C qd + g = tau
        M11 = a1 + 2 * a2 * c2
        M12 = a3 + a2 * c2
        h2 = a2 * s2
        f1 = tau1 + h2 * qd2 * qd1 + h2 * w12 * qd2 - a4 * s1 - a5 * s12
        f2 = tau2 - h2 * qd1 * qd1 - a5 * s12
        detM = M11 * a3 - M12 * M12
        qdd1 = (a3 * f1 - M12 * f2) / detM
        qdd2 = (-M12 * f1 + M11 * f2) / detM
        if out is not None:
            dah = (ah1 - a1, ah2 - a2, ah3 - a3, ah4 - a4, ah5 - a5)
            out.update(y=(y1, y2), y_c=(yc1, yc2), e_c=(ec1, ec2), r=(r1, r2),
                       v=(v1, v2), tau=(tau1, tau2), sigma=(sg1, sg2),
                       qdot_r=(qdr1, qdr2), omega=(om1, om2),
                       V_r=0.5 * (M11 * sg1 * sg1 + 2 * M12 * sg1 * sg2 + a3 * sg2 * sg2)
                       + 0.5 * (dah[0]**2 / G1 + dah[1]**2 / G2 + dah[2]**2 / G3
                                + dah[3]**2 / G4 + dah[4]**2 / G5))
        return [qd1, qd2, qdd1, qdd2, dah1, dah2, dah3, dah4, dah5, dxr1, dxr2,
                -l0 * zy1 + yc1, -l0 * zy2 + yc2, -l0 * zv1 + v1, -l0 * zv2 + v2,
                -lc * wf1 + om1, -lc * wf2 + om2, dt11, dt12, dt13, dt21, dt22,
                ydcd1, ydcd2, yddcd1, yddcd2]

    return rhs


def rhs(t, x, params):
    """f(t, x, params): closed-loop RHS (compiled closure cached in params)."""
    f = params.get("_rhs")
    if f is None:
        f = params["_rhs"] = make_rhs(params)
    return np.array(f(t, np.asarray(x, float)))


def outputs(t, x, params):
    """Algebraic signals (y_c, e_c, v, tau, sigma, V_r, ...) at one (t, x)."""
    f = params.get("_rhs") or make_rhs(params)
    out = {}
    f(t, np.asarray(x, float), out)
    return out


def V_r(q, qdot, qdot_r, a_hat, a, Gamma):
    """(11), joint-space form: 1/2 sigma' M sigma + 1/2 a~' Gamma^{-1} a~."""
    s = np.asarray(qdot) - np.asarray(qdot_r)
    at = np.asarray(a_hat) - np.asarray(a)
    return 0.5 * s @ mass_matrix(q, a) @ s + 0.5 * np.sum(at * at / np.asarray(Gamma))


# ---------------------------------------------------------------- simulate
def simulate_reference(params, t_eval=None, rtol=1e-8, atol=1e-8, method="RK45", x0=None,
                       **ivp_kw):
    """Integrate with scipy solve_ivp; return a dict of numpy arrays."""
    p = dict(params)
    p.pop("_rhs", None)
    f = make_rhs(p)
    t_eval = t_grid(p) if t_eval is None else np.asarray(t_eval, float)
    x0 = initial_state(p) if x0 is None else np.asarray(x0, float)
    nfev = [0]

    def fun(t, x):
        nfev[0] += 1
        return f(t, x)

    t0 = time.perf_counter()
    sol = solve_ivp(fun, (float(t_eval[0]), float(t_eval[-1])), x0, method=method,
                    t_eval=t_eval, rtol=rtol, atol=atol, **ivp_kw)
    wall = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed at t={sol.t[-1] if sol.t.size else 0}: {sol.message}")
    X = sol.y.T
    keys = ("y", "y_c", "e_c", "r", "v", "tau", "sigma", "qdot_r")
    sig = {k: np.empty((X.shape[0], 2)) for k in keys}
    Vr = np.empty(X.shape[0])
    out = {}
    for i, (ti, xi) in enumerate(zip(sol.t, X)):
        f(ti, xi, out)
        for k in keys:
            sig[k][i] = out[k]
        Vr[i] = out["V_r"]
    res = dict(t=sol.t, x=X, q=X[:, SL_Q], qdot=X[:, SL_QD], a_hat=X[:, SL_AH],
               x_r=X[:, SL_XR], theta_1=X[:, SL_TH1], theta_2=X[:, SL_TH2],
               y_cd=X[:, SL_YCD], ydot_cd=X[:, SL_YDCD], V_r=Vr, K_p=p["K_p"], a=p["a"],
               y_c0=p["y_c0"], sgn_d=p["sgn_d"], nfev=sol.nfev, nfev_counted=nfev[0],
               wall_time_s=wall)
    res.update(sig)
    return res


def paper_config_dict(**section_overrides):
    """Nested dict with the Sec. 6 values (docs/api.md field names); sections updated shallowly."""
    d = dict(
        camera=dict(f=0.008, Z=-0.632, alpha_1=72727.0, alpha_2=72727.0, phi=1.0, y_c0=None),
        arm=dict(m1=23.902, m2=3.88, l1=0.45, l2=0.55, lc1=0.091, lc2=0.048, I1=1.266,
                 I2=0.093, g=9.8),
        control=dict(K_D=(200.0, 20.0), lambda_=10.0, Gamma=(20.0,) * 5, lambda_c=10.0,
                     lambda_0=10.0, gamma_1=10.0, gamma_2=10.0, sgn_d=None, cascade="consistent"),
        reference=dict(kind="paper", w_r=1.0, c1=50.0, c2=300.0, c3=200.0, c4=50.0, c5=1.6),
        initial=dict(q=(-math.pi / 20, math.pi / 2), qdot=(0.0, 0.0), y_cd=(400.3, 355.7),
                     ydot_cd=(0.0, 0.0), theta_1=(1e-3, 0.0, 0.0), theta_2=(0.0, -1e-3),
                     a_hat=None, a_hat_ratio=0.9, filters="zero"),
        solver=dict(method="dopri5", duration=10.0, rtol=1e-8, atol=1e-8, output_dt=0.01,
                    t_eval=None))
    for sec, upd in section_overrides.items():
        d[sec] = {**d[sec], **upd}
    return d
