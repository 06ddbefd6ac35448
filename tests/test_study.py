"""`avservo sweep` and avservo.study: the spec and its errors, the plan, metrics against avservo.metrics, the
Parquet table, signals, resume after SIGKILL, Ctrl-C, and the figures. Runs are 1-2 s so the file stays fast;
the Dask back end is tested in test_study_dask.py."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import avservo
from avservo import metrics as M
from avservo import sweep
from avservo.cli.main import main

SPEC = """\
[base]
preset = "default"
set = { "solver.duration" = 2.0 }

[[axis]]
field = "camera.phi"
linspace = [-0.5, 1.0, 3]

[[axis]]
name = "gamma"
field = ["control.gamma_1", "control.gamma_2"]
logspace = [1e-6, 1e-5, 2]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px", "min_abs_sin_q2", "t_end"]
window = 1.0
"""

# 3000 sampled runs of 1 s (noise, 2 seeds per point): a few seconds on one worker, long enough to kill
KILL_SPEC = """\
[base]
preset = "default"
set = { "solver.duration" = 1.0, "sampling.mode" = "sampled", "vision.noise_std" = 0.2 }

[[axis]]
field = "initial.a_hat_ratio"
linspace = [0.8, 1.0, 750]

[[axis]]
field = "control.gamma_1"
values = [1e-6, 3e-6]

[sweep]
seeds = 2
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau"]
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def cli_env() -> dict:
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def no_wall(tab):
    return tab.drop(["wall_s"])


# ---------------------------------------------------------------- spec and plan

def test_plan_grid_values_and_order(tmp_path):
    sp = sweep.load_spec(write(tmp_path, SPEC))
    plan = sweep.make_plan(sp)
    assert [a.name for a in sp.axes] == ["camera.phi", "gamma"]
    assert sp.axes[0].values == (-0.5, 0.25, 1.0)
    assert sp.axes[1].values == pytest.approx((1e-6, 1e-5))
    assert plan.n_points == plan.n_runs == 6
    # last axis fastest; both gamma fields set to the same value
    assert [p["camera.phi"] for p in plan.points] == [-0.5, -0.5, 0.25, 0.25, 1.0, 1.0]
    assert plan.overrides[1]["control"] == {"gamma_1": sp.axes[1].values[1], "gamma_2": sp.axes[1].values[1]}
    assert sp.base.solver.duration == 2.0
    # the fingerprint depends on the plan, not on the spec's text
    plan2 = sweep.make_plan(sweep.load_spec(write(tmp_path, "# a comment\n" + SPEC, "other.toml")))
    assert plan2.fingerprint == plan.fingerprint
    plan3 = sweep.make_plan(sweep.load_spec(write(tmp_path, SPEC.replace("window = 1.0", "window = 0.5"), "w.toml")))
    assert plan3.fingerprint != plan.fingerprint


def test_random_and_lhs_designs(tmp_path):
    base = """[base]\nset = { "solver.duration" = 1.0 }\n[[axis]]\nfield = "initial.a_hat_ratio"\nrange = [0.5, 1.5]\n
[[axis]]\nname = "gamma"\nfield = ["control.gamma_1", "control.gamma_2"]\nrange = [1e-7, 1e-5]\nscale = "log"\n
[[axis]]\nfield = "control.cascade"\nvalues = ["consistent", "literal"]\n"""
    for design in ("random", "lhs"):
        text = base + f'[sweep]\ndesign = "{design}"\nsamples = 40\nseed = 3\n'
        p1 = sweep.make_plan(sweep.load_spec(write(tmp_path, text, f"{design}.toml")))
        p2 = sweep.make_plan(sweep.load_spec(write(tmp_path, text, f"{design}2.toml")))
        assert p1.points == p2.points and p1.n_runs == 40
        x = np.array([p["initial.a_hat_ratio"] for p in p1.points])
        g = np.array([p["gamma"] for p in p1.points])
        assert np.all((x >= 0.5) & (x <= 1.5)) and np.all((g >= 1e-7) & (g <= 1e-5))
        assert {p["control.cascade"] for p in p1.points} == {"consistent", "literal"}
        if design == "lhs":  # one sample in each of the 40 strata of every axis
            assert sorted(np.floor((x - 0.5) / 1.0 * 40).astype(int)) == list(range(40))
            lg = (np.log(g) - np.log(1e-7)) / (np.log(1e-5) - np.log(1e-7))
            assert sorted(np.floor(lg * 40).astype(int)) == list(range(40))
        other = sweep.make_plan(sweep.load_spec(write(tmp_path, text.replace("seed = 3", "seed = 4"), f"{design}3.toml")))
        assert other.points != p1.points


def test_seeds_and_indexed_fields(tmp_path):
    text = """[base]\nset = { "solver.duration" = 1.0, "sampling.mode" = "sampled", "vision.noise_std" = 0.3 }
[[axis]]\nfield = "initial.q[1]"\nvalues = [1.4, 1.5]\n[[axis]]\nfield = "initial.q[0]"\nvalues = [-0.2]
[sweep]\nseeds = [5, 9, 11]\n"""
    plan = sweep.make_plan(sweep.load_spec(write(tmp_path, text)))
    assert plan.n_points == 2 and plan.n_runs == 6
    assert plan.overrides[0]["initial"]["q"] == [-0.2, 1.4]
    assert [plan.run(i)[1] for i in range(6)] == [5, 9, 11, 5, 9, 11]
    assert plan.run(4)[2]["sampling"]["seed"] == 9


BAD = [
    ("unknown field", '[[axis]]\nfield = "camera.phy"\nvalues = [0.1]\n',
     ["camera.phy", "unknown field", "phi"]),
    ("unknown section", '[[axis]]\nfield = "lens.phi"\nvalues = [0.1]\n', ["lens.phi", "no config section"]),
    ("empty axis values", '[[axis]]\nfield = "camera.phi"\nvalues = []\n', ["camera.phi", "empty axis"]),
    ("empty linspace", '[[axis]]\nfield = "camera.phi"\nlinspace = [0.0, 1.0, 0]\n', ["camera.phi", "empty axis"]),
    ("wrong type", '[[axis]]\nfield = "camera.phi"\nvalues = [0.1, "steep"]\n',
     ["camera.phi", "value 2 of 2", "expected a number", "'steep'"]),
    ("wrong type int", '[[axis]]\nfield = "supervisor.hold_frames"\nvalues = [2.5]\n',
     ["supervisor.hold_frames", "expected an integer"]),
    ("wrong literal", '[[axis]]\nfield = "control.cascade"\nvalues = ["consistent", "sideways"]\n',
     ["control.cascade", "point 2 of 2", "sideways"]),
    ("out of range", '[[axis]]\nfield = "camera.phi"\nlinspace = [0.0, 2.0, 3]\n',
     ["axis 'camera.phi' (field camera.phi)", "point 3 of 3", "camera.phi = 2", "(-pi/2, pi/2)", "nothing was run"]),
    ("out of range, 2 axes", '[[axis]]\nfield = "camera.phi"\nvalues = [0.5]\n[[axis]]\nfield = "vision.rate"\n'
     'values = [60.0, -5.0]\n', ["axis 'vision.rate'", "point 2 of 2", "camera.phi = 0.5, vision.rate = -5"]),
    ("logspace exponents", '[[axis]]\nfield = "control.gamma_1"\nlogspace = [-7, -4, 4]\n',
     ["control.gamma_1", "values, not exponents"]),
    ("range in a grid", '[[axis]]\nfield = "camera.phi"\nrange = [0.0, 1.0]\n', ["camera.phi", "design = 'random'"]),
    ("unknown metric", '[[axis]]\nfield = "camera.phi"\nvalues = [0.1]\n[sweep]\nmetrics = ["rms_e_c"]\n',
     ["unknown metric 'rms_e_c'", "rms_e_c_last"]),
    ("unknown key", '[[axis]]\nfield = "camera.phi"\nvalue = [0.1]\n', ["axis[0]", "unknown key 'value'"]),
    ("no axis", '[sweep]\nmetrics = ["peak_e_c"]\n', ["no axis"]),
    ("seeds in continuous mode", '[[axis]]\nfield = "camera.phi"\nvalues = [0.1]\n[sweep]\nseeds = 3\n',
     ["seeds", "continuous"]),
    ("index out of range", '[[axis]]\nfield = "initial.q[2]"\nvalues = [0.1]\n', ["initial.q[2]", "index 2"]),
    ("bad base set", '[base]\nset = { "camera.phi" = 3.0 }\n[[axis]]\nfield = "camera.f"\nvalues = [0.008]\n',
     ["[base] set", "camera.phi"]),
]


@pytest.mark.parametrize("label,body,needles", BAD, ids=[b[0] for b in BAD])
def test_bad_specs_one_line_exit_2_nothing_written(tmp_path, capsys, label, body, needles):
    spec = write(tmp_path, body)
    out = tmp_path / "out"
    rc, so, se = run_cli(capsys, "sweep", str(spec), "--out", str(out))
    assert rc == 2, (label, se)
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("avservo sweep: error: spec file"), se
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()


def test_bad_options(tmp_path, capsys):
    spec = write(tmp_path, SPEC)
    rc, _, se = run_cli(capsys, "sweep", str(spec), "--signals", "e_c,nope")
    assert rc == 2 and "unknown signal 'nope'" in se
    rc, _, se = run_cli(capsys, "sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2")
    assert rc == 2 and "--workers" in se
    rc, _, se = run_cli(capsys, "sweep", str(tmp_path / "missing.toml"))
    assert rc == 2 and "not found" in se
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("x")
    rc, _, se = run_cli(capsys, "sweep", str(spec), "--out", str(tmp_path / "busy"))
    assert rc == 2 and "not empty" in se


def test_dry_run(tmp_path, capsys):
    rc, so, _ = run_cli(capsys, "sweep", str(write(tmp_path, SPEC)), "--dry-run", "--out", str(tmp_path / "o"))
    assert rc == 0 and "6 runs" in so and "every point valid" in so
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- a sweep end to end

def test_sweep_table_metrics_figures(tmp_path, capsys):
    spec = write(tmp_path, SPEC)
    out = tmp_path / "out"
    rc, so, se = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--workers", "2")
    assert rc == 0, se
    tab = pq.read_table(out / "results.parquet")
    assert tab.num_rows == 6 and tab.column("run_id").to_pylist() == list(range(6))
    assert tab.column_names == ["run_id", "point", "camera.phi", "gamma", "seed", "status", "converged", "reason", "t_stop",
                                "rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px", "min_abs_sin_q2", "t_end",
                                "wall_s", "n_rhs"]
    assert set(tab.column("status").to_pylist()) == {"ok"}
    meta = json.loads(tab.schema.metadata[b"avservo.sweep"])
    assert meta["metrics"]["rms_e_c_last"]["unit"] == "px"
    for f in ("sweep.json", "spec.toml", "base.toml", "summary.md", "summary.json", "figures/heatmaps.png"):
        assert (out / f).is_file(), f
    assert "summary" not in se and "rms_e_c_last [px]" in so
    # the metrics are those of avservo.metrics on the same run
    row = tab.to_pylist()[3]
    cfg = avservo.preset("default", {"solver": {"duration": 2.0}, "camera": {"phi": row["camera.phi"]},
                                     "control": {"gamma_1": row["gamma"], "gamma_2": row["gamma"]}})
    res = avservo.simulate(cfg)
    sig = {"t": res.t, **res.signals}
    sm = M.summarize(sig, K_p=res.K_p, u_sdu=float(avservo.sdu(res.K_p).U[0, 1]), window=1.0)
    assert row["rms_e_c_last"] == sm["rms_e_c_last_px"]
    assert row["peak_e_c"] == sm["max_e_c_px"]
    assert row["peak_tau"] == max(sm["peak_tau_Nm"])
    t1 = sm["time_below_px"]["1"]
    assert (row["settle_1px"] is None and t1 is None) or row["settle_1px"] == t1
    assert row["min_abs_sin_q2"] == sm["min_abs_sin_q2"]
    assert row["t_end"] == 2.0 and row["n_rhs"] == res.stats["n_rhs"]
    # re-running the finished sweep runs nothing and rewrites the same table
    rc, so, _ = run_cli(capsys, "sweep", str(spec), "--out", str(out))
    assert rc == 0 and "nothing to run" in so
    assert no_wall(pq.read_table(out / "results.parquet")).equals(no_wall(tab))
    # another spec in the same directory is refused; --force starts over
    other = write(tmp_path, SPEC.replace("[-0.5, 1.0, 3]", "[-0.5, 1.0, 2]"), "other.toml")
    rc, _, se = run_cli(capsys, "sweep", str(other), "--out", str(out))
    assert rc == 2 and "holds another sweep" in se and "--force" in se
    rc, _, se = run_cli(capsys, "sweep", str(other), "--out", str(out), "--force", "--no-figures")
    assert rc == 0 and pq.read_table(out / "results.parquet").num_rows == 4
    assert not (out / "figures").exists()


def test_failures_signals_and_recorded_invalid_points(tmp_path, capsys):
    text = """[base]\nset = { "solver.duration" = 1.0, "solver.max_steps" = 400 }
[[axis]]\nname = "gamma"\nfield = ["control.gamma_1", "control.gamma_2"]\nvalues = [1e-6, 10.0]
[[axis]]\nfield = "camera.phi"\nvalues = [0.5, 1.6]
[sweep]\ninvalid = "record"\nmetrics = ["rms_e_c_last", "peak_e_c", "t_end"]\n"""
    out = tmp_path / "out"
    rc, so, se = run_cli(capsys, "sweep", str(write(tmp_path, text)), "--out", str(out), "--signals", "e_c,tau")
    assert rc == 0, se
    rows = {(r["gamma"], r["camera.phi"]): r for r in pq.read_table(out / "results.parquet").to_pylist()}
    ok, div = rows[(1e-6, 0.5)], rows[(10.0, 0.5)]
    assert ok["status"] == "ok" and ok["reason"] is None and ok["rms_e_c_last"] > 0
    assert div["status"] == "diverged" and "step budget" in div["reason"] and 0 < div["t_stop"] < 1.0
    assert div["rms_e_c_last"] is None and div["peak_e_c"] >= 0 and div["t_end"] <= div["t_stop"]
    for g in (1e-6, 10.0):
        bad = rows[(g, 1.6)]
        assert bad["status"] == "config_error" and "camera.phi" in bad["reason"] and bad["wall_s"] is None
    # signals of the runs that ran, compressed Parquet, equal to a direct simulate
    sig = sweep.load_signals(out, ok["run_id"])
    res = avservo.simulate(avservo.preset("default", {"solver": {"duration": 1.0, "max_steps": 400},
                                                      "camera": {"phi": 0.5},
                                                      "control": {"gamma_1": 1e-6, "gamma_2": 1e-6}}))
    assert set(sig) == {"t", "e_c_1", "e_c_2", "tau_1", "tau_2"}
    assert np.array_equal(sig["t"], res.t) and np.array_equal(sig["e_c_2"], res.e_c[:, 1])
    assert len(sweep.load_signals(out, div["run_id"])["t"]) >= 1
    with pytest.raises(KeyError):
        sweep.load_signals(out, rows[(1e-6, 1.6)]["run_id"])
    assert pq.read_metadata(next((out / "signals").glob("part-*.parquet"))).row_group(0).column(1).compression == "ZSTD"
    # resuming with other --signals is refused (the parts would differ)
    rc, _, se = run_cli(capsys, "sweep", str(tmp_path / "spec.toml"), "--out", str(out))
    assert rc == 2 and "--signals" in se


def test_chunk_size_rule():
    assert sweep.chunk_size(10_000, 2, None) == sweep.CHUNK_FIRST
    assert sweep.chunk_size(10_000, 2, 1e-3) == 1000         # 1 s of work at 1 ms per run
    assert sweep.chunk_size(10_000, 2, 1e-6) == sweep.CHUNK_MAX
    assert sweep.chunk_size(100, 2, 1e-4) == 25              # at most remaining / (2 workers)
    assert sweep.chunk_size(3, 2, 1e-4) == 1 and sweep.chunk_size(1, 8, 10.0) == 1
    assert sweep.chunk_size(10_000, 2, 1e-3, fixed=7) == 7 and sweep.chunk_size(3, 2, None, fixed=7) == 3


def test_damaged_part_and_leftover_temp_files(tmp_path, capsys):
    spec = write(tmp_path, SPEC)
    out = tmp_path / "out"
    assert run_cli(capsys, "sweep", str(spec), "--out", str(out), "--chunk-size", "2", "--no-figures")[0] == 0
    ref = pq.read_table(out / "results.parquet")
    parts = sorted((out / "parts").glob("part-*.parquet"))
    assert len(parts) == 3
    parts[1].write_bytes(b"not parquet")                    # a damaged part: its runs are run again
    (out / "parts" / ".part-000009.parquet.abc.parquet.tmp").write_bytes(b"half")  # a killed write
    (out / "results.parquet").unlink()
    rc, so, _ = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert rc == 0 and "4 of 6 runs already done" in so
    assert no_wall(pq.read_table(out / "results.parquet")).equals(no_wall(ref))
    assert not list((out / "parts").glob(".*.tmp")) and len(list((out / "parts").glob("*.bad"))) == 1


# ---------------------------------------------------------------- kill -9 and Ctrl-C

def _start(spec: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "avservo.cli", "sweep", str(spec), "--out", str(out), "--no-figures",
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cli_env())


def _wait_parts(out: Path, n: int, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        k = len(list((out / "parts").glob("part-*.parquet"))) if (out / "parts").is_dir() else 0
        if k >= n:
            return k
        if proc.poll() is not None:
            raise AssertionError(f"sweep ended before {n} parts: {proc.communicate()}")
        time.sleep(0.01)
    raise AssertionError("timeout")


@pytest.fixture(scope="module")
def kill_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("killref")
    spec = write(d, KILL_SPEC)
    return spec, sweep.sweep(spec, d / "ref", workers=2)


def test_sigkill_at_any_moment_then_resume(tmp_path, kill_reference):
    spec, ref = kill_reference
    assert ref.num_rows == 3000
    out = tmp_path / "out"
    # 1. killed right after start (manifest, maybe a part or two)
    p = _start(spec, out, "--workers", "1", "--chunk-size", "40")
    while not (out / "sweep.json").exists():
        assert p.poll() is None, p.communicate()
        time.sleep(0.005)
    p.send_signal(signal.SIGKILL)
    p.wait()
    # 2. resumed, then killed mid-run
    p = _start(spec, out, "--workers", "1", "--chunk-size", "40")
    _wait_parts(out, 12, p)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert p.returncode == -signal.SIGKILL
    done = sweep.Store(out).done_ids()
    assert 0 < len(done) < 3000, len(done)
    assert not (out / "results.parquet").exists()
    # 3. resumed to the end (other chunking, two workers)
    p = _start(spec, out, "--workers", "2")
    so, se = p.communicate(timeout=120)
    assert p.returncode == 0, se
    assert f"{len(done)} of 3000 runs already done" in so
    tab = pq.read_table(out / "results.parquet")
    rid = tab.column("run_id").to_numpy()
    assert tab.num_rows == 3000 and len(np.unique(rid)) == 3000
    # the parts hold each run once: nothing repeated, nothing lost
    all_ids = np.concatenate([pq.read_table(f, columns=["run_id"]).column("run_id").to_numpy()
                              for f in (out / "parts").glob("part-*.parquet")])
    assert len(all_ids) == 3000 and len(np.unique(all_ids)) == 3000
    assert no_wall(tab).equals(no_wall(ref))
    seeds = set(tab.column("seed").to_pylist())
    assert seeds == {0, 1}


def test_ctrl_c_stops_cleanly_and_keeps_what_is_done(tmp_path, kill_reference):
    spec, ref = kill_reference
    out = tmp_path / "out"
    p = _start(spec, out, "--workers", "1", "--chunk-size", "40")
    _wait_parts(out, 3, p)
    p.send_signal(signal.SIGINT)
    so, se = p.communicate(timeout=60)
    assert p.returncode == 130, (so, se)
    assert "interrupted" in se and "re-run the same command" in se and "Traceback" not in se
    done = sweep.Store(out).done_ids()
    assert 0 < len(done) < 3000
    part = sweep.load_results(out)                     # what is done is readable as it is
    assert part.num_rows == len(done)
    p = _start(spec, out, "--workers", "2")
    so, se = p.communicate(timeout=120)
    assert p.returncode == 0, se
    assert no_wall(pq.read_table(out / "results.parquet")).equals(no_wall(ref))


# ---------------------------------------------------------------- figures

def test_line_plot_and_scatter_figures(tmp_path, capsys):
    one = """[base]\nset = { "solver.duration" = 1.0, "solver.max_steps" = 300 }
[[axis]]\nname = "gamma"\nfield = ["control.gamma_1", "control.gamma_2"]\nlogspace = [1e-6, 10.0, 4]\n"""
    out = tmp_path / "one"
    assert run_cli(capsys, "sweep", str(write(tmp_path, one, "one.toml")), "--out", str(out), "--format", "svg")[0] == 0
    svg = (out / "figures" / "lines.svg").read_text()
    assert "failed runs" in svg
    lhs = """[base]\nset = { "solver.duration" = 1.0 }\n[[axis]]\nfield = "initial.a_hat_ratio"\nrange = [0.6, 1.2]
[[axis]]\nfield = "camera.phi"\nrange = [0.2, 1.2]\n[sweep]\ndesign = "lhs"\nsamples = 8\n"""
    out = tmp_path / "lhs"
    assert run_cli(capsys, "sweep", str(write(tmp_path, lhs, "lhs.toml")), "--out", str(out))[0] == 0
    assert (out / "figures" / "scatter.png").stat().st_size > 1000
    assert "![scatter](figures/scatter.png)" in (out / "summary.md").read_text()


def test_killed_before_the_manifest_and_foreign_parts(tmp_path, capsys):
    spec = write(tmp_path, SPEC)
    out = tmp_path / "out"
    out.mkdir()
    for f in ("spec.toml", "base.toml", ".lock"):       # what a kill before sweep.json leaves
        (out / f).write_text("partial")
    (out / ".sweep.json.x1.tmp").write_text("{")
    rc, _, se = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert rc == 0, se
    assert (out / "base.toml").read_text().startswith("[camera]")
    # a part of another sweep dropped into parts/ is refused, not counted as done
    other = tmp_path / "other"
    assert run_cli(capsys, "sweep", str(write(tmp_path, SPEC.replace("window = 1.0", "window = 0.5"), "o.toml")),
                   "--out", str(other), "--no-figures")[0] == 0
    (out / "results.parquet").unlink()
    for f in (out / "parts").glob("part-*.parquet"):
        f.unlink()
    next((other / "parts").glob("part-*.parquet")).rename(out / "parts" / "part-000001.parquet")
    rc, _, se = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert rc == 2 and "belongs to another sweep" in se
