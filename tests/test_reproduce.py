"""`avservo reproduce` end to end: files, metrics against the saved signals, bit-exact re-run."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import metrics as M
from avservo.cli import main
from avservo.sweep import StudyPlan

FIG_STEMS = ("fig2_tracking_error", "fig3_image_trajectory", "fig4_torques", "fig5_theta", "fig6_a_hat",
             "fig7_lyapunov", "gamma_sweep", "filters", "cascade", "sign", "long", "sensing_noise", "sensing_rate",
             "sensing_latency", "sensing_drops", "sensing_convergence", "sensing_vs_update",
             "map_phi_scale", "map_phi_limit", "map_ahat_gamma", "map_theta_gamma")  # robustness maps


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "out"
    rc = main(["reproduce", "--out", str(out), "--duration", "2", "--quick"])
    assert rc == 0
    return out


def _close(a, b, path="", rtol=1e-12):
    """Recursive comparison of JSON-like structures (floats to rtol, None == NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            _close(a[k], b[k], f"{path}.{k}", rtol)
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]", rtol)
    elif isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            assert (a is None or not math.isfinite(a)) and (b is None or not math.isfinite(b)), path
        else:
            assert a == pytest.approx(b, rel=rtol, abs=1e-300), path
    else:
        assert a == b, path


def _recompute(sig: dict, meta) -> dict:
    K_p = np.asarray(meta["K_p"])
    u = float(np.asarray(meta["sdu_U"])[0, 1])
    t_end = float(sig["t"][-1])
    window = min(10.0, 0.5 * t_end) if t_end < 20.0 else 10.0
    return M.json_safe(M.summarize(sig, K_p=K_p, u_sdu=u, window=window))


def test_writes_every_file(run: Path):
    for name in ("config.toml", "signals.npz", "signals.csv", "metrics.json", "report.md", "report.html"):
        assert (run / name).is_file() and (run / name).stat().st_size > 0, name
    for stem in FIG_STEMS:
        f = run / "figures" / f"{stem}.png"
        assert f.is_file() and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
    html = (run / "report.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == len(FIG_STEMS)
    assert "<img src=\"figures/" not in html  # self-contained
    md = (run / "report.md").read_text(encoding="utf-8")
    for stem in FIG_STEMS:
        assert f"figures/{stem}.png" in md


def test_metrics_json_matches_npz(run: Path):
    saved = json.loads((run / "metrics.json").read_text())
    z = np.load(run / "signals.npz")
    sig = {k: z[k] for k in M.SIGNAL_ORDER if k in z.files}
    assert sig["t"][-1] == pytest.approx(2.0)
    _close(_recompute(sig, z), saved["main"])


def test_metrics_json_matches_csv(run: Path):
    saved = json.loads((run / "metrics.json").read_text())
    z = np.load(run / "signals.npz")
    sig = M.load_csv(run / "signals.csv")
    for k in sig:  # %.17g round-trips float64 exactly
        assert np.array_equal(sig[k], z[k]), k
    _close(_recompute(sig, z), saved["main"])


def _plain_numpy_check(sig: dict, saved: dict):
    """Headline metrics recomputed without avservo.metrics."""
    t = np.asarray(sig["t"], dtype=float)
    ec = np.asarray(sig["e_c"], dtype=float)
    e = np.hypot(ec[:, 0], ec[:, 1])
    W = saved["window_s"]
    last = t >= t[-1] - W
    assert saved["rms_e_c_last_px"] == pytest.approx(math.sqrt(float(np.mean(e[last] ** 2))), rel=1e-12)
    assert saved["max_e_c_px"] == pytest.approx(float(np.max(e)), rel=1e-12)
    tau = np.abs(np.asarray(sig["tau"], dtype=float))
    assert saved["peak_tau_Nm"] == pytest.approx([float(tau[:, 0].max()), float(tau[:, 1].max())], rel=1e-12)
    # first sample from which |e_c| < 1 px holds to the end
    stay = None
    for i in range(t.size - 1, -1, -1):
        if e[i] >= 1.0:
            break
        stay = float(t[i])
    assert saved["time_below_px"]["1"] == stay


def test_metrics_plain_numpy_npz(run: Path):
    saved = json.loads((run / "metrics.json").read_text())["main"]
    z = np.load(run / "signals.npz")
    _plain_numpy_check({k: z[k] for k in z.files}, saved)


def test_metrics_plain_numpy_csv(run: Path):
    import csv
    saved = json.loads((run / "metrics.json").read_text())["main"]
    with open(run / "signals.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    col = {n: data[:, i] for i, n in enumerate(head)}
    sig = {"t": col["t"], "e_c": np.column_stack([col["e_c_1"], col["e_c_2"]]),
           "tau": np.column_stack([col["tau_1"], col["tau_2"]])}
    _plain_numpy_check(sig, saved)


def test_plain_numpy_check_catches_a_bad_metric():
    t = np.linspace(0.0, 20.0, 201)
    e = np.column_stack([np.where(t < 5.0, 3.0, 0.2), np.zeros_like(t)])
    tau = np.column_stack([np.sin(t), 2 * np.cos(t)])
    sig = {"t": t, "e_c": e, "tau": tau}
    good = M.summarize({**sig, "v": tau, "theta_1": np.ones((t.size, 3)), "theta_2": np.ones((t.size, 2)),
                        "V_r": np.zeros_like(t), "q": np.ones((t.size, 2))},
                       K_p=np.eye(2), u_sdu=0.0, window=10.0)
    _plain_numpy_check(sig, good)
    with pytest.raises(AssertionError):
        _plain_numpy_check(sig, {**good, "rms_e_c_last_px": 1.01 * good["rms_e_c_last_px"]})


def test_csv_has_all_signals(run: Path):
    header = (run / "signals.csv").read_text().splitlines()[0].split(",")
    for k in ("t", "e_c_1", "e_c_2", "tau_1", "tau_2", "y_c_1", "y_cd_2", "theta_1_3", "theta_2_2", "a_hat_5", "V_r"):
        assert k in header, k


def test_printed_and_reported_numbers_come_from_the_run(run: Path):
    saved = json.loads((run / "metrics.json").read_text())["main"]
    md = (run / "report.md").read_text(encoding="utf-8")
    from avservo.report import g
    assert f"rms |e_c|, last {g(saved['window_s'])} s | {g(saved['rms_e_c_last_px'])} px" in md.replace("\\|", "|")
    assert g(saved["peak_tau_Nm"][0]) in md
    for w in saved["windows"]:
        assert f"{g(w['t0'])}-{g(w['t1'])} | {g(w['rms'])} | {g(w['max'])}" in md.replace("\\|", "|")


def test_rerun_from_saved_toml_is_bit_identical(run: Path, tmp_path: Path):
    out2 = tmp_path / "again"
    rc = main(["reproduce", "--config", str(run / "config.toml"), "--out", str(out2), "--quick", "--no-studies"])
    assert rc == 0
    a, b = np.load(run / "signals.npz"), np.load(out2 / "signals.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k
    assert (run / "config.toml").read_text() == (out2 / "config.toml").read_text()
    assert avservo.load_config(run / "config.toml").solver.duration == 2.0


def test_report_covers_parameters_and_ambiguities(run: Path):
    md = (run / "report.md").read_text(encoding="utf-8")
    cfg = avservo.load_config(run / "config.toml")
    flat = cfg.model_dump(mode="json")
    for sec, fields in flat.items():
        if isinstance(fields, dict):
            for k in fields:
                assert f"`{sec}.{k}`" in md, f"{sec}.{k} missing from the parameter table"
    for src in ("| paper |", "| choice |", "| user |"):  # --duration 2 differs from the preset
        assert src in md
    for heading in ("The sign of d_i", "camera offset y_c0", "Initial filter states", "adaptation gain",
                    "cascade", "Smaller points"):
        assert heading in md, heading
    assert "## Conclusion" in md and "What holds only under our choices" in md


def test_studies_recorded(run: Path):
    st = json.loads((run / "metrics.json").read_text())["studies"]
    plan = StudyPlan.quick_plan()
    assert [r["gamma"] for r in st["gamma_sweep"]] == list(plan.sweep_gammas)
    for r in st["gamma_sweep"]:
        assert isinstance(r["completed"], bool)
        assert r["completed"] or r["reason"]
    assert set(st["filters"]) == {"zero", "steady_state"}
    for f in st["filters"].values():
        assert f["tau_Nm"] >= 0 and f["e_c_px"] >= 0
    assert {"dopri5", "rk4", "main"} <= set(st["gamma10_probe"])
    assert set(st["cascade"]) == {"consistent", "literal"}
    assert st["sign"]["table1"]["sgn_d"] == [1, 1]


def test_sdu_signs_reported(run: Path):
    sdu = json.loads((run / "metrics.json").read_text())["sdu"]
    K = np.asarray(sdu["K_p"])
    assert sdu["minors"] == pytest.approx([K[0, 0], np.linalg.det(K)], rel=1e-9)
    assert sdu["sgn_d"] == [int(np.sign(K[0, 0])), int(np.sign(np.linalg.det(K) / K[0, 0]))]


# ---------------------------------------------------------------- metrics unit tests

def test_time_below_and_windows():
    t = np.linspace(0.0, 10.0, 101)
    e = np.where(t < 3.0, 5.0, 0.5)
    e[60] = 2.0  # a late excursion at t = 6
    assert M.time_below(t, e, 1.0) == pytest.approx(6.1)
    assert M.time_below(t, e, 10.0) == 0.0
    assert M.time_below(t, e, 0.1) is None
    w = M.window_stats(t, e, 5.0)
    assert [x["t0"] for x in w] == [0.0, 5.0]
    assert w[0]["max"] == 5.0 and w[1]["max"] == 2.0
    m = (t >= 5.0)
    assert w[1]["rms"] == pytest.approx(math.sqrt(np.mean(e[m] ** 2)))


def test_theta_family_matches_api():
    K = avservo.camera_matrix(avservo.preset("paper").camera)
    for u in (None, 0.3, -2.0):
        t1, t2 = avservo.theta_star(K, u)
        uu = float(avservo.sdu(K).U[0, 1]) if u is None else u
        m1, m2 = M.theta_family(K, uu)
        np.testing.assert_allclose(t1, m1, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(t2, m2, rtol=1e-12, atol=1e-15)
    # the closest member is exact in the third coordinate
    th = M.theta_errors(np.array([1e-3, 2e-3, 0.7]), np.array([0.0, -1e-3]), K, 0.0)
    assert th["theta_1_star_closest"][2] == pytest.approx(0.7)
    # theta_1 distances use the m/px entries only; entry 3 is reported apart
    t1s = np.asarray(th["theta_1_star_sdu"])
    assert th["err_theta_1_sdu"] == pytest.approx(float(np.linalg.norm(np.array([1e-3, 2e-3]) - t1s[:2])))
    assert th["diff_theta_1_3_sdu"] == pytest.approx(0.7 - t1s[2])


def test_workspace_check_paper_geometry():
    cfg = avservo.preset("default")
    K = avservo.camera_matrix(cfg.camera)
    ycd = np.array([[400.3, 355.7]])
    y0 = np.array([0.45 * math.cos(-math.pi / 20) + 0.55 * math.cos(-math.pi / 20 + math.pi / 2),
                   0.45 * math.sin(-math.pi / 20) + 0.55 * math.sin(-math.pi / 20 + math.pi / 2)])
    ws = M.workspace_check(ycd, ycd[0] - K @ y0, K, 0.45, 0.55)
    assert ws["radius_min_m"] == pytest.approx(np.linalg.norm(y0))
    assert ws["reachable"]
    assert ws["desired_min_abs_sin_q2"] == pytest.approx(1.0)  # q2(0) = pi/2


def test_columns_round_trip():
    sig = {"t": np.arange(3.0), "e_c": np.arange(6.0).reshape(3, 2), "theta_1": np.ones((3, 3)), "V_r": np.zeros(3)}
    names, data = M.flatten_columns(sig)
    assert names == ["t", "e_c_1", "e_c_2", "theta_1_1", "theta_1_2", "theta_1_3", "V_r"]
    back = M.columns_to_signals(names, data)
    for k in sig:
        assert np.array_equal(back[k], sig[k]), k


def test_animation_of_the_main_run(run: Path):
    """animation.gif: the main run's first seconds at twice real time (2 s run: 1 s of video), listed in the report."""
    from PIL import Image
    with Image.open(run / "animation.gif") as im:
        assert im.size == (560, 280) and im.n_frames == 10
    m = json.loads((run / "metrics.json").read_text())["animation"]
    assert m["frames"] == 10 and m["speed"] == pytest.approx(2.0, rel=0.02) and m["t1"] == pytest.approx(2.0)
    assert "`animation.gif`: animation of the main run" in (run / "report.md").read_text()
