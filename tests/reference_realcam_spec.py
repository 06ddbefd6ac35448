"""Independent reference of the real-camera variant's controller (issue 17), numpy only.

Written from docs/real-camera.md ((RC1)-(RC17)), docs/architecture.md ("The sampling model",
"The paper's controller, sampled"), docs/choices.md and the paper; NOT from the Rust sources
(crates/) and NOT from tests/reference_realcam.py. Never imports avservo. Reuses the independent
helpers of tests/reference_hybrid.py (Params, exact ZOH pieces, cascade and Slotine-Li) and
tests/reference_loop.py (arm, kinematics, SDU of Sec. 5.1).

Entry points: RealCamController (one controller step per call, the supervisor's held frame given)
and Supervised (the supervisor and actuator of docs/architecture.md around it, one call per tick,
with the signature of avservo.Controller.step).

Modelling choices (where the spec is silent or open; each is my reading):
 C1  SDU of K_p_hat (RC14): docs/choices.md, which real-camera.md cites, does not define the SDU
     factorization; I use the paper's (Sec. 5.1) as tests/reference_loop.sdu writes it:
     K = L D0 U0 (LDU), D = sgn(D0), U = D L^-T D U0, so u = U[0,1] = K12/K11 - d1 d2 K21/K11.
     "No SDU factorization" = reference_loop.sgn_d's ValueError (a leading minor ~0, relative
     1e-12) or a non-finite / singular K_p_hat.
 C2  The history row appended at the start step (RC17 step 2, before the start in step 4) has
     NaN y_cd, omega_f, v_hat_f2: the controller is not running yet when it is appended.
 C3  A frame "carries" t_exp / q_exp when they are given and finite; otherwise RC1 / RC2 fall
     through to their next case.
 C4  The time-aligned fallback (non-finite history values) is computed at the frame step and held
     with the rest of the adaptation input until the next frame (omega_f and theta_2' omega_f of
     the state at that step, not re-read at later ticks).
 C5  (RC13) damping is the joint K_D sigma also with control.motion = "cartesian"; a_hat(0) is the
     config's initial a_hat.
 C6  (RC16) "C_kk singular": det C_kk == 0 or a non-finite inverse; no rank tolerance.
 C7  (RC15) with a non-finite guess_scale there is no K_p_hat (theta(0) = initial.theta_*).
 C8  (RC9a) normalization uses |Psi_i|^2 of the adaptation input's regressor (the one the error
     multiplies), and rho_i the same vector; Psi_ic of (42) is the current state's.
 C9  With vs_update = "on_frame", theta is advanced over the time since the previous visual-servo
     step with the derivative of that step (as the paper's sampled scheme), (RC9a) with
     h_theta = 1 / vision.rate; the frozen flag: "any tick since the previous VS step clipped".
 C10 warning rho (adaptation_stiff): per step max(rho_1, rho_2 of the latest visual-servo
     evaluation, rho_a of this step); with "on_frame" rho_a is maxed since the last frame step.
     Logged after the controller's step (value rho), re-armed when rho < warn_ratio / 2.
 C11 The identification's frame sample uses the frame's q_e by (RC2) (q_exp, or the history).
 C12 r_b = r(t) exactly when beta = 1 (as RC11 says); beta evaluated with s = (t - t_s) / T_b.
"""
from __future__ import annotations

import math

import numpy as np

import reference_hybrid as H
from reference_loop import jacobian, kinematics, regressor, sdu

HISTORY_ROWS = 1024
NAN2 = np.full(2, np.nan)


def beta(s):
    """(RC10) quintic blend."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def A_of_theta(theta_1, theta_2):
    """(RC3)."""
    t11, t12, t13 = theta_1
    t21, t22 = theta_2
    return np.array([[t11 + t13 * t21, t12 + t13 * t22], [t21, t22]])


def K_hat_of_theta(theta_1, theta_2):
    """(RC4): A(theta)^-1, None when det A = 0 or not finite."""
    A = A_of_theta(theta_1, theta_2)
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    if not np.isfinite(A).all() or det == 0.0 or not math.isfinite(det):
        return None
    Ki = np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / det
    return Ki if np.isfinite(Ki).all() else None


def K_hat_guess(phi_g, s_g):
    """(RC15)."""
    if not (math.isfinite(s_g) and math.isfinite(phi_g)):
        return None
    c, s = math.cos(phi_g), math.sin(phi_g)
    return s_g * np.array([[-1.0, 0.0], [0.0, 1.0]]) @ np.array([[c, s], [-s, c]])


def K_hat_identified(samples):
    """(RC16) from [(y_meas, k(q_e)), ...]; None with n < 3, C_kk singular or non-finite."""
    n = len(samples)
    if n < 3:
        return None
    y0, k0 = samples[0]
    dy = np.array([y - y0 for y, _ in samples])
    dk = np.array([k - k0 for _, k in samples])
    sk, sy = dk.sum(axis=0), dy.sum(axis=0)
    C_kk = dk.T @ dk - np.outer(sk, sk) / n
    C_yk = dy.T @ dk - np.outer(sy, sk) / n
    det = C_kk[0, 0] * C_kk[1, 1] - C_kk[0, 1] * C_kk[1, 0]
    if not math.isfinite(det) or det == 0.0:
        return None
    K = C_yk @ np.linalg.inv(C_kk)
    return K if np.isfinite(K).all() else None


def theta_from_K_hat(K):
    """(RC14): (theta_1, theta_2, sgn_d) or None without an SDU factorization."""
    if K is None or not np.isfinite(K).all():
        return None
    try:
        _, D, U = sdu(K)
        Ki = np.linalg.inv(K)
    except (ValueError, np.linalg.LinAlgError, ZeroDivisionError):
        return None
    u = float(U[0, 1])
    th2 = Ki[1].copy()
    th1 = np.array([Ki[0, 0] + u * Ki[1, 0], Ki[0, 1] + u * Ki[1, 1], -u])
    if not (np.isfinite(th1).all() and np.isfinite(th2).all()):
        return None
    return th1, th2, np.diag(D).astype(float).copy()


def identification_desired(t, t0, q0, T, A):
    """(RC12): q_d, qdot_d, qddot_d."""
    w = 2.0 * math.pi / T
    phi = w * (t - t0)
    s1, c1, s2, c2 = math.sin(phi), math.cos(phi), math.sin(2 * phi), math.cos(2 * phi)
    q_d = q0 + A * np.array([(1.0 - c1) / 2.0, (s1 - s2 / 2.0) / 2.0])
    qd_d = A * w * np.array([s1 / 2.0, (c1 - c2) / 2.0])
    qdd_d = A * w * w * np.array([c1 / 2.0, (-s1 + 2.0 * s2) / 2.0])
    return q_d, qd_d, qdd_d


def rc9a(e_i, psi, g, sgn, mu, h, implicit):
    """(RC9a): (dtheta_i, rho_i) for one row."""
    n = 1.0 + mu * float(psi @ psi)
    g_n = g / n
    rho = h * float(psi @ (g_n * psi))
    c = 1.0 / (1.0 + rho) if implicit else 1.0
    return -sgn * e_i * c * g_n * psi, rho


def rc9c(Y, sigma, g, mu, h, implicit):
    """(RC9c): (da_hat, rho_a)."""
    n = 1.0 + mu * float(np.sum(Y * Y))
    g_n = g / n
    G = Y @ np.diag(g_n) @ Y.T
    rho = h * float(np.max(np.linalg.eigvalsh(0.5 * (G + G.T))))
    w = np.linalg.solve(np.eye(2) + h * G, sigma) if implicit else sigma
    return -g_n * (Y.T @ w), rho


class RCParams(H.Params):
    """H.Params plus the sections compensation, adaptation, start (cfg.model_dump() form)."""

    def __init__(self, cfg):
        super().__init__(cfg)
        comp = cfg.get("compensation") or {}
        ad = cfg.get("adaptation") or {}
        st = cfg.get("start") or {}
        smp = cfg.get("sampling") or {}

        def fnan(x):
            return math.nan if x is None or x in ("nan", "auto") else float(x)
        self.exposure_encoders = bool(comp.get("exposure_encoders", False))
        self.latency = fnan(comp.get("latency"))
        self.predictor = bool(comp.get("predictor", False))
        self.time_aligned = bool(comp.get("time_aligned", False))
        self.implicit = ad.get("discretization", "euler") == "implicit"
        norm = bool(ad.get("normalized", False))
        self.mu_theta = float(ad.get("mu_theta", 0.0) or 0.0) if norm else 0.0
        self.mu_a = float(ad.get("mu_a", 0.0) or 0.0) if norm else 0.0
        g1, g2 = ad.get("gamma_theta_1"), ad.get("gamma_theta_2")
        self.g_theta_1 = np.full(3, self.gamma[0]) if g1 is None else np.asarray(g1, float)
        self.g_theta_2 = np.full(2, self.gamma[1]) if g2 is None else np.asarray(g2, float)
        self.warn_ratio = float(ad.get("warn_ratio", 1.0))
        self.T_b = float(st.get("reference_blend", 0.0) or 0.0)
        self.theta0 = st.get("theta0", "config")
        self.guess_phi = float(st.get("guess_phi", 0.0) or 0.0)
        self.guess_scale = fnan(st.get("guess_scale"))
        self.T_id = float(st.get("identify_duration", 0.5))
        self.A_id = float(st.get("identify_amplitude", 0.05))
        self.sgn_d_given = cfg["control"].get("sgn_d") is not None
        self.on_frame = smp.get("vs_update", "on_frame") == "on_frame"
        self.T_c = 1.0 / float(smp.get("controller_rate", 1000.0))
        self.h_theta = 1.0 / float(cfg["vision"]["rate"]) if self.on_frame else self.T_c
        self.c_zy = 2 * self.lc * self.l0**2
        self.c_y = self.lc**2 + 2 * self.lc * self.l0


class RealCamController:
    """The variant's controller (RC17); step(t, q~, qdot~, frame, new_frame) -> tau.

    frame: the supervisor's held good frame, dict(y=(2,), t_exp=float|None, q_exp=(2,)|None).
    """

    def __init__(self, P):
        self.P = P
        self.mode = "waiting"             # waiting | identify | running
        self.hist = []                    # rows (t, q1, q2, ycd1, ycd2, wf1, wf2, vf2)
        self.x = None                     # the paper's 22 states (dict), None before the start
        self.sgn = P.sgn_d.copy()
        self.t_prev = None
        self.f = None
        self.f_vs = None
        self.t_vs = None
        self.v = None
        self.r_prev = None
        self.freeze_next = False
        self.vs_frozen_any = False
        self.y_meas = self.q_e = None
        self.t_e = None
        self.ain = None                   # adaptation input (e, Psi_2, v_hat_f2)
        self.samples = []
        self.t0 = self.q0 = None
        self.t_s = self.r_0 = None
        self.rho_theta = 0.0
        self.rho_a_max = 0.0
        self.rho = None                   # warning ratio of the last running step
        self.K_hat0 = None

    def freeze_adaptation(self):
        self.freeze_next = True

    # ---- history (RC6)
    def _append(self, t, q):
        if self.mode == "running":
            x = self.x
            row = [t, q[0], q[1], *x["y_cd"], *x["omega_f"], float(x["theta_2"] @ x["omega_f"])]
        else:
            row = [t, q[0], q[1]] + [math.nan] * 5
        self.hist.append(np.array(row, float))
        if len(self.hist) > HISTORY_ROWS:
            self.hist.pop(0)

    def _at(self, t_q, cols):
        rows = self.hist
        if t_q >= rows[-1][0]:
            return rows[-1][cols].copy()
        if t_q < rows[0][0]:
            return rows[0][cols].copy()
        k = max(i for i in range(len(rows)) if rows[i][0] <= t_q)
        a, b = rows[k], rows[k + 1]
        w = (t_q - a[0]) / (b[0] - a[0])
        return a[cols] + w * (b[cols] - a[cols])

    # ---- pieces
    def _predict(self, th1, th2, q):
        """(RC5)."""
        if not self.P.predictor:
            return self.y_meas.copy()
        K = K_hat_of_theta(th1, th2)
        if K is None:
            return self.y_meas.copy()
        P = self.P
        return self.y_meas + K @ (kinematics(q, P.l1, P.l2) - kinematics(self.q_e, P.l1, P.l2))

    def _r_b(self, t):
        """(RC11)."""
        r = np.array(self.P.r(t), float)
        if self.P.T_b <= 0.0:
            return r
        b = beta((t - self.t_s) / self.P.T_b)
        return r if b == 1.0 else self.r_0 + b * (r - self.r_0)

    def _tau_identify(self, t, q, qdot):
        """(RC13)."""
        P = self.P
        q_d, qd_d, qdd_d = identification_desired(t, self.t0, self.q0, P.T_id, P.A_id)
        qdot_r = qd_d - P.lam * (q - q_d)
        qddot_r = qdd_d - P.lam * (qdot - qd_d)
        sigma = qdot - qdot_r
        return regressor(q, qdot, qdot_r, qddot_r) @ P.a_hat0 - P.K_D * sigma

    def _start(self, t, q, qdot):
        P = self.P
        K = None
        if P.theta0 == "guess":
            K = K_hat_guess(P.guess_phi, P.guess_scale)
        elif P.theta0 == "identify":
            K = K_hat_identified(self.samples)
        self.K_hat0 = K
        th1, th2 = P.theta_1_0.copy(), P.theta_2_0.copy()
        got = theta_from_K_hat(K)
        if got is not None:
            th1, th2, sg = got
            if not P.sgn_d_given:
                self.sgn = sg
        y = self._predict(th1, th2, q)
        self.r_0, self.t_s = y.copy(), t
        if P.T_b > 0.0:
            y_cd0, ydot_cd0 = y.copy(), np.zeros(2)
        else:
            y_cd0, ydot_cd0 = P.y_cd0.copy(), P.ydot_cd0.copy()
        x = dict(a_hat=P.a_hat0.copy(), theta_1=th1, theta_2=th2, y_cd=y_cd0, ydot_cd=ydot_cd0)
        if P.filters == "steady_state":
            x.update(zeta_y=y / P.l0, zeta_v=np.zeros(2), omega_f=P.lc * (y_cd0 - y),
                     x_r=jacobian(q, P.l1, P.l2) @ qdot)
        else:
            x.update(zeta_y=np.zeros(2), zeta_v=np.zeros(2), omega_f=np.zeros(2), x_r=np.zeros(2))
        self.x = x
        self.mode = "running"
        if P.time_aligned:
            self.ain = (np.zeros(2), np.zeros(2), 0.0)

    def _advance(self, t, frozen, new_frame):
        P, x, f = self.P, self.x, self.f
        h = t - self.t_prev
        x["y_cd"], x["ydot_cd"] = H.reference_model_advance(x["y_cd"], x["ydot_cd"], self.r_prev,
                                                            P.lc, h)
        if not frozen:
            x["a_hat"] = x["a_hat"] + h * f["a_hat"]
        x["x_r"] = x["x_r"] + h * f["x_r"]
        self.vs_frozen_any |= frozen
        if not P.on_frame:
            hv, fr = h, frozen
        elif new_frame:
            hv, fr = t - self.t_vs, self.vs_frozen_any
        else:
            return
        fv = self.f_vs
        if not fr:
            x["theta_1"] = x["theta_1"] + hv * fv["theta_1"]
            x["theta_2"] = x["theta_2"] + hv * fv["theta_2"]
        x["zeta_y"] = x["zeta_y"] + H.filter_gain(P.l0, hv) * fv["zeta_y"]
        x["zeta_v"] = x["zeta_v"] + H.filter_gain(P.l0, hv) * fv["zeta_v"]
        x["omega_f"] = x["omega_f"] + H.filter_gain(P.lc, hv) * fv["omega_f"]

    def _visual_servo(self, y, r_b, e_c):
        """(RC9b) with (RC9a)."""
        P, x = self.P, self.x
        th1, th2, wf = x["theta_1"], x["theta_2"], x["omega_f"]
        omega = P.c_zy * x["zeta_y"] - P.c_y * y + P.lc**2 * r_b          # (24)
        psi_2c = wf
        psi_1c = np.array([wf[0], wf[1], float(th2 @ wf)])
        if P.time_aligned:
            e, psi2, vf2 = self.ain
        else:
            e, psi2, vf2 = e_c, wf, float(th2 @ wf)
        psi1 = np.array([psi2[0], psi2[1], vf2])
        dth2, rho2 = rc9a(e[1], np.asarray(psi2, float), P.g_theta_2, self.sgn[1], P.mu_theta,
                          P.h_theta, P.implicit)
        vh2 = float(dth2 @ psi_2c + th2 @ omega)
        Omega_1 = np.array([omega[0], omega[1], vh2])
        dth1, rho1 = rc9a(e[0], psi1, P.g_theta_1, self.sgn[0], P.mu_theta, P.h_theta, P.implicit)
        vh1 = float(dth1 @ psi_1c + th1 @ Omega_1)
        v = np.array([vh1, vh2]) - 2 * P.lc * x["zeta_v"]
        self.f_vs = dict(zeta_y=-P.l0 * x["zeta_y"] + y, zeta_v=-P.l0 * x["zeta_v"] + v,
                         omega_f=-P.lc * wf + omega, theta_1=dth1, theta_2=dth2)
        self.rho_theta = max(rho1, rho2)
        return v

    # ---- the step (RC17)
    def step(self, t, q, qdot, frame, new_frame):
        P = self.P
        q, qdot = np.asarray(q, float), np.asarray(qdot, float)
        frozen, self.freeze_next = self.freeze_next, False
        running_before = self.mode == "running"
        # 1. advance
        if running_before:
            self._advance(t, frozen, new_frame)
        # 2. history row
        self._append(t, q)
        # 3. a new frame
        if new_frame:
            t_exp = frame.get("t_exp")
            if math.isfinite(P.latency):
                t_e = t - P.latency
            elif t_exp is not None and math.isfinite(t_exp):
                t_e = float(t_exp)
            else:
                t_e = t
            q_exp = frame.get("q_exp")
            if (P.exposure_encoders and q_exp is not None
                    and np.isfinite(np.asarray(q_exp, float)).all()):
                q_e = np.asarray(q_exp, float).copy()
            else:
                q_e = self._at(t_e, slice(1, 3))
            self.y_meas, self.q_e, self.t_e = np.asarray(frame["y"], float).copy(), q_e, t_e
            if running_before and P.time_aligned:
                vals = self._at(t_e, slice(3, 8))
                if np.isfinite(vals).all():
                    self.ain = (self.y_meas - vals[0:2], vals[2:4].copy(), float(vals[4]))
                else:
                    x = self.x
                    self.ain = (np.zeros(2), x["omega_f"].copy(),
                                float(x["theta_2"] @ x["omega_f"]))
        # 4. not running
        start_step = False
        if not running_before:
            if self.mode == "waiting":
                if P.theta0 == "identify":
                    self.mode = "identify"
                    self.t0, self.q0 = t, q.copy()
                    self.samples = [(self.y_meas.copy(), kinematics(self.q_e, P.l1, P.l2))]
                    if t - self.t0 < P.T_id:
                        return self._tau_identify(t, q, qdot)
                start_step = True
            else:  # identify
                if new_frame and self.t_e >= self.t0:
                    self.samples.append((self.y_meas.copy(), kinematics(self.q_e, P.l1, P.l2)))
                if t - self.t0 < P.T_id:
                    return self._tau_identify(t, q, qdot)
                start_step = True
            self._start(t, q, qdot)
        # 5. the law
        x = self.x
        y = self._predict(x["theta_1"], x["theta_2"], q)
        r_b = self._r_b(t)
        e_c = y - x["y_cd"]
        if not P.on_frame or new_frame or start_step:
            self.v = self._visual_servo(y, r_b, e_c)
            self.t_vs = t
            self.vs_frozen_any = False
            self.rho_a_max = 0.0
        v = self.v
        tau, dx_r, Y, sigma = H.cascade_motion(P, q, qdot, x["x_r"], x["a_hat"], v)
        da_hat, rho_a = rc9c(Y, sigma, P.Gamma, P.mu_a, P.T_c, P.implicit)
        self.rho_a_max = max(self.rho_a_max, rho_a)
        self.rho = max(self.rho_theta, self.rho_a_max)
        self.f = dict(self.f_vs, x_r=dx_r, a_hat=da_hat)
        self.t_prev, self.r_prev = t, r_b
        self.last = dict(y=y, r_b=r_b, v=v, e_c=e_c, sigma=sigma)
        return tau

    @property
    def state(self):
        names = ("a_hat", "x_r", "zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2", "y_cd",
                 "ydot_cd")
        sizes = dict(a_hat=5, theta_1=3)
        if self.x is None:
            return {n: np.full(sizes.get(n, 2), np.nan) for n in names}
        return {n: self.x[n].copy() for n in names}


class Supervised:
    """Supervisor and actuator of docs/architecture.md around RealCamController, per tick.

    tick(t [s], q, qdot, y_c=None, q_exposure=None, t_exposure=None) -> tau, like
    avservo.Controller.step. Events: list of (t, kind, value).
    """

    def __init__(self, cfg):
        self.P = RCParams(cfg)
        self.ctrl = RealCamController(self.P)
        sup, act = cfg["supervisor"], cfg["actuator"]
        self.rate_v = float(cfg["vision"]["rate"])
        self.hold = int(sup["hold_frames"])
        self.sin_min = float(sup["sin_q2_min"])
        self.freeze_on_sat = bool(sup["freeze_on_saturation"])
        self.K_s = np.asarray(sup["stop_damping"], float)
        tm, rm = act.get("tau_max"), act.get("tau_rate_max")
        self.tau_max = None if tm is None else np.broadcast_to(np.asarray(tm, float), (2,))
        self.rate_max = None if rm is None else np.broadcast_to(np.asarray(rm, float), (2,))
        self.events = []
        self.stopped = False
        self.last_q = self.last_qd = None
        self.n_bad = 0
        self.frame = None
        self.t_g = None
        self.m = 0
        self.tau_prev = self.t_prev = None
        self.clipped = False
        self.stiff_pending = False

    def _stop(self, t, cause):
        self.events.append((t, cause, None))
        if not self.stopped:
            self.stopped = True
            self.events.append((t, "safe_stop", None))

    def tick(self, t, q, qdot, y_c=None, q_exposure=None, t_exposure=None):
        q, qdot = np.asarray(q, float), np.asarray(qdot, float)
        if np.isfinite(q).all() and np.isfinite(qdot).all():
            self.last_q, self.last_qd, self.n_bad = q, qdot, 0
        else:
            self.events.append((t, "encoder_invalid", None))
            self.n_bad += 1
            first = self.last_q is None
            q = np.zeros(2) if first else self.last_q
            qdot = np.zeros(2) if first else self.last_qd
            if (self.n_bad > self.hold or first) and not self.stopped:
                self._stop(t, "hold_expired")
        new_frame = False
        if y_c is not None and not np.isfinite(np.asarray(y_c, float)).all():
            self.events.append((t, "frame_invalid", None))
            y_c = None
        if self.t_g is None:
            self.t_g = t
        if y_c is not None:
            self.frame = dict(y=np.asarray(y_c, float),
                              t_exp=None if t_exposure is None else float(t_exposure),
                              q_exp=None if q_exposure is None else np.asarray(q_exposure, float))
            self.t_g, new_frame = t, True
        m = math.floor((t - self.t_g) * self.rate_v + 1e-6)
        if m > self.m and not self.stopped:
            self.events.append((t, "frame_missing", m))
        self.m = m
        if m > self.hold and not self.stopped:
            self._stop(t, "hold_expired")
        if not self.stopped and abs(math.sin(q[1])) < self.sin_min:
            self._stop(t, "singular")
        tau = None
        if not self.stopped and self.frame is not None:
            tau = self.ctrl.step(t, q, qdot, self.frame, new_frame)
            if not np.isfinite(tau).all():
                self._stop(t, "nonfinite_torque")
                tau = None
            elif (self.ctrl.mode == "running" and not self.P.implicit
                  and self.ctrl.rho is not None):
                rho, wr = self.ctrl.rho, self.P.warn_ratio
                if rho >= wr and not self.stiff_pending:
                    self.events.append((t, "adaptation_stiff", rho))
                    self.stiff_pending = True
                elif rho < wr / 2:
                    self.stiff_pending = False
        if tau is None:
            tau = -self.K_s * qdot
        rate_limited = False
        if self.rate_max is not None and self.tau_prev is not None:
            dmax = self.rate_max * (t - self.t_prev)
            lim = np.clip(tau, self.tau_prev - dmax, self.tau_prev + dmax)
            rate_limited = bool((lim != tau).any())
            tau = lim
        clipped = rate_limited
        if self.tau_max is not None:
            clipped = clipped or bool((np.abs(tau) > self.tau_max).any())
            tau = np.clip(tau, -self.tau_max, self.tau_max)
        if clipped != self.clipped:
            self.events.append((t, "saturation_start" if clipped else "saturation_end", None))
        self.clipped = clipped
        if self.freeze_on_sat and clipped:
            self.ctrl.freeze_adaptation()
        if not np.isfinite(tau).all():
            self.events.append((t, "nonfinite_torque", None))
            tau = np.where(np.isfinite(tau), tau, 0.0)
        self.tau_prev, self.t_prev = tau, t
        return tau
