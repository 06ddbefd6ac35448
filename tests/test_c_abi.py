"""The C API (include/avservo.h, crates/avservo-c): the library built and installed by
scripts/build-c, the examples built with CMake against it (find_package(avservo)) and run.

- examples/c/loop.c (the Sec. 6 arm by RK4 at 0.1 ms in C, a camera with latency, the controller
  at 1 kHz): its torques equal avservo.Controller's driven with the same inputs, bit for bit, and
  its trajectory agrees with avservo.simulate(cfg, plant=...) of the same plant in Python;
- examples/cpp (a ros2_control-shaped controller) runs the same loop;
- config errors from C carry Python's messages (ctypes on the shared library).
"""
from __future__ import annotations

import ctypes
import math
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import avservo
from avservo import ConfigError
from test_config_errors import BASE, NONFINITE_CASES, RANGE_CASES, SHAPE_CASES, _deep_merge, _nested

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "examples" / "c" / "sec6.toml"
DURATION = 5.0


@pytest.fixture(scope="module")
def prefix(tmp_path_factory) -> Path:
    """scripts/build-c into a fresh prefix (cargo rebuilds only what changed)."""
    p = tmp_path_factory.mktemp("avservo-c")
    out = subprocess.run([str(ROOT / "scripts" / "build-c"), str(p)], capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()) == p.resolve()
    for f in ("lib/libavservo_c.so", "lib/libavservo_c.a", "include/avservo.h", "lib/cmake/avservo/avservoConfig.cmake",
              "lib/cmake/avservo/avservoConfigVersion.cmake", "lib/pkgconfig/avservo.pc"):
        assert (p / f).is_file(), f
    assert (p / "include/avservo.h").read_bytes() == (ROOT / "include/avservo.h").read_bytes()
    return p


def _cmake(src: Path, build: Path, prefix: Path) -> None:
    if shutil.which("cmake") is None:
        pytest.fail("cmake is missing: scripts/setup installs it (apt-get install cmake)")
    subprocess.run(["cmake", "-S", str(src), "-B", str(build), f"-DCMAKE_PREFIX_PATH={prefix}", "-DCMAKE_BUILD_TYPE=Release"],
                   check=True, capture_output=True, text=True)
    r = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning" not in r.stdout + r.stderr, r.stdout + r.stderr


@pytest.fixture(scope="module")
def loop_run(prefix, tmp_path_factory):
    """examples/c built by CMake (shared and static), run for DURATION s; the log parsed."""
    build = tmp_path_factory.mktemp("build-c")
    _cmake(ROOT / "examples" / "c", build, prefix)
    logs = []
    for exe in ("loop", "loop_static"):
        log = build / f"{exe}.log"
        r = subprocess.run([str(build / exe), str(CONFIG), str(log), str(DURATION)], capture_output=True, text=True, cwd=build)
        assert r.returncode == 0, r.stderr
        logs.append(log.read_text())
    assert logs[0] == logs[1], "the shared and the static library gave different runs"
    head = [ln.split() for ln in logs[0].splitlines() if ln.startswith("#")]
    rows = np.array([[float.fromhex(v) if i not in (5, 11) else float(v) for i, v in enumerate(ln.split())]
                     for ln in logs[0].splitlines() if not ln.startswith("#")])
    meta = {head[0][k]: float.fromhex(head[0][k + 1]) for k in range(2, len(head[0]), 2)}
    meta["a"] = np.array([float.fromhex(v) for v in head[1][2:]])
    return meta, rows, r.stdout


def test_loop_uses_the_configs_plant_and_camera(loop_run):
    meta, rows, _ = loop_run
    cfg = avservo.load_config(CONFIG)
    np.testing.assert_allclose(meta["a"], avservo.arm_parameters(cfg.arm), rtol=1e-15)
    assert meta["cam_rate"] == cfg.vision.rate and meta["cam_latency"] == cfg.vision.latency
    assert meta["tick"] == 1.0 / cfg.sampling.controller_rate and meta["rk4_dt"] == 1e-4
    assert len(rows) == round(DURATION * 1000) + 1


def test_loop_torques_equal_the_python_controllers_bit_for_bit(loop_run):
    _, rows, stdout = loop_run
    ctrl = avservo.Controller(avservo.load_config(CONFIG))
    frames = 0
    for r in rows:
        y = r[6:8] if r[5] else None
        frames += y is not None
        tau = ctrl.step(r[0], r[1:3], r[3:5], y)
        assert struct.pack("<2d", *tau) == struct.pack("<2d", *r[9:11]), (r[0], tau, r[9:11])
    assert frames == round(DURATION * 125) and ctrl.events == [] and not ctrl.safe_stopped
    # the frames arrive 4 ms after their exposure, which the log carries
    has = rows[:, 5] == 1
    np.testing.assert_allclose(rows[has, 0] - rows[has, 8], 0.004, atol=1e-12)
    assert set(rows[:, 11]) == {0.0, 2.0}  # waiting for the first frame, then running
    assert "events 0" in stdout and "safe_stopped 0" in stdout


class Rk4Arm:
    """The same plant as examples/c/sec6_arm.h, in Python: the arm (3) by RK4 at 0.1 ms with tau held."""

    H = 1e-4

    def __init__(self, cfg):
        self.a = avservo.arm_parameters(cfg.arm)
        self.x = np.r_[cfg.initial.q, cfg.initial.qdot].astype(float)
        self.t = 0.0

    def _f(self, x, tau):
        a = self.a
        c2, s2 = math.cos(x[1]), math.sin(x[1])
        m11, m12, m22 = a[0] + 2 * a[1] * c2, a[2] + a[1] * c2, a[2]
        h = a[1] * s2
        r1 = tau[0] + h * x[3] * x[2] + h * (x[2] + x[3]) * x[3] - a[3] * math.sin(x[0]) - a[4] * math.sin(x[0] + x[1])
        r2 = tau[1] - h * x[2] * x[2] - a[4] * math.sin(x[0] + x[1])
        det = m11 * m22 - m12 * m12
        return np.array([x[2], x[3], (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det])

    def state(self):
        return self.x

    def advance(self, t1, tau, t_out):
        assert len(t_out) == 0  # the output grid is on the ticks
        n = round((t1 - self.t) / self.H)
        assert n >= 1 and abs(self.t + n * self.H - t1) < 1e-12, (self.t, t1)
        for _ in range(n):
            x, h = self.x, self.H
            k1 = self._f(x, tau)
            k2 = self._f(x + 0.5 * h * k1, tau)
            k3 = self._f(x + 0.5 * h * k2, tau)
            k4 = self._f(x + h * k3, tau)
            self.x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.t = t1
        return self.x[None, :]


def test_loop_trajectory_agrees_with_simulate_on_the_same_plant(loop_run):
    _, rows, _ = loop_run
    cfg = avservo.load_config(CONFIG)
    res = avservo.simulate(cfg, plant=Rk4Arm(cfg))
    assert res.t.shape == (len(rows),) and np.allclose(res.t, rows[:, 0], atol=1e-12)
    dq = np.max(np.abs(res.q - rows[:, 1:3])) / np.max(np.abs(res.q))
    dtau = np.max(np.abs(res.tau - rows[:, 9:11])) / np.max(np.abs(res.tau))
    print(f"loop.c vs simulate(plant=RK4 in Python), {DURATION} s: max relative difference q {dq:.1e}, tau {dtau:.1e}")
    assert dq < 1e-9 and dtau < 1e-9, (dq, dtau)
    assert res.events == []


def test_the_ros2_control_shaped_example_runs_the_same_loop(prefix, loop_run, tmp_path):
    _cmake(ROOT / "examples" / "cpp", tmp_path, prefix)
    r = subprocess.run([str(tmp_path / "avservo_ros_demo"), str(CONFIG), str(DURATION)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "events 0" in r.stdout and "safe_stopped 0" in r.stdout, r.stdout
    q = [float(v) for v in r.stdout.split("q = [")[1].split("]")[0].split()]
    _, rows, _ = loop_run
    # the same controller on the same arm; the demo integrates 0.1 ms past the last tick
    assert np.allclose(q, rows[-1, 1:3], atol=1e-4), (q, rows[-1, 1:3])


# ---------------------------------------------------------------- the C API from ctypes


@pytest.fixture(scope="module")
def lib(prefix):
    c = ctypes.CDLL(str(prefix / "lib" / "libavservo_c.so"))
    P = ctypes.c_void_p
    c.avservo_create.argtypes = [ctypes.c_char_p, ctypes.c_int32, ctypes.POINTER(P), ctypes.c_char_p, ctypes.c_size_t]
    c.avservo_create.restype = ctypes.c_int32
    c.avservo_step.argtypes = [P, ctypes.c_double, P, P, P, ctypes.c_double, P]
    c.avservo_step.restype = ctypes.c_int32
    c.avservo_message.argtypes = [P]
    c.avservo_message.restype = ctypes.c_char_p
    c.avservo_state.argtypes = [P, P, ctypes.c_size_t]
    c.avservo_state.restype = ctypes.c_int32
    c.avservo_destroy.argtypes = [P]
    c.avservo_abi_version.restype = ctypes.c_uint32
    return c


def _create(lib, doc: str):
    h = ctypes.c_void_p()
    err = ctypes.create_string_buffer(512)
    s = lib.avservo_create(doc.encode(), 0, ctypes.byref(h), err, len(err))
    return s, h, err.value.decode()


def _python_message(path: str, value) -> str:
    """Python's message for `path = value` on test_config_errors' short base (a vector as a list, as TOML gives it)."""
    v = list(value) if isinstance(value, tuple) else value
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", _deep_merge(BASE, _nested(path, v)))
    return str(ei.value)


def _toml(path: str, value) -> str:
    """The same override as a TOML document for C."""
    v = list(value) if isinstance(value, tuple) else value
    return tomli_w.dumps({"preset": "default", **_deep_merge(BASE, _nested(path, v))})




@pytest.mark.parametrize("path,value,field,ranges", RANGE_CASES + NONFINITE_CASES,
                         ids=[f"{c[0]}={c[1]}" for c in RANGE_CASES + NONFINITE_CASES])
def test_c_config_errors_carry_pythons_message(lib, path, value, field, ranges):
    s, h, msg = _create(lib, _toml(path, value))
    assert s == -4 and not h.value, (s, msg)  # AVSERVO_ERR_CONFIG, no handle
    py = _python_message(path, value)
    if ": Input should" in py:  # a bound pydantic checks first (solver.max_steps >= 1): same field and bound
        assert msg.startswith(field) and any(r in msg for r in ranges), (msg, py)
    else:
        assert msg == py
    assert field in msg


@pytest.mark.parametrize("path,value,field", [c[:3] for c in SHAPE_CASES], ids=[f"{c[0]}={c[1]}" for c in SHAPE_CASES])
def test_c_vector_length_errors_carry_pythons_message(lib, path, value, field):
    s, _, msg = _create(lib, _toml(path, value))
    assert s == -4 and msg == _python_message(path, value), msg


@pytest.mark.parametrize("doc,field", [('[camera]\nf = "x"\n', "camera.f"), ("[camera]\nf = true\n", "camera.f"),
                                       ('[controller]\nkind = "nope"\n', "controller.kind"), ("[initial]\nq = 1.0\n", "initial.q")])
def test_c_type_errors_name_the_field(lib, doc, field):
    # worded by the core's parser (serde), not pydantic (docs/deploy.md); the field is named
    s, _, msg = _create(lib, doc)
    assert s == -4 and msg.startswith(f"invalid config: {field}: ") and " at line " not in msg, msg


@pytest.mark.parametrize("doc,py", [
    ('[camera]\nnope = 1.0\n', lambda: avservo.preset("default", {"camera": {"nope": 1.0}})),
    ('[nope]\nx = 1\n', lambda: avservo.preset("default", {"nope": {"x": 1}})),
    ('preset = "nope"\n', lambda: avservo.preset("nope")),
    ('[initial]\n"q[2]" = 0.1\n', lambda: avservo.preset("default", {"initial.q[2]": 0.1})),
    ('[camera]\n"y_c0[0]" = 1.0\n', lambda: avservo.preset("default", {"camera.y_c0[0]": 1.0})),
])
def test_c_merge_errors_carry_pythons_message(lib, doc, py):
    with pytest.raises(ConfigError) as ei:
        py()
    s, _, msg = _create(lib, doc)
    assert s == -4 and msg == str(ei.value), (msg, str(ei.value))


def test_a_toml_file_from_c_is_the_config_python_loads(lib, tmp_path):
    """The same document gives the same controller: equal torques over a run with frames."""
    doc = '[sampling]\nmode = "sampled"\n[camera]\nphi = 0.7\ny_c0 = "auto"\n[initial]\n"q[1]" = 1.4\n'
    (tmp_path / "c.toml").write_text(doc)
    ctrl = avservo.Controller(avservo.load_config(tmp_path / "c.toml"))
    s, h, msg = _create(lib, doc)
    assert s == 0 and msg == "", msg
    y = np.array([400.3, 355.7])
    for k in range(200):
        q = np.array([-0.15 + 1e-4 * k, 1.4])
        qd = np.array([0.01, -0.02])
        frame = y + 0.01 * k if k % 16 == 0 else None
        tau_c = np.zeros(2)
        st = lib.avservo_step(h, k * 1e-3, q.ctypes.data, qd.ctypes.data, None if frame is None else frame.ctypes.data,
                              math.nan, tau_c.ctypes.data)
        assert st == 0, lib.avservo_message(h)
        assert np.array_equal(tau_c, ctrl.step(k * 1e-3, q, qd, frame))
    lib.avservo_destroy(h)


def test_the_exposure_time_reaches_the_real_camera_variant(lib):
    """preset real_camera from C with frames stamped at exposure: torques equal avservo.Controller's
    given the same t_exposure, bit for bit, and differ from a run whose frames carry no stamp."""
    doc = 'preset = "real_camera"\n[vision]\nlatency = 0.0333333\n'
    cfg = avservo.preset("real_camera", {"vision.latency": 0.0333333})
    ctrl = avservo.Controller(cfg)
    s, h, msg = _create(lib, doc)
    assert s == 0, msg
    s2, h2, msg2 = _create(lib, doc)
    assert s2 == 0, msg2
    differs = False
    for k in range(1500):
        t = k * 1e-3
        q = np.array([-0.15 + 0.05 * math.sin(2.0 * t), 1.4 + 0.03 * math.cos(3.0 * t)])
        qd = np.array([0.1 * math.cos(2.0 * t), -0.09 * math.sin(3.0 * t)])
        frame = np.array([400.3 + 5.0 * math.sin(t), 355.7 + 3.0 * math.cos(t)]) if k % 16 == 0 else None
        t_e = max(t - 0.0333333, 0.0) if frame is not None else math.nan
        tau_c, tau_n = np.zeros(2), np.zeros(2)
        fp = None if frame is None else frame.ctypes.data
        st = lib.avservo_step(h, t, q.ctypes.data, qd.ctypes.data, fp, t_e, tau_c.ctypes.data)
        assert st >= 0, lib.avservo_message(h)
        assert lib.avservo_step(h2, t, q.ctypes.data, qd.ctypes.data, fp, math.nan, tau_n.ctypes.data) >= 0
        tau_py = ctrl.step(t, q, qd, frame, t_exposure=None if frame is None else t_e)
        assert np.array_equal(tau_c, tau_py), (k, tau_c, tau_py)
        differs = differs or not np.array_equal(tau_c, tau_n)
    assert differs, "the exposure time changed no torque of the real-camera variant"
    lib.avservo_destroy(h)
    lib.avservo_destroy(h2)


def test_bad_calls_from_c_give_a_status_and_a_message(lib):
    assert lib.avservo_abi_version() == 1
    z = np.zeros(2)
    tau = np.full(2, 7.0)
    assert lib.avservo_step(None, 0.0, z.ctypes.data, z.ctypes.data, None, math.nan, tau.ctypes.data) == -1
    assert lib.avservo_message(None) == b"handle is NULL"
    s, h, _ = _create(lib, "")
    q = np.array([-0.15, 1.5])
    assert lib.avservo_step(h, 0.0, q.ctypes.data, z.ctypes.data, np.array([400.0, 350.0]).ctypes.data, math.nan, tau.ctypes.data) == 0
    nan_q = np.array([math.nan, 1.5])
    assert lib.avservo_step(h, 0.001, nan_q.ctypes.data, z.ctypes.data, None, math.nan, tau.ctypes.data) == 1  # AVSERVO_HELD
    assert b"non-finite encoder reading" in lib.avservo_message(h) and np.all(np.isfinite(tau))
    tau[:] = 7.0
    assert lib.avservo_step(h, 0.001, q.ctypes.data, z.ctypes.data, None, math.nan, tau.ctypes.data) == -2
    assert lib.avservo_message(h) == b"t = 0.001: must be > the previous step's t = 0.001 s (to the ns)"
    assert np.all(tau == 7.0)
    buf = np.zeros(21)
    assert lib.avservo_state(h, buf.ctypes.data, 21) == -3
    assert lib.avservo_message(h) == b"buf: expected room for 22 doubles, got len = 21"
    lib.avservo_destroy(h)
