"""avservo.Result: typed fields (no __getattr__), repr, to_pandas, save / load_result, plot without
pyplot, and simulate(..., on_divergence=...)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import typing

import numpy as np
import pytest

import avservo
from avservo import metrics as M


@pytest.fixture(scope="module")
def res() -> avservo.Result:
    return avservo.simulate(avservo.preset("default", {"solver": {"duration": 0.5}}))


@pytest.fixture(scope="module")
def sampled() -> avservo.Result:
    return avservo.simulate(avservo.preset("default", {"solver": {"duration": 0.5}, "sampling": {"mode": "sampled"},
                                                        "vision": {"noise_std": 0.3, "drop_rate": 0.2}}))


def _stopped() -> avservo.Config:
    return avservo.preset("default", {"solver": {"duration": 5.0, "max_steps": 50}})


def test_every_signal_is_a_declared_field_and_there_is_no_getattr(res):
    assert "__getattr__" not in vars(avservo.Result)
    names = {f.name for f in dataclasses.fields(avservo.Result)}
    hints = typing.get_type_hints(avservo.Result)
    for name in ("t",) + avservo.SIGNAL_NAMES:
        assert name in names and name in hints, name
        assert getattr(res, name) is res[name]
        assert res.signals.get(name, res.t) is res[name]
    for name in ("config", "stats", "K_p", "y_c0", "sgn_d", "a", "x0", "completed", "error", "frames", "events",
                 "ticks", "states"):
        assert name in names, name
    assert list(res.signals) == list(avservo.SIGNAL_NAMES)
    with pytest.raises(AttributeError):
        res.e_cc  # a mistyped name
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.t = np.zeros(3)  # type: ignore[misc]


def test_repr_is_compact(res, sampled):
    for r in (res, sampled):
        s = repr(r)
        assert len(s) < 200 and "\n" not in s, s
        assert s.startswith("<avservo.Result ") and f"({len(r.t)} samples)" in s and "completed" in s
    assert "frames" in repr(sampled) and "continuous" in repr(res)
    stopped = avservo.simulate(_stopped(), on_divergence="return")
    assert "stopped at t = " in repr(stopped) and "step budget" in repr(stopped)


def test_to_pandas_has_the_csv_columns(res):
    df = res.to_pandas()
    names, data = M.flatten_columns({"t": res.t, **res.signals})
    assert df.index.name == "t" and list(df.columns) == names[1:]
    np.testing.assert_array_equal(df.index.to_numpy(), res.t)
    np.testing.assert_array_equal(df.to_numpy(), data[:, 1:])
    np.testing.assert_array_equal(df["e_c_2"].to_numpy(), res.e_c[:, 1])
    np.testing.assert_array_equal(df["V_r"].to_numpy(), res.V_r)


@pytest.mark.parametrize("which", ["res", "sampled", "stopped"])
def test_save_and_load_round_trip(which, request, tmp_path):
    r = avservo.simulate(_stopped(), on_divergence="return") if which == "stopped" else request.getfixturevalue(which)
    p = r.save(tmp_path / "run.npz")
    assert p == tmp_path / "run.npz" and [q.name for q in tmp_path.iterdir()] == ["run.npz"]  # no temporary left
    with np.load(p, allow_pickle=False) as z:  # plain arrays, no pickle
        assert "config_json" in z.files and "e_c" in z.files
    back = avservo.load_result(p)
    assert back.config == r.config and back.config.to_json() == r.config.to_json()
    for f in dataclasses.fields(avservo.Result):
        a, b = getattr(r, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, f.name
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        elif isinstance(a, dict) and a and isinstance(next(iter(a.values())), np.ndarray):
            assert list(a) == list(b), f.name
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{f.name}.{k}")
        elif f.name != "config":
            assert a == b, f.name
    if which == "sampled":
        assert back.events == r.events and len(back.frames["t_exposure"]) > 0
    assert back.completed == (which != "stopped")


def test_load_result_refuses_other_files(tmp_path):
    np.savez(tmp_path / "x.npz", t=np.zeros(3))
    with pytest.raises(ValueError, match="not a file written by avservo.Result.save"):
        avservo.load_result(tmp_path / "x.npz")


def test_plot_returns_a_figure_and_leaves_pyplot_and_the_backend_alone(tmp_path):
    code = f"""
import sys, matplotlib
before = dict.__getitem__(matplotlib.rcParams, "backend")
import avservo
res = avservo.simulate(avservo.preset("default", {{"solver": {{"duration": 0.3}}}}))
fig = res.plot()
from matplotlib.figure import Figure
assert isinstance(fig, Figure) and len(fig.axes) == 2, fig.axes
fig3 = res.plot("e_c", "tau", "V_r")
assert len(fig3.axes) == 3 and [l.get_label() for l in fig3.axes[0].lines] == ["e_c_1", "e_c_2"]
fig.savefig({str(tmp_path / "p.png")!r})
assert "matplotlib.pyplot" not in sys.modules
assert dict.__getitem__(matplotlib.rcParams, "backend") == before
try:
    res.plot("nope")
except KeyError as e:
    assert "e_c" in str(e)
else:
    raise AssertionError("no KeyError")
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={k: v for k, v in os.environ.items() if k != "MPLBACKEND"})
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_on_divergence_raise_is_the_default_and_return_gives_the_partial():
    cfg = _stopped()
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(cfg)
    with pytest.raises(avservo.DivergenceError):
        avservo.simulate(cfg, on_divergence="raise")
    r = avservo.simulate(cfg, on_divergence="return")
    assert isinstance(r, avservo.Result) and not r.completed and "step budget" in r.error
    p = ei.value.partial
    np.testing.assert_array_equal(r.t, p.t)
    np.testing.assert_array_equal(r.e_c, p.e_c)
    assert r.error == p.error
    ok = avservo.simulate(avservo.preset("default", {"solver": {"duration": 0.1}}), on_divergence="return")
    assert ok.completed and ok.error is None
    with pytest.raises(avservo.ConfigError, match="on_divergence"):
        avservo.simulate(cfg, on_divergence="ignore")  # type: ignore[arg-type]


def test_simulate_many_with_a_single_config_is_a_type_error():
    cfg = avservo.preset("default", {"solver": {"duration": 0.1}})
    for one in (cfg, cfg.model_dump(), "cfg.toml"):
        with pytest.raises(TypeError, match="sequence of configs"):
            avservo.simulate_many(one)  # type: ignore[arg-type]
    assert isinstance(avservo.simulate_many([cfg])[0], avservo.Result)
    assert isinstance(avservo.simulate_many((cfg,))[0], avservo.Result)
