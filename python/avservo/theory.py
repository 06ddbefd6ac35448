"""Model quantities and the SDU/SPR theory of Sec. 5, computed by the core."""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from .config import Arm, Camera, Config, ConfigError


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
    leading principal minors, (sgn Delta_1, sgn Delta_2 / Delta_1) of :func:`sdu`."""
    if config.control.sgn_d is not None:
        return np.asarray(config.control.sgn_d, dtype=float)
    return np.asarray(sdu(camera_matrix(config.camera)).sgn_d, dtype=float)
