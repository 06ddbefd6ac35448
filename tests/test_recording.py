"""The BDF method's place in the config, and recording only the signals asked for (``signals=[...]`` in simulate and simulate_many, ``record`` in a
sweep spec): the values are the full recording's bit for bit, the core hands over only those columns,
unknown names are errors naming the valid ones, and the allocation-free reads of ``Controller``."""
from __future__ import annotations

import numpy as np
import pytest

import avservo
from avservo import sweep
from avservo._native import core as _core
from avservo.api import SIGNAL_LAYOUT, SIGNAL_NAMES
from avservo.sweep.spec import SpecError, parse_spec

PICK = ["tau", "e_c", "V_r", "theta_1"]  # out of layout order on purpose


def _cfg(mode: str = "continuous", T: float = 2.0, **over: object) -> avservo.Config:
    o: dict[str, object] = {"solver.duration": T, "solver.output_dt": 0.001, "sampling.mode": mode, **over}
    if mode == "sampled":
        o["vision.noise_std"] = 0.2
    return avservo.preset("default", o)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_subset_is_the_full_recording_bit_for_bit(mode):
    cfg = _cfg(mode)
    full = avservo.simulate(cfg)
    part = avservo.simulate(cfg, signals=PICK)
    assert part.recorded == tuple(n for n in SIGNAL_NAMES if n in PICK)
    assert list(part.signals) == list(part.recorded)
    for n in PICK:
        assert _same_bits(part[n], full[n]), n
    assert _same_bits(part.t, full.t)
    for k, v in full.states.items():
        assert _same_bits(part.states[k], v), k
    assert part.stats["n_rhs"] == full.stats["n_rhs"]
    # a signal not recorded: KeyError by name, an empty attribute
    with pytest.raises(KeyError, match="was not recorded"):
        part["q"]
    assert part.q.shape == (0, 2) and part.V_r.shape == (len(part.t),)
    assert part.y_c_meas.shape == (0, 2)


def test_the_core_hands_over_only_the_asked_columns():
    d = _core.simulate(_cfg().to_json(), None, ["e_c", "V_r"])
    assert d["recorded"] == ["e_c", "V_r"]
    assert d["signals"].shape == (len(d["t"]), 3)
    full = _core.simulate(_cfg().to_json(), None, None)
    assert full["signals"].shape[1] == sum(w for _, w in SIGNAL_LAYOUT)
    assert full["recorded"] == list(SIGNAL_NAMES)


@pytest.mark.parametrize("names", [["q", "a_hat", "y_cd"], ["e_c", "y"], ["y_c_meas", "theta_2"]])
def test_state_and_camera_signals_without_the_controller_match(names):
    # the state's signals need no evaluation, the camera's only (1)-(2): still the same bits
    cfg = _cfg()
    full = avservo.simulate(cfg)
    part = avservo.simulate(cfg, signals=names)
    for n in names:
        assert _same_bits(part[n], full[n]), n


def test_unknown_names_and_bad_arguments():
    with pytest.raises(avservo.ConfigError, match=r"signals = \"e_cc\".*e_c, r, tau"):
        avservo.simulate(_cfg(), signals=["e_c", "e_cc"])
    with pytest.raises(avservo.ConfigError, match="list of signal names"):
        avservo.simulate(_cfg(), signals="e_c")  # type: ignore[arg-type]
    with pytest.raises(avservo.ConfigError, match="e_cc"):
        avservo.simulate_many([_cfg()], signals=["e_cc"])
    # t is always recorded: naming it is allowed
    assert avservo.simulate(_cfg(), signals=["t", "e_c"]).recorded == ("e_c",)


def test_simulate_many_and_save_round_trip(tmp_path):
    cfgs = [_cfg(), _cfg("sampled")]
    full = avservo.simulate_many(cfgs, workers=1)
    part = avservo.simulate_many(cfgs, workers=2, signals=["e_c", "tau"])
    for f, p in zip(full, part):
        assert isinstance(f, avservo.Result) and isinstance(p, avservo.Result)
        assert p.recorded == ("e_c", "tau")
        assert _same_bits(p.e_c, f.e_c) and _same_bits(p.tau, f.tau)
    back = avservo.load_result(part[0].save(tmp_path / "r.npz"))
    assert back.recorded == ("e_c", "tau") and _same_bits(back.e_c, part[0].e_c)
    assert list(part[0].to_pandas().columns) == ["e_c_1", "e_c_2", "tau_1", "tau_2"]


def test_partial_result_keeps_the_subset():
    cfg = _cfg(**{"solver.max_steps": 50})
    r = avservo.simulate(cfg, signals=["e_c"], on_divergence="return")
    assert not r.completed and r.recorded == ("e_c",) and r.e_c.shape == (len(r.t), 2)


SWEEP = """\
[base]
preset = "default"
set = { "solver.duration" = 1.0, "solver.output_dt" = 0.001 }

[[axis]]
field = "camera.phi"
values = [0.0, 0.5]

[sweep]
metrics = ["rms_e_c_last", "peak_tau", "min_abs_sin_q2"]
"""


def test_sweep_record_gives_the_same_table(tmp_path):
    (tmp_path / "a.toml").write_text(SWEEP)
    (tmp_path / "b.toml").write_text(SWEEP + 'record = ["e_c", "tau", "q"]\n')
    a = sweep.sweep(tmp_path / "a.toml", tmp_path / "a", workers=1)
    b = sweep.sweep(tmp_path / "b.toml", tmp_path / "b", workers=1)
    for m in ("rms_e_c_last", "peak_tau", "min_abs_sin_q2"):
        assert a.column(m).to_pylist() == b.column(m).to_pylist(), m


def test_sweep_record_must_cover_the_metrics():
    import tomllib

    doc = tomllib.loads(SWEEP + 'record = ["e_c"]\n')
    with pytest.raises(SpecError, match="metrics read q, tau"):
        parse_spec(doc)
    doc = tomllib.loads(SWEEP + 'record = ["e_c", "tauu"]\n')
    with pytest.raises(SpecError, match="unknown signal 'tauu'"):
        parse_spec(doc)


def _sampled_controller() -> avservo.Controller:
    ctrl = avservo.Controller(avservo.preset("default"))
    q, qd = np.array([0.3, 1.2]), np.zeros(2)
    for k in range(40):
        ctrl.step(k * 1e-3, q, qd, np.array([300.0, 250.0]) if k % 16 == 0 else None)
    return ctrl


def test_read_state_is_state_refreshed_in_place():
    ctrl = _sampled_controller()
    views = ctrl.read_state()
    first = {k: v.copy() for k, v in views.items()}
    for k, v in ctrl.state.items():
        assert _same_bits(v, views[k]), k
    ctrl.step(0.05, np.array([0.31, 1.2]), np.zeros(2), np.array([301.0, 250.0]))
    again = ctrl.read_state()
    assert again is views and all(again[k] is views[k] for k in views)
    assert any(not np.array_equal(first[k], again[k]) for k in views), "refreshed in place"
    for k, v in ctrl.state.items():
        assert _same_bits(v, again[k]), k
    with pytest.raises(ValueError):
        views["a_hat"][0] = 1.0
    out = np.empty(22)
    ctrl.state_into(out)
    assert _same_bits(out, ctrl.state_vector())
    with pytest.raises(avservo.ConfigError, match="shape"):
        ctrl.state_into(np.empty(21))


def test_events_counted_and_fetched_since():
    ctrl = avservo.Controller(avservo.preset("default"))
    q, qd = np.array([0.3, 1.2]), np.zeros(2)
    ctrl.step(0.0, q, qd, np.array([300.0, 250.0]))
    for k in range(1, 200):  # no frame for 199 ms: frame_missing, then the hold expires
        ctrl.step(k * 1e-3, q, qd)
    ev = ctrl.events
    assert ctrl.n_events == len(ev) > 0
    assert repr(ctrl.events_since(0)) == repr(ev) and repr(ctrl.events_since(1)) == repr(ev[1:])  # NaN values
    assert ctrl.events_since(len(ev)) == [] and isinstance(ctrl.events_since(0)[0], avservo.Event)


def test_baseline_has_no_state_to_read():
    ctrl = avservo.Controller(avservo.preset("default", {"controller.kind": "kelly", "sampling.mode": "sampled"}))
    with pytest.raises(avservo.ConfigError, match="controller.kind"):
        ctrl.read_state()
    with pytest.raises(avservo.ConfigError, match="controller.kind"):
        ctrl.state_into(np.empty(22))


@pytest.mark.parametrize("method", ["bdf", "adams", "lsoda"])
def test_multistep_runs_the_continuous_loop_and_is_refused_in_the_sampled_one(method):
    # the sampled loop's torque jumps at every tick: a multistep method would restart at order 1
    r = avservo.simulate(_cfg(**{"solver.method": method, "solver.rtol": 1e-8, "solver.atol": 1e-8}))
    ref = avservo.simulate(_cfg(**{"solver.rtol": 1e-11, "solver.atol": 1e-11}))
    assert r.stats["method"] == method and r.stats["n_rhs"] > 0
    assert np.abs(r.e_c - ref.e_c).max() < 1e-4
    with pytest.raises(avservo.ConfigError, match=f"solver.method = {method}.*sampled"):
        avservo.simulate(_cfg("sampled", **{"solver.method": method}))
