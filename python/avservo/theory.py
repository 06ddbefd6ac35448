"""Model quantities and the SDU/SPR theory of Sec. 5, computed by the core."""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from avservo._native import core as _core
from .config import Arm, Camera, Config, ConfigError, with_overrides


class SDU(NamedTuple):
    """K = S D U: S symmetric positive definite, D diagonal, U unit upper triangular."""

    S: NDArray[np.float64]
    D: NDArray[np.float64]
    U: NDArray[np.float64]
    minors: NDArray[np.float64]
    sgn_d: NDArray[np.float64]


class SPR(NamedTuple):
    """Eq. (36) for the minimal realization of the error system: A'P + PA = -2Q, S B'P = C."""

    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    residual: float
    hf_margin: float
    s_min_eig: float


def _camera(c: Camera | Config) -> Camera:
    return c.camera if isinstance(c, Config) else c


def _arm(c: Arm | Config) -> Arm:
    return c.arm if isinstance(c, Config) else c


def camera_matrix(camera: Camera | Config) -> NDArray[np.float64]:
    """K_p of eq. (2) [px/m]."""
    c = _camera(camera)
    return _core.camera_matrix(c.f, c.Z, c.alpha_1, c.alpha_2, c.phi)


def arm_parameters(arm: Arm | Config) -> NDArray[np.float64]:
    """a = (a1, ..., a5) of Sec. 6."""
    a = _arm(arm)
    return _core.arm_parameters(a.m1, a.m2, a.l1, a.l2, a.lc1, a.lc2, a.I1, a.I2, a.g)


def _f64(x: ArrayLike, name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """x as a contiguous float array of the given shape; ConfigError naming the argument otherwise."""
    try:
        a = np.ascontiguousarray(np.asarray(x, dtype=float))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{name}: expected numbers of shape {shape}, got {x!r} ({e})") from None
    if a.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def sdu(K: ArrayLike, rel_tol: float = 1e-12) -> SDU:
    """SDU factorization of a 2x2 matrix; ConfigError (ValueError) if a leading minor is ~0."""
    return SDU(*_core.sdu(_f64(K, "K", (2, 2)), float(rel_tol)))


def spr_certificate(S: ArrayLike, lambda_c: float) -> SPR:
    """P, Q of eq. (36) for W(s) S = lambda_c^2/(s + lambda_c) S, and the margins."""
    return SPR(*_core.spr_certificate(_f64(S, "S", (2, 2)), float(lambda_c)))


def theta_star(K_p: ArrayLike, u: Optional[float] = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Matching parameters: theta_2* = row 2 of K_p^{-1}; theta_1* = [K_p^{-1}[0] + u K_p^{-1}[1], -u].
    u = None takes U[0, 1] of the SDU factorization."""
    K_p = _f64(K_p, "K_p", (2, 2))
    if u is None:
        u = float(sdu(K_p).U[0, 1])
    return _core.theta_star(K_p, float(u))


def arm_matrices(arm: Arm | Config, q: ArrayLike, qdot: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """M, C, g, J, Jdot of the Sec. 6 arm at (q, qdot)."""
    a = _arm(arm)
    M, C, g, J, Jdot = _core.arm_matrices(arm_parameters(a), a.l1, a.l2, _f64(q, "q", (2,)), _f64(qdot, "qdot", (2,)))
    return {"M": M, "C": C, "g": g, "J": J, "Jdot": Jdot}


def regressor(q: ArrayLike, qdot: ArrayLike, qdot_r: ArrayLike, qddot_r: ArrayLike) -> NDArray[np.float64]:
    """Y (2x5) with Y a = M qddot_r + C qdot_r + g."""
    return _core.regressor(_f64(q, "q", (2,)), _f64(qdot, "qdot", (2,)), _f64(qdot_r, "qdot_r", (2,)), _f64(qddot_r, "qddot_r", (2,)))


def forward_kinematics(arm: Arm | Config, q: ArrayLike) -> NDArray[np.float64]:
    """End effector y = k(q) of eq. (46)-(47) [m]."""
    a = _arm(arm)
    q = _f64(q, "q", (2,))
    return np.array([a.l1 * np.cos(q[0]) + a.l2 * np.cos(q[0] + q[1]), a.l1 * np.sin(q[0]) + a.l2 * np.sin(q[0] + q[1])])


def resolved_y_c0(config: Config) -> NDArray[np.float64]:
    """The image offset y_c0 [px] a run uses: ``camera.y_c0`` when given, else (auto)
    y_cd(0) - K_p k(q(0)), which puts the arm's start on the desired image point. The auto value
    follows the camera: changing ``camera.phi`` (or f, Z, alpha) moves it. To keep the offset of a
    physical mount while the camera turns, give this value of the mounted config explicitly:
    ``with_overrides(cfg, {"camera.phi": 0.5, "camera.y_c0": list(resolved_y_c0(cfg))})``."""
    c = config
    if c.camera.y_c0 is not None:
        return np.asarray(c.camera.y_c0, dtype=float)
    k_p: NDArray[np.float64] = camera_matrix(c.camera)
    y_c0: NDArray[np.float64] = np.asarray(c.initial.y_cd, dtype=float) - k_p @ forward_kinematics(c.arm, c.initial.q)
    return y_c0


def resolved_sgn_d(config: Config) -> np.ndarray:
    """sgn(d_1), sgn(d_2) a run uses: ``control.sgn_d`` when given, else (auto) the signs of K_p's
    leading principal minors, (sgn Delta_1, sgn Delta_2 / Delta_1) of [`sdu()`][avservo.theory.sdu]."""
    if config.control.sgn_d is not None:
        return np.asarray(config.control.sgn_d, dtype=float)
    return np.asarray(sdu(camera_matrix(config.camera)).sgn_d, dtype=float)


# ---------------------------------------------------------------- the sampled loop, linearized (issue 17)
#
# The image loop of Sec. 5 as `mode = "sampled"` runs it (docs/architecture.md, "The sampling model"), under
# these simplifications:
# - ideal inner loop: sigma = 0, so the Cartesian acceleration is the command, y'' = v, and the image
#   obeys y_c'' = K_p v (eq. (15) with sigma = 0); v is held between controller ticks (zero-order hold);
# - ticks per frame N = round(controller_rate / rate) and tick h = 1 / (N rate): the frame period is exact,
#   the tick is moved by at most half a tick so that frames fall on ticks; latency D = round(L / h) ticks;
# - noise-free frames; the reference model is unperturbed (delta y_cd = 0), so delta e_c = delta y_c;
# - theta held (the fixed loop), or, for the adaptive loop, frozen coefficients: linearized at e_c = 0 with
#   the regressor Psi frozen at a value psi (omega_f = psi, omega = lambda_c psi, its stationary value).
#   At e_c = 0 the rate (41) vanishes, so the linearization is delta theta_i' = -gamma_i sgn(d_i) delta e_ci Psi_i
#   and theta moves only along Psi_i (the other directions are neutral, eigenvalue 1, and are left out).
# The visual-servo step is the core's law (docs/choices.md step 3, eq. (24), (39)-(43), (28)) with every
# state advanced by its exact zero-order-hold solution (docs/architecture.md, `SampledPaper`); its Jacobian is
# taken by the complex step (exact to rounding: the law is polynomial in its states and inputs).


class SampledLoop(NamedTuple):
    """The sampled image loop linearized over one frame period.

    ``Phi`` is the per-frame transition matrix (the product of the N tick maps), ``rho`` its spectral radius:
    the loop is stable iff rho < 1, and a perturbation shrinks by rho per frame (by rho^(rate t) over t s).
    ``states`` names the rows of Phi."""

    Phi: NDArray[np.float64]
    rho: float
    eig: NDArray[np.complex128]
    ticks_per_frame: int
    delay_ticks: int
    tick: float
    states: tuple[str, ...]


def rotated_theta(K_p: ArrayLike, beta: float, scale: float = 1.0) -> NDArray[np.float64]:
    """Theta = scale R(beta) K_p^{-1}: the effective 2x2 map v_hat = Theta omega of a held theta.

    The paper's theta(0) (theta_1 = (1e-3, 0, 0), theta_2 = (0, -1e-3)) is beta = 1.00 rad, scale 0.9206 for
    the paper's camera (K_p^{-1} = 1.0863e-3 R(-phi) diag(1, -1) m/px, phi = 1 rad)."""
    K = _f64(K_p, "K_p", (2, 2))
    c, s = math.cos(beta), math.sin(beta)
    out: NDArray[np.float64] = scale * np.array([[c, -s], [s, c]]) @ np.linalg.inv(K)
    return out


def effective_theta(theta_1: ArrayLike, theta_2: ArrayLike) -> NDArray[np.float64]:
    """The 2x2 Theta of a held theta: v_hat_2 = theta_2' omega and v_hat_1 = theta_1' [omega; v_hat_2]
    (eq. (42)-(43) with dtheta = 0), so row 2 = theta_2, row 1 = theta_1[:2] + theta_1[2] theta_2."""
    t1 = _f64(theta_1, "theta_1", (3,))
    t2 = _f64(theta_2, "theta_2", (2,))
    return np.array([t1[:2] + t1[2] * t2, t2])


def theta_error(K_p: ArrayLike, theta_1: ArrayLike, theta_2: ArrayLike) -> tuple[float, float]:
    """(beta, scale) of a held theta: the eigenvalues of K_p Theta are scale e^(+-i beta) (the loop sees
    K_p Theta in place of the identity). The paper's theta(0): (1.000 rad, 0.9206)."""
    g = _f64(K_p, "K_p", (2, 2)) @ effective_theta(theta_1, theta_2)
    ev = np.linalg.eigvals(g)
    k = int(np.argmax(np.abs(np.imag(ev))))
    return float(abs(np.angle(ev[k]))), float(math.sqrt(abs(np.linalg.det(g))))


def _vs_law(x: NDArray[Any], lc: float, l0: float, gains: tuple[NDArray[np.float64], NDArray[np.float64]],
            sgn: NDArray[np.float64], mu: float, implicit: bool,
            theta0: tuple[NDArray[np.float64], NDArray[np.float64]], dirs: list[NDArray[np.float64]],
            r: NDArray[np.float64], h: float) -> NDArray[Any]:
    """One visual-servo step of the core's law at x = (zeta_y, zeta_v, omega_f, m (theta along dirs), y, e):
    returns (v (2), next state). Works on complex x (complex step). (41) with the options of
    ``adaptation``: G_n = G / (1 + mu |Psi|^2) (normalized), rate scaled by 1 / (1 + h Psi' G_n Psi)
    (implicit), as in the core's adaptation.rs (RC7)-(RC9)."""
    zy, zv, wf = x[0:2], x[2:4], x[4:6]
    nm = len(dirs)
    m = x[6:6 + nm]
    y, e = x[6 + nm:8 + nm], x[8 + nm:10 + nm]
    th1 = theta0[0] + (m[0] * dirs[0] if nm > 0 else 0.0)
    th2 = theta0[1] + (m[1] * dirs[1] if nm > 1 else 0.0)
    omega = 2 * lc * l0 * l0 * zy - (lc * lc + 2 * lc * l0) * y + lc * lc * r          # (24)
    psi2 = wf
    psi1 = np.array([wf[0], wf[1], th2 @ psi2])                                         # (39)

    def rate(g: NDArray[np.float64], psi: NDArray[Any], s_d: float, ei: Any) -> NDArray[Any]:
        gn = g * psi / (1 + mu * (psi @ psi))
        scale = 1 / (1 + h * (psi @ gn)) if implicit else 1.0
        out: NDArray[Any] = -s_d * ei * scale * gn
        return out

    dth2 = rate(gains[1], psi2, sgn[1], e[1])                                           # (41)
    vh2 = dth2 @ psi2 + th2 @ omega                                                     # (42)
    dth1 = rate(gains[0], psi1, sgn[0], e[0])
    vh1 = dth1 @ psi1 + th1 @ np.array([omega[0], omega[1], vh2])                      # (42)-(43)
    v = np.array([vh1, vh2]) - 2 * lc * zv                                              # (28)
    c0 = (1 - math.exp(-l0 * h)) / l0
    cc = (1 - math.exp(-lc * h)) / lc
    nxt = [zy + c0 * (-l0 * zy + y), zv + c0 * (-l0 * zv + v), wf + cc * (-lc * wf + omega)]
    dm = [dirs[0] @ dth1, dirs[1] @ dth2] if nm else []
    nxt.append(m + h * np.array(dm, dtype=x.dtype) if nm else np.zeros(0, dtype=x.dtype))
    return np.concatenate([v] + nxt)


def _complex_step_jacobian(f: Any, x0: NDArray[np.float64], n_out: int) -> NDArray[np.float64]:
    jac = np.empty((n_out, x0.size))
    step = 1e-30
    for j in range(x0.size):
        x = x0.astype(complex)
        x[j] += 1j * step
        jac[:, j] = np.imag(f(x)) / step
    return jac


# long: the per-frame transition matrix built block by block (reference model, filters, predictor, delay line, theta)
def sampled_loop(config: Config, *, rate: Optional[float] = None, latency: Optional[float] = None,
                 lambda_c: Optional[float] = None, gamma: Optional[tuple[float, float]] = None,
                 theta: Optional[ArrayLike] = None, beta: Optional[float] = None, scale: float = 1.0,
                 psi: Optional[ArrayLike] = None, predictor: Optional[bool] = None,
                 vs_update: Optional[str] = None, time_aligned: Optional[bool] = None,
                 mu_theta: Optional[float] = None, implicit: Optional[bool] = None) -> SampledLoop:
    """The sampled image loop of ``config`` linearized over one frame (see the simplifications above).

    Loop, per tick k of h seconds (tick maps composed over N ticks into Phi):
      frame (at delivery ticks, k = jN + D):  F = y_c(t_k - D h)
      seen point: y~ = F, or with the predictor y~ = F + (K_p Theta)^{-1} (y_c(t_k) - F)
        (the image advance K^_p (k(q_now) - k(q_exposure)) with K^_p = Theta^{-1}, the controller's own estimate)
      visual servo (at every tick with the predictor or vs_update = "every_tick", else at delivery ticks):
        v = law(zeta, y~, e), e = y~ - y_cd (time-aligned: e = F - y_cd(exposure)); zeta advanced by exact ZOH
      plant (v held): y_c+ = y_c + h y_c' + h^2/2 K_p v,  y_c'+ = y_c' + h K_p v.
    Arguments override the config: ``rate`` [Hz], ``latency`` [s], ``lambda_c`` [1/s], ``gamma`` (gamma_1,
    gamma_2), ``theta`` (a 2x2 Theta), or ``beta`` [rad] and ``scale`` (Theta = scale R(beta) K_p^{-1}), ``psi``
    (omega_f [px/s] at which the adaptive loop is frozen; None: theta held), the predictor and time alignment
    (default: the config's ``compensation`` section), ``mu_theta`` (normalized gradient gamma / (1 + mu |Psi|^2);
    default: the config's ``adaptation``), ``implicit`` (the implicit step of (41); default: the config's).

    Example (the paper's camera, lambda_c = lambda_0 = 10 1/s): rho = 0.905 per frame at 60 Hz, theta = theta*,
    no latency; with the paper's theta(0) (beta = 1 rad) rho = 1.0006 per ms at 1 kHz (the probe's number)."""
    c = config
    comp = getattr(c, "compensation", None)
    adapt = getattr(c, "adaptation", None)
    rate = float(c.vision.rate if rate is None else rate)
    lat = float(c.vision.latency if latency is None else latency)
    lc = float(c.control.lambda_c if lambda_c is None else lambda_c)
    l0 = float(c.control.lambda_0)
    gam = np.array([c.control.gamma_1, c.control.gamma_2] if gamma is None else gamma, dtype=float)
    g1 = np.full(3, gam[0])
    g2 = np.full(2, gam[1])
    if gamma is None and adapt is not None and adapt.gamma_theta_1 is not None:
        g1 = np.asarray(adapt.gamma_theta_1, dtype=float)
    if gamma is None and adapt is not None and adapt.gamma_theta_2 is not None:
        g2 = np.asarray(adapt.gamma_theta_2, dtype=float)
    pred = bool(getattr(comp, "predictor", False) if predictor is None else predictor)
    aligned = bool(getattr(comp, "time_aligned", False) if time_aligned is None else time_aligned)
    normalized = bool(getattr(adapt, "normalized", False))
    mu = float((adapt.mu_theta if normalized and adapt is not None else 0.0) if mu_theta is None else mu_theta)
    impl = bool(getattr(adapt, "discretization", "euler") == "implicit") if implicit is None else implicit
    every = pred or (c.sampling.vs_update if vs_update is None else vs_update) == "every_tick"
    K = camera_matrix(c.camera)
    sgn = np.asarray(resolved_sgn_d(c), dtype=float)
    if theta is not None:
        Th = _f64(theta, "theta", (2, 2))
    elif beta is not None:
        Th = rotated_theta(K, beta, scale)
    else:
        Th = effective_theta(c.initial.theta_1, c.initial.theta_2)
    # theta_1, theta_2 with Theta's rows and the config's theta_1[2] (the SDU coupling u = -theta_1[2])
    u3 = float(c.initial.theta_1[2])
    th2 = Th[1].copy()
    th1 = np.array([Th[0, 0] - u3 * th2[0], Th[0, 1] - u3 * th2[1], u3])
    N = max(1, int(round(c.sampling.controller_rate / rate)))
    h = 1.0 / (N * rate)
    D = int(round(lat / h))
    h_vs = h if every else N * h
    # operating point: e = 0, omega_f = psi, omega = lambda_c psi (r chosen for it with y = zeta_y = 0)
    dirs: list[NDArray[np.float64]] = []
    wf0 = np.zeros(2) if psi is None else _f64(psi, "psi", (2,))
    if psi is not None and (np.any(g1 > 0) or np.any(g2 > 0)):
        p1 = np.array([wf0[0], wf0[1], th2 @ wf0])
        for p in (g1 * p1, g2 * wf0):          # theta_i moves along G_i Psi_i
            n = float(np.linalg.norm(p))
            if n == 0.0:
                break
            dirs.append(p / n)
        if len(dirs) == 1:                     # Psi_2 = 0 makes Psi_1's direction the only one; keep both or none
            dirs = []
    nm = len(dirs)
    r0 = lc * wf0 / (lc * lc)
    x0 = np.concatenate([np.zeros(4), wf0, np.zeros(nm), np.zeros(4)])

    def law(x: NDArray[Any]) -> NDArray[Any]:
        return _vs_law(x, lc, l0, (g1, g2), sgn, mu, impl, (th1, th2), dirs, r0, h_vs)

    ns = 6 + nm
    J = _complex_step_jacobian(law, x0, 2 + ns)
    Cs, Dy, De = J[:2, :ns], J[:2, ns:ns + 2], J[:2, ns + 2:]
    As, By, Be = J[2:, :ns], J[2:, ns:ns + 2], J[2:, ns + 2:]
    # state: y_c (2), y_c' (2), held frame F (2), held v (2), visual servo (ns), y_c at the last m exposures
    # (slot 1 newest; exposures at ticks jN, so the frame delivered at tick k, exposed at k - D, is slot m)
    iP, iV, iF, iH, iS = slice(0, 2), slice(2, 4), slice(4, 6), slice(6, 8), slice(8, 8 + ns)
    m_q = D // N + 1
    n = 8 + ns + 2 * m_q

    def slot(i: int) -> slice:
        return slice(8 + ns + 2 * (i - 1), 8 + ns + 2 * i)

    Ginv = np.linalg.inv(K @ Th)
    I2 = np.eye(2)
    phase_del = D % N
    P = np.eye(n)                              # plant over one tick with the held v
    P[iP, iV] = h * I2
    P[iP, iH] = 0.5 * h * h * K
    P[iV, iH] = h * K
    Ex = np.eye(n)                             # an exposure: shift the queue, slot 1 <- y_c(t_k)
    for i in range(m_q, 1, -1):
        Ex[slot(i), :] = 0.0
        Ex[slot(i), slot(i - 1)] = I2
    Ex[slot(1), :] = 0.0
    Ex[slot(1), iP] = I2
    Phi = np.eye(n)
    for k in range(N):
        M = Ex.copy() if k == 0 else np.eye(n)
        delivered = k == phase_del
        if delivered:                          # F <- y_c(t_k - D h)
            M[iF, :] = M[slot(m_q), :]
        if every or delivered:
            Ysee = np.zeros((2, n))            # y~ over the state after exposure and delivery
            Ysee[:, iF] = I2
            if pred:
                Ysee[:, iF] -= Ginv
                Ysee[:, iP] += Ginv
            Ysee = Ysee @ M
            Ye = M[iF, :] if aligned else Ysee
            V = Cs @ M[iS, :] + Dy @ Ysee + De @ Ye
            Snew = As @ M[iS, :] + By @ Ysee + Be @ Ye
            M[iH, :] = V
            M[iS, :] = Snew
        Phi = P @ M @ Phi
    eig = np.asarray(np.linalg.eigvals(Phi), dtype=complex)
    names = (["y_c_1", "y_c_2", "ydot_c_1", "ydot_c_2", "frame_1", "frame_2", "v_1", "v_2", "zeta_y_1",
              "zeta_y_2", "zeta_v_1", "zeta_v_2", "omega_f_1", "omega_f_2"] + [f"theta_{i + 1}_along_psi"
                                                                             for i in range(nm)]
             + [f"y_c_{j + 1}(exposure -{i - 1})" for i in range(1, m_q + 1) for j in range(2)])
    return SampledLoop(Phi, float(np.max(np.abs(eig))), eig, N, D, h, tuple(names))


def tolerated_rotation(config: Config, *, scale: float = 1.0, tol: float = 1e-4, **kw: Any) -> float:
    """The largest |beta| [rad] of a held Theta = scale R(beta) K_p^{-1} with rho < 1 (bisection; rho grows
    with |beta|); 0 if the calibrated loop (beta = 0) is already unstable. ``kw`` as for [`sampled_loop()`][avservo.theory.sampled_loop]
    (rate, latency, lambda_c, predictor, ...). The probe's numbers (lambda_c = 10, 0/1/2 frames): 0.90/0.72/0.55
    rad at 60 Hz, 0.87/0.50/0.12 rad at 30 Hz."""
    kw.pop("psi", None)

    def rho(b: float) -> float:
        return sampled_loop(config, beta=b, scale=scale, **kw).rho

    if rho(0.0) >= 1.0:
        return 0.0
    lo, hi = 0.0, math.pi / 2
    if rho(hi - 1e-9) < 1.0:
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo


def lambda_c_max(config: Config, *, tie_lambda_0: bool = False, tol: float = 1e-3, lo: float = 0.1,
                 hi: float = 1000.0, **kw: Any) -> float:
    """The largest lambda_c [1/s] with rho < 1 for the calibrated, held Theta (bisection in log lambda_c);
    lambda_0 as configured, or = lambda_c (``tie_lambda_0``); ``kw`` as for [`sampled_loop()`][avservo.theory.sampled_loop].

    With lambda_0 = lambda_c: lambda_c,max T (1 + d) = 1.10, 1.24, 1.13, 1.08 for d = 0, 1, 2, 3 frames at 30,
    60 and 120 Hz (the probe's rule lambda_c <~ 1.1 rate / (1 + d), confirmed). With the paper's lambda_0 = 10 held,
    the limit at 0-1 frames is lambda_c T ~ 1 (120 Hz: 120 1/s at 0, 1 and 2 frames): the explicit step of the
    filter (28), zeta_v+ = (e^{-lambda_0 T} - 2 lambda_c (1 - e^{-lambda_0 T}) / lambda_0) zeta_v + ..., whose
    coefficient passes -1 near lambda_c T = 1; latency limits it only at 2+ frames at 30 Hz (12.5 1/s)."""
    kw.setdefault("beta", 0.0)

    def rho(x: float) -> float:
        c = with_overrides(config, {"control.lambda_0": x}) if tie_lambda_0 else config
        return sampled_loop(c, lambda_c=x, **kw).rho

    if rho(lo) >= 1.0:
        return 0.0
    if rho(hi) < 1.0:
        return hi
    while hi / lo > 1.0 + tol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo


class InnerLoop(NamedTuple):
    """The sampled Slotine-Li loop linearized at a frozen operating point (see [`inner_loop()`][avservo.theory.inner_loop])."""

    Phi: NDArray[np.float64]
    rho: float
    gain: float          # h^2 max eig(M^{-1} Y Gamma Y') : the sampled adaptation's loop gain per tick
    damping: float       # h max eig(M^{-1} K_D)


def inner_loop(config: Config, q: ArrayLike, qddot_r: ArrayLike, *, qdot: ArrayLike = (0.0, 0.0),
               Gamma: Optional[ArrayLike] = None, K_D: Optional[ArrayLike] = None,
               controller_rate: Optional[float] = None, mu_a: float = 0.0, implicit: bool = False) -> InnerLoop:
    """The joint-space Slotine-Li loop (8)-(10) at the controller period h, linearized at sigma = 0,
    a_hat = a, with the regressor Y = Y(q, qdot, qdot_r = qdot, qddot_r) frozen.

    Per tick (tau_k = Y a_hat_k - K_D sigma_k held; a_hat_{k+1} = a_hat_k - h Gamma Y' sigma_k, the core's
    explicit step), with the cascade's lambda sigma inside qddot_r (eq. (16)) and a~ = Gamma Y' m:
      sigma_{k+1} = sigma_k + c M^{-1} (Y Gamma Y' m_k - K_D sigma_k),  c = (1 - e^{-lambda h}) / lambda
      m_{k+1}     = m_k - h W sigma_k,  W = I / n (Euler) or (I + h Y Gamma Y' / n)^{-1} / n (implicit, (RC9)),
      n = 1 + mu_a |Y|^2 (the normalized gradient; mu_a = 0: off)
    (a~ outside the range of Gamma Y' is neutral and left out; the Coriolis term is dropped.)
    Stable iff rho < 1. Per mode the characteristic polynomial is z^2 - (2 - c d) z + (1 - c d + c h g) with
    d an eigenvalue of M^{-1} K_D and g of M^{-1} Y Gamma Y' (when they share eigenvectors), so the product of
    the roots leaves the unit circle when h g > d: the sampled adaptation is unstable when
    ``gain`` = h^2 g exceeds ``damping`` = h d, i.e. Gamma |Y|^2 h >~ K_D (per unit inertia). At the default
    preset's q(0) and 1 kHz (damping 0.212): Gamma = 20 at |qddot_r| = 50 rad/s^2 gives gain 1.99, rho = 1.66;
    Gamma = 2 gives 0.198, rho = 0.997 (the failure at 30 Hz: frame steps of v reach |qddot_r| ~ 100 rad/s^2)."""
    c = config
    h = 1.0 / float(c.sampling.controller_rate if controller_rate is None else controller_rate)
    lam = float(c.control.lambda_)
    G = np.diag(np.asarray(c.control.Gamma if Gamma is None else Gamma, dtype=float))
    KD = np.diag(np.asarray(c.control.K_D if K_D is None else K_D, dtype=float))
    qv = _f64(q, "q", (2,))
    qd = _f64(qdot, "qdot", (2,))
    Y = regressor(qv, qd, qd, _f64(qddot_r, "qddot_r", (2,)))
    Minv = np.linalg.inv(arm_matrices(c, qv, qd)["M"])
    cc = (1.0 - math.exp(-lam * h)) / lam if lam > 0 else h
    norm = 1.0 + mu_a * float(np.sum(Y * Y))
    W = np.eye(2) / norm
    if implicit:                               # (RC9): rate = -G_n Y' (I + h Y G_n Y')^{-1} sigma
        W = np.linalg.inv(np.eye(2) + h * Y @ G @ Y.T / norm) / norm
    Phi = np.block([[np.eye(2) - cc * Minv @ KD, cc * Minv @ Y @ G @ Y.T],
                    [-h * W, np.eye(2)]])
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    gain = float(np.max(np.real(np.linalg.eigvals(h * h / norm * Minv @ Y @ G @ Y.T))))
    damping = float(np.max(np.real(np.linalg.eigvals(h * Minv @ KD))))
    return InnerLoop(Phi, rho, gain, damping)


def psi_along_reference(config: Config, *, blend: Optional[float] = None, duration: Optional[float] = None,
                        dt: float = 1e-3) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(t, omega_f) along the converged trajectory y_c = y_cd: the reference model (18) driven by r (blended in
    from y_cd(0) over ``blend`` s by (RC11)'s quintic, default ``start.reference_blend``), zeta_y = Lambda^{-1} y_c
    (21) and omega_f = L^{-1} omega (24), (31), each filter by its exact zero-order-hold step of ``dt``.
    Psi_2 = omega_f is the regressor (39) at which the adaptive loop is frozen ([`sampled_loop()`][avservo.theory.sampled_loop], ``psi``)."""
    c = config
    tb = float(getattr(getattr(c, "start", None), "reference_blend", 0.0) if blend is None else blend)
    dur = float(c.solver.duration if duration is None else duration)
    lc, l0 = float(c.control.lambda_c), float(c.control.lambda_0)
    t = np.arange(0.0, dur + 0.5 * dt, dt)
    r = _reference(c, t)
    y0 = np.asarray(c.initial.y_cd, dtype=float)
    if tb > 0:
        s = np.clip(t / tb, 0.0, 1.0)
        b = s ** 3 * (10 - 15 * s + 6 * s * s)
        r = y0 + b[:, None] * (r - y0)
    # per axis, x = (y_cd, ydot_cd, zeta_y, omega_f): x_{k+1} = A x_k + B r_k (the steps below, r held)
    E, E0 = math.exp(-lc * dt), math.exp(-l0 * dt)
    c0, cc = (1 - E0) / l0, (1 - E) / lc
    A = np.array([[E * (1 + lc * dt), E * dt, 0.0, 0.0],                       # (18), exact step
                  [-E * lc * lc * dt, E * (1 - lc * dt), 0.0, 0.0],
                  [c0, 0.0, E0, 0.0],                                          # (21) at y_c = y_cd
                  [cc * -(lc * lc + 2 * lc * l0), 0.0, cc * 2 * lc * l0 * l0, E]])   # (31) with omega of (24)
    B = np.array([1.0 - E * (1 + lc * dt), E * lc * lc * dt, 0.0, cc * lc * lc])
    out = np.empty((t.size, 2))
    yd0 = np.asarray(c.initial.ydot_cd, dtype=float)
    for i in range(2):                         # steady-state filters (docs/choices.md): zeta_y = y/lambda_0
        x0, x1, x2, x3 = float(y0[i]), float(yd0[i]), float(y0[i]) / l0, 0.0
        (a00, a01, _, _), (a10, a11, _, _), (a20, _, a22, _), (a30, _, a32, a33) = A.tolist()
        b0, b1, _, b3 = B.tolist()
        col = out[:, i]
        ri = r[:, i].tolist()
        for k in range(t.size):
            col[k] = x3
            rk = ri[k]
            x0, x1, x2, x3 = (a00 * x0 + a01 * x1 + b0 * rk, a10 * x0 + a11 * x1 + b1 * rk,
                              a20 * x0 + a22 * x2, a30 * x0 + a32 * x2 + a33 * x3 + b3 * rk)
    return t, out


def _reference(c: Config, t: NDArray[np.float64]) -> NDArray[np.float64]:
    """r(t) of the config's reference section (docs/api.md)."""
    from .config import ConstantReference, PaperReference, SinusoidsReference
    ref = c.reference
    if isinstance(ref, PaperReference):
        w = ref.w_r
        r1 = ref.c1 * np.sin(w * t) + ref.c2 + ref.c4 * np.sin(1.5 * w * t)          # (48)
        r2 = ref.c1 * np.sin(w * t + ref.c5) + ref.c3 + ref.c4 * np.sin(1.5 * w * t + ref.c5)   # (49)
        return np.stack([r1, r2], axis=1)
    if isinstance(ref, ConstantReference):
        return np.tile(np.asarray(ref.value, dtype=float), (t.size, 1))
    if isinstance(ref, SinusoidsReference):
        out = np.tile(np.asarray(ref.offset, dtype=float), (t.size, 1))
        for term in ref.terms:
            for i in range(2):
                out[:, i] += term.amplitude[i] * np.sin(term.omega * t + term.phase[i])
        return out
    tt = np.asarray(ref.t, dtype=float)
    vv = np.asarray(ref.values, dtype=float)
    return np.stack([np.interp(t, tt, vv[:, i]) for i in range(2)], axis=1)
