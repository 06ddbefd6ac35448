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
    fields. The numeric ranges are the core's: :meth:`Config.validate`."""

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
        """A copy with ``update`` applied and validated (types; a whole :class:`Config` also gets the
        core's range checks). Unlike pydantic's default it never skips validation; always deep."""
        d = self.model_dump()
        d.update(update or {})
        return type(self).model_validate(d)


class Camera(_Section):
    """Eq. (1)-(2). f [m], Z [m], alpha [px/m], phi [rad], y_c0 [px] (None: start on y_cd(0))."""

    f: float
    Z: float
    alpha_1: float
    alpha_2: float
    phi: float
    y_c0: Annotated[Optional[Pair], BeforeValidator(_auto)] = None


class Arm(_Section):
    """Planar two-link arm of Sec. 6: masses [kg], lengths [m], inertias [kg m^2], g [m/s^2]."""

    m1: float
    m2: float
    l1: float
    l2: float
    lc1: float
    lc2: float
    I1: float
    I2: float
    g: float


class Control(_Section):
    """Gains: K_D diag, lambda_ (cascade and Slotine-Li), Gamma diag, lambda_c, lambda_0, gamma_i."""

    K_D: Pair
    lambda_: float
    Gamma: Five
    lambda_c: float
    lambda_0: float
    gamma_1: float
    gamma_2: float
    sgn_d: Annotated[Optional[Pair], BeforeValidator(_auto)] = None
    cascade: Literal["consistent", "literal"] = "consistent"
    motion: Literal["joint", "cartesian"] = "joint"


class PaperReference(_Section):
    """Eq. (48)-(49)."""

    kind: Literal["paper"] = "paper"
    w_r: float
    c1: float
    c2: float
    c3: float
    c4: float
    c5: float


class ConstantReference(_Section):
    """``reference.kind = "constant"``: r(t) = value [px]."""

    kind: Literal["constant"] = "constant"
    value: Annotated[Pair, BeforeValidator(_listify)]


class SinusoidTerm(_Section):
    """One term of a sinusoids reference: amplitude_i sin(omega t + phase_i) [px, rad/s, rad]."""

    amplitude: Pair
    omega: float
    phase: Pair


class SinusoidsReference(_Section):
    """r_i = offset_i + sum_k amplitude_ki sin(omega_k t + phase_ki)."""

    kind: Literal["sinusoids"] = "sinusoids"
    offset: Pair
    terms: list[SinusoidTerm]


class SampledReference(_Section):
    """Linear interpolation of (t, values), held constant outside [t_0, t_end]."""

    kind: Literal["sampled"] = "sampled"
    t: Annotated[list[float], BeforeValidator(_listify)]
    values: Annotated[list[Pair], BeforeValidator(_listify)]


Reference = Annotated[
    Union[PaperReference, ConstantReference, SinusoidsReference, SampledReference],
    Field(discriminator="kind"),
]


class Initial(_Section):
    """Initial states; filters 'zero' (paper's nulls) or 'steady_state' (docs/choices.md)."""

    q: Pair
    qdot: Pair
    y_cd: Pair
    ydot_cd: Pair
    theta_1: Triple
    theta_2: Pair
    a_hat: Annotated[Optional[Five], BeforeValidator(_auto)] = None
    a_hat_ratio: float
    filters: Literal["zero", "steady_state"]


class Solver(_Section):
    """dopri5, tsit5 or dop853 (adaptive, rtol/atol) or rk4 (fixed dt); output every output_dt or
    at t_eval [s]."""

    method: Literal["dopri5", "tsit5", "dop853", "rk4"]
    duration: float
    rtol: float
    atol: float
    dt: float
    output_dt: float
    t_eval: Annotated[Optional[list[float]], BeforeValidator(_auto)] = None
    max_steps: int = Field(ge=1, le=10**15)
    singular_tol: float


class Sampling(_Section):
    """Which loop runs: 'continuous' (one ODE, Sec. 6) or 'sampled' (hybrid loop of
    docs/architecture.md). controller_rate [Hz]; vs_update 'on_frame' (visual servo at frames) or
    'every_tick' (at every tick on the held frame); seed of the run."""

    mode: Literal["continuous", "sampled"] = "continuous"
    controller_rate: float = 1000.0
    vs_update: Literal["every_tick", "on_frame"] = "on_frame"
    seed: int = Field(default=0, ge=0, le=2**64 - 1)


class Vision(_Section):
    """The camera as a sensor (sampled mode): rate [Hz], latency [s], noise_std [px],
    quantization [px] (0: none), drop_rate, drop_model 'bernoulli' | 'gilbert', burst_length [frames],
    outlier_rate, outlier_std [px]."""

    rate: float = 60.0
    latency: float = 0.0
    noise_std: float = 0.0
    quantization: float = 0.0
    drop_rate: float = 0.0
    drop_model: Literal["bernoulli", "gilbert"] = "bernoulli"
    burst_length: float = 5.0
    outlier_rate: float = 0.0
    outlier_std: float = 50.0


class Encoder(_Section):
    """Joint encoders (sampled mode): counts_per_rev (0: exact), velocity 'exact' | 'difference',
    velocity_cutoff [Hz] of the first-order filter on the difference (0: none)."""

    counts_per_rev: int = Field(default=0, ge=0)
    velocity: Literal["exact", "difference"] = "exact"
    velocity_cutoff: float = 0.0


class Actuator(_Section):
    """Per-joint torque saturation tau_max [N m] and rate limit tau_rate_max [N m/s]; None: none."""

    tau_max: Annotated[Optional[Pair], BeforeValidator(_auto)] = None
    tau_rate_max: Annotated[Optional[Pair], BeforeValidator(_auto)] = None


class Supervisor(_Section):
    """Safety supervisor (sampled mode): hold_frames, sin_q2_min, freeze_on_saturation,
    stop_damping [N m s/rad] of the safe stop tau = -K_s qdot."""

    hold_frames: int = Field(default=10, ge=0, le=2**32 - 1)
    sin_q2_min: float = 0.05
    freeze_on_saturation: bool = False
    stop_damping: Pair = (50.0, 5.0)


class ControllerChoice(_Section):
    """Which controller runs (docs/baselines.md): 'paper' (the default, with the options of
    ``robust``), 'kelly', 'ibvs', 'broyden' or 'adaptive_jacobian' (these need sampling.mode =
    'sampled')."""

    kind: Literal["paper", "kelly", "ibvs", "broyden", "adaptive_jacobian"] = "paper"


class Calibration(_Section):
    """What the baselines believe of the camera: (1 + scale_error) times the true scale, phi +
    phi_error [rad], y_c0 + offset_error [px] (eq. (B1) of docs/baselines.md)."""

    scale_error: float = 0.0
    phi_error: float = 0.0
    offset_error: Pair = (0.0, 0.0)


class Kelly(_Section):
    """Kelly (1996) image PD with gravity compensation: K_p [N/px], K_v [N m s/rad], desired-velocity
    feedforward on/off."""

    K_p: Pair = (2.0, 2.0)
    K_v: Pair = (200.0, 20.0)
    feedforward: bool = True


class Ibvs(_Section):
    """Calibrated IBVS: image rate lambda_ [1/s], computed-torque velocity gain K_v [1/s]
    (also the loops of 'broyden')."""

    lambda_: float = 10.0
    K_v: Pair = (50.0, 50.0)


class Broyden(_Section):
    """Broyden image-Jacobian update: step alpha in (0, 1], least joint motion min_step [rad]."""

    alpha: float = 1.0
    min_step: float = 2e-3


class AdaptiveJacobian(_Section):
    """Cheah, Liu and Slotine (2006) in image space: alpha [1/s], K_p, K_v, K [N m s/rad], L_k, L_d,
    velocity_cutoff [Hz] of the frame-difference filter (0: none)."""

    alpha: float = 10.0
    K_p: Pair = (2e-3, 2e-3)
    K_v: Pair = (2e-4, 2e-4)
    K: Pair = (200.0, 20.0)
    L_k: float = 10.0
    L_d: Five = (20.0, 20.0, 20.0, 20.0, 20.0)
    velocity_cutoff: float = 20.0


class Robust(_Section):
    """Robust modifications of the paper's adaptation laws (10) and (41) (docs/baselines.md):
    leakage 'none' | 'sigma' | 'e1' with rates sigma_theta, sigma_a [1/s]; dead zones dead_zone_e
    [px] and dead_zone_sigma [rad/s]; projection boxes theta_min/max (theta_1, theta_2) and a_min/max
    (None: none)."""

    leakage: Literal["none", "sigma", "e1"] = "none"
    sigma_theta: float = 0.0
    sigma_a: float = 0.0
    dead_zone_e: float = 0.0
    dead_zone_sigma: float = 0.0
    theta_min: Annotated[Optional[Five], BeforeValidator(_auto)] = None
    theta_max: Annotated[Optional[Five], BeforeValidator(_auto)] = None
    a_min: Annotated[Optional[Five], BeforeValidator(_auto)] = None
    a_max: Annotated[Optional[Five], BeforeValidator(_auto)] = None


class Compensation(_Section):
    """Delay compensation of the real-camera variant (docs/real-camera.md, sampled loop):
    exposure_encoders (frames carry the encoder angles latched at exposure), latency [s] known
    (None/nan: from the frame's exposure time), predictor (image point advanced to now with K_p_hat
    from theta), time_aligned (error and regressor of (41) at the exposure time)."""

    exposure_encoders: bool = False
    latency: Annotated[Optional[float], BeforeValidator(_nan_none)] = None
    predictor: bool = False
    time_aligned: bool = False


class Adaptation(_Section):
    """The sampled adaptation of a_hat and theta (docs/real-camera.md): discretization 'euler' |
    'implicit', normalized gradient with mu_theta, mu_a, per-parameter gains gamma_theta_1 (3),
    gamma_theta_2 (2) (None: control.gamma_1, gamma_2), warn_ratio of the event adaptation_stiff."""

    discretization: Literal["euler", "implicit"] = "euler"
    normalized: bool = False
    mu_theta: float = 0.0
    mu_a: float = 0.0
    gamma_theta_1: Annotated[Optional[Triple], BeforeValidator(_auto)] = None
    gamma_theta_2: Annotated[Optional[Pair], BeforeValidator(_auto)] = None
    warn_ratio: float = 1.0


class Start(_Section):
    """A start a real robot can make (docs/real-camera.md): reference_blend [s], theta0 'config' |
    'guess' | 'identify', guess_phi [rad], guess_scale [px/m] (f alpha / Z, signed; None/nan: unset),
    identify_duration [s], identify_amplitude [rad]."""

    reference_blend: float = 0.0
    theta0: Literal["config", "guess", "identify"] = "config"
    guess_phi: float = 0.0
    guess_scale: Annotated[Optional[float], BeforeValidator(_nan_none)] = None
    identify_duration: float = 0.5
    identify_amplitude: float = 0.05


class Config(_Section):
    """A complete closed-loop simulation config. Build it with :func:`preset`."""

    camera: Camera
    arm: Arm
    control: Control
    reference: Reference
    initial: Initial
    solver: Solver
    sampling: Sampling = Field(default_factory=Sampling)
    vision: Vision = Field(default_factory=Vision)
    encoder: Encoder = Field(default_factory=Encoder)
    actuator: Actuator = Field(default_factory=Actuator)
    supervisor: Supervisor = Field(default_factory=Supervisor)
    controller: ControllerChoice = Field(default_factory=ControllerChoice)
    calibration: Calibration = Field(default_factory=Calibration)
    kelly: Kelly = Field(default_factory=Kelly)
    ibvs: Ibvs = Field(default_factory=Ibvs)
    broyden: Broyden = Field(default_factory=Broyden)
    adaptive_jacobian: AdaptiveJacobian = Field(default_factory=AdaptiveJacobian)
    robust: Robust = Field(default_factory=Robust)
    compensation: Compensation = Field(default_factory=Compensation)
    adaptation: Adaptation = Field(default_factory=Adaptation)
    start: Start = Field(default_factory=Start)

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
    """``d`` validated as a :class:`Config`; ConfigError naming the first bad field otherwise."""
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
    """A copy of ``cfg`` with overrides (nested, dotted or both, as :func:`preset`) applied and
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
    nested deeper than :data:`TOML_MAX_DEPTH` (which would otherwise reach Python's recursion limit)."""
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


__all__ = [
    "Config", "Camera", "Arm", "Control", "Initial", "Solver", "Sampling", "Vision", "Encoder", "Actuator",
    "Supervisor", "ControllerChoice", "Calibration", "Kelly", "Ibvs", "Broyden", "AdaptiveJacobian", "Robust", "Compensation", "Adaptation", "Start",
    "PaperReference", "ConstantReference",
    "SinusoidsReference", "SampledReference", "SinusoidTerm", "PRESETS", "preset", "with_overrides",
    "dump_config", "load_config", "parse_toml", "provenance", "flatten", "ConfigError",
]
