"""Property-based tests (hypothesis) of what a user can hand the package (issue 19): config files, sweep specs
(parsed, planned and run by the command line as --dry-run), compare configs, saved results for load_result,
and Controller.step's arguments. Every generated input gives a valid result or one exception of the package's
own kind (ConfigError, SpecError, ResultFileError: ValueErrors; TypeError for a wrong type) whose message names
the field; never another exception, a panic (pyo3's PanicException is a BaseException) or a traceback from a
command. Seeded and bounded for CI (profile "ci": derandomize, 40 examples a test); a longer run:
``AVSERVO_HYPOTHESIS_PROFILE=soak .venv/bin/python -m pytest -q tests/test_properties.py`` (docs/security.md).
The seeded fuzz of tests/test_fuzz.py stays; hypothesis's shrinking is what makes a failure here readable."""
from __future__ import annotations

import io
import json
import math
import os
import tempfile
import warnings
import zipfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import avservo
import avservo.config as C
from avservo import sweep
from avservo.cli.main import main
from avservo.controller import Controller

settings.register_profile("ci", max_examples=40, derandomize=True, deadline=None, database=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("soak", max_examples=3000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("AVSERVO_HYPOTHESIS_PROFILE", "ci"))

REF = {k: v for k, v in C.flatten(avservo.preset("default")).items()}
FIELDS = sorted(REF)
NAMES = {p for k in FIELDS for p in k.split(".")}

# ---------------------------------------------------------------- values a user might type

huge_int = st.sampled_from([2**31, 2**53 + 1, 2**63 - 1, 2**63, 2**64 - 1, 2**64, 10**12, -(2**63), 10**30])
number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10**6), huge_int,
                   st.sampled_from([0.0, -0.0, 1e-300, 1e300, 1e308, -1e308, 5e-324]))
scalar = st.one_of(number, st.booleans(), st.text(max_size=8), st.sampled_from(["auto", "paper", "sampled", "rk4"]))
value = st.one_of(scalar, st.lists(number, max_size=6), st.lists(scalar, max_size=3),
                  st.dictionaries(st.sampled_from(sorted(NAMES)), scalar, max_size=2))


@st.composite
def field_value(draw):
    """A field of the config (or sometimes a made-up one) and a value: near the preset's, or anything."""
    f = draw(st.one_of(st.sampled_from(FIELDS), st.sampled_from(FIELDS).map(lambda s: s + "x"),
                       st.text(alphabet="abcxyz._[]0123", min_size=1, max_size=10)))
    ref = REF.get(f)
    near = None
    if isinstance(ref, (int, float)) and not isinstance(ref, bool):
        near = st.floats(-1e3, 1e3).map(lambda k: type(ref)(ref * k) if isinstance(ref, float) else int(ref * k) if
                                        abs(ref * k) < 2**62 else ref)
    elif isinstance(ref, (tuple, list)):
        near = st.lists(st.floats(-2e3, 2e3), min_size=max(0, len(ref) - 1), max_size=len(ref) + 1)
    v = draw(value if near is None else st.one_of(near, value))
    return f, v


def _toml_safe(x):
    if isinstance(x, dict):
        return {str(k): _toml_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_toml_safe(v) for v in x]
    return x


def nest(pairs) -> dict:
    """{"camera.phi": v} -> {"camera": {"phi": v}}; keys that do not nest stay whole."""
    doc: dict = {}
    for k, v in pairs:
        parts = k.split(".")
        if len(parts) == 2 and parts[0] and parts[1] and "[" not in k:
            sec = doc.setdefault(parts[0], {})
            if isinstance(sec, dict):
                sec[parts[1]] = v
        else:
            doc[k] = v
    return doc


def names_a_field(msg: str, doc_keys) -> bool:
    words = set(doc_keys) | NAMES | {"TOML", "preset", "config"}
    return any(w and w in msg for w in words)


def _dump(doc: dict) -> str | None:
    try:
        return tomli_w.dumps(_toml_safe(doc))
    except (TypeError, ValueError):
        return None


# ---------------------------------------------------------------- config files

@given(st.lists(field_value(), min_size=1, max_size=4), st.one_of(st.none(), st.sampled_from(["paper", "default",
                                                                                                 "nope", 3])))
def test_config_files(pairs, preset):
    doc = nest(pairs)
    if preset is not None:
        doc["preset"] = preset
    text = _dump(doc)
    assume(text is not None)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "c.toml"
        p.write_text(text)
        try:
            cfg = avservo.load_config(p)
        except C.ConfigError as e:
            msg = str(e)
            assert msg and names_a_field(msg, [k for k, _ in pairs]), msg
            return
    assert isinstance(cfg, C.Config)
    cfg.check()                                          # a returned config passes the core's checks too


@given(st.text(max_size=200))
def test_any_text_as_toml(text):
    try:
        doc = C.parse_toml(text)
    except C.ConfigError as e:
        assert str(e).startswith("invalid TOML")
        return
    assert isinstance(doc, dict)


@given(st.integers(1, 3000), st.sampled_from(["[", "{a = ", "[[", "{x = ["]))
def test_deep_toml_is_one_error(depth, opener):
    close = {"[": "]", "{a = ": "}", "[[": "]]", "{x = [": "]}"}[opener]
    text = "k = " + opener * depth + "1" + close * depth
    try:
        C.parse_toml(text)
    except C.ConfigError as e:
        assert "invalid TOML" in str(e)


# ---------------------------------------------------------------- sweep specs

@st.composite
def axis(draw):
    f = draw(st.one_of(st.sampled_from(["camera.phi", "control.gamma_1", "initial.a_hat_ratio", "initial.q[1]",
                                        "sampling.seed", "solver.method", "arm.l1"]),
                       st.sampled_from(FIELDS), st.text(max_size=6)))
    kind = draw(st.sampled_from(["values", "linspace", "logspace", "range", "two", "none"]))
    ax: dict = {"field": draw(st.one_of(st.just(f), st.lists(st.sampled_from(FIELDS), max_size=2)))}
    if draw(st.booleans()):
        ax["name"] = draw(st.one_of(st.text(max_size=5), st.integers()))
    space = st.one_of(st.tuples(number, number, st.one_of(st.integers(-2, 40), huge_int, number)).map(list),
                      st.lists(number, max_size=4), st.fixed_dictionaries({"start": number, "stop": number,
                                                                           "num": st.integers(-1, 30)}))
    if kind == "values":
        ax["values"] = draw(st.one_of(st.lists(scalar, max_size=6), st.lists(number, min_size=1, max_size=6), scalar))
    elif kind in ("linspace", "logspace"):
        ax[kind] = draw(space)
    elif kind == "range":
        ax["range"] = draw(st.one_of(st.tuples(number, number).map(list), st.lists(number, max_size=3)))
    elif kind == "two":
        ax["values"], ax["linspace"] = [0.1], [0.0, 1.0, 3]
    if draw(st.booleans()):
        ax["scale"] = draw(st.sampled_from(["linear", "log", "cubic", 1]))
    return ax


@st.composite
def spec_doc(draw):
    doc: dict = {}
    if draw(st.booleans()):
        base: dict = {"set": {"solver.duration": 0.2}}
        if draw(st.booleans()):
            base["set"].update(dict(draw(st.lists(field_value(), max_size=2))))
        if draw(st.booleans()):
            base["preset"] = draw(st.sampled_from(["paper", "default", "nope"]))
        doc["base"] = base
    doc["axis"] = draw(st.lists(axis(), min_size=0, max_size=3))
    sw = draw(st.dictionaries(st.sampled_from(["design", "samples", "seed", "seeds", "metrics", "window", "invalid",
                                               "name", "bogus"]),
                              st.one_of(scalar, huge_int, st.lists(st.integers(0, 2**64), max_size=3),
                                        st.sampled_from(["grid", "random", "lhs", "record"]),
                                        st.lists(st.sampled_from(["rms_e_c_last", "peak_tau", "nope"]), max_size=3)),
                              max_size=4))
    if sw:
        doc["sweep"] = sw
    return doc


@given(spec_doc())
def test_sweep_specs_parse_plan_and_dry_run(doc):
    with tempfile.TemporaryDirectory() as d:
        try:
            spec = sweep.parse_spec(doc, Path(d))
        except sweep.SpecError as e:
            assert str(e), doc
            return
        n = sweep.plan.n_points(spec)
        assert 1 <= n * spec.n_seeds <= sweep.spec.MAX_RUNS
        pre = sweep.plan.preview(spec, sample=10)
        assert pre.n_points == n and 1 <= pre.checked <= 10
        if n <= 12:
            try:
                plan = sweep.make_plan(spec)
            except sweep.SpecError as e:
                assert "point" in str(e)
            else:
                assert plan.n_runs == n * spec.n_seeds and len(plan.seeds) == n
                assert all(0 <= s <= sweep.spec.SEED_MAX for s in plan.seeds)
        text = _dump(doc)
        if text is not None:                              # the same spec through the command line
            p = Path(d) / "spec.toml"
            p.write_text(text)
            out, err = io.StringIO(), io.StringIO()
            with redirect_stdout(out), redirect_stderr(err):
                rc = main(["sweep", str(p), "--dry-run"])
            assert rc in (0, 2) and "Traceback" not in err.getvalue(), err.getvalue()


@given(st.dictionaries(st.sampled_from(["base", "grid", "variants", "bogus"]),
                       st.dictionaries(st.sampled_from(["seeds", "duration", "window", "rate", "latency", "noise",
                                                        "controllers", "drops", "nominal", "leakage", "box_factor",
                                                        "preset", "config", "set"]),
                                       st.one_of(value, huge_int), max_size=3), max_size=3))
def test_compare_configs(doc):
    from avservo import compare
    try:
        compare.parse_doc(doc, Path(tempfile.gettempdir()), quick=True)
    except ValueError as e:                              # SpecError, ConfigError
        assert str(e)


# ---------------------------------------------------------------- load_result

@pytest.fixture(scope="module")
def saved_arrays() -> dict:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.npz"
        avservo.simulate(avservo.preset("default", {"solver": {"duration": 0.2}})).save(p)
        with np.load(p) as z:
            return {k: z[k] for k in z.files}


any_array = hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.dtype("<U3")]),
                       shape=hnp.array_shapes(min_dims=0, max_dims=3, max_side=25))


def _check_loaded(r) -> None:
    n = len(r.t)
    assert np.all(np.isfinite(r.t)) and (n < 2 or np.all(np.diff(r.t) > 0))
    for name, x in r.signals.items():
        assert len(x) == n and x.dtype.kind == "f", name


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_load_result_on_mutated_files(saved_arrays, data):
    a = dict(saved_arrays)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(sorted(a) + ["meta"]))
        how = data.draw(st.sampled_from(["replace", "drop", "truncate", "meta"]))
        if how == "meta" or key == "meta":
            try:                                         # an earlier draw may have replaced or dropped it
                meta = json.loads(str(a["meta_json"]))
            except (KeyError, ValueError):
                continue
            if not isinstance(meta, dict) or not meta:
                continue
            k = data.draw(st.sampled_from(sorted(meta)))
            meta[k] = data.draw(st.one_of(scalar, st.lists(scalar, max_size=2), st.none()))
            a["meta_json"] = np.array(json.dumps(meta))
        elif how == "drop":
            a.pop(key, None)
        elif how == "truncate" and key in a and a[key].ndim >= 1:
            a[key] = a[key][: data.draw(st.integers(0, max(0, len(a[key]) - 1)))]
        elif key in a:
            a[key] = data.draw(any_array)
    compressed = data.draw(st.booleans())
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.npz"
        (np.savez_compressed if compressed else np.savez)(p, **a)
        try:
            r = avservo.load_result(p)
        except avservo.api.ResultFileError as e:
            assert str(p) in str(e) and len(str(e).splitlines()) == 1
            return
    _check_loaded(r)


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_load_result_on_damaged_bytes(saved_arrays, data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.npz"
        np.savez(p, **saved_arrays)
        b = bytearray(p.read_bytes())
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(b) - 1))
            b[i] = data.draw(st.integers(0, 255))
        if data.draw(st.booleans()):
            b = b[: data.draw(st.integers(0, len(b)))]
        p.write_bytes(bytes(b))
        try:
            r = avservo.load_result(p)
        except avservo.api.ResultFileError:
            return
    _check_loaded(r)


# ---------------------------------------------------------------- Controller.step

pairish = st.one_of(hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128]),
                               shape=hnp.array_shapes(min_dims=0, max_dims=2, max_side=3),
                               elements={"allow_nan": True} if False else None),
                    st.lists(number, max_size=3), st.tuples(number, number), st.none(), st.text(max_size=3), number)
out_arg = st.one_of(st.none(), hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int32]),
                                          shape=hnp.array_shapes(min_dims=1, max_dims=2, max_side=3)),
                    st.just("read-only"), st.just("view"), st.lists(number, max_size=2))


@given(st.lists(st.tuples(st.one_of(number, st.floats(0, 10)), pairish, pairish, pairish, out_arg, pairish,
                          st.one_of(st.none(), number)), min_size=1, max_size=6),
       st.sampled_from(["continuous", "sampled"]))
def test_controller_step_arguments(calls, mode):
    c = Controller(avservo.preset("default", {"sampling": {"mode": mode}}))
    for t, q, qdot, y_c, out, q_e, t_e in calls:
        if isinstance(out, str):
            o = np.zeros(4)
            if out == "read-only":
                o = np.zeros(2)
                o.flags.writeable = False
            else:
                o = o[::2]
            out = o
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                tau = c.step(t, q, qdot, y_c=y_c, out=out, q_exposure=q_e, t_exposure=t_e)
        except (ValueError, TypeError) as e:             # ConfigError is a ValueError
            assert str(e), type(e)
            continue
        except BaseException as e:                        # a PanicException, an OverflowError, ...: the bug
            raise AssertionError(f"{type(e).__name__}: {e}") from None
        assert not caught, [str(w.message) for w in caught]   # e.g. numpy's ComplexWarning for a complex q
        assert tau.shape == (2,) and tau.dtype == np.float64
        assert np.all(np.isfinite(tau)), tau             # documented: always finite
        if out is not None:
            assert tau is out


# ---------------------------------------------------------------- the command line on generated files

CLI = settings(max_examples=12 if settings.default.max_examples <= 40 else 300,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _cli(*argv: str) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(list(argv))                            # an exception escaping main() would be a traceback
    return rc, err.getvalue()


@CLI
@given(st.lists(field_value(), min_size=1, max_size=3))
def test_simulate_command_on_generated_configs(pairs):
    doc = nest(pairs)
    doc.setdefault("solver", {})
    if isinstance(doc["solver"], dict):
        doc["solver"]["duration"] = min(0.2, doc["solver"].get("duration", 0.2)) \
            if isinstance(doc["solver"].get("duration", 0.2), (int, float)) else doc["solver"]["duration"]
    text = _dump(doc)
    assume(text is not None)
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "c.toml").write_text(text)
        rc, err = _cli("simulate", str(Path(d) / "c.toml"), "--out", str(Path(d) / "o"), "--no-figures")
    assert rc in (0, 1, 2), err
    assert "Traceback" not in err and "panicked" not in err and len(err.strip().splitlines()) <= 1, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("prop") / "run"
    assert _cli("simulate", "--preset", "default", "--duration", "0.3", "--out", str(d), "--no-figures")[0] == 0
    return d


@settings(CLI, max_examples=6 if settings.default.max_examples <= 40 else 200)
@given(st.lists(field_value(), min_size=1, max_size=3))
def test_animate_command_on_generated_run_configs(run_dir, pairs):
    import shutil
    text = _dump(nest(pairs))
    assume(text is not None)
    with tempfile.TemporaryDirectory() as d:
        rd = Path(d) / "run"
        shutil.copytree(run_dir, rd)
        (rd / "config.toml").write_text(text)
        rc, err = _cli("animate", str(rd), "--out", str(Path(d) / "v.gif"), "--stride", "15")
    assert rc in (0, 2), err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
