"""Independent reference of the baseline controllers and of the robust modifications of the
paper's laws (numpy/scipy only), for the sampled loop of tests/reference_hybrid.py.

Written from docs/baselines.md and the equations of its sources (Kelly, IEEE T-RA 12(5) 1996,
eq. (9); Chaumette and Hutchinson, IEEE RAM 2006, eq. (3)-(5); Siciliano et al. 2009, Sec. 8.5.2;
Jaegersand, Fuentes and Nelson, ICRA 1997 and Piepmeier, Lipkin and McMurray, IEEE T-RA 20(1) 2004;
Cheah, Liu and Slotine, IEEE TAC 51(6) 2006; Ioannou and Sun, Robust Adaptive Control 1996, Ch. 8;
Narendra and Annaswamy, IEEE TAC 32(2) 1987), not from the Rust code (crates/) nor from the
avservo package. Never imports avservo. The plant, sensors, supervisor, actuator and recording are
those of tests/reference_hybrid.py (its simulate_hybrid, with a controller factory); arm, camera and
regressor helpers come from tests/reference_loop.py.

Everything outside the controller block is reference_hybrid's (its header lists those choices:
schedule, sensors, supervisor, actuator, recording, DOP853 between events at rtol = atol = 1e-12).
For speed simulate() passes it the same arm in scalar arithmetic (fast_plant_rhs) and one_step_ivp,
which takes scipy's DOP853 step over a whole inter-event interval when its error norm passes and
otherwise calls solve_ivp (on these runs bit-identical to solve_ivp: scipy's first step already
covers the 1 ms interval).

Modelling choices shared with the core (docs/baselines.md, "Shared by every baseline"):
- every baseline knows l1, l2 (J(q), Jdot(q, qdot) exact), a nominal model a_nom = initial.a_hat
  (or initial.a_hat_ratio * a) and the believed camera (B1)
  K^_p = (1 + calibration.scale_error) (f/Z) diag(-alpha1, alpha2) R(phi + calibration.phi_error),
  R the rotation of (2) (reference_loop.camera_matrix); calibration.offset_error enters no law
  (image errors only), so it is not read at all;
- desired image trajectory: the reference model (18) started at initial.y_cd, initial.ydot_cd at the
  first step, advanced by its exact ZOH solution with r held at r(t_{k-1}); at a step at t
  yddot_cd = -2 lambda_c ydot_cd - lambda_c^2 (y_cd - r(t)) from the state propagated to t;
  e_c = y_c - y_cd with y_c the newest good frame (held between frames); y_cd recorded at a row
  propagated exactly from the last step (reference_hybrid's recording);
- first step at the first tick with a frame (before it the supervisor's stop torque); adaptive
  states (a_hat, theta_k of adaptive_jacobian) advanced by forward Euler with the previous step's
  derivative, then the law evaluated on the measurements at t; freeze_adaptation holds them over
  the next interval;
- q, qdot the encoder readings; Y(q, qdot, qdot_r, qddot_r) the Sec. 6 regressor
  (Y a = M qddot_r + C(q, qdot) qdot_r + g); the nominal gravity g(q, a_nom) = (a4 s1 + a5 s12, a5 s12);
- kelly (K1)-(K2): tau = J' (S R^)' diag(K_p) (y_cd - y_c) + diag(K_v) (qdot_d - qdot) + g(q, a_nom),
  S = sign diag of (f/Z) diag(-alpha1, alpha2), R^ = R(phi + phi_error),
  qdot_d = (K^_p J)^-1 ydot_cd with feedforward, else 0;
- ibvs (I1)-(I2): qdot_d = (K^_p J)^-1 (ydot_cd - lambda e_c),
  u = (K^_p J)^-1 (yddot_cd - K^_p Jdot qdot) + K_v (qdot_d - qdot), tau = Y(q, qdot, qdot, u) a_nom;
- broyden (B2)-(B3): J^(0) = K^_p J(q) at the first frame, which also sets (y_p, q_p); at a later
  tick with a new frame, dq = q - q_p, dy = y_c - y_p, if |dq| (2-norm) >= min_step:
  J^ += alpha (dy - J^ dq) dq' / (dq' dq), y_p = y_c, q_p = q (else nothing changes); then
  qdot_d = J^-1 (ydot_cd - lambda e_c), u = J^-1 yddot_cd + K_v (qdot_d - qdot),
  tau = Y(q, qdot, qdot, u) a_nom, with lambda, K_v of the ibvs section;
- adaptive_jacobian (A1)-(A5): image velocity at each new frame
  ydot^ = b ydot^ + (1 - b)(y_c - y_prev)/(t - t_prev), b = exp(-2 pi f_c (t - t_prev)) (0 if f_c = 0),
  ydot^ = 0 at the first frame, held between frames; theta_k = (K11, K12, K21, K22) row-major,
  K^_p(0) from (B1); dtheta_k = L_k z w' (= L_k Y_k' z), z = K_v dydot + K_p dy, w = J(q) qdot;
  Jhat = K^_p J, Jhat_dot = dK^_p J + K^_p Jdot with dK^_p the (A5) rate of the same step;
  qdot_r = Jhat^-1 ydot_r, qddot_r = Jhat^-1 (yddot_r - Jhat_dot qdot_r), s = qdot - qdot_r,
  tau = -Jhat' z - K s + Y(q, qdot, qdot_r, qddot_r) a_hat, da_hat = -L_d Y' s;
- robust modifications of the paper (docs/baselines.md Sec. 5), on top of reference_hybrid's
  SampledPaper: (41') dtheta_i = -gamma_i sgn(d_i) dz(e_ci, dead_zone_e) Psi_i - L_theta,i and (10')
  da_hat = -Gamma Y' dz(sigma, dead_zone_sigma) - L_a, dz scalar sign(e) max(|e| - d, 0), vector
  sigma max(0, 1 - d/|sigma|); leakage "sigma": sigma_theta (theta_i - theta_i(0)),
  sigma_a (a_hat - a_hat(0)); "e1": the same times |e_ci| and |sigma| (2-norm of the joint sigma);
  projection: an entry at or beyond a bound whose rate points outward gets rate 0, and after each
  update (forward Euler) the entry is clipped to the box.

Readings of the spec (where it is open):
- the rate (42) uses in v_hat_i is the fully modified one: dead zone, leakage and projection;
- the leakage e1 and the dead zone use the raw e_c (the frame's y_c - y_cd at the visual-servo step)
  and the raw joint sigma; the damping -K_D sigma of (9) is not modified;
- adaptive_jacobian: t and t_prev of the image velocity are the tick times at which the frames
  arrive (the controller sees no exposure time); the image velocity filter is not frozen by
  freeze_adaptation (it is an estimator, not an adaptation law); dK^_p in (A2) is the (A5) rate
  even on a frozen step;
- broyden: J^ is the scheme's adaptive state: after a freeze_adaptation the update at the next tick
  with a frame is skipped (y_p, q_p unchanged);
- sampling.vs_update does not apply to the baselines (their laws run at every tick on the held
  frame; broyden and adaptive_jacobian do their frame-driven updates at ticks with a new frame).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as _dop

import reference_hybrid as H
from reference_loop import (camera_matrix, gravity, jacobian, jacobian_dot, kinematics,
                            mass_matrix, regressor)

KINDS = ("paper", "kelly", "ibvs", "broyden", "adaptive_jacobian")


# ---------------------------------------------------------------- camera beliefs
def believed_camera(cam, cal):
    """(B1): (1 + scale_error) (f/Z) diag(-alpha1, alpha2) R(phi + phi_error)."""
    return (1.0 + float(cal["scale_error"])) * camera_matrix(
        cam["f"], cam["Z"], cam["alpha_1"], cam["alpha_2"], float(cam["phi"]) + float(cal["phi_error"]))


def rotation(phi):
    """R(phi) of (2) (the rotation factor of reference_loop.camera_matrix)."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, s], [-s, c]])


def sign_pattern(cam):
    """S = sign diag of (f/Z) diag(-alpha1, alpha2)."""
    fz = float(cam["f"]) / float(cam["Z"])
    return np.diag([math.copysign(1.0, -fz * cam["alpha_1"]), math.copysign(1.0, fz * cam["alpha_2"])])


def pixel_scale(cam):
    """|f/Z diag(alpha1, alpha2)| (diagonal entries)."""
    fz = abs(float(cam["f"]) / float(cam["Z"]))
    return np.array([fz * cam["alpha_1"], fz * cam["alpha_2"]])


# ---------------------------------------------------------------- the shared stepping
class Baseline:
    """Reference model, first step, forward Euler of the adaptive states; law() per kind.

    x: state dict (None before the first step): y_cd, ydot_cd, a_hat (the nominal model, constant
    unless the kind adapts it) and the kind's states.
    """

    adaptive = ()           # Euler-integrated states (held by freeze_adaptation)
    signals = {}            # recorded signals of the last step besides r, tau (sigma: s of (A3))

    def __init__(self, P, cfg):
        self.P, self.cfg = P, cfg
        cam = cfg["camera"]
        self.K_hat = believed_camera(cam, cfg["calibration"])
        self.a_nom = np.asarray(P.a_hat0, float).copy()   # the nominal model (recorded as a_hat)
        self.x = None
        self.t = None
        self.f = None
        self.r_prev = None
        self.freeze_next = False
        self.last = {}

    def freeze_adaptation(self):
        self.freeze_next = True

    def step(self, t, q, qdot, y_c, new_frame):
        P = self.P
        frozen, self.freeze_next = self.freeze_next, False
        first = self.x is None
        if first:
            self.x = dict(y_cd=P.y_cd0.copy(), ydot_cd=P.ydot_cd0.copy(), a_hat=self.a_nom.copy())
            self.initialize(t, q, qdot, y_c)
        else:
            h = t - self.t
            x = self.x
            x["y_cd"], x["ydot_cd"] = H.reference_model_advance(x["y_cd"], x["ydot_cd"],
                                                                self.r_prev, P.lc, h)
            if not frozen:
                for n in self.adaptive:
                    x[n] = x[n] + h * self.f[n]
        x = self.x
        r = np.array(P.r(t))
        ydd_cd = -2 * P.lc * x["ydot_cd"] - P.lc**2 * (x["y_cd"] - r)
        tau, f = self.law(t, q, qdot, y_c, new_frame, first, frozen, r, x["y_cd"], x["ydot_cd"],
                          ydd_cd)
        self.f, self.t, self.r_prev = f, t, r
        self.last = dict(r=r, tau=tau, **self.signals)
        return tau

    def y_cd_at(self, t):
        if self.x is None:
            return self.P.y_cd0.copy()
        return H.reference_model_advance(self.x["y_cd"], self.x["ydot_cd"], self.r_prev,
                                         self.P.lc, t - self.t)[0]

    def initialize(self, t, q, qdot, y_c):
        pass

    def law(self, t, q, qdot, y_c, new_frame, first, frozen, r, y_cd, ydot_cd, ydd_cd):
        raise NotImplementedError


class Kelly(Baseline):
    """(K1)-(K2)."""

    def __init__(self, P, cfg, image_sign=1.0):
        super().__init__(P, cfg)
        k, cam = cfg["kelly"], cfg["camera"]
        self.Kp, self.Kv = np.asarray(k["K_p"], float), np.asarray(k["K_v"], float)
        self.ff = bool(k["feedforward"])
        self.SR = sign_pattern(cam) @ rotation(float(cam["phi"]) + float(cfg["calibration"]["phi_error"]))
        self.image_sign = image_sign     # -1: the image term flipped (a test of the Lyapunov test)

    def law(self, t, q, qdot, y_c, new_frame, first, frozen, r, y_cd, ydot_cd, ydd_cd):
        P = self.P
        J = jacobian(q, P.l1, P.l2)
        qd_d = np.linalg.solve(self.K_hat @ J, ydot_cd) if self.ff else np.zeros(2)
        tau = (self.image_sign * (J.T @ (self.SR.T @ (self.Kp * (y_cd - y_c))))
               + self.Kv * (qd_d - qdot) + gravity(q, self.a_nom))
        return tau, {}


class Ibvs(Baseline):
    """(I1)-(I2)."""

    def __init__(self, P, cfg):
        super().__init__(P, cfg)
        self.lam = float(cfg["ibvs"]["lambda_"])
        self.Kv = np.asarray(cfg["ibvs"]["K_v"], float)

    def law(self, t, q, qdot, y_c, new_frame, first, frozen, r, y_cd, ydot_cd, ydd_cd):
        P = self.P
        J, Jd = jacobian(q, P.l1, P.l2), jacobian_dot(q, qdot, P.l1, P.l2)
        A = self.K_hat @ J
        e_c = y_c - y_cd
        qd_d = np.linalg.solve(A, ydot_cd - self.lam * e_c)
        u = np.linalg.solve(A, ydd_cd - self.K_hat @ (Jd @ qdot)) + self.Kv * (qd_d - qdot)
        return regressor(q, qdot, qdot, u) @ self.a_nom, {}


class Broyden(Baseline):
    """(B2)-(B3). States J_hat (2x2), y_p, q_p; n_updates counts the accepted updates."""

    def __init__(self, P, cfg):
        super().__init__(P, cfg)
        self.lam = float(cfg["ibvs"]["lambda_"])
        self.Kv = np.asarray(cfg["ibvs"]["K_v"], float)
        self.alpha = float(cfg["broyden"]["alpha"])
        self.min_step = float(cfg["broyden"]["min_step"])
        self.n_updates = 0

    def initialize(self, t, q, qdot, y_c):
        P = self.P
        self.x.update(J_hat=self.K_hat @ jacobian(q, P.l1, P.l2), y_p=np.array(y_c, float),
                      q_p=np.array(q, float))

    def law(self, t, q, qdot, y_c, new_frame, first, frozen, r, y_cd, ydot_cd, ydd_cd):
        x = self.x
        if new_frame and not first and not frozen:
            dq, dy = q - x["q_p"], y_c - x["y_p"]
            n2 = float(dq @ dq)
            if math.sqrt(n2) >= self.min_step:
                Jh = x["J_hat"]
                x["J_hat"] = Jh + self.alpha * np.outer(dy - Jh @ dq, dq) / n2
                x["y_p"], x["q_p"] = np.array(y_c, float), np.array(q, float)
                self.n_updates += 1
        Jh = x["J_hat"]
        e_c = y_c - y_cd
        qd_d = np.linalg.solve(Jh, ydot_cd - self.lam * e_c)
        u = np.linalg.solve(Jh, ydd_cd) + self.Kv * (qd_d - qdot)
        return regressor(q, qdot, qdot, u) @ self.a_nom, {}


class AdaptiveJacobian(Baseline):
    """(A1)-(A5). States a_hat (5), theta_k (4, row-major K^_p), ydot_hat, y_prev, t_prev."""

    adaptive = ("a_hat", "theta_k")

    def __init__(self, P, cfg):
        super().__init__(P, cfg)
        aj = cfg["adaptive_jacobian"]
        self.alpha = float(aj["alpha"])
        self.Kp, self.Kv = np.asarray(aj["K_p"], float), np.asarray(aj["K_v"], float)
        self.K = np.asarray(aj["K"], float)
        self.L_k, self.L_d = float(aj["L_k"]), np.asarray(aj["L_d"], float)
        self.fc = float(aj["velocity_cutoff"])

    def initialize(self, t, q, qdot, y_c):
        self.x.update(a_hat=self.a_nom.copy(), theta_k=self.K_hat.ravel().copy(),
                      ydot_hat=np.zeros(2), y_prev=np.array(y_c, float), t_prev=t)

    def law(self, t, q, qdot, y_c, new_frame, first, frozen, r, y_cd, ydot_cd, ydd_cd):
        P, x = self.P, self.x
        if new_frame and not first:
            dt = t - x["t_prev"]
            b = math.exp(-2 * math.pi * self.fc * dt) if self.fc > 0 else 0.0
            x["ydot_hat"] = b * x["ydot_hat"] + (1 - b) * (y_c - x["y_prev"]) / dt
            x["y_prev"], x["t_prev"] = np.array(y_c, float), t
        J, Jd = jacobian(q, P.l1, P.l2), jacobian_dot(q, qdot, P.l1, P.l2)
        Kh = x["theta_k"].reshape(2, 2)
        dy = y_c - y_cd                                          # (A1)
        dyd = x["ydot_hat"] - ydot_cd
        yr_d = ydot_cd - self.alpha * dy
        yr_dd = ydd_cd - self.alpha * dyd
        z = self.Kv * dyd + self.Kp * dy
        w = J @ qdot
        dK = self.L_k * np.outer(z, w)                           # (A5), Y_k' z = z w' row-major
        Jh = Kh @ J                                              # (A2)
        Jh_dot = dK @ J + Kh @ Jd
        qr_d = np.linalg.solve(Jh, yr_d)
        qr_dd = np.linalg.solve(Jh, yr_dd - Jh_dot @ qr_d)
        s = qdot - qr_d                                          # (A3)
        Y = regressor(q, qdot, qr_d, qr_dd)
        tau = -Jh.T @ z - self.K * s + Y @ x["a_hat"]            # (A4)
        self.signals = dict(sigma=s)
        return tau, dict(a_hat=-self.L_d * (Y.T @ s), theta_k=dK.ravel())


# ---------------------------------------------------------------- robust paper
def dead_zone(e, d):
    """Scalar dz(e, d) = sign(e) max(|e| - d, 0)."""
    return math.copysign(max(abs(e) - d, 0.0), e) if d > 0 else float(e)


def dead_zone_vec(s, d):
    """Vector dz: s max(0, 1 - d/|s|)."""
    if d <= 0:
        return np.array(s, float)
    n = float(np.linalg.norm(s))
    return s * max(0.0, 1.0 - d / n) if n > 0 else np.zeros_like(s)


def project_rate(x, f, lo, hi):
    """Rate 0 for an entry at or beyond a bound whose rate points outward."""
    if lo is None:
        return f
    f = np.array(f, float)
    f[((x >= hi) & (f > 0)) | ((x <= lo) & (f < 0))] = 0.0
    return f


ROBUST_OFF = dict(leakage="none", sigma_theta=0.0, sigma_a=0.0, dead_zone_e=0.0,
                  dead_zone_sigma=0.0, theta_min=None, theta_max=None, a_min=None, a_max=None)


def _box(rb, lo, hi):
    if rb.get(lo) is None:
        return None, None
    return np.asarray(rb[lo], float), np.asarray(rb[hi], float)


class RobustPaper(H.SampledPaper):
    """The paper's SampledPaper with (41'), (10'), leakage, dead zones and projection."""

    def __init__(self, P, cfg, on_frame_freeze="any"):
        super().__init__(P, on_frame=cfg["sampling"]["vs_update"] == "on_frame",
                         on_frame_freeze=on_frame_freeze)
        rb = {**ROBUST_OFF, **(cfg.get("robust") or {})}
        self.leak = rb["leakage"]
        self.s_th, self.s_a = float(rb["sigma_theta"]), float(rb["sigma_a"])
        self.dz_e, self.dz_s = float(rb["dead_zone_e"]), float(rb["dead_zone_sigma"])
        self.th_lo, self.th_hi = _box(rb, "theta_min", "theta_max")
        self.a_lo, self.a_hi = _box(rb, "a_min", "a_max")
        self.th0 = (np.asarray(P.theta_1_0, float), np.asarray(P.theta_2_0, float))
        self.a0 = np.asarray(P.a_hat0, float)

    def _theta_rate(self, i, theta, e, psi):
        """(41') for theta_i (i = 0, 1), with leakage and projection."""
        P = self.P
        f = -P.gamma[i] * P.sgn_d[i] * dead_zone(e, self.dz_e) * psi
        if self.leak == "sigma":
            f = f - self.s_th * (theta - self.th0[i])
        elif self.leak == "e1":
            f = f - self.s_th * abs(e) * (theta - self.th0[i])
        if self.th_lo is not None:
            sl = slice(0, 3) if i == 0 else slice(3, 5)
            f = project_rate(theta, f, self.th_lo[sl], self.th_hi[sl])
        return f

    def visual_servo(self, P, zeta_y, zeta_v, omega_f, theta_1, theta_2, y_c, y_cd, r):
        """Table 1, (24), (28), (39)-(43) (docs/choices.md step 3) with (41')."""
        lc, l0 = P.lc, P.l0
        e_c = y_c - y_cd
        omega = 2 * lc * l0**2 * zeta_y - (lc**2 + 2 * lc * l0) * y_c + lc**2 * r   # (24)
        psi_2 = omega_f
        psi_1 = np.array([omega_f[0], omega_f[1], theta_2 @ psi_2])             # (39)
        dtheta_2 = self._theta_rate(1, theta_2, e_c[1], psi_2)
        v_hat_2 = dtheta_2 @ psi_2 + theta_2 @ omega                              # (42)
        Omega_1 = np.array([omega[0], omega[1], v_hat_2])                        # (43)
        dtheta_1 = self._theta_rate(0, theta_1, e_c[0], psi_1)
        v_hat_1 = dtheta_1 @ psi_1 + theta_1 @ Omega_1
        v = np.array([v_hat_1, v_hat_2]) - 2 * lc * zeta_v                        # (28)
        return v, dict(zeta_y=-l0 * zeta_y + y_c, zeta_v=-l0 * zeta_v + v,
                       omega_f=-lc * omega_f + omega, theta_1=dtheta_1, theta_2=dtheta_2)

    def cascade_slotine_li(self, P, q, qdot, x_r, a_hat, v):
        """Cascade (joint-space form) and Slotine-Li (9) with (10')."""
        tau, dx_r, Y, sigma = H.cascade_motion(P, q, qdot, x_r, a_hat, v)
        da = -P.Gamma * (Y.T @ dead_zone_vec(sigma, self.dz_s))                  # (10')
        if self.leak == "sigma":
            da = da - self.s_a * (a_hat - self.a0)
        elif self.leak == "e1":
            da = da - self.s_a * float(np.linalg.norm(sigma)) * (a_hat - self.a0)
        da = project_rate(a_hat, da, self.a_lo, self.a_hi)
        return tau, dx_r, da

    def _advance(self, names, f, h, frozen, h_theta=None):
        super()._advance(names, f, h, frozen, h_theta)
        x = self.x
        if self.th_lo is not None:
            x["theta_1"] = np.clip(x["theta_1"], self.th_lo[:3], self.th_hi[:3])
            x["theta_2"] = np.clip(x["theta_2"], self.th_lo[3:], self.th_hi[3:])
        if self.a_lo is not None:
            x["a_hat"] = np.clip(x["a_hat"], self.a_lo, self.a_hi)


# ---------------------------------------------------------------- plant (same arm, scalar form)
def fast_plant_rhs(P):
    """The arm (3) of reference_hybrid.plant_rhs, M, C, g of Sec. 6, in scalar arithmetic (speed)."""
    a1, a2, a3, a4, a5 = (float(v) for v in P.a)
    sin, cos = math.sin, math.cos

    def f(t, x, tau):
        q1, q2, qd1, qd2 = x.tolist()
        t1, t2 = float(tau[0]), float(tau[1])
        s1, s2, c2, s12 = sin(q1), sin(q2), cos(q2), sin(q1 + q2)
        M11, M12 = a1 + 2 * a2 * c2, a3 + a2 * c2
        h = a2 * s2
        b1 = t1 + h * qd2 * qd1 + h * (qd1 + qd2) * qd2 - a4 * s1 - a5 * s12   # tau - C qd - g
        b2 = t2 - h * qd1 * qd1 - a5 * s12
        det = M11 * a3 - M12 * M12
        return np.array([qd1, qd2, (a3 * b1 - M12 * b2) / det, (-M12 * b1 + M11 * b2) / det])
    return f


_N = _dop.N_STAGES
_A, _B, _C = _dop.A[:_N, :_N], _dop.B, _dop.C[:_N]
_E3, _E5 = _dop.E3, _dop.E5


class _OneStep:
    success, message, sol = True, "one DOP853 step", None

    def __init__(self, y):
        self.y = y[:, None]


def one_step_ivp(fun, t_span, y0, method="DOP853", rtol=1e-12, atol=1e-12, args=(),
                 dense_output=False):
    """solve_ivp(DOP853) between two events, fast: one DOP853 step over the whole interval
    (scipy's tableau and error norm), accepted if its error norm is < 1 at rtol, atol; otherwise,
    or when dense output is asked for, scipy's solve_ivp itself. (With the 1 ms intervals of these
    runs scipy takes exactly that one step: its first step already covers the interval.)"""
    if dense_output or method != "DOP853":
        return solve_ivp(fun, t_span, y0, method=method, rtol=rtol, atol=atol, args=args,
                         dense_output=dense_output)
    t, h = t_span[0], t_span[1] - t_span[0]
    y = np.asarray(y0, float)
    K = np.empty((_N + 1, y.size))
    K[0] = fun(t, y, *args)
    for s in range(1, _N):
        K[s] = fun(t + _C[s] * h, y + (K[:s].T @ _A[s, :s]) * h, *args)
    y_new = y + h * (K[:-1].T @ _B)
    K[-1] = fun(t + h, y_new, *args)
    scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
    e5, e3 = (K.T @ _E5) / scale, (K.T @ _E3) / scale
    n5, n3 = float(e5 @ e5), float(e3 @ e3)
    err = 0.0 if n5 == 0 and n3 == 0 else abs(h) * n5 / math.sqrt((n5 + 0.01 * n3) * y.size)
    if err < 1.0:
        return _OneStep(y_new)
    return solve_ivp(fun, t_span, y0, method=method, rtol=rtol, atol=atol, args=args)


# ---------------------------------------------------------------- entry points
def controller_factory(kind=None, **kw):
    """(P, cfg) -> the controller of cfg["controller"]["kind"] (or kind)."""
    def make(P, cfg):
        k = kind or cfg.get("controller", {}).get("kind", "paper")
        if k == "paper":
            return RobustPaper(P, cfg, **kw)
        return {"kelly": Kelly, "ibvs": Ibvs, "broyden": Broyden,
                "adaptive_jacobian": AdaptiveJacobian}[k](P, cfg, **kw)
    return make


def simulate(cfg, t_out=None, rtol=1e-12, atol=1e-12, kind=None, keep_controller=False, fast=True,
             **kw):
    """reference_hybrid.simulate_hybrid with the controller of cfg (model_dump() form).
    fast: the plant in scalar form and one_step_ivp (False: scipy's solve_ivp at every event)."""
    made = []
    fac = controller_factory(kind, **kw)

    def factory(P, c):
        made.append(fac(P, c))
        return made[-1]

    out = H.simulate_hybrid(cfg, t_out=t_out, rtol=rtol, atol=atol, controller=factory,
                            plant=fast_plant_rhs, ivp=one_step_ivp if fast else None)
    out["n_updates"] = getattr(made[0], "n_updates", None)     # broyden: accepted updates
    if keep_controller:
        out["controller"] = made[0]
    return out


def kelly_lyapunov(cfg, q, qdot, e_c):
    """(K3) along a run: 1/2 qdot' M(q) qdot + 1/2 e' K_p^kelly |f/Z diag(alpha)|^-1 e (true M)."""
    P = H.Params(cfg)
    w = np.asarray(cfg["kelly"]["K_p"], float) / pixel_scale(cfg["camera"])
    q, qdot, e_c = (np.asarray(v, float) for v in (q, qdot, e_c))
    kin = np.array([qd @ mass_matrix(qq, P.a) @ qd for qq, qd in zip(q, qdot)])
    return 0.5 * kin + 0.5 * np.sum(w * e_c * e_c, axis=1)


__all__ = ["Kelly", "Ibvs", "Broyden", "AdaptiveJacobian", "RobustPaper", "simulate",
           "controller_factory", "believed_camera", "kelly_lyapunov", "fast_plant_rhs",
           "dead_zone", "dead_zone_vec", "project_rate", "kinematics"]
