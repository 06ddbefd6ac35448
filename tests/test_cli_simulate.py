"""`avservo simulate CONFIG.toml --out DIR`: one run, continuous or sampled, its files, exact re-run from the
written config.toml, one-line errors (exit 2), a diverging run (exit 1, partial result written) and a safe stop."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import metrics as M
from avservo.cli.main import main

CONT_STEMS = ("tracking_error", "image_trajectory", "torques", "theta", "a_hat", "lyapunov")
FRAME_COLS = ["t_exposure", "t_delivery", "dropped", "noise_1", "noise_2", "outlier_1", "outlier_2",
              "y_c_true_1", "y_c_true_2", "y_c_meas_1", "y_c_meas_2"]

CONT_TOML = """\
preset = "default"
[solver]
duration = 2.0
"""

# noise, Gilbert drops, latency, outliers and quantization; still converging (checked below), 2 s
SAMPLED_TOML = """\
preset = "default"
[solver]
duration = 2.0
[sampling]
mode = "sampled"
seed = 7
[vision]
rate = 100.0
latency = 0.002
noise_std = 0.3
quantization = 0.25
drop_rate = 0.1
drop_model = "gilbert"
burst_length = 3.0
outlier_rate = 0.02
outlier_std = 5.0
[encoder]
counts_per_rev = 20000
velocity = "difference"
velocity_cutoff = 100.0
[actuator]
tau_max = [150.0, 20.0]
"""

# 50 ms camera latency at 60 Hz: the default controller diverges in about 0.16 s (arm driven into q2 = pi)
DIVERGE_TOML = """\
[solver]
duration = 2.0
[sampling]
mode = "sampled"
[vision]
rate = 60.0
latency = 0.05
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _simulate(capsys, argv) -> tuple[int, str, str]:
    rc = main(["simulate", *argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_line_error(rc: int, err: str, code: int = 2) -> str:
    assert rc == code, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("avservo simulate: error:"), lines[0]
    return lines[0]


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:  # no allow_pickle: every array must load without it
        return {k: z[k] for k in z.files}


def _signals(z: dict) -> dict[str, np.ndarray]:
    return {k: z[k] for k in M.ordered_keys({k: None for k in ("t", *avservo.SIGNAL_NAMES)})}


def _recompute(sig: dict, z: dict) -> dict:
    """metrics.json "main" from the saved arrays alone (the window rule of `avservo reproduce`)."""
    t_end = float(sig["t"][-1])
    window = min(10.0, 0.5 * t_end) if t_end < 20.0 else 10.0
    return M.json_safe(M.summarize(sig, K_p=z["K_p"], u_sdu=float(z["sdu_U"][0, 1]), window=window))


def _close(a, b, path=""):
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-300), path
    else:
        assert a == b, path


# ---------------------------------------------------------------- runs shared by the tests

@pytest.fixture(scope="module")
def cont(tmp_path_factory):
    d = tmp_path_factory.mktemp("cont")
    out = d / "out"
    rc = main(["simulate", str(_write(d / "c.toml", CONT_TOML)), "--out", str(out)])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def samp(tmp_path_factory):
    d = tmp_path_factory.mktemp("samp")
    out = d / "out"
    rc = main(["simulate", str(_write(d / "s.toml", SAMPLED_TOML)), "--out", str(out)])
    assert rc == 0
    return out


# ---------------------------------------------------------------- help

def test_help_explains_the_command(capsys):
    assert main(["simulate", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in ("CONFIG.toml", "--out", "--force", "--preset", "--duration", "--format", "--no-figures"):
        assert opt in out, opt
    for word in ("continuous", "sampled", "frames.csv", "events.csv", "config.toml", "Exit status", "safe stop"):
        assert word in out, word
    assert main(["--help"]) == 0
    assert "simulate" in capsys.readouterr().out


# ---------------------------------------------------------------- continuous

def test_continuous_writes_every_file(cont: Path):
    for name in ("config.toml", "signals.npz", "signals.csv", "metrics.json", "report.md", "report.html"):
        assert (cont / name).is_file() and (cont / name).stat().st_size > 0, name
    assert not (cont / "frames.csv").exists() and not (cont / "events.csv").exists()
    for stem in CONT_STEMS:
        assert (cont / "figures" / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
    assert not (cont / "figures" / "frames_events.png").exists()
    html = (cont / "report.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == len(CONT_STEMS)
    md = (cont / "report.md").read_text(encoding="utf-8")
    for stem in CONT_STEMS:
        assert f"figures/{stem}.png" in md
    assert not list(cont.glob(".*.tmp"))  # atomic writes leave no temporary file


def test_continuous_npz_csv_and_metrics(cont: Path):
    z = _npz(cont / "signals.npz")
    assert {"t", *avservo.SIGNAL_NAMES, "K_p", "y_c0", "sgn_d", "a", "sdu_U"} <= set(z)
    assert not any(k.startswith(("frames_", "events_")) for k in z)
    sig = _signals(z)
    assert sig["t"][0] == 0.0 and sig["t"][-1] == pytest.approx(2.0)
    # the CSV holds the same numbers, one column per component, lossless (%.17g)
    names, data = M.flatten_columns(sig)
    with open(cont / "signals.csv", encoding="utf-8") as fh:
        assert fh.readline().strip().split(",") == names
    back = M.load_csv(cont / "signals.csv")
    for k, v in sig.items():
        np.testing.assert_array_equal(back[k], v, err_msg=k)
    met = json.loads((cont / "metrics.json").read_text())
    assert met["run"]["mode"] == "continuous" and met["run"]["completed"] is True and met["sampled"] is None
    _close(_recompute(sig, z), {k: v for k, v in met["main"].items() if k != "controller_signals_from_s"})
    # the same run through the API gives the same signals
    res = avservo.simulate(avservo.preset("default", {"solver": {"duration": 2.0}}))
    np.testing.assert_array_equal(res.e_c, sig["e_c"])


def test_continuous_report_sentences_follow_the_numbers(cont: Path):
    met = json.loads((cont / "metrics.json").read_text())["main"]
    md = (cont / "report.md").read_text(encoding="utf-8")
    from avservo.output.numbers import g
    assert f"{g(met['rms_e_c_last_px'])} px over the last {g(met['window_s'])} s" in md
    assert f"peak {g(met['max_e_c_px'])} px" in md
    t1 = met["time_below_px"]["1"]
    converged = t1 is not None and met["rms_e_c_last_px"] < 0.1 * met["windows"][0]["rms"]
    assert ("|e_c| converged by this report's criterion**" in md) == converged
    if t1 is None:
        assert "does not stay below 1 px" in md
    assert "Sampled-data loop" not in md
    # 2 s of the default preset: the only value that differs from it is the duration
    assert "| `solver.duration` | 2 | 100 |" in md


# ---------------------------------------------------------------- sampled

def test_sampled_writes_frames_events_and_figure(samp: Path):
    for name in ("config.toml", "signals.npz", "signals.csv", "frames.csv", "events.csv", "metrics.json",
                 "report.md", "report.html"):
        assert (samp / name).is_file(), name
    for stem in (*CONT_STEMS, "frames_events"):
        assert (samp / "figures" / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
    assert (samp / "report.html").read_text(encoding="utf-8").count("data:image/png;base64,") == len(CONT_STEMS) + 1


def test_sampled_frames_and_events_tables(samp: Path):
    z = _npz(samp / "signals.npz")
    met = json.loads((samp / "metrics.json").read_text())
    s = met["sampled"]
    # frames: one row per exposure, every 10 ms from 0 to 2 s inclusive
    te = z["frames_t_exposure"]
    assert te.size == 201 and s["frames"]["exposed"] == 201
    np.testing.assert_allclose(te, np.arange(201) * 0.01, rtol=0, atol=1e-12)
    np.testing.assert_allclose(z["frames_t_delivery"] - te, 0.002, rtol=0, atol=1e-12)
    assert z["frames_dropped"].dtype == bool and z["frames_y_c_meas"].shape == (201, 2)
    with open(samp / "frames.csv", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == FRAME_COLS and len(rows) == 202
    fc = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(fc[:, 2].astype(bool), z["frames_dropped"])
    np.testing.assert_array_equal(fc[:, 9:11], z["frames_y_c_meas"])
    # noise and quantization: measured frames differ from the truth; quantized to 0.25 px
    meas, true = z["frames_y_c_meas"], z["frames_y_c_true"]
    delivered = ~z["frames_dropped"] & (z["frames_t_delivery"] <= 2.0)
    assert s["frames"]["delivered"] == int(delivered.sum()) and s["frames"]["in_flight_at_end"] == 1
    err = np.linalg.norm(meas - true, axis=1)[delivered]
    assert 0.1 < s["frames"]["meas_error_rms_px"] < 5.0
    assert s["frames"]["meas_error_rms_px"] == pytest.approx(float(np.sqrt(np.mean(err ** 2))), rel=1e-9)
    np.testing.assert_allclose(meas / 0.25, np.round(meas / 0.25), rtol=0, atol=1e-9)
    # drops: the counts agree with the table and with the supervisor's frame_missing events
    n_drop = int(z["frames_dropped"].sum())
    assert 0 < n_drop == s["frames"]["dropped"]
    assert s["frames"]["drop_fraction"] == pytest.approx(n_drop / 201)
    # events: the same list in npz, events.csv and metrics.json
    with open(samp / "events.csv", encoding="utf-8") as fh:
        ev = list(csv.reader(fh))
    assert ev[0] == ["t", "kind", "value"] and len(ev) - 1 == z["events_t"].size == s["events"]["total"]
    assert [r[1] for r in ev[1:]] == z["events_kind"].tolist()
    np.testing.assert_array_equal(np.array([float(r[0]) for r in ev[1:]]), z["events_t"])
    assert dict(Counter(z["events_kind"].tolist())) == s["events"]["by_kind"]
    assert s["events"]["by_kind"].get("frame_missing", 0) > 0
    assert s["ticks"] == 2001 and s["safe_stop"]["happened"] is False
    assert met["run"]["mode"] == "sampled" and met["run"]["completed"] is True
    # the sampled loop still tracks: the error of the last second is well below the first second's
    w = met["main"]["windows"]
    assert w[-1]["rms"] < 0.5 * w[0]["rms"]


def test_sampled_metrics_match_the_saved_signals(samp: Path):
    z = _npz(samp / "signals.npz")
    sig = _signals(z)
    met = json.loads((samp / "metrics.json").read_text())["main"]
    re = _recompute(sig, z)
    # e_c-based numbers use every row; V_r starts at the first row where the controller's signals exist
    for k in ("rms_e_c_last_px", "max_e_c_px", "final_e_c_px", "time_below_px", "windows", "peak_tau_Nm"):
        _close(re[k], met[k], k)
    i0 = int(np.argmax(np.isfinite(sig["V_r"])))
    assert sig["t"][i0] == met["controller_signals_from_s"]
    assert met["V_r"]["max"] == pytest.approx(float(np.max(sig["V_r"][i0:])), rel=1e-12)
    assert np.all(np.isnan(sig["V_r"][:i0]))  # NaN before the controller's first step (latency)


def test_sampled_report_is_computed_from_the_data(samp: Path):
    md = (samp / "report.md").read_text(encoding="utf-8")
    s = json.loads((samp / "metrics.json").read_text())["sampled"]
    assert "Sampled-data loop" in md and "latency 2 ms" in md and "100 Hz" in md
    assert f"The camera exposed {s['frames']['exposed']} frames; {s['frames']['dropped']} were dropped" in md
    assert f"frame_missing ×{s['events']['by_kind']['frame_missing']}" in md
    assert "No safe stop." in md
    assert "figures/frames_events.png" in md


def test_config_toml_repeats_the_run_exactly(samp: Path, tmp_path, capsys):
    cfg = avservo.load_config(samp / "config.toml")
    assert cfg.model_dump() == avservo.load_config(_write(tmp_path / "s.toml", SAMPLED_TOML)).model_dump()
    rc, _, err = _simulate(capsys, [str(samp / "config.toml"), "--out", str(tmp_path / "again"), "--no-figures"])
    assert rc == 0, err
    a, b = _npz(samp / "signals.npz"), _npz(tmp_path / "again" / "signals.npz")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)  # NaN == NaN here; bit-identical otherwise
    for name in ("signals.csv", "frames.csv", "events.csv", "config.toml"):
        assert (samp / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
    assert not (tmp_path / "again" / "figures").exists()


# ---------------------------------------------------------------- errors (exit 2)

@pytest.mark.parametrize("body, field", [
    ("[vision]\nrate = -1\n", "vision.rate"),
    ("[vision]\ndrop_rate = 1.5\n", "vision.drop_rate"),
    ("[sampling]\nmode = \"hybrid\"\n", "sampling.mode"),
])
def test_bad_config_value_is_one_line_naming_the_field(capsys, tmp_path, body, field):
    f = _write(tmp_path / "bad.toml", body)
    line = _one_line_error(*_simulate(capsys, [str(f), "--out", str(tmp_path / "o")])[::2])
    assert field in line and "bad.toml" in line
    assert not (tmp_path / "o").exists()


def test_missing_config_file(capsys, tmp_path):
    line = _one_line_error(*_simulate(capsys, [str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")])[::2])
    assert "none.toml" in line and "not found" in line
    assert not (tmp_path / "o").exists()


def test_no_source_both_sources_and_a_directory(capsys, tmp_path):
    line = _one_line_error(*_simulate(capsys, ["--out", str(tmp_path / "o")])[::2])
    assert "CONFIG.toml" in line and "--preset" in line
    f = _write(tmp_path / "c.toml", CONT_TOML)
    line = _one_line_error(*_simulate(capsys, [str(f), "--preset", "default"])[::2])
    assert "--preset" in line and "CONFIG.toml" in line
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.toml").write_text(CONT_TOML)
    line = _one_line_error(*_simulate(capsys, [str(tmp_path / "run")])[::2])
    assert "directory" in line and "config.toml" in line


def test_existing_output_needs_force(capsys, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    argv = ["--preset", "default", "--duration", "0.2", "--out", str(out), "--no-figures"]
    line = _one_line_error(*_simulate(capsys, argv)[::2])
    assert "--force" in line and sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    rc, _, err = _simulate(capsys, [*argv, "--force"])
    assert rc == 0, err
    assert (out / "keep.txt").read_text() == "x"
    assert _npz(out / "signals.npz")["t"][-1] == pytest.approx(0.2)
    assert avservo.load_config(out / "config.toml").solver.duration == 0.2


def test_subprocess_error_has_no_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "avservo.cli", "simulate", str(tmp_path / "none.toml"),
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert "none.toml" in p.stderr and "not found" in p.stderr


# ---------------------------------------------------------------- a diverging run (exit 1) and a safe stop

def test_diverging_run_exits_1_and_writes_the_partial_result(capsys, tmp_path):
    out = tmp_path / "o"
    rc, _, err = _simulate(capsys, [str(_write(tmp_path / "d.toml", DIVERGE_TOML)), "--out", str(out)])
    line = _one_line_error(rc, err, code=1)
    assert "stopped early" in line and "of 2 s" in line and str(out) in line
    met = json.loads((out / "metrics.json").read_text())
    run = met["run"]
    assert run["completed"] is False and 0.0 < run["stopped_at_s"] < 1.0 and run["stopped_reason"]
    z = _npz(out / "signals.npz")
    t = z["t"]
    assert 2 <= t.size < 101 and t[-1] <= run["stopped_at_s"] and t[-1] == run["t_end_s"]
    assert np.all(np.isfinite(z["e_c"])) and z["frames_t_exposure"].size >= 1
    assert M.load_csv(out / "signals.csv")["e_c"].shape == (t.size, 2)
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "**The run stopped early**" in md and "no verdict" in md and "converged by" not in md
    assert (out / "figures" / "frames_events.png").is_file()
    assert avservo.load_config(out / "config.toml").vision.latency == 0.05


def test_safe_stop_is_reported_with_time_and_cause(capsys, tmp_path):
    body = DIVERGE_TOML.replace("duration = 2.0", "duration = 1.0") + "[actuator]\ntau_max = [150.0, 20.0]\n"
    out = tmp_path / "o"
    rc, _, err = _simulate(capsys, [str(_write(tmp_path / "s.toml", body)), "--out", str(out), "--no-figures"])
    assert rc == 0
    assert "safe stop" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    z = _npz(out / "signals.npz")
    ss = json.loads((out / "metrics.json").read_text())["sampled"]["safe_stop"]
    kinds = z["events_kind"].tolist()
    assert ss["happened"] is True and "safe_stop" in kinds
    i = kinds.index("safe_stop")
    assert ss["t_s"] == z["events_t"][i] and ss["cause"] == kinds[i - 1] == "singular"
    assert ss["cause_value"] == pytest.approx(z["events_value"][i - 1]) and ss["cause_value"] < 0.05
    # after the stop the controller is frozen: a_hat no longer moves
    after = z["t"] > ss["t_s"] + 0.011
    assert np.all(z["a_hat"][after] == z["a_hat"][after][0])
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "ended by the supervisor's safe stop" in md and f"**Safe stop at t = " in md
    assert math.isclose(z["t"][-1], 1.0)


def test_report_html_shows_the_markdown(cont: Path, samp: Path):
    from test_report_html import assert_html_shows_markdown  # noqa: E402
    for out in (cont, samp):
        assert_html_shows_markdown(out)  # the same text and tables, every figure embedded


def test_simulation_time_and_command_time_are_labelled_as_such(tmp_path: Path, capsys):
    """One meaning per number: the console shows the simulation time (the run) and the command time (run, figures,
    files) on two labelled rows; report.md states the simulation time as such; metrics.json keeps both under those
    names, the command time the larger."""
    out = tmp_path / "out"
    assert main(["simulate", str(_write(tmp_path / "c.toml", CONT_TOML)), "--out", str(out)]) == 0
    console = capsys.readouterr().out
    assert "wall time" not in console
    rows = {ln.split("│")[1].strip(): ln.split("│")[2].strip() for ln in console.splitlines() if ln.count("│") == 3}
    sim, cmd = rows["simulation time (the run)"], rows["command time (run, figures, files)"]
    met = json.loads((out / "metrics.json").read_text())
    assert "wall_time_s" not in met and 0 < met["simulation_time_s"] < met["command_time_s"]
    assert sim == f"{met['simulation_time_s']:.2f} s"
    assert float(cmd.split()[0]) >= float(sim.split()[0])
    md = (out / "report.md").read_text()
    assert "wall time" not in md and "s simulation time (the integration alone" in md
