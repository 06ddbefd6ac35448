"""Typed, validated simulation configs and the built-in presets.

Structure and types are checked here (pydantic, unknown keys refused); every numeric range is
checked once, in the Rust core (``Config::validate``), and reported with the field's path.
Preset values live in the core too, so Rust and Python share one source.
"""
# long: every config section with its fields, units, defaults and checks, the one contract docs/api.md describes

from __future__ import annotations

import copy
import json
import math
import re
import warnings
from pathlib import Path
from typing import Annotated, Any, Iterable, Literal, Mapping, Optional, Union

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from avservo._native import core as _core
ConfigError = _core.ConfigError

def _length(n: int) -> BeforeValidator:
    """Fixed-length vector: numpy arrays accepted; a wrong length is named with the expected one."""

    def check(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if isinstance(v, (list, tuple)) and len(v) != n:
            raise ValueError(f"expected {n} items, got {len(v)}")
        return v

    return BeforeValidator(check)


Pair = Annotated[tuple[float, float], _length(2)]
Triple = Annotated[tuple[float, float, float], _length(3)]
Five = Annotated[tuple[float, float, float, float, float], _length(5)]


def _auto(v: Any) -> Any:
    """'auto' (the TOML spelling of None) means: derive the value."""
    if isinstance(v, str) and v == "auto":
        return None
    return v


def _nan_none(v: Any) -> Any:
    """nan (the schema's "not set"), 'nan' or 'auto' mean None (JSON carries no nan)."""
    if isinstance(v, str) and v in ("auto", "nan"):
        return None
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def _nonfinite(x: Any, path: str) -> Optional[str]:
    """Path of the first non-finite number in a dumped config, if any."""
    if isinstance(x, float):
        return None if math.isfinite(x) else path
    items: Iterable[tuple[Any, Any]]
    if isinstance(x, dict):
        items = x.items()
    elif isinstance(x, (list, tuple)):
        items = ((f"[{i}]", v) for i, v in enumerate(x))
    else:
        return None
    for k, v in items:
        sub = f"{path}{k}" if str(k).startswith("[") else (f"{path}.{k}" if path else str(k))
        hit = _nonfinite(v, sub)
        if hit:
            return hit
    return None


def _listify(v: Any) -> Any:
    return v.tolist() if isinstance(v, np.ndarray) else v


def eval_path(d: Any, path: str) -> Any:
    """``d["a"]["b"][2]`` for path ``"a.b[2]"``."""
    import re

    for part in re.findall(r"[^.\[\]]+|\[\d+\]", path):
        d = d[int(part[1:-1])] if part.startswith("[") else d[part]
    return d


def _has_bool(v: Any) -> bool:
    if isinstance(v, (bool, np.bool_)):
        return True
    return isinstance(v, (list, tuple)) and any(_has_bool(x) for x in v)


class _Section(BaseModel):
    """A config section: unknown keys refused, types checked on construction and on assignment (a
    section instance given as a value is validated again, never shared), booleans refused in number
    fields. The numeric ranges are the core's: [`Config.validate()`][avservo.config.Config.validate]."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, revalidate_instances="always")

    @model_validator(mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, data: Any) -> Any:
        """pydantic would read True as 1.0 in a number field; refuse it (the core does too). Runs on
        construction and on assignment."""
        items = data.items() if isinstance(data, dict) else vars(data).items() if isinstance(data, BaseModel) else ()
        for k, v in items:
            f = cls.model_fields.get(k)
            if f is not None and f.annotation is not bool and _has_bool(v):
                raise ValueError(f"{k} = {v!r}: expected a number, not a boolean")
        return data

    def model_copy(self, *, update: Optional[Mapping[str, Any]] = None, deep: bool = False) -> Any:
        """A copy with ``update`` applied and validated (types; a whole [`Config`][avservo.config.Config] also gets the
        core's range checks). Unlike pydantic's default it never skips validation; always deep."""
        d = self.model_dump()
        d.update(update or {})
        return type(self).model_validate(d)


def _field(default: Any = ..., *, doc: str, unit: str, limits: Optional[str] = None, **kw: Any) -> Any:
    """A config field with what the reference shows (docs/reference/config.md): its description, unit
    (``"1"`` dimensionless, ``"-"`` a choice or a flag) and the range the core checks (``limits``, text)."""
    extra: dict[str, Any] = {"unit": unit}
    if limits is not None:
        extra["limits"] = limits
    return Field(default, description=doc, json_schema_extra=extra, **kw)


class Camera(_Section):
    """Eq. (1)-(2). f [m], Z [m], alpha [px/m], phi [rad], y_c0 [px] (None: start on y_cd(0))."""

    f: float = _field(doc="focal length, eq. (2)", unit="m", limits="> 0")
    Z: float = _field(doc="depth of the image plane, eq. (2) (negative in every preset)", unit="m",
                      limits="finite, nonzero")
    alpha_1: float = _field(doc="scale factor of the first image axis, eq. (2)", unit="px/m", limits="> 0")
    alpha_2: float = _field(doc="scale factor of the second image axis, eq. (2)", unit="px/m", limits="> 0")
    phi: float = _field(doc="rotation of the camera about its optical axis, R(phi) in eq. (2)", unit="rad",
                        limits="in (-pi/2, pi/2)")
    y_c0: Annotated[Optional[Pair], BeforeValidator(_auto)] = _field(
        None, doc="image offset of eq. (1); None (auto): y_cd(0) - K_p k(q(0)), the arm starts on the desired "
        "image point", unit="px", limits="finite")


class Arm(_Section):
    """Planar two-link arm of Sec. 6: masses [kg], lengths [m], inertias [kg m^2], g [m/s^2]."""

    m1: float = _field(doc="mass of link 1 (Sec. 6)", unit="kg", limits="> 0")
    m2: float = _field(doc="mass of link 2 (Sec. 6)", unit="kg", limits="> 0")
    l1: float = _field(doc="length of link 1, eq. (46)-(47)", unit="m", limits="> 0")
    l2: float = _field(doc="length of link 2, eq. (46)-(47)", unit="m", limits="> 0")
    lc1: float = _field(doc="distance from joint 1 to the centre of mass of link 1", unit="m", limits=">= 0")
    lc2: float = _field(doc="distance from joint 2 to the centre of mass of link 2", unit="m", limits=">= 0")
    I1: float = _field(doc="inertia of link 1 about its centre of mass", unit="kg m^2", limits=">= 0")
    I2: float = _field(doc="inertia of link 2 about its centre of mass", unit="kg m^2",
                       limits=">= 0, and I2 + m2 lc2^2 > 0")
    g: float = _field(doc="gravity acceleration (0: the horizontal-plane reading of Sec. 6)", unit="m/s^2",
                      limits=">= 0")


class Control(_Section):
    """Gains: K_D diag, lambda_ (cascade and Slotine-Li), Gamma diag, lambda_c, lambda_0, gamma_i."""

    K_D: Pair = _field(doc="Slotine-Li damping gain (diagonal), eq. (9) (N s/m with motion = 'cartesian')",
                       unit="N m s/rad", limits="> 0")
    lambda_: float = _field(doc="cascade and Slotine-Li gain lambda, G(s) = s + lambda, eq. (8), (14), (16)",
                            unit="1/s", limits="> 0")
    Gamma: Five = _field(doc="parameter adaptation gain (diagonal), eq. (10)", unit="[a_k]^2/J", limits="> 0")
    lambda_c: float = _field(doc="reference-model and filter pole, G_m = lambda_c^2/(s + lambda_c)^2, eq. (18), (31)",
                             unit="1/s", limits="> 0")
    lambda_0: float = _field(doc="observer pole, Lambda(s) = s + lambda_0, eq. (20)-(24)", unit="1/s", limits="> 0")
    gamma_1: float = _field(doc="adaptation gain of theta_1, eq. (41) (paper: 10; see docs/choices.md)",
                            unit="m/px^3", limits=">= 0")
    gamma_2: float = _field(doc="adaptation gain of theta_2, eq. (41) (paper: 10; see docs/choices.md)",
                            unit="m/px^3", limits=">= 0")
    sgn_d: Annotated[Optional[Pair], BeforeValidator(_auto)] = _field(
        None, doc="signs of d_1, d_2 in eq. (41); None (auto): from K_p's leading principal minors", unit="1",
        limits="each +1 or -1")
    cascade: Literal["consistent", "literal"] = _field(
        "consistent", doc="'consistent': x_r = J qdot_r, dx_r/dt = v + lambda J sigma; 'literal': dx_r/dt = v + "
        "lambda sigma as printed in Sec. 6", unit="-")
    motion: Literal["joint", "cartesian"] = _field(
        "joint", doc="'joint': Slotine-Li in joint space (Sec. 6); 'cartesian': eq. (8)-(10) as written", unit="-")


class PaperReference(_Section):
    """Eq. (48)-(49): r_1 = c1 sin(w_r t) + c2 + c4 sin(1.5 w_r t), r_2 = c1 sin(w_r t + c5) + c3 +
    c4 sin(1.5 w_r t + c5)."""

    kind: Literal["paper"] = _field("paper", doc="the paper's reference, eq. (48)-(49)", unit="-")
    w_r: float = _field(doc="angular frequency w_r, eq. (48)-(49)", unit="rad/s", limits=">= 0")
    c1: float = _field(doc="amplitude of the w_r terms, eq. (48)-(49)", unit="px", limits="finite")
    c2: float = _field(doc="offset of r_1, eq. (48)", unit="px", limits="finite")
    c3: float = _field(doc="offset of r_2, eq. (49)", unit="px", limits="finite")
    c4: float = _field(doc="amplitude of the 1.5 w_r terms, eq. (48)-(49)", unit="px", limits="finite")
    c5: float = _field(doc="phase of r_2, eq. (49)", unit="rad", limits="finite")


class ConstantReference(_Section):
    """``reference.kind = "constant"``: r(t) = value [px]."""

    kind: Literal["constant"] = _field("constant", doc="a constant reference", unit="-")
    value: Annotated[Pair, BeforeValidator(_listify)] = _field(doc="r(t) = value", unit="px", limits="finite")


class SinusoidTerm(_Section):
    """One term of a sinusoids reference: amplitude_i sin(omega t + phase_i) [px, rad/s, rad]."""

    amplitude: Pair = _field(doc="amplitude per image axis", unit="px", limits="finite")
    omega: float = _field(doc="angular frequency", unit="rad/s", limits="finite")
    phase: Pair = _field(doc="phase per image axis", unit="rad", limits="finite")


class SinusoidsReference(_Section):
    """r_i = offset_i + sum_k amplitude_ki sin(omega_k t + phase_ki)."""

    kind: Literal["sinusoids"] = _field("sinusoids", doc="a sum of sinusoids", unit="-")
    offset: Pair = _field(doc="constant part of r", unit="px", limits="finite")
    terms: list[SinusoidTerm] = _field(doc="the sinusoidal terms (amplitude, omega, phase)", unit="-")


class SampledReference(_Section):
    """Linear interpolation of (t, values), held constant outside [t_0, t_end]."""

    kind: Literal["sampled"] = _field("sampled", doc="a sampled reference, linearly interpolated", unit="-")
    t: Annotated[list[float], BeforeValidator(_listify)] = _field(doc="sample times", unit="s",
                                                                  limits="at least 1, strictly increasing")
    values: Annotated[list[Pair], BeforeValidator(_listify)] = _field(doc="r at the sample times, one row per t",
                                                                      unit="px", limits="finite")


Reference = Annotated[
    Union[PaperReference, ConstantReference, SinusoidsReference, SampledReference],
    Field(discriminator="kind"),
]


class Initial(_Section):
    """Initial states; filters 'zero' (paper's nulls) or 'steady_state' (docs/choices.md)."""

    q: Pair = _field(doc="joint angles q(0)", unit="rad", limits="finite")
    qdot: Pair = _field(doc="joint velocities qdot(0)", unit="rad/s", limits="finite")
    y_cd: Pair = _field(doc="desired image point y_cd(0) of the reference model, eq. (18)", unit="px", limits="finite")
    ydot_cd: Pair = _field(doc="desired image velocity ydot_cd(0)", unit="px/s", limits="finite")
    theta_1: Triple = _field(doc="theta_1(0) of the visual servo, eq. (40)-(42)", unit="m/px (entry 3: 1)",
                             limits="finite")
    theta_2: Pair = _field(doc="theta_2(0) of the visual servo, eq. (40)-(42)", unit="m/px", limits="finite")
    a_hat: Annotated[Optional[Five], BeforeValidator(_auto)] = _field(
        None, doc="a_hat(0), the estimate of the arm parameters a; None (auto): a_hat_ratio times a",
        unit="a1-a3 kg m^2, a4-a5 N m", limits="finite")
    a_hat_ratio: float = _field(doc="a_hat(0) = a_hat_ratio a when a_hat is None (Sec. 6: 0.9)", unit="1",
                                limits="finite")
    filters: Literal["zero", "steady_state"] = _field(
        doc="initial filter states: 'zero' (the paper's nulls) or 'steady_state' (no huge first command; "
        "docs/choices.md)", unit="-")


class Solver(_Section):
    """dopri5, tsit5, dop853, bdf, adams or lsoda (adaptive, rtol/atol) or rk4 (fixed dt); output every
    output_dt or at t_eval [s]."""

    method: Literal["dopri5", "tsit5", "dop853", "rk4", "bdf", "adams", "lsoda"] = _field(
        doc="integrator: adaptive 'tsit5', 'dopri5', 'dop853', fixed-step 'rk4' (continuous loop only), or the "
        "variable-order multistep methods (continuous loop only): implicit 'bdf' (BDF/NDF orders 1-5 of ode15s), "
        "'adams' (Adams-Moulton orders 1-12 of LSODA's non-stiff mode) and 'lsoda' (both, with LSODA's automatic "
        "switching; docs/choices.md, Integrator)", unit="-")
    duration: float = _field(doc="simulated time", unit="s", limits="> 0")
    rtol: float = _field(doc="relative tolerance of the adaptive methods", unit="1", limits="> 0")
    atol: float = _field(doc="absolute tolerance of the adaptive methods (on every state, in its unit)", unit="1",
                         limits="> 0")
    dt: float = _field(doc="step of rk4", unit="s", limits="> 0 (rk4: <= duration)")
    output_dt: float = _field(doc="spacing of the output grid 0, output_dt, ..., duration", unit="s",
                              limits="> 0, at most 5e6 output samples")
    t_eval: Annotated[Optional[list[float]], BeforeValidator(_auto)] = _field(
        None, doc="explicit output times (overrides output_dt); None: the output_dt grid", unit="s",
        limits="1 to 5e6 times in [0, duration], strictly increasing")
    max_steps: int = _field(doc="step budget of a run (a run that needs more stops early)", unit="steps",
                            limits=">= 1", ge=1, le=10**15)
    singular_tol: float = _field(doc="stop when |sin q2| < singular_tol, assumption (A2)", unit="1",
                                 limits="in (0, 1)")


class Sampling(_Section):
    """Which loop runs: 'continuous' (one ODE, Sec. 6) or 'sampled' (hybrid loop of
    docs/architecture.md). controller_rate [Hz]; vs_update 'on_frame' (visual servo at frames) or
    'every_tick' (at every tick on the held frame); seed of the run; plant_rk4_step [s]: 0, the arm
    between events by the adaptive pair of solver.method, > 0, by classic RK4 steps of at most this length."""

    mode: Literal["continuous", "sampled"] = _field(
        "continuous", doc="'continuous': one ODE (Sec. 6); 'sampled': the hybrid loop of docs/architecture.md", unit="-")
    controller_rate: float = _field(1000.0, doc="rate of the controller's ticks (sampled mode, avservo.Controller)",
                                    unit="Hz", limits="in [1e-3, 1e6]")
    vs_update: Literal["every_tick", "on_frame"] = _field(
        "on_frame", doc="'on_frame': the visual servo runs at the frames, v held between them; 'every_tick': at "
        "every tick on the held frame", unit="-")
    seed: int = _field(0, doc="seed of the run's random streams (the camera's: noise, drops, outliers)", unit="1",
                       limits="integer in [0, 2^64 - 1]", ge=0, le=2**64 - 1)
    plant_rk4_step: float = _field(
        0.0, doc="the arm between events (sampled mode): 0, the adaptive pair of solver.method; > 0, classic RK4 "
        "steps of at most this length, each segment in equal steps (docs/choices.md)", unit="s", limits=">= 0")


class Vision(_Section):
    """The camera as a sensor (sampled mode): rate [Hz], latency [s], noise_std [px],
    quantization [px] (0: none), drop_rate, drop_model 'bernoulli' | 'gilbert', burst_length [frames],
    outlier_rate, outlier_std [px]."""

    rate: float = _field(60.0, doc="frame rate 1/T_v", unit="Hz", limits="in [1e-3, 1e6]")
    latency: float = _field(0.0, doc="exposure-to-delivery latency", unit="s", limits=">= 0, at most 62 camera periods")
    noise_std: float = _field(0.0, doc="standard deviation of the Gaussian pixel noise per axis", unit="px",
                              limits=">= 0")
    quantization: float = _field(0.0, doc="pixel quantization step (0: none)", unit="px", limits=">= 0")
    drop_rate: float = _field(0.0, doc="stationary fraction of dropped frames", unit="1", limits="in [0, 0.99]")
    drop_model: Literal["bernoulli", "gilbert"] = _field(
        "bernoulli", doc="'bernoulli': independent drops; 'gilbert': drops in bursts", unit="-")
    burst_length: float = _field(5.0, doc="mean length of a burst of drops (gilbert)", unit="frames",
                                 limits="in [1, 1e6], >= drop_rate/(1 - drop_rate) (gilbert)")
    outlier_rate: float = _field(0.0, doc="probability that a frame carries an outlier", unit="1", limits="in [0, 1]")
    outlier_std: float = _field(50.0, doc="standard deviation of an outlier per axis", unit="px", limits=">= 0")


class Encoder(_Section):
    """Joint encoders (sampled mode): counts_per_rev (0: exact), velocity 'exact' | 'difference',
    velocity_cutoff [Hz] of the first-order filter on the difference (0: none)."""

    counts_per_rev: int = _field(0, doc="encoder counts per revolution (0: exact q)", unit="counts/rev",
                                 limits="integer in [0, 2^40]", ge=0)
    velocity: Literal["exact", "difference"] = _field(
        "exact", doc="'exact' qdot, or 'difference': the backward difference of the counts", unit="-")
    velocity_cutoff: float = _field(0.0, doc="cutoff of the first-order filter on the difference (0: none)",
                                    unit="Hz", limits=">= 0")


class Actuator(_Section):
    """Per-joint torque saturation tau_max [N m] and rate limit tau_rate_max [N m/s]; None: none."""

    tau_max: Annotated[Optional[Pair], BeforeValidator(_auto)] = _field(
        None, doc="torque saturation per joint (None: none)", unit="N m", limits="> 0")
    tau_rate_max: Annotated[Optional[Pair], BeforeValidator(_auto)] = _field(
        None, doc="torque rate limit per joint (None: none)", unit="N m/s", limits="> 0")


class Supervisor(_Section):
    """Safety supervisor (sampled mode): hold_frames, sin_q2_min, freeze_on_saturation,
    stop_damping [N m s/rad] of the safe stop tau = -K_s qdot."""

    hold_frames: int = _field(10, doc="lost frames (camera periods) held before the safe stop; also encoder ticks",
                              unit="frames", limits="integer in [0, 2^32 - 1]", ge=0, le=2**32 - 1)
    sin_q2_min: float = _field(0.05, doc="safe stop when |sin q2| falls below it", unit="1", limits="in [0, 0.999]")
    freeze_on_saturation: bool = _field(False, doc="freeze the adaptation while the torque saturates (anti-windup)",
                                        unit="-")
    stop_damping: Pair = _field((50.0, 5.0), doc="damping K_s of the safe stop tau = -K_s qdot", unit="N m s/rad",
                                limits=">= 0")


class ControllerChoice(_Section):
    """Which controller runs (docs/baselines.md): 'paper' (the default, with the options of
    ``robust``), 'kelly', 'ibvs', 'broyden' or 'adaptive_jacobian' (these need sampling.mode =
    'sampled')."""

    kind: Literal["paper", "kelly", "ibvs", "broyden", "adaptive_jacobian"] = _field(
        "paper", doc="the controller: 'paper' or a baseline of docs/baselines.md (sampled mode only)", unit="-")


class Calibration(_Section):
    """What the baselines believe of the camera: (1 + scale_error) times the true scale, phi +
    phi_error [rad], y_c0 + offset_error [px] (eq. (B1) of docs/baselines.md)."""

    scale_error: float = _field(0.0, doc="believed scale = (1 + scale_error) times the true one, eq. (B1)", unit="1",
                                limits="> -1")
    phi_error: float = _field(0.0, doc="believed phi = phi + phi_error, eq. (B1)", unit="rad",
                              limits="camera.phi + phi_error in (-pi/2, pi/2)")
    offset_error: Pair = _field((0.0, 0.0), doc="believed y_c0 = y_c0 + offset_error (enters no law)", unit="px",
                                limits="finite")


class Kelly(_Section):
    """Kelly (1996) image PD with gravity compensation: K_p [N/px], K_v [N m s/rad], desired-velocity
    feedforward on/off."""

    K_p: Pair = _field((2.0, 2.0), doc="image proportional gain, eq. (K1)", unit="N/px", limits="> 0")
    K_v: Pair = _field((200.0, 20.0), doc="joint damping, eq. (K1)", unit="N m s/rad", limits="> 0")
    feedforward: bool = _field(True, doc="desired-velocity feedforward K_v (K_p_hat J)^-1 ydot_cd", unit="-")


class Ibvs(_Section):
    """Calibrated IBVS: image rate lambda_ [1/s], computed-torque velocity gain K_v [1/s]
    (also the loops of 'broyden')."""

    lambda_: float = _field(10.0, doc="image convergence rate, eq. (I1)", unit="1/s", limits="> 0")
    K_v: Pair = _field((50.0, 50.0), doc="computed-torque velocity-loop gain, eq. (I2)", unit="1/s", limits="> 0")


class Broyden(_Section):
    """Broyden image-Jacobian update: step alpha in (0, 1], least joint motion min_step [rad]."""

    alpha: float = _field(1.0, doc="step of the Broyden update, eq. (B2)", unit="1", limits="in (0, 1]")
    min_step: float = _field(2e-3, doc="least joint motion between two updates", unit="rad", limits="> 0")


class AdaptiveJacobian(_Section):
    """Cheah, Liu and Slotine (2006) in image space: alpha [1/s], K_p, K_v, K [N m s/rad], L_k, L_d,
    velocity_cutoff [Hz] of the frame-difference filter (0: none)."""

    alpha: float = _field(10.0, doc="weight of the image error in the sliding vector s, eq. (A3)", unit="1/s",
                          limits="> 0")
    K_p: Pair = _field((2e-3, 2e-3), doc="image proportional gain, eq. (A1)", unit="N m/px", limits="> 0")
    K_v: Pair = _field((2e-4, 2e-4), doc="image velocity gain, eq. (A1) (0: no velocity feedback)", unit="N m s/px",
                       limits=">= 0")
    K: Pair = _field((200.0, 20.0), doc="gain on the sliding vector s, eq. (A1)", unit="N m s/rad", limits="> 0")
    L_k: float = _field(10.0, doc="kinematic adaptation gain, eq. (A4) (0: no kinematic adaptation)", unit="1",
                        limits=">= 0")
    L_d: Five = _field((20.0, 20.0, 20.0, 20.0, 20.0), doc="dynamic adaptation gains, eq. (A5) (0: none)", unit="1",
                       limits=">= 0")
    velocity_cutoff: float = _field(20.0, doc="cutoff of the filter on frame differences (0: none)", unit="Hz",
                                    limits=">= 0")


class Robust(_Section):
    """Robust modifications of the paper's adaptation laws (10) and (41) (docs/baselines.md):
    leakage 'none' | 'sigma' | 'e1' with rates sigma_theta, sigma_a [1/s]; dead zones dead_zone_e
    [px] and dead_zone_sigma [rad/s]; projection boxes theta_min/max (theta_1, theta_2) and a_min/max
    (None: none)."""

    leakage: Literal["none", "sigma", "e1"] = _field("none", doc="leakage of (10) and (41): 'none', 'sigma' or 'e1'",
                                                     unit="-")
    sigma_theta: float = _field(0.0, doc="leakage rate of (41')", unit="1/s",
                                limits=">= 0 (one of sigma_theta, sigma_a > 0 with leakage)")
    sigma_a: float = _field(0.0, doc="leakage rate of (10')", unit="1/s", limits=">= 0")
    dead_zone_e: float = _field(0.0, doc="dead zone on |e_c| in (41') (0: none)", unit="px", limits=">= 0")
    dead_zone_sigma: float = _field(0.0, doc="dead zone on |sigma| in (10') (0: none)", unit="rad/s", limits=">= 0")
    theta_min: Annotated[Optional[Five], BeforeValidator(_auto)] = _field(
        None, doc="lower box of the theta projection (theta_1, theta_2; None: none)", unit="as theta_1, theta_2",
        limits="finite, with theta_max, holds the initial value")
    theta_max: Annotated[Optional[Five], BeforeValidator(_auto)] = _field(
        None, doc="upper box of the theta projection (None: none)", unit="as theta_1, theta_2",
        limits=">= theta_min, holds the initial value")
    a_min: Annotated[Optional[Five], BeforeValidator(_auto)] = _field(
        None, doc="lower box of the a_hat projection (None: none)", unit="as a", limits="finite, with a_max")
    a_max: Annotated[Optional[Five], BeforeValidator(_auto)] = _field(
        None, doc="upper box of the a_hat projection (None: none)", unit="as a", limits=">= a_min")


class Compensation(_Section):
    """Delay compensation of the real-camera variant (docs/real-camera.md, sampled loop):
    exposure_encoders (frames carry the encoder angles latched at exposure), latency [s] known
    (None/nan: from the frame's exposure time), predictor (image point advanced to now with K_p_hat
    from theta), time_aligned (error and regressor of (41) at the exposure time)."""

    exposure_encoders: bool = _field(False, doc="frames carry the encoder angles latched at exposure", unit="-")
    latency: Annotated[Optional[float], BeforeValidator(_nan_none)] = _field(
        None, doc="known latency (None/nan: from the frame's exposure time)", unit="s", limits=">= 0")
    predictor: bool = _field(False, doc="the image predictor (RC5): the image point advanced to now with K_p_hat from theta", unit="-")
    time_aligned: bool = _field(False, doc="error and regressor of (41) at the exposure time", unit="-")


class Adaptation(_Section):
    """The sampled adaptation of a_hat and theta (docs/real-camera.md): discretization 'euler' |
    'implicit', normalized gradient with mu_theta, mu_a, per-parameter gains gamma_theta_1 (3),
    gamma_theta_2 (2) (None: control.gamma_1, gamma_2), warn_ratio of the event adaptation_stiff."""

    discretization: Literal["euler", "implicit"] = _field("euler", doc="'euler' (the paper's sampled scheme) or 'implicit', eq. (RC9)",
                                                          unit="-")
    normalized: bool = _field(False, doc="normalized gradient G / (1 + mu |Y|^2), eq. (RC7)", unit="-")
    mu_theta: float = _field(0.0, doc="mu of (RC7) in the theta law (RC9a)", unit="1/|Psi_i|^2", limits=">= 0")
    mu_a: float = _field(0.0, doc="mu of (RC7) in the a_hat law (RC9c)", unit="1/|Y|_F^2", limits=">= 0")
    gamma_theta_1: Annotated[Optional[Triple], BeforeValidator(_auto)] = _field(
        None, doc="per-entry gains of theta_1 (None: control.gamma_1)", unit="as control.gamma_1", limits=">= 0")
    gamma_theta_2: Annotated[Optional[Pair], BeforeValidator(_auto)] = _field(
        None, doc="per-entry gains of theta_2 (None: control.gamma_2)", unit="as control.gamma_2", limits=">= 0")
    warn_ratio: float = _field(1.0, doc="the event adaptation_stiff when rho of (RC8) reaches it (euler only)", unit="1", limits="> 0")


class Start(_Section):
    """A start a real robot can make (docs/real-camera.md): reference_blend [s], theta0 'config' |
    'guess' | 'identify', guess_phi [rad], guess_scale [px/m] (f alpha / Z, signed; None/nan: unset),
    identify_duration [s], identify_amplitude [rad]."""

    reference_blend: float = _field(0.0, doc="T_b of the reference blend (RC11) (0: none)",
                                    unit="s", limits=">= 0")
    theta0: Literal["config", "guess", "identify"] = _field(
        "config", doc="theta(0): 'config' (initial.theta_*), 'guess' (RC15) or 'identify' (RC12)-(RC16)", unit="-")
    guess_phi: float = _field(0.0, doc="guessed roll phi_g of (RC15)", unit="rad", limits="finite")
    guess_scale: Annotated[Optional[float], BeforeValidator(_nan_none)] = _field(
        None, doc="guessed signed scale s_g = f alpha / Z of (RC15) (None/nan: unset; needed by theta0 = 'guess')", unit="px/m",
        limits="finite, nonzero")
    identify_duration: float = _field(0.5, doc="T of the identification motion (RC12)",
                                      unit="s", limits="> 0")
    identify_amplitude: float = _field(0.05, doc="A of the identification motion (RC12)", unit="rad",
                                       limits="> 0")


class Config(_Section):
    """A complete closed-loop simulation config. Build it with [`preset()`][avservo.config.preset]."""

    camera: Camera = Field(description="the camera, eq. (1)-(2)", json_schema_extra={"unit": "-"})
    arm: Arm = Field(description="the planar two-link arm of Sec. 6", json_schema_extra={"unit": "-"})
    control: Control = Field(description="the controller's gains", json_schema_extra={"unit": "-"})
    reference: Reference = Field(description="the external reference r of the reference model, eq. (18), (48)-(49)", json_schema_extra={"unit": "-"})
    initial: Initial = Field(description="the initial states", json_schema_extra={"unit": "-"})
    solver: Solver = Field(description="the integrator and the output grid", json_schema_extra={"unit": "-"})
    sampling: Sampling = Field(default_factory=Sampling, description="which loop runs (continuous or sampled) and its rates", json_schema_extra={"unit": "-"})
    vision: Vision = Field(default_factory=Vision, description="the camera as a sensor (sampled mode)", json_schema_extra={"unit": "-"})
    encoder: Encoder = Field(default_factory=Encoder, description="the joint encoders (sampled mode)", json_schema_extra={"unit": "-"})
    actuator: Actuator = Field(default_factory=Actuator, description="torque limits (sampled mode)", json_schema_extra={"unit": "-"})
    supervisor: Supervisor = Field(default_factory=Supervisor, description="the safety supervisor (sampled mode)", json_schema_extra={"unit": "-"})
    controller: ControllerChoice = Field(default_factory=ControllerChoice, description="which controller runs (docs/baselines.md)", json_schema_extra={"unit": "-"})
    calibration: Calibration = Field(default_factory=Calibration, description="what the baselines believe of the camera", json_schema_extra={"unit": "-"})
    kelly: Kelly = Field(default_factory=Kelly, description="Kelly (1996) baseline", json_schema_extra={"unit": "-"})
    ibvs: Ibvs = Field(default_factory=Ibvs, description="calibrated IBVS baseline", json_schema_extra={"unit": "-"})
    broyden: Broyden = Field(default_factory=Broyden, description="Broyden baseline", json_schema_extra={"unit": "-"})
    adaptive_jacobian: AdaptiveJacobian = Field(default_factory=AdaptiveJacobian, description="Cheah-Liu-Slotine (2006) baseline", json_schema_extra={"unit": "-"})
    robust: Robust = Field(default_factory=Robust, description="robust modifications of (10) and (41)", json_schema_extra={"unit": "-"})
    compensation: Compensation = Field(default_factory=Compensation, description="delay compensation of the real-camera variant", json_schema_extra={"unit": "-"})
    adaptation: Adaptation = Field(default_factory=Adaptation, description="sampled adaptation of the real-camera variant", json_schema_extra={"unit": "-"})
    start: Start = Field(default_factory=Start, description="the start of the real-camera variant", json_schema_extra={"unit": "-"})

    def to_json(self) -> str:
        """The JSON document the core reads; non-finite numbers are refused by field name
        (JSON cannot carry them)."""
        d = self.model_dump()
        bad = _nonfinite(d, "")
        if bad:
            value = eval_path(d, bad)
            raise ConfigError(f"{bad} = {value}: must be finite")
        return json.dumps(d, allow_nan=False)

    def check(self) -> "Config":
        """Run the core's range checks; raises ConfigError naming the field."""
        _core.validate(self.to_json())
        return self

    def validate(self) -> "Config":  # type: ignore[override]
        """Validate this config as it stands, after assignments: every type again (pydantic, also
        inside lists changed in place) and the core's range checks. Raises ConfigError naming the
        field; returns self. An assignment (``cfg.camera.phi = 0.5``) checks the type at once; the
        ranges, which may depend on several fields, are checked here and by every run (simulate,
        simulate_many, Controller)."""
        with warnings.catch_warnings():  # a wrong type changed in place: the error below says which
            warnings.simplefilter("ignore")
            d = self.model_dump()
        validated(d)
        return self

    def model_copy(self, *, update: Optional[Mapping[str, Any]] = None, deep: bool = False) -> "Config":
        """``with_overrides(self, update)``: nested or dotted overrides, validated (types and ranges)."""
        return with_overrides(self, dict(update or {}))


PRESETS: tuple[str, ...] = tuple(_core.presets())


_INDEXED = re.compile(r"^([A-Za-z_]\w*)\[(\d+)\]$")


def _nest(over: Mapping[str, Any], path: str = "") -> dict[str, Any]:
    """Dotted keys expanded: {"camera.phi": 0.5, "camera": {"f": 0.01}} -> {"camera": {"phi": 0.5, "f": 0.01}}
    (in order; a later value for the same field wins). "initial.q[1]" sets one entry of a vector."""
    out: dict[str, Any] = {}
    for k, v in over.items():
        if isinstance(v, BaseModel):
            v = v.model_dump()
        parts = k.split(".") if isinstance(k, str) else [k]
        if any(p == "" for p in parts):
            raise ConfigError(f"bad config key {path + str(k)!r}; use SECTION.FIELD, e.g. 'camera.phi'")
        if isinstance(v, dict):
            v = _nest(v, f"{path}{k}.")
        for p in reversed(parts[1:]):
            v = {p: v}
        _put(out, parts[0], v)
    return out


def _put(d: dict[Any, Any], k: Any, v: Any) -> None:
    if isinstance(v, dict) and isinstance(d.get(k), dict):
        for kk, vv in v.items():
            _put(d[k], kk, vv)
    else:
        d[k] = v


def _merge(base: dict[str, Any], over: dict[str, Any], path: str = "") -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        here = f"{path}{k}"
        m = _INDEXED.match(k) if isinstance(k, str) else None
        if m and m.group(1) in out:  # "q[1]": one entry of a vector
            name, i = m.group(1), int(m.group(2))
            cur = out[name]
            if not isinstance(cur, (list, tuple)):
                what = "auto" if cur is None else type(cur).__name__
                raise ConfigError(f"{here}: {path}{name} is {what}, not a vector; set {path}{name} whole")
            if i >= len(cur):
                raise ConfigError(f"{here}: index out of range; {path}{name} has {len(cur)} entries")
            cur = list(cur)
            cur[i] = v
            out[name] = cur
            continue
        if k not in out:
            raise ConfigError(f"unknown config key {here!r}; valid keys here: {', '.join(sorted(out))}")
        if isinstance(v, dict) and isinstance(out[k], dict):
            if k == "reference" and "kind" in v and v["kind"] != out[k].get("kind"):
                out[k] = copy.deepcopy(v)  # another kind of reference: replace, do not merge
            else:
                out[k] = _merge(out[k], v, here + ".")
        else:
            out[k] = v
    return out


def validated(d: dict[str, Any]) -> Config:
    """``d`` validated as a [`Config`][avservo.config.Config]; ConfigError naming the first bad field otherwise."""
    try:
        cfg = Config.model_validate(d)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"] if not (isinstance(p, str) and p in {"paper", "constant", "sinusoids", "sampled"}))
        msg = err["msg"]
        if err["type"] == "value_error" and msg.startswith("Value error, ") and isinstance(err.get("input"), dict):
            raise ConfigError(f"{loc}.{msg[len('Value error, '):]}") from None  # a section's own check, per field
        raise ConfigError(f"{loc}: {msg} (got {err.get('input')!r})") from None
    return cfg.check()


def preset(name: str = "default", overrides: Optional[Mapping[str, Any]] = None) -> Config:
    """A built-in preset ('paper': Sec. 6 literally; 'default': paper + tractable choices),
    optionally with overrides, nested (``{"control": {"gamma_1": 1e-5}}``), dotted
    (``{"control.gamma_1": 1e-5, "initial.q[1]": 1.2}``) or both, applied in order."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}")
    base = json.loads(_core.preset_json(name))
    return validated(_merge(base, _nest(overrides or {})))


def with_overrides(cfg: Config, overrides: Mapping[str, Any]) -> Config:
    """A copy of ``cfg`` with overrides (nested, dotted or both, as [`preset()`][avservo.config.preset]) applied and
    validated; ``cfg`` is not changed."""
    return validated(_merge(cfg.model_dump(), _nest(overrides)))


def _toml_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _toml_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_toml_ready(v) for v in x]
    return "auto" if x is None else x


def dump_config(cfg: Config) -> str:
    """The complete config as TOML (None written as "auto"); load_config reads it back exactly."""
    import tomli_w

    return tomli_w.dumps(_toml_ready(cfg.model_dump()))


def load_config(path: str | Path) -> Config:
    """A TOML config. Missing keys come from the preset named by a top-level ``preset`` key
    (default 'default'), so a file may hold only what differs."""
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"config file not found: {p}")
    try:
        d = parse_toml(p.read_text(encoding="utf-8"))
    except (ConfigError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: {e}") from None
    base = d.pop("preset", "default")
    if not isinstance(base, str):
        raise ConfigError(f"{p}: preset: expected a preset name (a string), got {base!r}")
    return preset(base, d)


TOML_MAX_DEPTH = 32
"""The deepest nesting of tables and arrays a TOML file of avservo may have (a config needs 4)."""


def parse_toml(text: str) -> dict[str, Any]:
    """``tomllib.loads(text)``, or ConfigError ("invalid TOML: ...") for bad TOML, including a document
    nested deeper than `TOML_MAX_DEPTH` (which would otherwise reach Python's recursion limit)."""
    import tomllib

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"invalid TOML: {e}") from None
    except RecursionError:
        raise ConfigError(f"invalid TOML: nested more than {TOML_MAX_DEPTH} levels deep") from None
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:  # iterative: the check itself must not recurse
        x, depth = stack.pop()
        if depth > TOML_MAX_DEPTH:
            raise ConfigError(f"invalid TOML: nested more than {TOML_MAX_DEPTH} levels deep")
        if isinstance(x, dict):
            stack.extend((v, depth + 1) for v in x.values())
        elif isinstance(x, list):
            stack.extend((v, depth + 1) for v in x)
    return doc


# Where each value comes from: ("paper", where) | ("unspecified", our choice) | ("choice", why).
_PAPER = ("paper", "Sec. 6")
_PROVENANCE: dict[str, tuple[str, str]] = {
    **{f"camera.{k}": _PAPER for k in ("f", "Z", "alpha_1", "alpha_2", "phi")},
    "camera.y_c0": ("unspecified", "auto: y_c0 = y_cd(0) - K_p k(q(0)), the arm starts on the desired image point (pitfalls 2)"),
    **{f"arm.{k}": ("paper", "Sec. 6, Kelly (1996)") for k in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2")},
    "arm.g": ("paper", "Sec. 6, Kelly (1996); yet Sec. 6 also says the arm moves on a horizontal plane, where gravity "
                       "would do no work: kept as printed in a4, a5; g = 0 is the horizontal-plane reading"),
    "control.K_D": _PAPER,
    "control.lambda_": _PAPER,
    "control.Gamma": ("paper", "Sec. 6: Gamma = 20 I"),
    "control.lambda_c": _PAPER,
    "control.lambda_0": _PAPER,
    "control.gamma_1": _PAPER,
    "control.gamma_2": _PAPER,
    "control.sgn_d": ("unspecified", "auto: signs of d_i from K_p's leading principal minors; Table 1 omits sgn(d_i) (pitfalls 1)"),
    "control.cascade": ("choice", "paper: literal; Sec. 6 prints v = d/dt(J qdot_r) - lambda sigma, which adds the "
                                  "joint-space sigma to a Cartesian signal; consistent maps it to J sigma: x_r = J qdot_r, "
                                  "dx_r/dt = v + lambda J sigma"),
    "control.motion": ("paper", "Sec. 6: Slotine-Li in joint space; 'cartesian' offers (8)-(10) as written"),
    **{f"reference.{k}": ("paper", "eq. (48)-(49), Sec. 6") for k in ("kind", "w_r", "c1", "c2", "c3", "c4", "c5")},
    "initial.q": _PAPER,
    "initial.qdot": ("paper", "Sec. 6: 'all other initial states are nulls'"),
    "initial.y_cd": _PAPER,
    "initial.ydot_cd": ("paper", "Sec. 6: 'all other initial states are nulls'"),
    "initial.theta_1": _PAPER,
    "initial.theta_2": _PAPER,
    "initial.a_hat": ("paper", "Sec. 6: a_hat(0) = 0.9 a"),
    "initial.a_hat_ratio": ("paper", "Sec. 6: a_hat(0) = 0.9 a"),
    "initial.filters": ("paper", "Sec. 6: 'all other initial states are nulls'"),
    "solver.method": ("unspecified", "the paper names no integrator; the adaptive pair on the work-precision front for the preset's loop (docs/choices.md, Integrator)"),
    "solver.duration": ("unspecified", "the paper gives no horizon; 100 s shows convergence"),
    "solver.rtol": ("unspecified", "our choice"),
    "solver.atol": ("unspecified", "our choice"),
    "solver.dt": ("unspecified", "RK4 step, our choice"),
    "solver.output_dt": ("unspecified", "our choice"),
    "solver.t_eval": ("unspecified", "our choice"),
    "solver.max_steps": ("unspecified", "step budget, our choice"),
    "solver.singular_tol": ("unspecified", "stop when |sin q2| < tol, assumption (A2)"),
    "sampling.mode": ("unspecified", "the paper simulates in continuous time; 'sampled' is the hybrid loop of docs/architecture.md"),
    "sampling.controller_rate": ("choice", "1 kHz, a typical torque-loop rate (sampled mode only)"),
    "sampling.vs_update": ("choice", "on_frame: the visual servo runs at the frames, v held between them; it tracks better than every_tick below the controller rate (sensing study of the reproduction report)"),
    "sampling.seed": ("choice", "seed of the run's random streams"),
    "sampling.plant_rk4_step": ("choice", "0: the arm between events by the adaptive pair of solver.method; RK4 at 1e-3 s is "
                                          "the cheaper option (docs/choices.md, bench/results.md section hybrid_scan)"),
    **{f"vision.{k}": ("choice", "sensor model, not in the paper (sampled mode only)") for k in (
        "rate", "latency", "noise_std", "quantization", "drop_rate", "drop_model", "burst_length", "outlier_rate", "outlier_std")},
    **{f"encoder.{k}": ("choice", "sensor model, not in the paper (sampled mode only)") for k in ("counts_per_rev", "velocity", "velocity_cutoff")},
    **{f"actuator.{k}": ("choice", "actuator limits, not in the paper (sampled mode only)") for k in ("tau_max", "tau_rate_max")},
    **{f"supervisor.{k}": ("choice", "safety supervisor, not in the paper (sampled mode only)") for k in (
        "hold_frames", "sin_q2_min", "freeze_on_saturation", "stop_damping")},
    "controller.kind": ("choice", "the paper's scheme; the baselines of docs/baselines.md are options (sampled mode only)"),
    **{f"calibration.{k}": ("choice", "what the baselines believe of the camera, not in the paper (docs/baselines.md)") for k in (
        "scale_error", "phi_error", "offset_error")},
    **{f"kelly.{k}": ("choice", "Kelly (1996) baseline gains, ours (docs/baselines.md)") for k in ("K_p", "K_v", "feedforward")},
    **{f"ibvs.{k}": ("choice", "IBVS baseline gains, ours (docs/baselines.md)") for k in ("lambda_", "K_v")},
    **{f"broyden.{k}": ("choice", "Broyden baseline settings, ours (docs/baselines.md)") for k in ("alpha", "min_step")},
    **{f"adaptive_jacobian.{k}": ("choice", "Cheah-Liu-Slotine (2006) baseline gains, ours (docs/baselines.md)") for k in (
        "alpha", "K_p", "K_v", "K", "L_k", "L_d", "velocity_cutoff")},
    **{f"robust.{k}": ("choice", "robust modification of (10) and (41), not in the paper (Ioannou and Sun 1996; docs/baselines.md)") for k in (
        "leakage", "sigma_theta", "sigma_a", "dead_zone_e", "dead_zone_sigma", "theta_min", "theta_max", "a_min", "a_max")},
    **{f"compensation.{k}": ("choice", "real-camera variant: delay compensation, not in the paper (docs/real-camera.md)") for k in (
        "exposure_encoders", "latency", "predictor", "time_aligned")},
    **{f"adaptation.{k}": ("choice", "real-camera variant: the sampled updates of θ and â, not in the paper (docs/real-camera.md)") for k in (
        "discretization", "normalized", "mu_theta", "mu_a", "gamma_theta_1", "gamma_theta_2", "warn_ratio")},
    **{f"start.{k}": ("choice", "real-camera variant: the start, not in the paper (docs/real-camera.md)") for k in (
        "reference_blend", "theta0", "guess_phi", "guess_scale", "identify_duration", "identify_amplitude")},
}
_DEFAULT_CHOICES = {
    "control.gamma_1": ("choice", "paper: 10, numerically intractable in pixel units; chosen from the gamma sweep of the reproduction report (pitfalls 4)"),
    "control.gamma_2": ("choice", "paper: 10, numerically intractable in pixel units; chosen from the gamma sweep of the reproduction report (pitfalls 4)"),
    "initial.filters": ("choice", "paper: nulls; steady state removes the huge first command (pitfalls 3)"),
}


def provenance(preset_name: str = "default") -> dict[str, tuple[str, str]]:
    """Source of every config field for a preset: 'paper', 'unspecified' (our reading) or 'choice'."""
    if preset_name not in PRESETS:
        raise ConfigError(f"unknown preset {preset_name!r}; valid presets: {', '.join(PRESETS)}")
    out = dict(_PROVENANCE)
    if preset_name == "default":
        out.update(_DEFAULT_CHOICES)
    return out


def flatten(cfg: Config) -> dict[str, Any]:
    """{"camera.f": 0.008, ...} for tables."""
    out: dict[str, Any] = {}
    for sec, vals in cfg.model_dump().items():
        for k, v in vals.items():
            out[f"{sec}.{k}"] = v
    return out


def random_sources(cfg: Config) -> tuple[str, ...]:
    """The fields that make a run depend on ``sampling.seed``: the camera's random stream is the only one
    (sampled mode), drawn for pixel noise (vision.noise_std > 0), dropped frames (vision.drop_rate > 0) and
    outliers (vision.outlier_rate > 0 with vision.outlier_std > 0). Empty: every seed gives the same run."""
    if cfg.sampling.mode != "sampled":
        return ()
    v = cfg.vision
    out = [name for name, on in (("vision.noise_std", v.noise_std > 0), ("vision.drop_rate", v.drop_rate > 0),
                                 ("vision.outlier_rate", v.outlier_rate > 0 and v.outlier_std > 0)) if on]
    return tuple(out)


def _type_text(tp: Any) -> str:
    """The type of a field as the reference shows it: float, int, bool, "a" or "b", float x 2, list of ..."""
    import typing

    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Annotated:
        return _type_text(args[0])
    if origin is Union:
        inner = [a for a in args if a is not type(None)]
        return " or ".join(_type_text(a) for a in inner) + (" or None" if len(inner) < len(args) else "")
    if origin is Literal:
        return " or ".join(json.dumps(a) for a in args)
    if origin is tuple:
        return f"{_type_text(args[0])} x {len(args)}"
    if origin is list:
        return f"list of {_type_text(args[0])}"
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return "tables (" + ", ".join(tp.model_fields) + ")"
    return getattr(tp, "__name__", str(tp))


#: the reference's unit of a choice or a flag (and of a section)
NO_UNIT = "-"
#: the unit of a dimensionless number
DIMENSIONLESS = "1"


def field_reference() -> list[dict[str, Any]]:
    """Every field of every config section as the reference shows it (docs/reference/config.md): path
    (``camera.f``; the reference kinds as ``reference[constant].value``), type, unit ([`DIMENSIONLESS`][avservo.config.DIMENSIONLESS]
    ``"1"``, [`NO_UNIT`][avservo.config.NO_UNIT] ``"-"`` for a choice or a flag), the range the core checks, the description, and
    the value in each preset (``presets``: name -> value; absent where a preset has no such field)."""
    dumps = {name: json.loads(_core.preset_json(name)) for name in PRESETS}
    rows: list[dict[str, Any]] = []
    kinds = (PaperReference, ConstantReference, SinusoidsReference, SampledReference)
    for sec, finfo in Config.model_fields.items():
        models: list[tuple[Optional[str], type[BaseModel]]]
        if sec == "reference":
            models = [(str(m.model_fields["kind"].default), m) for m in kinds]
        else:
            ann = finfo.annotation
            assert isinstance(ann, type) and issubclass(ann, BaseModel)
            models = [(None, ann)]
        for kind, model in models:
            for name, f in model.model_fields.items():
                extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
                presets = {p: d[sec][name] for p, d in dumps.items()
                           if name in d[sec] and (kind is None or d[sec].get("kind") == kind)}
                rows.append({"path": f"{sec}.{name}" if kind is None else f"{sec}[{kind}].{name}", "section": sec,
                             "kind": kind, "name": name, "type": _type_text(f.annotation), "unit": extra.get("unit"),
                             "limits": extra.get("limits"), "description": f.description, "presets": presets})
                if name == "terms":  # the table of one sinusoid term
                    base = rows[-1]["path"]
                    for tname, tf in SinusoidTerm.model_fields.items():
                        te = tf.json_schema_extra if isinstance(tf.json_schema_extra, dict) else {}
                        rows.append({"path": f"{base}[k].{tname}", "section": sec, "kind": kind,
                                     "name": f"terms[k].{tname}", "type": _type_text(tf.annotation),
                                     "unit": te.get("unit"), "limits": te.get("limits"), "description": tf.description,
                                     "presets": {}})
    return rows


__all__ = [
    "Config", "Camera", "Arm", "Control", "Initial", "Solver", "Sampling", "Vision", "Encoder", "Actuator",
    "Supervisor", "ControllerChoice", "Calibration", "Kelly", "Ibvs", "Broyden", "AdaptiveJacobian", "Robust", "Compensation", "Adaptation", "Start",
    "PaperReference", "ConstantReference",
    "SinusoidsReference", "SampledReference", "SinusoidTerm", "PRESETS", "preset", "with_overrides",
    "dump_config", "load_config", "parse_toml", "provenance", "flatten", "ConfigError", "field_reference", "NO_UNIT",
    "DIMENSIONLESS", "random_sources",
]
