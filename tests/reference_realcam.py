"""Independent reference of the real-camera variant (docs/real-camera.md), numpy only.

Written from docs/real-camera.md (RC1)-(RC17), not from the Rust code; never imports avservo.
Scope: `vs_update = "every_tick"` (the variant's mode; "on_frame" is not covered here).
Modelling choices shared with the core, all from the docs: the paper's sampled scheme and its
initial state (docs/architecture.md, via tests/reference_hybrid.py), the SDU member of theta*
(docs/choices.md, via tests/reference_loop.py), the history interpolation (RC6), the adaptation
input held per frame and zero before the first frame after the start (Sec. 2), the implicit step
with the nominal period (Sec. 3), y_cd(0) = r_0 with the blend (Sec. 4).
"""
from __future__ import annotations

import math

import numpy as np

import reference_hybrid as H
import reference_loop as R


def k_p_hat(theta_1, theta_2):
    """(RC3)-(RC4)."""
    A = np.array([[theta_1[0] + theta_1[2] * theta_2[0], theta_1[1] + theta_1[2] * theta_2[1]],
                  [theta_2[0], theta_2[1]]])
    d = np.linalg.det(A)
    if not (math.isfinite(d) and d != 0.0):
        return None
    return np.linalg.inv(A)


def theta_from_k(K):
    """(RC14): theta(0) and sgn(d) from K_p_hat through its SDU factorization, or None."""
    try:
        _, D, U = R.sdu(K)
    except ValueError:
        return None
    t1, t2 = R.theta_star(K, float(U[0, 1]))
    return t1, t2, np.diag(D).copy()


class History:
    """(RC6): rows at step times, linear interpolation, clamped."""

    def __init__(self, cap=1024):
        self.t, self.rows, self.cap = [], [], cap

    def push(self, t, row):
        self.t.append(t)
        self.rows.append(np.asarray(row, float))
        if len(self.t) > self.cap:
            self.t.pop(0)
            self.rows.pop(0)

    def at(self, tq):
        if tq >= self.t[-1]:
            return self.rows[-1]
        for k in range(len(self.t) - 2, -1, -1):
            if self.t[k] <= tq:
                w = (tq - self.t[k]) / (self.t[k + 1] - self.t[k])
                return self.rows[k] + w * (self.rows[k + 1] - self.rows[k])
        return self.rows[0]


def rate_row(g, sgn, e, psi, mu, h, implicit):
    """(RC9a): dtheta_i and rho_i."""
    gn = g / (1.0 + mu * (psi @ psi))
    rho = h * (psi @ (gn * psi))
    c = 1.0 / (1.0 + rho) if implicit else 1.0
    return -sgn * e * c * gn * psi, rho


class RealCam:
    """The variant's controller (RC17) at every tick, without supervisor or actuator."""

    def __init__(self, cfg):
        self.P = P = H.Params(cfg)
        c, a, s = cfg["compensation"], cfg["adaptation"], cfg["start"]
        self.c, self.s = c, s
        self.implicit = a["discretization"] == "implicit"
        mu_ok = a["normalized"]
        self.mu_t, self.mu_a = (a["mu_theta"] if mu_ok else 0.0), (a["mu_a"] if mu_ok else 0.0)
        self.g1 = np.array(a["gamma_theta_1"] if a["gamma_theta_1"] is not None else [P.gamma[0]] * 3, float)
        self.g2 = np.array(a["gamma_theta_2"] if a["gamma_theta_2"] is not None else [P.gamma[1]] * 2, float)
        self.h = 1.0 / cfg["sampling"]["controller_rate"]
        self.sgn_given = cfg["control"].get("sgn_d") is not None
        self.hist = History()
        self.phase = "wait"
        self.x = None
        self.ad = (np.zeros(2), np.zeros(2), 0.0)

    def kin(self, q):
        return R.kinematics(q, self.P.l1, self.P.l2)

    def image(self, q, theta_1, theta_2):
        """(RC5)."""
        if not self.c["predictor"]:
            return self.y_meas
        K = k_p_hat(theta_1, theta_2)
        return self.y_meas if K is None else self.y_meas + K @ (self.kin(q) - self.kin(self.q_e))

    def start(self, t, q, qdot, K):
        P = self.P
        th1, th2 = P.theta_1_0.copy(), P.theta_2_0.copy()
        if self.s["theta0"] == "guess":
            sg, ph = self.s["guess_scale"], self.s["guess_phi"]
            K = sg * np.diag([-1.0, 1.0]) @ np.array([[math.cos(ph), math.sin(ph)], [-math.sin(ph), math.cos(ph)]])
        res = theta_from_k(K) if K is not None else None
        if res is not None:
            th1, th2 = res[0], res[1]
            if not self.sgn_given:
                P.sgn_d = res[2]
        y = self.image(q, th1, th2)
        y_cd0, yd0 = P.y_cd0.copy(), P.ydot_cd0.copy()
        if self.s["reference_blend"] > 0:
            y_cd0, yd0 = y.copy(), np.zeros(2)
        self.r0, self.t_s = y.copy(), t
        # docs/architecture.md "Initialize", steady-state filters, at the image point y
        self.x = dict(a_hat=P.a_hat0.copy(), theta_1=th1, theta_2=th2, y_cd=y_cd0, ydot_cd=yd0,
                      zeta_y=y / P.l0, zeta_v=np.zeros(2), omega_f=P.lc * (y_cd0 - y),
                      x_r=R.jacobian(q, P.l1, P.l2) @ qdot)
        self.phase = "run"

    def r_b(self, t):
        """(RC10)-(RC11)."""
        r = np.array(self.P.r(t))
        Tb = self.s["reference_blend"]
        if Tb <= 0:
            return r
        sv = (t - self.t_s) / Tb
        b = 0.0 if sv <= 0 else 1.0 if sv >= 1 else sv**3 * (10 - 15 * sv + 6 * sv * sv)
        return r if b == 1.0 else self.r0 + b * (r - self.r0)

    def ident_torque(self, t, q, qdot):
        """(RC12)-(RC13)."""
        P, T, A = self.P, self.s["identify_duration"], self.s["identify_amplitude"]
        w = 2 * math.pi / T
        p = w * (t - self.t0)
        qd = self.q0 + A * np.array([(1 - math.cos(p)) / 2, (math.sin(p) - math.sin(2 * p) / 2) / 2])
        qdd = A * w * np.array([math.sin(p) / 2, (math.cos(p) - math.cos(2 * p)) / 2])
        qddd = A * w * w * np.array([math.cos(p) / 2, (-math.sin(p) + 2 * math.sin(2 * p)) / 2])
        qdot_r = qdd - P.lam * (q - qd)
        qddot_r = qddd - P.lam * (qdot - qdd)
        sigma = qdot - qdot_r
        return R.regressor(q, qdot, qdot_r, qddot_r) @ P.a_hat0 - P.K_D * sigma

    def add_sample(self, y, q_e):
        self.samples.append((np.asarray(y, float), self.kin(q_e)))

    def k_identified(self):
        """(RC16)."""
        n = len(self.samples)
        if n < 3:
            return None
        y0, k0 = self.samples[0]
        dy = np.array([y - y0 for y, _ in self.samples])
        dk = np.array([k - k0 for _, k in self.samples])
        Ckk = dk.T @ dk - np.outer(dk.sum(0), dk.sum(0)) / n
        Cyk = dy.T @ dk - np.outer(dy.sum(0), dk.sum(0)) / n
        if abs(np.linalg.det(Ckk)) == 0.0:
            return None
        K = Cyk @ np.linalg.inv(Ckk)
        return K if np.all(np.isfinite(K)) else None

    def step(self, t, q, qdot, frame):
        """frame: None or (y_meas, t_exp or None, q_exp or None). Returns tau or None."""
        P = self.P
        if self.phase == "wait" and frame is None:
            return None  # the supervisor steps the controller from the first frame on (Sec. 2)
        running = self.phase == "run"
        x = self.x
        if running:  # 1. advance, the paper's sampled scheme
            h = t - self.t_prev
            x["y_cd"], x["ydot_cd"] = H.reference_model_advance(x["y_cd"], x["ydot_cd"], self.r_prev, P.lc, h)
            for n in ("a_hat", "x_r", "theta_1", "theta_2"):
                x[n] = x[n] + h * self.f[n]
            for n in ("zeta_y", "zeta_v"):
                x[n] = x[n] + H.filter_gain(P.l0, h) * self.f[n]
            x["omega_f"] = x["omega_f"] + H.filter_gain(P.lc, h) * self.f["omega_f"]
        # 2. history row
        nan = float("nan")
        if running:
            row = [*q, *x["y_cd"], *x["omega_f"], x["theta_2"] @ x["omega_f"]]
        else:
            row = [*q, nan, nan, nan, nan, nan]
        self.hist.push(t, row)
        # 3. the frame: (RC1), (RC2), time-aligned input
        t_e = nan
        if frame is not None:
            y_m, t_exp, q_exp = frame
            L = self.c["latency"]
            t_e = t - L if L is not None else (t_exp if t_exp is not None else t)
            if self.c["exposure_encoders"] and q_exp is not None:
                q_e = np.asarray(q_exp, float)
            else:
                q_e = self.hist.at(t_e)[:2]
            self.y_meas, self.q_e = np.asarray(y_m, float), q_e
            if running and self.c["time_aligned"]:
                rw = self.hist.at(t_e)
                if np.all(np.isfinite(rw[2:7])):
                    self.ad = (self.y_meas - rw[2:4], rw[4:6], rw[6])
                else:
                    self.ad = (np.zeros(2), x["omega_f"].copy(), x["theta_2"] @ x["omega_f"])
        # 4. not running
        if self.phase == "wait":
            if frame is None:
                return None
            if self.s["theta0"] == "identify":
                self.t0, self.q0, self.samples = t, np.asarray(q, float), []
                self.add_sample(self.y_meas, self.q_e)
                self.phase = "identify"
                return self.ident_torque(t, q, qdot)
            self.start(t, q, qdot, None)
        elif self.phase == "identify":
            if frame is not None and t_e >= self.t0:
                self.add_sample(self.y_meas, self.q_e)
            if t - self.t0 < self.s["identify_duration"]:
                return self.ident_torque(t, q, qdot)
            self.start(t, q, qdot, self.k_identified())
        x = self.x
        # 5. the law
        y = self.image(q, x["theta_1"], x["theta_2"])
        r = self.r_b(t)
        e_c = y - x["y_cd"]
        if self.c["time_aligned"]:
            e, psi2a, vf2a = self.ad
        else:
            e, psi2a, vf2a = e_c, x["omega_f"], x["theta_2"] @ x["omega_f"]
        lc, l0 = P.lc, P.l0
        omega = 2 * lc * l0**2 * x["zeta_y"] - (lc**2 + 2 * lc * l0) * y + lc**2 * r
        psi2c = x["omega_f"]
        psi1c = np.array([x["omega_f"][0], x["omega_f"][1], x["theta_2"] @ x["omega_f"]])
        dth2, _ = rate_row(self.g2, P.sgn_d[1], e[1], np.asarray(psi2a, float), self.mu_t, self.h, self.implicit)
        v2 = dth2 @ psi2c + x["theta_2"] @ omega
        dth1, _ = rate_row(self.g1, P.sgn_d[0], e[0], np.array([psi2a[0], psi2a[1], vf2a]), self.mu_t, self.h, self.implicit)
        v1 = dth1 @ psi1c + x["theta_1"] @ np.array([omega[0], omega[1], v2])
        v = np.array([v1, v2]) - 2 * lc * x["zeta_v"]
        tau, dx_r, Y, sigma = H.cascade_motion(P, q, qdot, x["x_r"], x["a_hat"], v)
        # (RC9c)
        gn = P.Gamma / (1.0 + self.mu_a * np.sum(Y * Y))
        G = Y @ np.diag(gn) @ Y.T
        w = np.linalg.solve(np.eye(2) + self.h * G, sigma) if self.implicit else sigma
        da = -gn * (Y.T @ w)
        self.f = dict(a_hat=da, x_r=dx_r, theta_1=dth1, theta_2=dth2, zeta_y=-l0 * x["zeta_y"] + y,
                      zeta_v=-l0 * x["zeta_v"] + v, omega_f=-lc * x["omega_f"] + omega)
        self.t_prev, self.r_prev = t, r
        return tau

    def state_vector(self):
        x = self.x
        return np.concatenate([x[n] for n in ("a_hat", "x_r", "zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2", "y_cd", "ydot_cd")])
