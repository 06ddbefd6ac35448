"""Interop (issue 20, item 7): Result.to_xarray(), a sweep's grid as an xarray Dataset, and a Result as
python-control's TimeResponseData; values, dimensions, labels and units checked against the Result itself."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import control
import numpy as np
import pytest
import xarray as xr

import avservo
from avservo import sweep
from avservo.api import SIGNALS


@pytest.fixture(scope="module")
def res() -> avservo.Result:
    return avservo.simulate(avservo.preset("default", {"solver.duration": 0.5}))


def test_to_xarray_values_dims_units(res: avservo.Result) -> None:
    ds = res.to_xarray()
    assert isinstance(ds, xr.Dataset)
    assert set(ds.data_vars) == set(avservo.SIGNAL_NAMES) and len(ds.data_vars) == 17
    np.testing.assert_array_equal(ds["t"].values, res.t)
    assert ds["t"].attrs["units"] == "s"
    for name in avservo.SIGNAL_NAMES:
        v = ds[name]
        np.testing.assert_array_equal(v.values, res[name])  # the same numbers, bit for bit
        assert v.attrs["units"] == SIGNALS[name].unit and v.attrs["long_name"] == SIGNALS[name].doc
        assert v.dims[0] == "t" and v.shape == res[name].shape
    assert ds["q"].dims == ("t", "joint") and ds["tau"].dims == ("t", "joint")
    assert ds["e_c"].dims == ("t", "axis") and ds["a_hat"].dims == ("t", "a_k") and ds["V_r"].dims == ("t",)
    assert ds["theta_1"].dims == ("t", "theta_1_k")
    assert ds["q"].attrs["units"] == "rad" and ds["e_c"].attrs["units"] == "px" and ds["tau"].attrs["units"] == "N m"
    # label-based selection, as a user would: joint 2's torque at t = 0.25 s
    assert float(ds["tau"].sel(joint=2, t=0.25)) == res.tau[np.argmin(abs(res.t - 0.25)), 1]
    assert list(ds["a_k"].values) == ["a1", "a2", "a3", "a4", "a5"]
    assert ds.attrs["mode"] == "continuous" and ds.attrs["completed"] == 1
    assert avservo.Config.model_validate(json.loads(ds.attrs["avservo_config"])).solver.duration == 0.5
    # the same numbers as to_pandas (its columns e_c_1, e_c_2)
    df = res.to_pandas()
    np.testing.assert_array_equal(ds["e_c"].sel(axis=2).values, df["e_c_2"].values)


def test_signals_table_and_attribute_docs_agree(res: avservo.Result) -> None:
    """The 17 signals with unit and shape: the table (the API page), the attribute docs and the arrays."""
    import ast
    import inspect

    assert list(SIGNALS) == list(avservo.SIGNAL_NAMES)
    tree = ast.parse(inspect.getsource(avservo.Result))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for a, b in zip(body, body[1:]):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
            docs[a.target.id] = b.value.value  # type: ignore[union-attr]
    for name, s in SIGNALS.items():
        n = len(res.t)
        shape = tuple(int(x) if x != "N" else n for x in s.shape.strip("()").replace(" ", "").split(",") if x)
        assert res[name].shape == shape, name
        assert f"[{s.unit}]" in docs[name] and f"shape {s.shape}" in docs[name], (name, docs.get(name))
    assert "[s]" in docs["t"]


def test_to_time_response_is_python_controls(res: avservo.Result) -> None:
    tr = res.to_time_response()
    assert isinstance(tr, control.TimeResponseData)
    np.testing.assert_array_equal(tr.time, res.t)
    assert tr.output_labels == ["y_c_1", "y_c_2"] and tr.input_labels == ["r_1", "r_2"]
    np.testing.assert_array_equal(tr.outputs, res.y_c.T)
    np.testing.assert_array_equal(tr.inputs, res.r.T)
    assert tr.nstates == 26 and tr.state_labels[:4] == ["q_1", "q_2", "qdot_1", "qdot_2"]
    np.testing.assert_array_equal(tr.states[:, 0], res.x0)  # the states in x0's order
    np.testing.assert_array_equal(tr.states[2:4], res.qdot.T)
    tr2 = res.to_time_response(outputs=("e_c", "V_r"), inputs=("tau",), states=False)
    assert tr2.output_labels == ["e_c_1", "e_c_2", "V_r"] and tr2.nstates == 0 and tr2.x is None
    np.testing.assert_array_equal(tr2.outputs[2], res.V_r)
    # python-control's own tools read it: its DataFrame has the same columns
    df = tr.to_pandas()
    np.testing.assert_array_equal(df["y_c_2"].values, res.y_c[:, 1])


GRID = """[base]\nset = { "solver.duration" = 1.0 }
[[axis]]\nfield = "camera.phi"\nvalues = [0.8, 1.0]
[[axis]]\nname = "gamma"\nfield = ["control.gamma_1", "control.gamma_2"]\nvalues = [1e-6, 3e-6, 1e-5]
[sweep]\nmetrics = ["rms_e_c_last", "peak_tau"]\nwindow = 0.5\n"""


def test_sweep_grid_as_xarray(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(GRID)
    tab = sweep.sweep(sweep.load_spec(tmp_path / "s.toml"), tmp_path / "out", workers=1)
    ds = sweep.to_xarray(tmp_path / "out")
    assert dict(ds.sizes) == {"camera.phi": 2, "gamma": 3}
    assert {"rms_e_c_last", "peak_tau", "status", "converged", "run_id"} <= set(ds.data_vars)
    assert ds["camera.phi"].attrs["units"] == "rad" and ds["rms_e_c_last"].attrs["units"] == "px"
    assert ds["peak_tau"].attrs["units"] == "N m"
    assert "units" not in ds["gamma"].attrs  # two fields: no one unit
    assert ds["gamma"].attrs["long_name"] == "control.gamma_1, control.gamma_2"
    assert "rms_e_c_last <= 2 px" in ds["converged"].attrs["long_name"]
    rows = tab.to_pylist()
    for r in rows:  # every cell holds its run's numbers
        cell = ds.sel({"camera.phi": r["camera.phi"], "gamma": r["gamma"]})
        assert float(cell["rms_e_c_last"]) == r["rms_e_c_last"] and int(cell["run_id"]) == r["run_id"]
        assert str(cell["status"].values) == r["status"] and bool(cell["converged"]) == r["converged"]
    line = ds["rms_e_c_last"].sel(gamma=3e-6)
    assert line.dims == ("camera.phi",)
    fig_ax = line.plot()  # xarray's plotting reads the dims and the units
    assert "rad" in fig_ax[0].axes.get_xlabel()


def test_sweep_with_seeds_and_a_random_design_as_xarray(tmp_path: Path) -> None:
    seeded = """[base]\nset = { "solver.duration" = 0.3, "sampling.mode" = "sampled", "vision.noise_std" = 0.5 }
[[axis]]\nfield = "camera.phi"\nvalues = [0.9, 1.0]\n[sweep]\nseeds = 2\nmetrics = ["rms_e_c_last"]\n"""
    (tmp_path / "a.toml").write_text(seeded)
    tab = sweep.sweep(sweep.load_spec(tmp_path / "a.toml"), tmp_path / "a", workers=1)
    ds = sweep.to_xarray(tab)
    assert dict(ds.sizes) == {"camera.phi": 2, "seed": 2}
    r = tab.to_pylist()[3]
    assert float(ds["rms_e_c_last"].sel({"camera.phi": r["camera.phi"], "seed": r["seed"]})) == r["rms_e_c_last"]
    rnd = """[base]\nset = { "solver.duration" = 0.3 }
[[axis]]\nfield = "camera.phi"\nrange = [0.5, 1.0]\n[[axis]]\nfield = "initial.a_hat_ratio"\nrange = [0.8, 1.0]
[sweep]\ndesign = "random"\nsamples = 3\nmetrics = ["rms_e_c_last"]\n"""
    (tmp_path / "b.toml").write_text(rnd)
    tab = sweep.sweep(sweep.load_spec(tmp_path / "b.toml"), tmp_path / "b", workers=1)
    ds = sweep.to_xarray(tab)
    assert dict(ds.sizes) == {"run": 3} and "camera.phi" in ds.coords  # 3 points of 2 axes: not a grid
    np.testing.assert_array_equal(ds["camera.phi"].values, tab.column("camera.phi").to_numpy())


@pytest.mark.parametrize("module, extra, code", [
    ("xarray", "xarray", "r.to_xarray()"),
    ("control", "control", "r.to_time_response()"),
])
def test_a_missing_extra_is_named(module: str, extra: str, code: str) -> None:
    src = textwrap.dedent(f"""
        import sys
        class Blocker:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == {module!r}:
                    raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        sys.meta_path.insert(0, Blocker())
        import avservo
        r = avservo.simulate(avservo.preset("default", {{"solver.duration": 0.1}}))
        {code}
    """)
    p = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1
    assert f"pip install 'avservo[{extra}]'" in p.stderr.strip().splitlines()[-1], p.stderr
