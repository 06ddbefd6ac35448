"""Independent reference of the sampled-data ("hybrid") loop, mode = "sampled" (numpy/scipy only).

Written from docs/architecture.md, section "The sampling model (specification)", docs/choices.md
and the paper (eq. (1)-(49), Table 1); not from the Rust code (crates/) nor from the avservo
package. Never imports avservo. Arm, camera and regressor helpers come from tests/reference_loop.py
(itself written from the paper). simulate_hybrid takes another controller (a factory), plant
right-hand side or between-event integrator as options (tests/reference_baselines.py); the
defaults are the paper's SampledPaper, plant_rhs and scipy's solve_ivp.

Modelling choices shared with the core (from docs/choices.md and the spec):
- plant: arm (3) in joint space, M, C, g of Sec. 6 with gravity; integrated between event times
  with the torque held (ZOH); here scipy solve_ivp DOP853 (the core: its own Dopri5);
- camera (1)-(2): y_c = K_p k(q) + y_c0; y_c0 auto = y_cd(0) - K_p k(q(0)) (initial q);
  sgn(d) from K_p's leading principal minors (d_1 = D1, d_2 = D2/D1) unless control.sgn_d;
- schedule in integer ns that never accumulates: t_k = round(k 1e9 / controller_rate),
  e_j = round(j 1e9 / vision.rate), d_j = e_j + L, L = round(1e9 latency), all <= duration,
  rounding half away from zero; seconds = ns / 1e9; T_c = 1/controller_rate and
  T_v = 1/vision.rate [s] are the nominal periods; order at an instant: exposure, delivery, tick;
- frame at a tick: the newest non-dropped frame delivered since the previous tick;
- camera error: measured = quantize(y_c + noise + outlier), quantize(x) = Q floor(x/Q + 1/2);
  random numbers from ChaCha8 (seed_from_u64(seed), stream 1), six uniforms per exposure
  (u = (next_u64 >> 11) 2^-53), Box-Muller rho = sqrt(-2 ln(1 - u1)); or replayed from a
  recorded `frames` table;
- encoders: q~ = D floor(q/D + 1/2), D = 2 pi / counts; velocity exact, or difference
  w_k = (q~_k - q~_{k-1}) / T_c (q~_{-1} = q~_0) filtered by qdot~_k = b qdot~_{k-1} + (1 - b) w_k,
  b = exp(-2 pi f_c T_c), qdot~_{-1} = 0;
- controller: the continuous law of docs/choices.md steps 2-5 (consistent/literal cascade,
  joint/cartesian Slotine-Li) on the measurements; 22 states advanced by the exact ZOH of each
  state's own equation with the previous step's derivative (integrators x += h f; first-order
  filters x += (1 - e^{-l h})/l f; reference model (18) by its 2x2 exact solution with r held
  at r(t_{k-1})); vs_update "every_tick" (frame held) or "on_frame";
- initialization at the first step with a frame: steady_state filters zeta_y = y~_c/lambda_0,
  zeta_v = 0, omega_f = lambda_c (y_cd(0) - y~_c), x_r = J(q~) qdot~; or "zero";
- supervisor: finite guards (encoders: last finite reading, safe stop "hold_expired" after more
  than hold_frames bad ticks or at a bad first reading), frame hold with
  m = floor((t_k - t_g) 1e-9 vision.rate + 1e-6), safe stop latched (tau = -K_s qdot~,
  controller frozen), |sin q~2| guard, stop torque before the first frame;
- actuator: rate limit |tau - tau_{k-1}| <= R (t_k - t_{k-1}) (none at the first tick), then
  saturation; freeze_on_saturation freezes a_hat, theta_1, theta_2 over the next interval;
- recording: q, qdot from the dense output; controller signals held from the last tick; y_cd
  propagated exactly from the last controller step (r held); e_c = true y_c - y_cd.

Readings of the spec (the last two settled in docs/architecture.md after a first reading of
this reference disagreed with the core; the other readings remain options):
- before the controller's first step y_cd is recorded at initial.y_cd (model at rest), the other
  controller signals (r, v, theta, a_hat, y_c_meas) are NaN and tau is the stop torque;
- after a safe stop, y_cd is propagated from the controller's last step (its state is frozen);
- "clipped" (saturation events, anti-windup) means changed by tau_max or by the rate limit
  (rate_limit_clips=False: by tau_max only);
- vs_update = "on_frame": theta holds at a visual-servo step if any tick since the previous
  visual-servo step was clipped (on_frame_freeze="any"); options: "previous_tick", "vs_step",
  "fraction" (theta moves over the unfrozen part of the interval only);
- no frame_missing events after a latched safe stop.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from reference_loop import (arm_parameters, camera_matrix, coriolis, gravity, jacobian,
                            jacobian_dot, kinematics, make_reference, mass_matrix, regressor,
                            sgn_d)

def sec(t_ns):
    """Schedule ns to seconds (by division, correctly rounded)."""
    return t_ns / 1e9


def round_half_away(x):
    """Round to the nearest integer, halves away from zero."""
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


# ---------------------------------------------------------------- ChaCha8 stream
MASK32 = 0xFFFFFFFF


def _rotl(x, n):
    return ((x << n) | (x >> (32 - n))) & MASK32


def _chacha_block(key_words, counter, stream, double_rounds):
    """One ChaCha block (16 u32): 64-bit counter in words 12-13, 64-bit stream in 14-15."""
    s = [0x61707865, 0x3320646E, 0x79622D32, 0x6B206574, *key_words,
         counter & MASK32, counter >> 32, stream & MASK32, stream >> 32]
    x = list(s)

    def qr(a, b, c, d):
        x[a] = (x[a] + x[b]) & MASK32; x[d] = _rotl(x[d] ^ x[a], 16)
        x[c] = (x[c] + x[d]) & MASK32; x[b] = _rotl(x[b] ^ x[c], 12)
        x[a] = (x[a] + x[b]) & MASK32; x[d] = _rotl(x[d] ^ x[a], 8)
        x[c] = (x[c] + x[d]) & MASK32; x[b] = _rotl(x[b] ^ x[c], 7)

    for _ in range(double_rounds):
        qr(0, 4, 8, 12); qr(1, 5, 9, 13); qr(2, 6, 10, 14); qr(3, 7, 11, 15)
        qr(0, 5, 10, 15); qr(1, 6, 11, 12); qr(2, 7, 8, 13); qr(3, 4, 9, 14)
    return [(a + b) & MASK32 for a, b in zip(x, s)]


def pcg32_seed(state, n_bytes=32):
    """rand_core's seed_from_u64: PCG32 output words, little endian."""
    MUL, INC = 6364136223846793005, 11634580027462260723
    out = b""
    while len(out) < n_bytes:
        state = (state * MUL + INC) & 0xFFFFFFFFFFFFFFFF
        xs = (((state >> 18) ^ state) >> 27) & MASK32
        rot = state >> 59
        out += (((xs >> rot) | (xs << ((32 - rot) & 31))) & MASK32).to_bytes(4, "little")
    return out[:n_bytes]


class ChaChaRng:
    """ChaCha with 2 * double_rounds rounds, u32 words consumed in block order."""

    def __init__(self, seed_bytes, stream=0, double_rounds=4):
        self.key = [int.from_bytes(seed_bytes[4 * i:4 * i + 4], "little") for i in range(8)]
        self.stream, self.dr = stream, double_rounds
        self.counter, self.buf = 0, []

    @classmethod
    def seed_from_u64(cls, seed, stream=0, double_rounds=4):
        return cls(pcg32_seed(seed), stream, double_rounds)

    def next_u32(self):
        if not self.buf:
            self.buf = _chacha_block(self.key, self.counter, self.stream, self.dr)
            self.counter += 1
        return self.buf.pop(0)

    def next_u64(self):
        lo = self.next_u32()
        return lo | (self.next_u32() << 32)

    def uniform(self):
        return (self.next_u64() >> 11) * 2.0**-53


def box_muller(u1, u2):
    rho = math.sqrt(-2.0 * math.log(1.0 - u1))
    return rho * math.cos(2 * math.pi * u2), rho * math.sin(2 * math.pi * u2)


def camera_errors(vision, seed, n):
    """Per-exposure (dropped, noise, outlier) of the spec's camera stream, n exposures."""
    rng = ChaChaRng.seed_from_u64(int(seed), stream=1)
    d, B = float(vision["drop_rate"]), float(vision["burst_length"])
    gilbert = vision["drop_model"] == "gilbert"
    dropped = np.zeros(n, bool)
    noise, outlier = np.zeros((n, 2)), np.zeros((n, 2))
    bad = False
    for j in range(n):
        u = [rng.uniform() for _ in range(6)]
        if gilbert:
            p_bad = (1.0 - 1.0 / B) if bad else d / (B * (1.0 - d))
            bad = u[0] < p_bad
            dropped[j] = bad
        else:
            dropped[j] = u[0] < d
        noise[j] = float(vision["noise_std"]) * np.array(box_muller(u[1], u[2]))
        if u[3] < float(vision["outlier_rate"]):
            outlier[j] = float(vision["outlier_std"]) * np.array(box_muller(u[4], u[5]))
    return dict(dropped=dropped, noise=noise, outlier=outlier)


def quantize(x, Q):
    """Q floor(x/Q + 1/2) per component; Q = 0: identity."""
    if Q == 0:
        return np.array(x, float)
    return Q * np.floor(np.asarray(x, float) / Q + 0.5)


# ---------------------------------------------------------------- exact ZOH pieces
def filter_gain(l, h):
    """x' = -l x + u, u held: x(h) = x + ((1 - e^{-l h}) / l) x'(0)."""
    return (1.0 - math.exp(-l * h)) / l


def reference_model_advance(y, yd, r, lc, h):
    """(18) y'' = lc^2 (r - y) - 2 lc y' over h with r held; z = y - r, E = e^{-lc h}."""
    E = math.exp(-lc * h)
    z = y - r
    return r + E * ((1 + lc * h) * z + h * yd), E * (-lc * lc * h * z + (1 - lc * h) * yd)


# ---------------------------------------------------------------- parameters
class Params:
    """Constants of one config dict (cfg.model_dump() form)."""

    def __init__(self, cfg):
        cam, arm, ctl, ini = cfg["camera"], cfg["arm"], cfg["control"], cfg["initial"]
        self.K = camera_matrix(cam["f"], cam["Z"], cam["alpha_1"], cam["alpha_2"], cam["phi"])
        self.a = arm_parameters(arm["m1"], arm["m2"], arm["l1"], arm["l2"], arm["lc1"],
                                arm["lc2"], arm["I1"], arm["I2"], arm["g"])
        self.l1, self.l2 = float(arm["l1"]), float(arm["l2"])
        self.sgn_d = sgn_d(self.K) if ctl.get("sgn_d") is None else np.asarray(ctl["sgn_d"], float)
        self.K_D = np.asarray(ctl["K_D"], float)
        self.lam = float(ctl["lambda_"])
        self.Gamma = np.asarray(ctl["Gamma"], float)
        self.lc, self.l0 = float(ctl["lambda_c"]), float(ctl["lambda_0"])
        self.gamma = np.array([float(ctl["gamma_1"]), float(ctl["gamma_2"])])
        self.cascade = ctl.get("cascade", "consistent")
        self.motion = ctl.get("motion", "joint")
        self.r = make_reference(cfg["reference"])
        self.q0, self.qdot0 = np.asarray(ini["q"], float), np.asarray(ini["qdot"], float)
        self.y_cd0, self.ydot_cd0 = np.asarray(ini["y_cd"], float), np.asarray(ini["ydot_cd"], float)
        self.theta_1_0, self.theta_2_0 = (np.asarray(ini["theta_1"], float),
                                          np.asarray(ini["theta_2"], float))
        self.a_hat0 = (float(ini.get("a_hat_ratio", 0.9)) * self.a if ini.get("a_hat") is None
                       else np.asarray(ini["a_hat"], float))
        self.filters = ini.get("filters", "zero")
        # y_c0 auto: y_cd(0) - K_p k(q(0)), so the true y_c(0) = y_cd(0)
        self.y_c0 = (self.y_cd0 - self.K @ kinematics(self.q0, self.l1, self.l2)
                     if cam.get("y_c0") is None else np.asarray(cam["y_c0"], float))

    def y_c(self, q):
        """(1): y_c = K_p k(q) + y_c0."""
        return self.K @ kinematics(q, self.l1, self.l2) + self.y_c0


# ---------------------------------------------------------------- the continuous law
def visual_servo(P, zeta_y, zeta_v, omega_f, theta_1, theta_2, y_c, y_cd, r):
    """Table 1, (24), (28), (39)-(43): v and the derivatives of the visual-servo states."""
    lc, l0 = P.lc, P.l0
    e_c = y_c - y_cd
    omega = 2 * lc * l0**2 * zeta_y - (lc**2 + 2 * lc * l0) * y_c + lc**2 * r   # (24)
    psi_2 = omega_f
    v_hat_f2 = theta_2 @ psi_2
    psi_1 = np.array([omega_f[0], omega_f[1], v_hat_f2])                       # (39)
    dtheta_2 = -P.gamma[1] * P.sgn_d[1] * e_c[1] * psi_2                        # (41)
    v_hat_2 = dtheta_2 @ psi_2 + theta_2 @ omega                                # (42)
    Omega_1 = np.array([omega[0], omega[1], v_hat_2])                          # (43)
    dtheta_1 = -P.gamma[0] * P.sgn_d[0] * e_c[0] * psi_1
    v_hat_1 = dtheta_1 @ psi_1 + theta_1 @ Omega_1
    v = np.array([v_hat_1, v_hat_2]) - 2 * lc * zeta_v                          # (28)
    d = dict(zeta_y=-l0 * zeta_y + y_c, zeta_v=-l0 * zeta_v + v,
             omega_f=-lc * omega_f + omega, theta_1=dtheta_1, theta_2=dtheta_2)
    return v, d


def cascade_slotine_li(P, q, qdot, x_r, a_hat, v):
    """Cascade (14)/(16) in joint-space form and Slotine-Li (8)-(10): tau, dx_r, da_hat."""
    tau, dx_r, Y, sigma = cascade_motion(P, q, qdot, x_r, a_hat, v)
    da_hat = -P.Gamma * (Y.T @ sigma)                                           # (10)
    return tau, dx_r, da_hat


def cascade_motion(P, q, qdot, x_r, a_hat, v):
    """Cascade (14)/(16) in joint-space form and Slotine-Li (8)-(9): tau, dx_r, Y, sigma."""
    J = jacobian(q, P.l1, P.l2)
    Jd = jacobian_dot(q, qdot, P.l1, P.l2)
    qdot_r = np.linalg.solve(J, x_r)
    sigma = qdot - qdot_r
    dx_r = v + P.lam * (sigma if P.cascade == "literal" else J @ sigma)
    qddot_r = np.linalg.solve(J, dx_r - Jd @ qdot_r)
    Y = regressor(q, qdot, qdot_r, qddot_r)
    damping = P.K_D * sigma if P.motion == "joint" else J.T @ (P.K_D * (J @ sigma))
    tau = Y @ a_hat - damping                                                   # (9)
    return tau, dx_r, Y, sigma


# ---------------------------------------------------------------- SampledPaper
STATES = ("a_hat", "x_r", "zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2", "y_cd", "ydot_cd")
VS_STATES = ("zeta_y", "zeta_v", "omega_f", "theta_1", "theta_2")


class SampledPaper:
    """The paper's law at the controller's steps, exact ZOH per state.

    visual_servo and cascade_slotine_li are looked up on the instance, so a subclass can replace
    the laws (tests/reference_baselines.py: the robust modifications) and keep the stepping.
    """

    visual_servo = staticmethod(visual_servo)
    cascade_slotine_li = staticmethod(cascade_slotine_li)

    def __init__(self, P, on_frame=False, on_frame_freeze="any"):
        self.P, self.on_frame = P, on_frame
        self.on_frame_freeze = on_frame_freeze
        self.vs_frozen_any = False  # on_frame: some interval since the last VS step was frozen
        self.vs_free_time = 0.0     # on_frame: unfrozen time since the last VS step [s]
        self.vs_frozen_at_step = False  # on_frame: the tick of the last VS step was clipped
        self.vs_step_now = False
        self.x = None              # state dict, None before the first step
        self.t = None              # time of the previous step [s]
        self.f = None              # derivatives of the previous step
        self.r_prev = None         # r(t_{k-1})
        self.freeze_next = False   # set by freeze_adaptation, applies to the next advance
        self.t_vs = None           # on_frame: time of the previous visual-servo step
        self.v = None              # v held (on_frame)
        self.f_vs = None

    def freeze_adaptation(self):
        self.freeze_next = True
        if self.vs_step_now:
            self.vs_frozen_at_step = True

    def _initialize(self, q, qdot, y_c):
        P = self.P
        x = dict(a_hat=P.a_hat0.copy(), theta_1=P.theta_1_0.copy(), theta_2=P.theta_2_0.copy(),
                 y_cd=P.y_cd0.copy(), ydot_cd=P.ydot_cd0.copy())
        if P.filters == "steady_state":
            x.update(zeta_y=y_c / P.l0, zeta_v=np.zeros(2),
                     omega_f=P.lc * (P.y_cd0 - y_c),
                     x_r=jacobian(q, P.l1, P.l2) @ qdot)
        elif P.filters == "zero":
            x.update(zeta_y=np.zeros(2), zeta_v=np.zeros(2), omega_f=np.zeros(2), x_r=np.zeros(2))
        else:
            raise ValueError(f"unknown filters {P.filters!r}")
        self.x = x

    def _advance(self, names, f, h, frozen, h_theta=None):
        P, x = self.P, self.x
        for n in names:
            if n in ("a_hat", "theta_1", "theta_2"):
                if not frozen:
                    hh = h if (h_theta is None or n == "a_hat") else h_theta
                    x[n] = x[n] + hh * f[n]                          # integrators (10), (41)
            elif n == "x_r":
                x[n] = x[n] + h * f[n]                               # (14)/(16)
            elif n in ("zeta_y", "zeta_v"):
                x[n] = x[n] + filter_gain(P.l0, h) * f[n]            # Lambda^-1
            elif n == "omega_f":
                x[n] = x[n] + filter_gain(P.lc, h) * f[n]            # L^-1

    def step(self, t, q, qdot, y_c, new_frame):
        """One step at t [s]; y_c the newest good frame (held). Returns tau."""
        P = self.P
        frozen, self.freeze_next = self.freeze_next, False
        self.vs_step_now = False
        first = self.x is None
        if first:
            self._initialize(q, qdot, y_c)
        else:
            h = t - self.t
            x = self.x
            x["y_cd"], x["ydot_cd"] = reference_model_advance(x["y_cd"], x["ydot_cd"],
                                                              self.r_prev, P.lc, h)
            self._advance(("a_hat", "x_r"), self.f, h, frozen)
            self.vs_frozen_any |= frozen
            self.vs_free_time += 0.0 if frozen else h
            if not self.on_frame:
                self._advance(VS_STATES, self.f, h, frozen)
            elif new_frame:
                # docs/architecture.md: theta holds if any tick since the previous VS step was clipped
                mode, h_vs, h_th = self.on_frame_freeze, t - self.t_vs, None
                fr = {"previous_tick": frozen, "any": self.vs_frozen_any,
                      "vs_step": self.vs_frozen_at_step, "fraction": False}[mode]
                if mode == "fraction":
                    h_th = self.vs_free_time
                self._advance(VS_STATES, self.f_vs, h_vs, fr, h_th)
        x = self.x
        r = np.array(P.r(t))
        if not self.on_frame or first or new_frame:
            v, d_vs = self.visual_servo(P, x["zeta_y"], x["zeta_v"], x["omega_f"], x["theta_1"],
                                   x["theta_2"], y_c, x["y_cd"], r)
            self.v, self.f_vs, self.t_vs = v, d_vs, t
            self.vs_frozen_any, self.vs_free_time = False, 0.0
            self.vs_frozen_at_step, self.vs_step_now = False, True
        v = self.v
        tau, dx_r, da_hat = self.cascade_slotine_li(P, q, qdot, x["x_r"], x["a_hat"], v)
        self.f = dict(self.f_vs, x_r=dx_r, a_hat=da_hat)
        self.t, self.r_prev = t, r
        self.last = dict(r=r, v=v, tau=tau)
        return tau

    def y_cd_at(self, t):
        """Reference model propagated exactly from the last step to t (r held)."""
        if self.x is None:
            return self.P.y_cd0.copy()
        return reference_model_advance(self.x["y_cd"], self.x["ydot_cd"], self.r_prev,
                                       self.P.lc, t - self.t)[0]


# ---------------------------------------------------------------- supervisor + actuator
class Supervised:
    """Supervisor and actuator around SampledPaper, one call per tick."""

    def __init__(self, cfg, ctrl, rate_limit_clips=True):
        sup, act = cfg["supervisor"], cfg["actuator"]
        self.ctrl = ctrl
        self.rate_limit_clips = rate_limit_clips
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
        self.n_bad_enc = 0
        self.frame = None          # last good frame
        self.t_g = None            # tick [ns] at which the last good frame arrived
        self.m = 0
        self.tau_prev = None
        self.t_prev = None         # previous tick [ns]
        self.n_rate_limited = 0    # ticks at which the rate limit acted (diagnostic)
        self.clipped = False
        self.y_c_used = np.full(2, np.nan)

    def _event(self, t_ns, kind):
        self.events.append((sec(t_ns), kind))

    def _stop(self, t_ns, cause):
        if cause:
            self._event(t_ns, cause)
        if not self.stopped:
            self.stopped = True
            self._event(t_ns, "safe_stop")

    def tick(self, t_ns, q, qdot, frame):
        """frame: the newest frame delivered since the previous tick, or None."""
        # 1. encoders
        if np.isfinite(q).all() and np.isfinite(qdot).all():
            self.last_q, self.last_qd, self.n_bad_enc = q, qdot, 0
        else:
            self._event(t_ns, "encoder_invalid")
            self.n_bad_enc += 1
            first = self.last_q is None
            q = np.zeros(2) if first else self.last_q
            qdot = np.zeros(2) if first else self.last_qd
            if (self.n_bad_enc > self.hold or first) and not self.stopped:
                self._stop(t_ns, "hold_expired")
        # 2. frame
        new_frame = False
        if frame is not None and not np.isfinite(frame).all():
            self._event(t_ns, "frame_invalid")
            frame = None
        if self.t_g is None:
            self.t_g = t_ns                      # before the first good frame: the first tick
        if frame is not None:
            self.frame, self.t_g, new_frame = frame, t_ns, True
        m = math.floor((t_ns - self.t_g) * 1e-9 * self.rate_v + 1e-6)
        if m > self.m and not self.stopped:
            self._event(t_ns, "frame_missing")
        self.m = m
        if m > self.hold and not self.stopped:
            self._stop(t_ns, "hold_expired")
        # 3. singularity
        if not self.stopped and abs(math.sin(q[1])) < self.sin_min:
            self._stop(t_ns, "singular")
        # 4. controller
        tau = None
        if not self.stopped and self.frame is not None:
            tau = self.ctrl.step(sec(t_ns), q, qdot, self.frame, new_frame)
            self.y_c_used = self.frame
            if not np.isfinite(tau).all():
                self._stop(t_ns, "nonfinite_torque")
                tau = None
        # 5. safe stop (and before the first frame)
        if tau is None:
            tau = -self.K_s * qdot
        # 6. actuator: rate limit, then saturation
        rate_limited = False
        if self.rate_max is not None and self.tau_prev is not None:
            dmax = self.rate_max * sec(t_ns - self.t_prev)
            limited = np.clip(tau, self.tau_prev - dmax, self.tau_prev + dmax)
            rate_limited = bool((limited != tau).any())
            self.n_rate_limited += rate_limited
            tau = limited
        clipped = rate_limited and self.rate_limit_clips
        if self.tau_max is not None:
            clipped = clipped or bool((np.abs(tau) > self.tau_max).any())
            tau = np.clip(tau, -self.tau_max, self.tau_max)
        if clipped != self.clipped:
            self._event(t_ns, "saturation_start" if clipped else "saturation_end")
        self.clipped = clipped
        # 7. anti-windup
        if self.freeze_on_sat and clipped:
            self.ctrl.freeze_adaptation()
        # 8. finite torque
        if not np.isfinite(tau).all():
            self._event(t_ns, "nonfinite_torque")
            tau = np.where(np.isfinite(tau), tau, 0.0)
        self.tau_prev, self.t_prev = tau, t_ns
        return tau


class Encoders:
    def __init__(self, enc, T_c):
        n = int(enc["counts_per_rev"])
        self.D = 2 * math.pi / n if n > 0 else 0.0
        self.mode = enc["velocity"]
        self.T_c = T_c                      # nominal period [s]
        fc = float(enc["velocity_cutoff"])
        self.b = math.exp(-2 * math.pi * fc * self.T_c) if fc > 0 else 0.0
        self.q_prev = None
        self.qd_prev = np.zeros(2)

    def read(self, q, qdot):
        qt = self.D * np.floor(q / self.D + 0.5) if self.D > 0 else np.array(q, float)
        if self.mode == "exact":
            qdt = np.array(qdot, float)
        elif self.mode == "difference":
            w = (qt - (qt if self.q_prev is None else self.q_prev)) / self.T_c
            qdt = self.b * self.qd_prev + (1 - self.b) * w
            self.q_prev, self.qd_prev = qt, qdt
        else:
            raise ValueError(f"unknown encoder velocity {self.mode!r}")
        return qt, qdt


# ---------------------------------------------------------------- plant
def plant_rhs(P):
    a = P.a

    def f(t, x, tau):
        q, qd = x[:2], x[2:]
        qdd = np.linalg.solve(mass_matrix(q, a), tau - coriolis(q, qd, a) @ qd - gravity(q, a))
        return np.concatenate([qd, qdd])
    return f


# ---------------------------------------------------------------- the loop
def schedule(cfg):
    """Ticks, exposures (lists of ns, <= duration), latency L and duration D [ns]."""
    fc, fv = float(cfg["sampling"]["controller_rate"]), float(cfg["vision"]["rate"])
    L = round_half_away(1e9 * float(cfg["vision"]["latency"]))
    D = round_half_away(1e9 * float(cfg["solver"]["duration"]))

    def times(rate):
        out, k = [], 0
        while True:
            t = round_half_away(k * 1e9 / rate)
            if t > D:
                return out
            out.append(t)
            k += 1
    return times(fc), times(fv), L, D


DEFAULT_SECTIONS = dict(
    sampling=dict(mode="sampled", controller_rate=1000.0, vs_update="on_frame", seed=0),
    vision=dict(rate=60.0, latency=0.0, noise_std=0.0, quantization=0.0, drop_rate=0.0,
                drop_model="bernoulli", burst_length=5.0, outlier_rate=0.0, outlier_std=50.0),
    encoder=dict(counts_per_rev=0, velocity="exact", velocity_cutoff=0.0),
    actuator=dict(tau_max=None, tau_rate_max=None),
    supervisor=dict(hold_frames=10, sin_q2_min=0.05, freeze_on_saturation=False,
                    stop_damping=(50.0, 5.0)))


def with_defaults(cfg, **section_overrides):
    """cfg with the sampled-loop sections filled from DEFAULT_SECTIONS, then updated shallowly."""
    d = {k: dict(v) if isinstance(v, dict) else v for k, v in cfg.items()}
    for name, vals in DEFAULT_SECTIONS.items():
        d[name] = {**vals, **(d.get(name) or {})}
    for name, upd in section_overrides.items():
        d[name] = {**d[name], **upd}
    return d


def simulate_hybrid(cfg, frames=None, t_out=None, rtol=1e-12, atol=1e-12, errors="none",
                    rate_limit_clips=True, on_frame_freeze="any", controller=None, plant=None,
                    ivp=None):
    """Sampled loop of docs/architecture.md.

    cfg: config dict (model_dump() form). frames: recorded per-exposure errors (dropped (n,),
    noise (n,2), outlier (n,2)) to replay; if None, errors="none" gives exact exposures and
    errors="chacha" draws them from the spec's ChaCha8 stream. t_out: output times [s]
    (default: 0, output_dt, ..., duration). rate_limit_clips: a tick at which the rate limit acted
    also counts as clipped (saturation events, anti-windup); the spec is open on this (default:
    only tau_max clips).
    controller: None (the paper's SampledPaper) or a factory (P, cfg) -> controller with the
    interface of SampledPaper (step, freeze_adaptation, y_cd_at, x (None before the first step;
    its a_hat, theta_1, theta_2 are recorded when present), last (r, v, sigma recorded when
    present; SampledPaper records no sigma: NaN)).
    plant: None (plant_rhs) or a factory P -> f(t, x, tau) of the same arm.
    ivp: None (scipy's solve_ivp) or a drop-in replacement with its signature and result fields
    (success, message, y, sol) used between events.
    """
    P = Params(cfg)
    ticks, exposures, L, D = schedule(cfg)
    vis = cfg["vision"]
    Q = float(vis["quantization"])
    n_exp = len(exposures)
    if frames is None:
        if errors == "chacha":
            frames = camera_errors(vis, cfg["sampling"]["seed"], n_exp)
        else:
            frames = dict(dropped=np.zeros(n_exp, bool), noise=np.zeros((n_exp, 2)),
                          outlier=np.zeros((n_exp, 2)))
    dropped = np.asarray(frames["dropped"], bool)
    noise, outl = np.asarray(frames["noise"], float), np.asarray(frames["outlier"], float)
    if len(dropped) < n_exp:
        raise ValueError(f"frames has {len(dropped)} exposures, the schedule {n_exp}")
    if t_out is None:
        dt = float(cfg["solver"]["output_dt"])
        t_out = np.arange(int(round(cfg["solver"]["duration"] / dt)) + 1) * dt
    t_out = np.asarray(t_out, float)
    row_ns = np.array([round_half_away(t * 1e9) for t in t_out])

    # event times: ticks, exposures, deliveries (ns, <= duration)
    exposure_index = {e: j for j, e in enumerate(exposures)}
    tick_set = set(ticks)
    events = sorted(tick_set | set(exposures) | {e + L for e in exposures if e + L <= D})

    if controller is None:
        ctrl = SampledPaper(P, on_frame=cfg["sampling"]["vs_update"] == "on_frame",
                            on_frame_freeze=on_frame_freeze)
    else:
        ctrl = controller(P, cfg)
    sup = Supervised(cfg, ctrl, rate_limit_clips)
    enc = Encoders(cfg["encoder"], 1.0 / float(cfg["sampling"]["controller_rate"]))
    f = plant_rhs(P) if plant is None else plant(P)

    x = np.concatenate([P.q0, P.qdot0])
    tau = np.zeros(2)
    queue = []                       # (d_j [ns], j, measured y_c, dropped)
    newest = None                    # newest frame delivered since the previous tick
    fr_true, fr_meas = np.full((n_exp, 2), np.nan), np.full((n_exp, 2), np.nan)

    n = len(t_out)
    out = {k: np.full((n, 2), np.nan) for k in ("q", "qdot", "tau", "y_cd", "e_c", "y_c",
                                               "y_c_meas", "r", "v", "sigma")}
    out["a_hat"], out["theta_1"], out["theta_2"] = (np.full((n, 5), np.nan),
                                                    np.full((n, 3), np.nan), np.full((n, 2), np.nan))
    row = 0

    def record(i, t, xi):
        out["q"][i], out["qdot"][i], out["tau"][i] = xi[:2], xi[2:], tau
        y_c = P.y_c(xi[:2])
        y_cd = ctrl.y_cd_at(t)
        out["y_c"][i], out["y_cd"][i], out["e_c"][i] = y_c, y_cd, y_c - y_cd
        out["y_c_meas"][i] = sup.y_c_used
        if ctrl.x is not None:
            for k in ("r", "v", "sigma"):
                if k in ctrl.last:
                    out[k][i] = ctrl.last[k]
            for k in ("a_hat", "theta_1", "theta_2"):
                if k in ctrl.x:
                    out[k][i] = ctrl.x[k]

    t_prev = 0
    for t_ns in events:
        # integrate the plant from the previous event to t_ns, torque held
        if t_ns > t_prev:
            inside = (row_ns > t_prev) & (row_ns < t_ns)
            t_eval = t_out[inside]
            sol = (solve_ivp if ivp is None else ivp)(
                f, (sec(t_prev), sec(t_ns)), x, method="DOP853", rtol=rtol, atol=atol,
                args=(tau.copy(),), dense_output=t_eval.size > 0)
            if not sol.success:
                raise RuntimeError(f"plant integration failed at {sec(t_prev)}: {sol.message}")
            for i in np.nonzero(inside)[0]:
                record(i, t_out[i], sol.sol(t_out[i]))
            x = sol.y[:, -1]
            if not np.isfinite(x).all() or np.abs(x[2:]).max() > 1e4:
                raise RuntimeError(f"plant diverged at t = {sec(t_ns)} s: q, qdot = {x}")
        # 1. exposure
        if t_ns in exposure_index:
            j = exposure_index[t_ns]
            y_true = P.y_c(x[:2])
            meas = quantize(y_true + noise[j] + outl[j], Q)
            fr_true[j], fr_meas[j] = y_true, meas
            queue.append((t_ns + L, j, meas, bool(dropped[j])))
        # 2. delivery, oldest first
        while queue and queue[0][0] <= t_ns:
            _, j, meas, drop = queue.pop(0)
            if not drop:
                newest = meas
        # 3. tick
        if t_ns in tick_set:
            q_m, qd_m = enc.read(x[:2], x[2:])
            tau = sup.tick(t_ns, q_m, qd_m, newest)
            newest = None
        # rows at this event time, after its events
        for i in np.nonzero(row_ns == t_ns)[0]:
            record(i, t_out[i], x)
        t_prev = t_ns

    t_exp = np.array(exposures, dtype=np.int64)
    out.update(t=t_out, events=sup.events, n_rate_limited=sup.n_rate_limited,
               frames=dict(t_exposure=t_exp / 1e9, t_delivery=(t_exp + L) / 1e9, dropped=dropped[:n_exp],
                           noise=noise[:n_exp], outlier=outl[:n_exp], y_c_true=fr_true,
                           y_c_meas=fr_meas),
               K_p=P.K, y_c0=P.y_c0, sgn_d=P.sgn_d, schedule_ns=dict(ticks=ticks, exposures=exposures, L=L, D=D))
    return out
