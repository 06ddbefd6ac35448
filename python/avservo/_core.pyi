"""Type stubs of ``avservo._core``, the PyO3 binding of the Rust core (crates/avservo-py/src/lib.rs).

The binding converts arguments only; the control logic lives in the Rust crate ``avservo``.
Configs cross the boundary as JSON documents (``avservo.Config.to_json()``); the core parses
them (unknown keys refused) and runs every range check (``Config::validate``).

Errors: a bad config or argument raises [`ConfigError`][avservo.config.ConfigError] (a ``ValueError``) whose message
names the field and its valid range, e.g. ``"camera.phi = 2: must be in (-pi/2, pi/2)"``.
A Rust panic is caught and raised as ``RuntimeError("internal error in avservo core: ...")``.
Array arguments must be ``numpy.ndarray`` of dtype float64 with the stated number of
dimensions (a wrong dtype or ndim raises ``TypeError`` from the conversion); the Python
wrappers in [`avservo.theory`][avservo.theory] convert for you.
"""

from typing import Any, Callable, Optional, TypedDict

import numpy as np
from numpy.typing import NDArray
from typing_extensions import disjoint_base

__all__ = [
    "ConfigError",
    "Controller",
    "arm_matrices",
    "arm_open_loop",
    "arm_parameters",
    "camera_matrix",
    "preset_json",
    "presets",
    "regressor",
    "sdu",
    "signal_layout",
    "simulate",
    "simulate_many",
    "simulate_plant",
    "spr_certificate",
    "state_layout",
    "theta_star",
    "validate",
]

_F64 = NDArray[np.float64]

class ConfigError(ValueError):
    """Invalid configuration or argument; the message names the field and its valid range."""

class _Stats(TypedDict):
    n_accepted: int
    n_rejected: int
    n_rhs: int
    h_min: float
    h_max: float

class _StopInfo(TypedDict):
    reason: str
    t: float

class _RunDict(TypedDict):
    """One run as returned by [`simulate()`][avservo.api.simulate] (and by [`simulate_many()`][avservo.api.simulate_many] per slot).

    ``signals`` has one row per output time with the columns of `signal_layout()`
    (35 columns), ``states`` the 26 closed-loop states of `state_layout()`.
    ``error`` is ``None`` for a complete run, else ``{"reason", "t"}`` and the arrays hold the
    output times reached before the stop (a partial run).
    """

    t: _F64  # (N,) output times [s]
    signals: _F64  # (N, 35)
    states: _F64  # (N, 26)
    stats: _Stats
    K_p: _F64  # (2, 2) camera matrix used, eq. (2) [px/m]
    y_c0: _F64  # (2,) image offset used [px]
    sgn_d: _F64  # (2,) sgn(d_i) used, eq. (41)
    a: _F64  # (5,) true arm parameters a1..a5
    x0: _F64  # (26,) initial state
    error: Optional[_StopInfo]

def simulate(config_json: str, progress: Optional[Callable[[float], object]] = None) -> _RunDict:
    """Integrate the closed loop of one config document.

    ``progress(fraction)`` (fraction in (0, 1], increasing, last call 1.0 for a complete run) is
    called about 200 times with the GIL held; an exception raised in it stops the run and
    propagates (as does a pending KeyboardInterrupt). Raises [`ConfigError`][avservo.config.ConfigError] for an invalid
    document, including checks that need the resolved model (K_p singular, no SDU
    factorization when ``sgn_d`` is auto, ``initial.q`` at a Jacobian singularity).
    A run that stops early (non-finite state, step-size collapse, singular Jacobian, step
    budget) is not an exception here: the dict's ``error`` is set and the arrays are partial.
    """

def simulate_many(config_jsons: list[str], workers: Optional[int] = None) -> list[dict[str, Any]]:
    """Run many config documents in parallel (GIL released) on ``workers`` threads (None: all
    cores). Returns one dict per document, in input order: a `_RunDict`, or
    ``{"config_error": message}`` for a document that fails to parse or validate.
    ``workers = 0`` raises [`ConfigError`][avservo.config.ConfigError].
    """

def preset_json(name: str) -> str:
    """The JSON document of a built-in preset (see `presets()`); unknown name ->
    [`ConfigError`][avservo.config.ConfigError] listing the valid names."""

def presets() -> list[str]:
    """Names of the built-in presets: ``["paper", "default"]``."""

def validate(config_json: str) -> None:
    """Parse, range-check and resolve a config document without running it (the closed loop is
    built: K_p singular, no SDU factorization, ``initial.q`` at a Jacobian singularity are refused
    too); raises [`ConfigError`][avservo.config.ConfigError]."""

def signal_layout() -> list[tuple[str, int]]:
    """(name, width) of the columns of ``signals``, in order: q, qdot, y, y_c, y_cd, e_c, r,
    tau, v, sigma (2 each), theta_1 (3), theta_2 (2), a_hat (5), V_r (1), x_r, omega_f (2)."""

def state_layout() -> list[tuple[str, int, int]]:
    """(name, offset, width) of the closed-loop state (26): q, qdot, a_hat, x_r, zeta_y,
    zeta_v, omega_f, theta_1, theta_2, y_cd, ydot_cd."""

def camera_matrix(f: float, Z: float, alpha_1: float, alpha_2: float, phi: float) -> _F64:
    """K_p = f/Z diag(-alpha_1, alpha_2) R(phi), eq. (2), shape (2, 2) [px/m].
    No range checks here (Z = 0 gives non-finite entries)."""

def arm_parameters(m1: float, m2: float, l1: float, l2: float, lc1: float, lc2: float, I1: float, I2: float, g: float) -> _F64:
    """a = (a1, ..., a5) of Sec. 6, shape (5,). No range checks here."""

def arm_matrices(a: _F64, l1: float, l2: float, q: _F64, qdot: _F64) -> tuple[_F64, _F64, _F64, _F64, _F64]:
    """(M, C, g, J, Jdot) of the Sec. 6 arm at (q, qdot) for parameters ``a`` (5,) and link
    lengths l1, l2: M, C, J, Jdot of shape (2, 2), g of shape (2,). ``a`` must have 5 entries,
    ``q`` and ``qdot`` 2 (else [`ConfigError`][avservo.config.ConfigError] naming the argument)."""

def regressor(q: _F64, qdot: _F64, qdot_r: _F64, qddot_r: _F64) -> _F64:
    """Y (2, 5) of the Sec. 6 arm with Y a = M(q) qddot_r + C(q, qdot) qdot_r + g(q).
    Each argument must have shape (2,) (else [`ConfigError`][avservo.config.ConfigError] naming it)."""

def sdu(k: _F64, rel_tol: float = 1e-12) -> tuple[_F64, _F64, _F64, _F64, _F64]:
    """SDU factorization K = S diag(D) U of a (2, 2) matrix: returns (S (2, 2) symmetric
    positive definite, D (2,) = sgn_d, U (2, 2) unit upper triangular, minors (2,) = leading
    principal minors (Delta_1, Delta_2), sgn_d (2,) = sgn(Delta_1), sgn(Delta_2/Delta_1)).
    Raises [`ConfigError`][avservo.config.ConfigError] for a non-finite entry, a shape other than (2, 2), or a leading
    minor with |Delta_k| <= rel_tol ||K||_F^k."""

def spr_certificate(s: _F64, lambda_c: float) -> tuple[_F64, _F64, float, float, float]:
    """Eq. (36) for the minimal realization {A = -lambda_c I, B = lambda_c^2 I, C = I} of
    W(s) S = lambda_c^2/(s + lambda_c) S: returns (P = S^-1/lambda_c^2, Q = lambda_c P,
    residual = max|A'P + PA + 2Q| + max|S B'P - C|, hf_margin = lambda_c^3 lambda_min(S),
    s_min_eig = lambda_min(S)). Raises [`ConfigError`][avservo.config.ConfigError] when ``S`` is not (2, 2),
    not symmetric or not positive definite, or ``lambda_c`` is not finite and > 0."""

def theta_star(k_p: _F64, u: float) -> tuple[_F64, _F64]:
    """Matching parameters for K_p (2, 2): theta_2* = row 2 of K_p^-1 (2,),
    theta_1* = [K_p^-1[0] + u K_p^-1[1], -u] (3,); u = U[0, 1] of the SDU gives eq. (38).
    Raises [`ConfigError`][avservo.config.ConfigError] when K_p is singular or not (2, 2)."""

@disjoint_base
class Controller:
    """The controller of ``controller.kind`` sampled at ``sampling.controller_rate`` behind the supervisor and
    the actuator limits (docs/architecture.md); the object the hybrid loop steps. Built from a
    config JSON document; [`avservo.Controller`][avservo.controller.Controller] wraps it with a Config."""

    def __new__(cls, config_json: str) -> "Controller": ...
    def step(self, t: float, q: Any, qdot: Any, y_c: Any = None, out: Optional[_F64] = None,
             q_exposure: Any = None, t_exposure: Optional[float] = None) -> _F64:
        """tau (2,) [N m], always finite, at time t [s] (strictly increasing) from the encoder
        readings q, qdot (2,) and the frame y_c (2,) [px] that arrived since the previous step, or
        None; q_exposure (2,) [rad] and t_exposure [s]: the encoder angles latched at the frame's
        exposure and its exposure time (docs/real-camera.md), or None. Writes into ``out``
        (float64, (2,)) when given and returns it."""
    def reset(self) -> None:
        """Back to the state before the first step; the event log is cleared."""
    def state_vector(self) -> _F64:
        """The paper controller's 22 states (STATE_LAYOUT after q, qdot) at the last step; NaN before the
        first frame. ConfigError for a baseline (controller.kind != "paper")."""
    @property
    def events(self) -> list[tuple[float, str, float]]:
        """Supervisor events so far as (t [s], kind, value)."""
    @property
    def period(self) -> float:
        """Controller period [s]."""
    @property
    def safe_stopped(self) -> bool:
        """True once the supervisor has latched a safe stop."""
    @property
    def started(self) -> bool:
        """True once the controller has seen its first frame."""

def simulate_plant(config_json: str, plant: Any, progress: Optional[Callable[[float], object]] = None) -> _RunDict:
    """The sampled loop of the config on a plant written in Python: ``plant.state()`` (4,),
    ``plant.advance(t1, tau, t_out)`` (len(t_out) + 1, 4), optional ``plant.image(t, q)``. Holds
    the GIL; an exception raised by the plant propagates."""

def arm_open_loop(config_json: str, t_knots: _F64, tau: _F64, t_out: _F64) -> _F64:
    """The core's plant driven open loop: the arm (3) of the config from its initial q, qdot, by
    Dopri5 at the config's solver tolerances, with tau[k] (n - 1, 2) held on
    [t_knots[k], t_knots[k + 1]); returns the states [q1, q2, qdot1, qdot2] at t_out (m, 4)."""
