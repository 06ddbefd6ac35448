"""Bad input: every non-finite or out-of-range value gets an avservo.ConfigError (a ValueError)
whose message names the field and its valid range; no Rust panic ever reaches Python.

Each case is tried by three routes:
  preset           avservo.preset("default", overrides)           (Python merge + core check)
  simulate_dict    avservo.simulate(<complete config dict>)        (pydantic + core check)
  simulate_config  avservo.simulate(<valid Config, then mutated>)  (the core's own check)
                   (mutated with model_construct, which skips pydantic)
"""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import ConfigError
from avservo.config import Camera

NAN = float("nan")
INF = float("inf")
HALF_PI = math.pi / 2

# A short, valid base: anything that slips through validation runs quickly.
BASE = {"solver": {"duration": 0.2, "max_steps": 20_000}}


def _nested(path: str, value) -> dict:
    """"control.K_D" -> {"control": {"K_D": value}}."""
    out: dict = {}
    d = out
    keys = path.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value
    return out


def _deep_merge(a: dict, b: dict) -> dict:
    out = copy.deepcopy(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def _base_config(extra: dict | None = None) -> avservo.Config:
    return avservo.preset("default", _deep_merge(BASE, extra or {}))


def _route_call(route: str, path: str, value, base_extra: dict | None = None):
    """A zero-argument callable that applies `path = value` by `route`."""
    if route == "preset":
        ov = _deep_merge(_deep_merge(BASE, base_extra or {}), _nested(path, value))
        return lambda: avservo.preset("default", ov)
    if route == "simulate_dict":
        d = _base_config(base_extra).model_dump()
        sec, key = path.split(".")
        d[sec][key] = value
        return lambda: avservo.simulate(d)
    if route == "simulate_config":
        # model_construct (pydantic's unvalidated constructor) skips pydantic entirely: only the core's
        # check stands. (model_copy(update=...) validates: tests/test_config_api.py.)
        cfg = _base_config(base_extra)
        sec, key = path.split(".")
        s = getattr(cfg, sec)
        section = type(s).model_construct(**{**dict(s), key: value})
        cfg = avservo.Config.model_construct(**{**dict(cfg), sec: section})
        return lambda: avservo.simulate(cfg)
    raise AssertionError(route)


def _check_message(msg: str, field: str, ranges: tuple[str, ...]):
    assert field in msg, f"message does not name the field {field!r}: {msg!r}"
    assert any(r in msg for r in ranges), f"message gives none of the ranges {ranges!r}: {msg!r}"


ROUTES = ("preset", "simulate_dict", "simulate_config")
POS = ("> 0",)
NONNEG = (">= 0",)
FINITE = ("finite",)
PHI = ("(-pi/2, pi/2)",)

# (config path, bad value, field named in the message, acceptable range texts)
RANGE_CASES = [
    # gains that are not positive
    ("control.K_D", (0.0, 20.0), "control.K_D[0]", POS),
    ("control.K_D", (200.0, -1.0), "control.K_D[1]", POS),
    ("control.lambda_", 0.0, "control.lambda_", POS),
    ("control.lambda_", -10.0, "control.lambda_", POS),
    ("control.Gamma", (20.0, 20.0, 0.0, 20.0, 20.0), "control.Gamma[2]", POS),
    ("control.Gamma", (20.0, 20.0, 20.0, 20.0, -1.0), "control.Gamma[4]", POS),
    ("control.lambda_c", 0.0, "control.lambda_c", POS),
    ("control.lambda_c", -1.0, "control.lambda_c", POS),
    ("control.lambda_0", 0.0, "control.lambda_0", POS),
    ("control.lambda_0", -3.0, "control.lambda_0", POS),
    ("control.gamma_1", -1.0, "control.gamma_1", NONNEG),
    ("control.gamma_2", -1e-9, "control.gamma_2", NONNEG),
    # camera
    ("camera.phi", HALF_PI, "camera.phi", PHI),
    ("camera.phi", -HALF_PI, "camera.phi", PHI),
    ("camera.phi", 2.0, "camera.phi", PHI),
    ("camera.phi", -3.0, "camera.phi", PHI),
    ("camera.f", 0.0, "camera.f", POS),
    ("camera.f", -0.008, "camera.f", POS),
    ("camera.Z", 0.0, "camera.Z", ("nonzero",)),
    ("camera.alpha_1", 0.0, "camera.alpha_1", POS),
    ("camera.alpha_2", -5.0, "camera.alpha_2", POS),
    # masses, lengths, inertias, gravity
    ("arm.m1", -1.0, "arm.m1", POS),
    ("arm.m2", 0.0, "arm.m2", POS),
    ("arm.l1", -0.1, "arm.l1", POS),
    ("arm.l2", 0.0, "arm.l2", POS),
    ("arm.lc1", -0.1, "arm.lc1", NONNEG),
    ("arm.lc2", -0.01, "arm.lc2", NONNEG),
    ("arm.I1", -0.1, "arm.I1", NONNEG),
    ("arm.I2", -0.1, "arm.I2", NONNEG),
    ("arm.g", -9.8, "arm.g", NONNEG),
    # durations and time steps
    ("solver.dt", 0.0, "solver.dt", POS),
    ("solver.dt", -1e-3, "solver.dt", POS),
    ("solver.output_dt", 0.0, "solver.output_dt", POS),
    ("solver.output_dt", -0.01, "solver.output_dt", POS),
    ("solver.duration", 0.0, "solver.duration", POS),
    ("solver.duration", -1.0, "solver.duration", POS),
    ("solver.rtol", 0.0, "solver.rtol", POS),
    ("solver.atol", -1e-8, "solver.atol", POS),
    ("solver.singular_tol", 1.0, "solver.singular_tol", ("in (0, 1)",)),
    ("solver.singular_tol", -0.1, "solver.singular_tol", ("in (0, 1)",)),
    ("solver.max_steps", 0, "solver.max_steps", ("1",)),
    # sgn_d not +-1
    ("control.sgn_d", (1.0, 0.0), "control.sgn_d[1]", ("+1 or -1",)),
    ("control.sgn_d", (2.0, -1.0), "control.sgn_d[0]", ("+1 or -1",)),
    ("control.sgn_d", (0.5, 1.0), "control.sgn_d[0]", ("+1 or -1",)),
    # t_eval not increasing / outside [0, duration]
    ("solver.t_eval", [0.0, 0.1, 0.05], "solver.t_eval[2]", ("strictly increasing",)),
    ("solver.t_eval", [0.0, 0.1, 0.1], "solver.t_eval[2]", ("strictly increasing",)),
    ("solver.t_eval", [0.0, 0.5], "solver.t_eval[1]", ("[0, solver.duration",)),
    ("solver.t_eval", [-0.1, 0.1], "solver.t_eval[0]", ("[0, solver.duration",)),
    ("solver.t_eval", [], "solver.t_eval", ("at least 1",)),
    # the paper reference
    ("reference.w_r", -1.0, "reference.w_r", NONNEG),
    # the sampled loop's sections (docs/architecture.md)
    ("sampling.controller_rate", 0.0, "sampling.controller_rate", ("[1e-3, 1e6] Hz",)),
    ("sampling.controller_rate", 2e6, "sampling.controller_rate", ("[1e-3, 1e6] Hz",)),
    ("sampling.plant_rk4_step", -1e-3, "sampling.plant_rk4_step", NONNEG),
    ("vision.rate", -60.0, "vision.rate", ("[1e-3, 1e6] Hz",)),
    ("vision.latency", -0.01, "vision.latency", NONNEG),
    ("vision.latency", 2.0, "vision.latency", ("62 camera periods",)),
    ("vision.noise_std", -0.1, "vision.noise_std", NONNEG),
    ("vision.quantization", -1.0, "vision.quantization", NONNEG),
    ("vision.drop_rate", 1.0, "vision.drop_rate", ("[0, 0.99]",)),
    ("vision.drop_rate", -0.1, "vision.drop_rate", ("[0, 0.99]",)),
    ("vision.burst_length", 0.5, "vision.burst_length", ("[1, 1e6] frames",)),
    ("vision.outlier_rate", 1.5, "vision.outlier_rate", ("[0, 1]",)),
    ("vision.outlier_std", -5.0, "vision.outlier_std", NONNEG),
    ("encoder.velocity_cutoff", -1.0, "encoder.velocity_cutoff", NONNEG),
    ("actuator.tau_max", (0.0, 10.0), "actuator.tau_max[0]", POS),
    ("actuator.tau_rate_max", (10.0, -1.0), "actuator.tau_rate_max[1]", POS),
    ("supervisor.sin_q2_min", 1.0, "supervisor.sin_q2_min", ("[0, 0.999]",)),
    ("supervisor.stop_damping", (-1.0, 5.0), "supervisor.stop_damping[0]", NONNEG),
]


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("path,value,field,ranges", RANGE_CASES, ids=[f"{c[0]}={c[1]}" for c in RANGE_CASES])
def test_out_of_range(route, path, value, field, ranges):
    with pytest.raises(ConfigError) as ei:
        _route_call(route, path, value)()
    assert isinstance(ei.value, ValueError)
    _check_message(str(ei.value), field, ranges)


# NaN and inf in many fields: the message must name the field and say it must be finite
# (or give the field's own range).
NONFINITE_CASES = [
    ("camera.phi", NAN, "camera.phi", FINITE + PHI),
    ("camera.f", INF, "camera.f", FINITE),
    ("camera.Z", NAN, "camera.Z", FINITE),
    ("camera.alpha_1", -INF, "camera.alpha_1", FINITE),
    ("camera.y_c0", (NAN, 0.0), "camera.y_c0", FINITE),
    ("arm.m1", NAN, "arm.m1", FINITE),
    ("arm.l2", INF, "arm.l2", FINITE),
    ("arm.g", NAN, "arm.g", FINITE),
    ("control.K_D", (INF, 20.0), "control.K_D", FINITE),
    ("control.lambda_", NAN, "control.lambda_", FINITE),
    ("control.Gamma", (20.0, NAN, 20.0, 20.0, 20.0), "control.Gamma", FINITE),
    ("control.gamma_1", NAN, "control.gamma_1", FINITE),
    ("control.gamma_2", INF, "control.gamma_2", FINITE),
    ("control.lambda_c", INF, "control.lambda_c", FINITE),
    ("initial.q", (0.1, NAN), "initial.q", FINITE),
    ("initial.qdot", (INF, 0.0), "initial.qdot", FINITE),
    ("initial.y_cd", (-INF, 0.0), "initial.y_cd", FINITE),
    ("initial.theta_1", (NAN, 0.0, 0.0), "initial.theta_1", FINITE),
    ("initial.a_hat", (1.0, 1.0, 1.0, 1.0, INF), "initial.a_hat", FINITE),
    ("initial.a_hat_ratio", NAN, "initial.a_hat_ratio", FINITE),
    ("solver.duration", INF, "solver.duration", FINITE),
    ("solver.dt", NAN, "solver.dt", FINITE),
    ("solver.output_dt", INF, "solver.output_dt", FINITE),
    ("solver.rtol", NAN, "solver.rtol", FINITE),
    ("solver.t_eval", [0.0, NAN], "solver.t_eval", FINITE),
    ("reference.w_r", NAN, "reference.w_r", FINITE),
    ("reference.c1", INF, "reference.c1", FINITE),
    ("sampling.controller_rate", NAN, "sampling.controller_rate", FINITE + ("[1e-3, 1e6] Hz",)),
    ("vision.latency", INF, "vision.latency", FINITE),
    ("sampling.plant_rk4_step", NAN, "sampling.plant_rk4_step", FINITE),
    ("vision.noise_std", NAN, "vision.noise_std", FINITE),
    ("actuator.tau_max", (INF, 1.0), "actuator.tau_max", FINITE),
]


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("path,value,field,ranges", NONFINITE_CASES, ids=[f"{c[0]}={c[1]}" for c in NONFINITE_CASES])
def test_non_finite(route, path, value, field, ranges):
    with pytest.raises(ConfigError) as ei:
        _route_call(route, path, value)()
    _check_message(str(ei.value), field, ranges)


def test_non_finite_from_toml_file(tmp_path):
    """TOML spells nan/inf natively: a config file with phi = nan is refused by name."""
    p = tmp_path / "bad.toml"
    p.write_text('preset = "default"\n[camera]\nphi = nan\n')
    with pytest.raises(ConfigError) as ei:
        avservo.load_config(p)
    _check_message(str(ei.value), "camera.phi", FINITE + PHI)


# Non-finite values in the other kinds of reference.
REF_NONFINITE = [
    ({"kind": "constant", "value": (1.0, INF)}, "reference.value"),
    ({"kind": "sinusoids", "offset": (0.0, 0.0), "terms": [{"amplitude": (1.0, 1.0), "omega": NAN, "phase": (0.0, 0.0)}]},
     "reference.terms[0].omega"),
    ({"kind": "sampled", "t": [0.0, 1.0], "values": [[1.0, 2.0], [3.0, NAN]]}, "reference.values[1]"),
]


@pytest.mark.parametrize("ref,field", REF_NONFINITE, ids=[r[0]["kind"] for r in REF_NONFINITE])
def test_non_finite_reference(ref, field):
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", _deep_merge(BASE, {"reference": ref}))
    _check_message(str(ei.value), field, FINITE)


# ----------------------------------------------------------------------------- shapes
SHAPE_CASES = [
    # a 3-vector where 2 are expected, a 1-vector, a 4-vector where 5 are expected
    ("control.K_D", (1.0, 2.0, 3.0), "control.K_D", ("2 items",)),
    ("initial.q", (0.1, 1.0, 2.0), "initial.q", ("2 items",)),
    ("initial.theta_1", (0.0, 0.0, 0.0, 0.0), "initial.theta_1", ("3 items",)),
    ("control.K_D", (200.0,), "control.K_D", ("2 items",)),
    ("control.Gamma", (1.0, 2.0, 3.0, 4.0), "control.Gamma", ("5 items",)),
]


@pytest.mark.parametrize("route", ("preset", "simulate_dict"))
@pytest.mark.parametrize("path,value,field,ranges", SHAPE_CASES, ids=[f"{c[0]}-len{len(c[1])}" for c in SHAPE_CASES])
def test_wrong_vector_length(route, path, value, field, ranges):
    with pytest.raises(ConfigError) as ei:
        _route_call(route, path, value)()
    _check_message(str(ei.value), field, ranges)


SAMPLED_CASES = [
    ({"t": [0.0, 1.0, 2.0], "values": [[1.0, 2.0], [3.0, 4.0]]}, "reference.values", ("3 rows",)),
    ({"t": [0.0, 1.0], "values": [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]}, "reference.values", ("2 rows",)),
    ({"t": [], "values": []}, "reference.t", ("at least 1",)),
    ({"t": [0.0, 2.0, 1.0], "values": [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]}, "reference.t[2]", ("strictly increasing",)),
    ({"t": [0.0, 1.0, 1.0], "values": [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]}, "reference.t[2]", ("strictly increasing",)),
    ({"t": [0.0, 1.0], "values": [[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]]}, "reference.values", ("2 items",)),
]


@pytest.mark.parametrize("route", ("preset", "simulate_dict"))
@pytest.mark.parametrize("sampled,field,ranges", SAMPLED_CASES, ids=[str(i) for i in range(len(SAMPLED_CASES))])
def test_sampled_reference_shapes(route, sampled, field, ranges):
    ref = {"kind": "sampled", **sampled}
    if route == "preset":
        call = lambda: avservo.preset("default", _deep_merge(BASE, {"reference": ref}))  # noqa: E731
    else:
        d = _base_config().model_dump()
        d["reference"] = ref
        call = lambda: avservo.simulate(d)  # noqa: E731
    with pytest.raises(ConfigError) as ei:
        call()
    _check_message(str(ei.value), field, ranges)


def test_sampled_reference_core_check():
    """Bypassing pydantic's per-field checks: the core still refuses mismatched lengths."""
    cfg = _base_config({"reference": {"kind": "sampled", "t": [0.0, 1.0], "values": [[1.0, 2.0], [3.0, 4.0]]}})
    cfg.reference.t = [0.0, 1.0, 2.0]
    with pytest.raises(ConfigError) as ei:
        avservo.simulate(cfg)
    _check_message(str(ei.value), "reference.values", ("3 rows",))


# ------------------------------------------------------------- names: presets and keys
def test_unknown_preset():
    with pytest.raises(ConfigError) as ei:
        avservo.preset("nope")
    msg = str(ei.value)
    assert "nope" in msg
    for name in avservo.PRESETS:
        assert name in msg
    with pytest.raises(ConfigError) as ei:
        avservo.provenance("nope")
    assert "nope" in str(ei.value) and "paper" in str(ei.value)


def test_unknown_preset_in_toml(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('preset = "nope"\n')
    with pytest.raises(ConfigError) as ei:
        avservo.load_config(p)
    assert "nope" in str(ei.value) and "default" in str(ei.value)


@pytest.mark.parametrize(
    "overrides,key,valid",
    [
        ({"foo": 1}, "foo", ("camera", "solver")),
        ({"camera": {"focal": 1.0}}, "camera.focal", ("alpha_1", "phi")),
        ({"solver": {"durration": 1.0}}, "solver.durration", ("duration",)),
        ({"reference": {"foo": 1.0}}, "reference.foo", ("w_r",)),
    ],
)
def test_unknown_key_overrides(overrides, key, valid):
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", overrides)
    msg = str(ei.value)
    assert repr(key) in msg or key in msg, msg
    for v in valid:
        assert v in msg, msg
    with pytest.raises(ConfigError) as ei:
        avservo.with_overrides(avservo.preset("default"), overrides)
    assert key in str(ei.value)


@pytest.mark.parametrize("where", ["top", "nested"])
def test_unknown_key_full_dict_and_toml(where, tmp_path):
    d = _base_config().model_dump()
    if where == "top":
        d["extra_section"] = {}
        key, toml = "extra_section", 'extra_section = 1\n'
    else:
        d["arm"]["m3"] = 1.0
        key, toml = "m3", '[arm]\nm3 = 1.0\n'
    with pytest.raises(ConfigError) as ei:
        avservo.simulate(d)
    assert key in str(ei.value)
    p = tmp_path / "c.toml"
    p.write_text(toml)
    with pytest.raises(ConfigError) as ei:
        avservo.load_config(p)
    assert key in str(ei.value)


@pytest.mark.parametrize(
    "path,value,field",
    [
        ("solver.method", "euler", "solver.method"),
        ("initial.filters", "warm", "initial.filters"),
        ("control.cascade", "other", "control.cascade"),
    ],
)
def test_bad_choice_names_the_choices(path, value, field):
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", _nested(path, value))
    msg = str(ei.value)
    assert field in msg and value in msg
    valid = {"solver.method": ("dopri5", "tsit5", "dop853", "rk4"), "initial.filters": ("zero", "steady_state"),
             "control.cascade": ("consistent", "literal")}[path]
    for v in valid:
        assert v in msg


def test_bad_reference_kind_names_the_kinds():
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", {"reference": {"kind": "square"}})
    msg = str(ei.value)
    assert "reference" in msg and "square" in msg
    for kind in ("paper", "constant", "sinusoids", "sampled"):
        assert kind in msg


def test_rk4_step_longer_than_duration():
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", {"solver": {"method": "rk4", "dt": 2.0, "duration": 1.0}})
    _check_message(str(ei.value), "solver.dt", ("<= solver.duration",))


def test_max_steps_beyond_machine_integer():
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", {"solver": {"max_steps": 2**64}})
    assert "solver.max_steps" in str(ei.value)


def test_mass_matrix_degenerate():
    """I2 = lc2 = 0 makes M singular: refused by name."""
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", {"arm": {"I2": 0.0, "lc2": 0.0}})
    _check_message(str(ei.value), "arm.I2", ("> 0",))


# --------------------------------------------- singular configurations (derived checks)
SINGULAR_Q = [(0.1, 0.0), (0.1, math.pi), (-0.3, 1e-4), (0.0, -math.pi)]


@pytest.mark.parametrize("q", SINGULAR_Q)
@pytest.mark.parametrize("route", ROUTES)
def test_initial_q_singular(route, q):
    with pytest.raises(ConfigError) as ei:
        _route_call(route, "initial.q", q)()
    _check_message(str(ei.value), "initial.q", ("sin q2", "singular"))


@pytest.mark.parametrize("route", ROUTES)
def test_camera_singular_K_p(route):
    """With f > 0, Z != 0, alpha > 0 and |phi| < pi/2, K_p = f/Z diag(-a1, a2) R(phi) is always
    invertible; only floating-point underflow (f/Z = 1e-300/1e300 = 0) makes it singular."""
    cfg = _base_config()
    assert abs(np.linalg.det(avservo.camera_matrix(cfg.camera))) > 0
    cam = {"f": 1e-300, "Z": 1e300}
    if route == "preset":
        call = lambda: avservo.preset("default", _deep_merge(BASE, {"camera": cam}))  # noqa: E731
    elif route == "simulate_dict":
        d = cfg.model_dump()
        d["camera"].update(cam)
        call = lambda: avservo.simulate(d)  # noqa: E731
    else:
        cfg.camera.f, cfg.camera.Z = cam["f"], cam["Z"]
        call = lambda: avservo.simulate(cfg)  # noqa: E731
    with pytest.raises(ConfigError) as ei:
        call()
    msg = str(ei.value)
    assert "K_p" in msg and "singular" in msg, msg


def test_camera_without_sdu():
    """phi a hair below pi/2: K_p[0,0] ~ 0, no SDU factorization, so sgn(d) cannot be derived."""
    cfg = _base_config()
    cfg.camera.phi = HALF_PI - 1e-15
    with pytest.raises(ConfigError) as ei:
        avservo.simulate(cfg)
    msg = str(ei.value)
    assert "minor 1" in msg and "K_p" in msg, msg


def test_camera_matrix_helper_refuses_zero_depth():
    cam = Camera(f=0.008, Z=0.0, alpha_1=72727.0, alpha_2=72727.0, phi=1.0)
    with pytest.raises(ConfigError) as ei:
        avservo.camera_matrix(cam)
    assert "Z" in str(ei.value)


# --------------------------------------------------------------- theory helper inputs
@pytest.mark.parametrize(
    "K,minor",
    [
        ([[1.0, 2.0], [2.0, 4.0]], "minor 2"),
        ([[0.0, 1.0], [1.0, 0.0]], "minor 1"),
        ([[0.0, 0.0], [0.0, 0.0]], "minor 1"),
        ([[3.0, 1.0], [6.0, 2.0]], "minor 2"),
    ],
)
def test_sdu_singular(K, minor):
    with pytest.raises(ConfigError) as ei:
        avservo.sdu(K)
    msg = str(ei.value)
    assert minor in msg and "nonzero" in msg, msg


def test_theta_star_singular():
    with pytest.raises(ConfigError) as ei:
        avservo.theta_star([[1.0, 2.0], [2.0, 4.0]], u=0.5)
    assert "K_p" in str(ei.value) and "singular" in str(ei.value)
    with pytest.raises(ConfigError) as ei:  # u from the SDU, which does not exist
        avservo.theta_star([[1.0, 2.0], [2.0, 4.0]])
    assert "minor 2" in str(ei.value)


@pytest.mark.parametrize("fn", ["sdu", "theta_star", "spr_certificate"])
def test_helpers_refuse_3x3(fn):
    call = {"sdu": lambda: avservo.sdu(np.eye(3)), "theta_star": lambda: avservo.theta_star(np.eye(3), u=0.0),
            "spr_certificate": lambda: avservo.spr_certificate(np.eye(3), 10.0)}[fn]
    with pytest.raises(ConfigError) as ei:
        call()
    assert "(2, 2)" in str(ei.value) and "3" in str(ei.value)


@pytest.mark.parametrize("K", [np.ones(4), np.ones(2), [], np.ones((1, 2, 2))], ids=["1d-4", "1d-2", "empty", "3d"])
def test_sdu_wrong_ndim_is_a_value_error(K):
    with pytest.raises(ValueError) as ei:
        avservo.sdu(K)
    assert "(2, 2)" in str(ei.value), str(ei.value)


@pytest.mark.parametrize(
    "args,field",
    [
        (([0.0, 1.0, 2.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), "q"),
        (([0.0, 1.0], [0.0], [0.0, 0.0], [0.0, 0.0]), "qdot"),
        (([0.0, 1.0], [0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0]), "qdot_r"),
        (([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], []), "qddot_r"),
    ],
)
def test_regressor_wrong_length(args, field):
    with pytest.raises(ConfigError) as ei:
        avservo.regressor(*args)
    msg = str(ei.value)
    assert msg.startswith(field + ":") and "(2,)" in msg, msg


def test_regressor_wrong_ndim_is_a_value_error():
    with pytest.raises(ValueError) as ei:
        avservo.regressor([[0.0, 1.0]], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert "q" in str(ei.value) and "(2,)" in str(ei.value)


def test_arm_matrices_wrong_length():
    arm = _base_config().arm
    with pytest.raises(ConfigError) as ei:
        avservo.arm_matrices(arm, [0.0, 1.0, 2.0], [0.0, 0.0])
    assert "q" in str(ei.value) and "(2,)" in str(ei.value)


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: avservo.sdu([[NAN, 0.0], [0.0, 1.0]]), "finite"),
        (lambda: avservo.sdu([[INF, 0.0], [0.0, 1.0]]), "finite"),
        (lambda: avservo.theta_star([[NAN, 0.0], [0.0, 1.0]], u=0.0), "finite"),
        (lambda: avservo.theta_star(np.eye(2), u=NAN), "finite"),
        (lambda: avservo.spr_certificate([[NAN, 0.0], [0.0, 1.0]], 10.0), "finite"),
        (lambda: avservo.spr_certificate([[INF, 0.0], [0.0, 1.0]], 10.0), "finite"),
        (lambda: avservo.spr_certificate(np.eye(2), NAN), "lambda_c"),
        (lambda: avservo.spr_certificate(np.eye(2), 0.0), "lambda_c"),
        (lambda: avservo.spr_certificate([[1.0, 0.0], [0.0, -1.0]], 10.0), "positive definite"),
        (lambda: avservo.spr_certificate([[1.0, 2.0], [0.0, 1.0]], 10.0), "symmetric"),
        (lambda: avservo.sdu(np.eye(2), rel_tol=NAN), "rel_tol"),
        (lambda: avservo.sdu([[0.0, 1.0], [1.0, 1.0]], rel_tol=-1.0), "rel_tol"),
    ],
    ids=["sdu-nan", "sdu-inf", "theta-nan", "theta-u-nan", "spr-nan", "spr-inf", "spr-lc-nan", "spr-lc-0",
         "spr-indef", "spr-nonsym", "sdu-tol-nan", "sdu-tol-neg"],
)
def test_helpers_refuse_bad_values(call, field):
    with pytest.raises(ConfigError) as ei:
        call()
    assert field in str(ei.value), str(ei.value)


# ------------------------------------------------- simulate_many workers and bad entries
@pytest.mark.parametrize("workers", [0, -1, 1.5, "2"])
def test_simulate_many_bad_workers(workers):
    with pytest.raises(ConfigError) as ei:
        avservo.simulate_many([_base_config()], workers=workers)
    assert "workers" in str(ei.value) and ">= 1" in str(ei.value)


def test_core_simulate_many_zero_workers():
    with pytest.raises(ConfigError) as ei:
        avservo._core.simulate_many([_base_config().to_json()], 0)
    assert "workers" in str(ei.value) and ">= 1" in str(ei.value)


def test_simulate_rejects_non_config():
    for bad in ("paper", 3, None, [1, 2]):
        with pytest.raises(ConfigError) as ei:
            avservo.simulate(bad)
        assert "Config" in str(ei.value)


# ------------------------------------------------------ hostile inputs: never a panic
HOSTILE = {
    "huge alpha": {"camera": {"alpha_1": 1e308, "alpha_2": 1e308}},
    "huge K_D": {"control": {"K_D": (1e300, 1e300)}},
    "huge gamma": {"control": {"gamma_1": 1e300, "gamma_2": 1e300}},
    "huge Gamma": {"control": {"Gamma": (1e300,) * 5}},
    "huge lambda_c": {"control": {"lambda_c": 1e300}},
    "huge lambda_0": {"control": {"lambda_0": 1e300}},
    "huge q": {"initial": {"q": (1e300, 1e300)}},
    "huge qdot": {"initial": {"qdot": (1e300, -1e300)}},
    "huge y_cd": {"initial": {"y_cd": (1e308, -1e308)}},
    "huge y_c0": {"camera": {"y_c0": (1e308, 1e308)}},
    "huge theta": {"initial": {"theta_1": (1e300, 1e300, 1e300), "theta_2": (1e300, 1e300)}},
    "huge a_hat": {"initial": {"a_hat": (1e308,) * 5}},
    "huge reference": {"reference": {"c2": 1e308, "w_r": 1e300}},
    "huge masses": {"arm": {"m1": 1e308, "m2": 1e308}},
    "tiny masses": {"arm": {"m1": 1e-320, "m2": 1e-320, "I1": 0.0, "I2": 1e-320}},
    "huge lengths": {"arm": {"l1": 1e308, "l2": 1e308}},
    "tiny lengths": {"arm": {"l1": 1e-320, "l2": 1e-320}},
    "tiny f": {"camera": {"f": 5e-324}},
    "huge tolerances": {"solver": {"rtol": 1e300, "atol": 1e300}},
    "tiny tolerances": {"solver": {"rtol": 1e-300, "atol": 1e-300}},
    "rk4 tiny dt": {"solver": {"method": "rk4", "dt": 1e-300}},
    "rk4 huge gains": {"solver": {"method": "rk4", "dt": 1e-2}, "control": {"K_D": (1e12, 1e12)}},
    "tiny duration": {"solver": {"duration": 1e-300}},
    "t_eval single zero": {"solver": {"t_eval": [0.0]}},
    "t_eval at the end": {"solver": {"t_eval": [0.2]}},
    "singular_tol zero": {"solver": {"singular_tol": 0.0}},
    "huge max_steps": {"solver": {"max_steps": 2**64 - 1, "duration": 0.01}},
    "sampled single": {"reference": {"kind": "sampled", "t": [0.3], "values": [[300.0, 200.0]]}},
    "sampled huge t": {"reference": {"kind": "sampled", "t": [-1e308, 1e308], "values": [[0.0, 0.0], [1e308, 1e308]]}},
    "sampled dense": {"reference": {"kind": "sampled", "t": [0.0, 5e-324], "values": [[0.0, 0.0], [1.0, 1.0]]}},
    "sinusoids empty": {"reference": {"kind": "sinusoids", "offset": (300.0, 200.0), "terms": []}},
    "sinusoids huge": {"reference": {"kind": "sinusoids", "offset": (0.0, 0.0),
                                      "terms": [{"amplitude": (1e308, 1e308), "omega": 1e308, "phase": (0.0, 0.0)}]}},
    "constant huge": {"reference": {"kind": "constant", "value": (1e308, -1e308)}},
    "sgn_d flipped": {"control": {"sgn_d": (-1.0, 1.0)}},
    "literal cascade zero filters": {"control": {"cascade": "literal"}, "initial": {"filters": "zero"}},
}


def _hostile(over: dict) -> dict:
    return _deep_merge({"solver": {"duration": 0.2, "max_steps": 3000}}, over)


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_input_only_value_or_runtime_errors(name):
    try:
        res = avservo.simulate(avservo.preset("default", _hostile(HOSTILE[name])))
    except (ValueError, RuntimeError) as e:
        assert str(e)  # some explanation
        if isinstance(e, avservo.DivergenceError):
            assert isinstance(e.partial, avservo.Result) and e.reason
    except BaseException as e:  # a PanicException is a BaseException
        pytest.fail(f"{name}: {type(e).__module__}.{type(e).__name__} escaped: {e}")
    else:
        assert len(res.t) >= 1 and res.completed


def _unchecked(overrides: dict) -> avservo.Config:
    """A Config that passed pydantic but not the core's checks (preset() would refuse it early)."""
    base = json.loads(avservo._core.preset_json("default"))
    return avservo.Config.model_validate(avservo.config._merge(base, overrides))


def test_hostile_inputs_in_simulate_many():
    names, cfgs = [], []
    for name, o in HOSTILE.items():
        try:
            cfgs.append(_unchecked(_hostile(o)))
            names.append(name)
        except ValueError:  # refused by pydantic already (a ValueError): fine
            pass
    assert len(cfgs) > len(HOSTILE) // 2
    try:
        out = avservo.simulate_many(cfgs, workers=2)
    except BaseException as e:
        pytest.fail(f"simulate_many raised {type(e).__name__}: {e}")
    assert len(out) == len(cfgs)
    for name, o in zip(names, out):
        assert isinstance(o, (avservo.Result, ValueError, RuntimeError)), name


def test_hostile_core_inputs():
    """Direct calls into the extension with malformed documents and arrays."""
    bad_calls = [
        lambda: avservo._core.simulate("{"),
        lambda: avservo._core.simulate("[]"),
        lambda: avservo._core.simulate(""),
        lambda: avservo._core.validate('{"camera": 1}'),
        lambda: avservo._core.simulate_many(["{", "null"], 1),
        lambda: avservo._core.preset_json(""),
        lambda: avservo._core.sdu(np.zeros((2, 2)), 1e-12),
        lambda: avservo._core.theta_star(np.zeros((2, 2)), 0.0),
        lambda: avservo._core.spr_certificate(np.zeros((2, 2)), 1.0),
        lambda: avservo._core.arm_matrices(np.ones(4), 1.0, 1.0, np.zeros(2), np.zeros(2)),
        lambda: avservo._core.camera_matrix(0.0, 0.0, 0.0, 0.0, 0.0),
    ]
    for call in bad_calls:
        try:
            out = call()
        except (ValueError, RuntimeError):
            pass
        except BaseException as e:
            pytest.fail(f"{type(e).__name__} escaped: {e}")
        else:
            if isinstance(out, list):  # simulate_many: errors are returned in the slots
                assert all("config_error" in d for d in out)


def test_output_grid_overflow_is_a_config_error():
    """duration/output_dt = 1e600: the output grid cannot be built; must be refused by name,
    not surface as an internal error."""
    with pytest.raises(ConfigError) as ei:
        avservo.simulate(avservo.preset("default", {"solver": {"duration": 1e300, "output_dt": 1e-300, "max_steps": 10}}))
    assert "solver.output_dt" in str(ei.value)


def test_simulate_many_keeps_other_runs_when_one_cannot_start():
    good = _base_config()
    hostile = _unchecked({"solver": {"duration": 1e300, "output_dt": 1e-300, "max_steps": 10}})
    try:
        out = avservo.simulate_many([good, hostile, good], workers=1)
    except BaseException as e:
        pytest.fail(f"one bad run lost the whole batch: {type(e).__name__}: {e}")
    assert isinstance(out[0], avservo.Result) and isinstance(out[2], avservo.Result)
    assert isinstance(out[1], (ValueError, RuntimeError))


def test_huge_output_grid_does_not_abort_the_interpreter():
    """1e17 output samples: the core must refuse (ConfigError), not abort the process on a
    failed allocation. Run in a child interpreter so that an abort does not kill the suite."""
    code = textwrap.dedent(
        """
        import avservo
        try:
            cfg = avservo.preset("default", {"solver": {"duration": 1e5, "output_dt": 1e-12, "max_steps": 10}})
            avservo.simulate(cfg)
        except avservo.ConfigError as e:
            print("CONFIGERROR", e)
        except BaseException as e:
            print("OTHER", type(e).__name__, e)
        else:
            print("NOERROR")
        """
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parent)
    assert p.returncode == 0, f"interpreter died (rc {p.returncode}): {p.stderr.strip().splitlines()[:2]}"
    assert "CONFIGERROR" in p.stdout and "solver.output_dt" in p.stdout, p.stdout


def test_progress_exception_is_not_swallowed_as_config_error():
    class Stop(Exception):
        pass

    def cb(frac):
        raise Stop("from the callback")

    with pytest.raises(Stop):
        avservo.simulate(_base_config(), progress=cb)


def test_non_callable_progress():
    with pytest.raises((TypeError, ValueError)):
        avservo.simulate(_base_config(), progress=3)


def test_error_types():
    assert issubclass(ConfigError, ValueError)
    assert issubclass(avservo.DivergenceError, RuntimeError)
    assert ConfigError is avservo._core.ConfigError
    # message format of a range error: "<field> = <value>: must be <range>"
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", {"camera": {"phi": 2.0}})
    assert re.fullmatch(r"camera\.phi = 2: must be in \(-pi/2, pi/2\)", str(ei.value)), str(ei.value)


def test_gilbert_burst_length_must_fit_the_drop_rate():
    with pytest.raises(ConfigError, match=r"vision.burst_length = 1: must be >= drop_rate / \(1 - drop_rate\) = 4"):
        avservo.preset("default", {"vision": {"drop_model": "gilbert", "drop_rate": 0.8, "burst_length": 1.0}})


@pytest.mark.parametrize("path,value", [("sampling.mode", "hybrid"), ("vision.drop_model", "markov"),
                                         ("encoder.velocity", "kalman"), ("sampling.vs_update", "sometimes"),
                                         ("encoder.counts_per_rev", -1), ("supervisor.hold_frames", -2)])
def test_bad_choices_in_the_sampled_sections_name_the_field(path, value):
    with pytest.raises(ConfigError, match=path):
        avservo.preset("default", _nested(path, value))


def test_sampled_mode_needs_dense_output():
    with pytest.raises(ConfigError, match="solver.method.*dopri5"):
        avservo.preset("default", {"sampling": {"mode": "sampled"}, "solver": {"method": "rk4"}})
