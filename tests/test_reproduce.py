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
from avservo.cli.main import main
from avservo.reproduce.studies import StudyPlan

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
    for name in ("config.toml", "signals.npz", "signals.csv.gz", "metrics.json", "report.md", "report.html"):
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
    sig = M.load_csv(run / "signals.csv.gz")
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
    import gzip
    with gzip.open(run / "signals.csv.gz", "rt", newline="") as fh:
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
    import gzip
    with gzip.open(run / "signals.csv.gz", "rt") as fh:
        header = fh.readline().strip().split(",")
    for k in ("t", "e_c_1", "e_c_2", "tau_1", "tau_2", "y_c_1", "y_cd_2", "theta_1_3", "theta_2_2", "a_hat_5", "V_r"):
        assert k in header, k


def test_printed_and_reported_numbers_come_from_the_run(run: Path):
    saved = json.loads((run / "metrics.json").read_text())["main"]
    md = (run / "report.md").read_text(encoding="utf-8")
    from avservo.output.numbers import g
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
    base = avservo.preset("default").model_dump(mode="json")
    variant = ("compensation", "adaptation", "start")  # the real-camera variant: listed only when it differs
    for sec, fields in flat.items():
        if isinstance(fields, dict):
            for k in fields:
                if sec in variant and fields[k] == base[sec][k]:
                    assert f"`{sec}.{k}`" not in md, f"{sec}.{k} at the preset's value is listed"
                    continue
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


# ---------------------------------------------------------------- figures and report (issue 8, item 6)

def _md(run: Path) -> str:
    return (run / "report.md").read_text(encoding="utf-8")


def test_every_figure_is_a_300_dpi_png_and_an_svg(run: Path):
    from PIL import Image
    md = _md(run)
    for stem in FIG_STEMS:
        png, svg = run / "figures" / f"{stem}.png", run / "figures" / f"{stem}.svg"
        assert svg.is_file() and svg.read_text(encoding="utf-8").lstrip().startswith("<?xml"), stem
        im = Image.open(png)
        assert im.info["dpi"][0] == pytest.approx(300, abs=0.01), stem
        assert png.stat().st_size < 600_000, stem  # palette PNG: sane sizes although 300 dpi
        assert f"`figures/{stem}.svg`" in md, stem  # listed under Files
    html = (run / "report.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == len(FIG_STEMS) and "image/svg+xml" not in html


def test_report_cites_nothing_a_reader_cannot_see(run: Path):
    from avservo.reproduce.report import cite_items
    for text in (_md(run), (run / "report.html").read_text(encoding="utf-8")):
        low = text.lower()
        for bad in ("pitfall", "core issue", "frequency-domain margin", "or diverged"):
            assert bad not in low, bad
    for name in avservo.PRESETS:  # every provenance note as the report prints it
        for src, note in avservo.provenance(name).values():
            assert "pitfall" not in cite_items(note).lower(), note
    assert cite_items("x (pitfalls 4)") == "x (see “4. The adaptation gain γ = 10” above)"


def test_log_plots_start_at_the_first_nonzero_sample(run: Path):
    """|e_c|(0) = 0 exactly (y_c0 auto): the log curves start at the next sample, and the caption says so."""
    from avservo.output import figstyle
    from avservo.reproduce import figures
    z = np.load(run / "signals.npz")
    sig = {k: z[k] for k in z.files}
    e = M.err_norm(sig["e_c"])
    assert e[0] == 0.0 and e[1] > 0
    fig = figures.fig_tracking_error(sig)
    ax = fig.axes[2]
    assert ax.get_yscale() == "log"
    line = next(ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2)
    x, y = np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)
    assert x[0] == sig["t"][1] and y[0] == e[1] and y[0] > 0  # not e_c(0) = 0 floored to a plunge
    assert np.all(np.isnan(y) | (y > 0))
    assert ax.get_ylim()[0] <= y[0]  # the first point is inside the axes
    assert "e_c(0) = 0" in line.get_label()
    assert "starts at its first nonzero sample, t = " in _md(run)
    # the same for the other log plots of |e_c| (two runs, the long run)
    res = avservo.simulate(avservo.load_config(run / "config.toml"))
    for fig in (figures.fig_compare(res, res, "a", "b", "t"), figures.fig_long(res, 1.0)):
        ax = fig.axes[0]
        for ln in ax.get_lines():
            yy = np.asarray(ln.get_ydata(), dtype=float)
            if yy.size > 2:
                assert yy[0] > 0 and np.all(np.isnan(yy) | (yy > 0))
        assert "e_c(0) = 0" in ax.get_title() + " ".join(ln.get_label() for ln in ax.get_lines())
    assert figures.log_zero_start(np.arange(3.0), np.array([0.0, 0.0, 2.0])) == 2.0
    assert figures.log_zero_start(np.arange(3.0), np.array([1.0, 0.0, 2.0])) is None


def test_gamma_sweep_figure_marks_and_ticks():
    from avservo.output import figstyle
    from avservo.reproduce import figures
    rows = [{"gamma": 1e-6, "completed": True, "rms_e_c_last_px": 1.2, "max_e_c_px": 30.0, "time_below_1px_s": None,
             "rhs_per_sim_s": 900.0, "n_output_samples": 10001, "reason": None},
            {"gamma": 1e-5, "completed": True, "rms_e_c_last_px": 0.3, "max_e_c_px": 33.0, "time_below_1px_s": 70.0,
             "rhs_per_sim_s": 910.0, "n_output_samples": 10001, "reason": None},
            {"gamma": 1e-2, "completed": False, "rms_e_c_last_px": None, "max_e_c_px": 95.0, "time_below_1px_s": None,
             "rhs_per_sim_s": 5e7, "n_output_samples": 4, "reason": "step budget of 300000 steps exhausted"},
            {"gamma": 10.0, "completed": False, "rms_e_c_last_px": None, "max_e_c_px": 0.0, "time_below_1px_s": None,
             "rhs_per_sim_s": 2e8, "n_output_samples": 1, "reason": "step budget of 300000 steps exhausted"}]
    fig = figures.fig_gamma_sweep(rows, chosen=1e-5, window=10.0, duration=100.0)
    fig.canvas.draw()
    red = matplotlib_color(figstyle.c(4))
    for ax in fig.axes:
        for ln in ax.get_lines():
            if ln.get_marker() in ("x", "s"):  # stopped runs: red in every panel
                assert matplotlib_color(ln.get_color()) == red
        for lab in ax.get_xticklabels() + ax.get_yticklabels():
            if lab.get_text():
                assert lab.get_text().startswith("$"), lab.get_text()  # every tick label in math text
    # the stopped run with a value up to the stop is an x at that value; without one, a hollow square
    peak = fig.axes[1]
    xs = [ln for ln in peak.get_lines() if ln.get_marker() == "x"]
    sq = [ln for ln in peak.get_lines() if ln.get_marker() == "s"]
    assert [float(v) for v in xs[0].get_ydata()] == [95.0] and [float(v) for v in sq[0].get_xdata()] == [10.0]
    rms = fig.axes[0]
    assert not [ln for ln in rms.get_lines() if ln.get_marker() == "x"]  # no rms value for a stopped run
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("step budget of 300000 steps exhausted" in t for t in labels)


def matplotlib_color(c):
    from matplotlib.colors import to_hex
    return to_hex(c)


def test_peaks_are_refined_between_output_samples(run: Path):
    saved = json.loads((run / "metrics.json").read_text())
    fp = saved["checks"]["fine_peaks"]
    assert fp and fp["spacing_s"] == pytest.approx(fp["grid_spacing_s"] / fp["factor"])
    for j, c in enumerate(fp["tau"]):
        assert c["grid_peak"] == saved["main"]["peak_tau_Nm"][j]      # the output grid's peak, as recomputed above
        assert c["peak"] >= c["grid_peak"]
    assert fp["max_rel_diff_shared"] < 1e-6 and fp["n_shared_samples"] >= 3  # the same run, sampled more finely
    md = _md(run).replace("\\|", "|")
    from avservo.output.numbers import g
    assert (f"peak |τ₁|, |τ₂| between output samples (refined grid) | {g(fp['tau'][0]['peak'])}, "
            f"{g(fp['tau'][1]['peak'])} N m") in md
    assert "peak |τ₁|, |τ₂| on the output grid" in md


def test_peak_windows_pick_the_grid_maxima():
    from avservo.reproduce.checks import peak_windows
    t = np.linspace(0.0, 1.0, 11)
    x = np.array([0, 1, 5, 2, 1, 4.5, 1, 0, 0, 1, 0.5])
    assert peak_windows(t, x) == [pytest.approx((0.1, 0.3)), pytest.approx((0.4, 0.6))]  # 1 at t = 0.9: below half
    assert peak_windows(t, np.zeros(11)) == []


def test_a_hat_bound_share_of_V_r0_is_reported(run: Path):
    saved = json.loads((run / "metrics.json").read_text())
    dr = saved["checks"]["a_hat"]
    top = max(dr["components"], key=lambda c: c["share_of_V0"])
    assert top["i"] == 4 and top["share_of_V0"] > 0.9  # V_r(0) is almost all of a_4's initial error
    assert sum(c["share_of_V0"] for c in dr["components"]) * dr["V_r0"] + dr["sigma_part"] == pytest.approx(dr["V_r0"])
    md = _md(run)
    from avservo.output.numbers import g
    assert f"Of V_r(0) = {g(dr['V_r0'])}, " in md and "is the initial error of â₄ alone" in md
    for c in dr["components"]:  # the drift of every estimate is in the table
        assert f"| {c['i']} | " in md.replace("\\|", "|")


def test_a_hat_drift_unit():
    from avservo.reproduce.checks import a_hat_drift
    t = np.linspace(0.0, 10.0, 11)
    a = np.array([1.0, 2.0])
    ah = np.column_stack([np.full(11, 0.5), np.linspace(1.8, 6.0, 11)])
    G = np.array([1.0, 4.0])
    V = np.full(11, 0.5 * 0.25 / 1.0 + 0.5 * 0.04 / 4.0 + 0.1)
    d = a_hat_drift({"t": t, "a_hat": ah, "V_r": V}, a, G, 2.0)
    c1, c2 = d["components"]
    assert c1["share_of_V0"] == pytest.approx(0.125 / V[0]) and d["sigma_part"] == pytest.approx(0.1)
    assert c2["ratio_0"] == pytest.approx(0.9) and c2["ratio_end"] == pytest.approx(3.0) and c2["drift"] == pytest.approx(2.1)
    assert c2["max_abs_err"] == pytest.approx(4.0) and c2["t_max_s"] == 10.0
    assert c1["bound"] == pytest.approx(math.sqrt(2 * V[0]))


def test_gamma10_extrapolation_uses_the_wall_time_shown(run: Path):
    saved = json.loads((run / "metrics.json").read_text())
    pr = saved["studies"]["gamma10_probe"]
    assert pr["main"]["wall_time_s"] == saved["wall_time_s"]["main"]
    d = pr["dopri5"]
    if d.get("extrapolated_wall_s_for_main_duration"):
        rate = pr["main"]["n_rhs"] / saved["wall_time_s"]["main"]
        assert d["extrapolated_wall_s_for_main_duration"] == pytest.approx(d["extrapolated_rhs_for_main_duration"] / rate)
        from avservo.output.numbers import g
        assert f"{g(pr['main']['n_rhs'])} evaluations in the main run's {g(saved['wall_time_s']['main'])} s" in _md(run)


def test_stopped_runs_are_named_by_reason():
    from avservo.output.numbers import stop_kind, stopped_by_kind
    rows = [{"gamma": 1.0, "completed": False, "reason": "step budget of 300000 steps exhausted"},
            {"gamma": 10.0, "completed": False, "reason": "state became non-finite"},
            {"gamma": 0.1, "completed": False, "reason": "step budget of 300000 steps exhausted"},
            {"gamma": 1e-6, "completed": True, "reason": None}]
    assert stopped_by_kind(rows) == ("γ ∈ {1, 0.1} stopped early (step budget of 300000 steps exhausted); "
                                     "γ ∈ {10} stopped early (state became non-finite)")
    assert stop_kind("arm Jacobian near singular (|sin q2| = 9.998e-04, assumption A2)") == \
        "arm Jacobian near singular (assumption A2)"


def test_integration_artefact_claim_only_for_rerun_runs(run: Path):
    saved = json.loads((run / "metrics.json").read_text())
    ck = saved["checks"]
    names = {r["name"] for r in ck["tolerance"]}
    st = saved["studies"]
    done = {f"sweep/gamma={r['gamma']:g}" for r in st["gamma_sweep"] if r["completed"]}
    assert done <= names and "long/main" in names                   # every completed, quoted run was re-run
    assert not names & set(ck["not_rechecked"])
    assert all(not st["gamma_sweep"][i]["completed"] for i, r in enumerate(st["gamma_sweep"])
               if f"sweep/gamma={r['gamma']:g}" in ck["not_rechecked"])
    md = _md(run)
    assert "so the main run's numbers are not integration artefacts" in md
    assert "their numbers are not integration artefacts either" in md and all(r["agrees"] for r in ck["tolerance"])
    assert "Not re-run, and covered by no such claim" in md and "the γ = 10 probe (Dormand-Prince)" in md
    assert len(ck["not_rechecked_stopped"]) == len(ck["not_rechecked"])


def test_tolerance_sentence_withholds_the_claim_when_a_rerun_disagrees():
    from types import SimpleNamespace

    from avservo.reproduce.report import _tolerance_sentence
    cfg = avservo.preset("default")
    tol = {"method": "dopri5", "rtol": 1e-10, "atol": 1e-10, "dt": 1e-4, "max_abs_diff_e_c_px": 1e-7,
           "rms_last_main_px": 0.3, "rms_last_tight_px": 0.3, "max_abs_diff_tau_Nm": 1e-6}
    rows = [{"name": "sweep/gamma=1e-05", "method": "dopri5", "rtol": 1e-8, "atol": 1e-8, "dt": 1e-4,
             "tight_rtol": 1e-10, "tight_atol": 1e-10, "tight_dt": 1e-4, "rel_diff_e_c": 0.2, "rel_diff_tau": 0.001,
             "agrees": False}]
    inp = SimpleNamespace(cfg=cfg, studies={"tolerance": tol}, metrics={"peak_tau_Nm": [60.0, 3.0]},
                          checks={"tolerance": rows, "rel_ok": 0.01, "not_rechecked": ["probe/rk4", "sign/table1"],
                                  "not_rechecked_stopped": [False, True]})
    txt = _tolerance_sentence(inp)
    assert "the main run's numbers are not integration artefacts" in txt
    assert "either" not in txt and "γ = 1e-05 (20 % in e_c" in txt and "depend on the tolerance" in txt
    assert ("the runs that stopped early (sgn(d) = (+1, +1); their numbers are up to the stop), the γ = 10 probe (RK4), "
            "the sensing study and the robustness maps.") in txt
    inp.checks = None
    assert "covers the main run only" in _tolerance_sentence(inp)


def test_spr_constant_and_provenance_wording(run: Path):
    md = _md(run)
    assert "analytic high-frequency constant λ_c³ λ_min(S)" in md
    sdu = json.loads((run / "metrics.json").read_text())["sdu"]
    assert sdu["spr_hf_constant"] == pytest.approx(avservo.preset("default").control.lambda_c ** 3 * sdu["spr_s_min_eig"])
    row = next(ln for ln in md.splitlines() if ln.startswith("| `control.cascade` |"))
    assert "| literal | choice |" in row  # the paper prints the literal form; ours is a choice
    g_row = next(ln for ln in md.splitlines() if ln.startswith("| `arm.g` |"))
    assert "horizontal plane" in g_row
    for name in avservo.PRESETS:
        assert avservo.provenance(name)["control.cascade"][0] == "choice"


def test_animation_of_the_main_run(run: Path):
    """animation.gif: the main run's first seconds at twice real time (2 s run: 1 s of video), listed in the report."""
    from PIL import Image
    with Image.open(run / "animation.gif") as im:
        assert im.size == (560, 280) and im.n_frames == 10
    m = json.loads((run / "metrics.json").read_text())["animation"]
    assert m["frames"] == 10 and m["speed"] == pytest.approx(2.0, rel=0.02) and m["t1"] == pytest.approx(2.0)
    assert "`animation.gif`: animation of the main run" in (run / "report.md").read_text()


def test_report_html_shows_the_markdown(run: Path):
    from test_report_html import assert_html_shows_markdown  # noqa: E402
    assert_html_shows_markdown(run)  # the same text and tables, every figure embedded


def test_the_theorem_2_bound_on_a_hat_is_labelled_a_circular_consistency_check(run: Path):
    # issue 23 item 1: V_r (11) contains ½ã_i²/Γ_i, so the bound holds by definition once V_r never rises
    md = (run / "report.md").read_text(encoding="utf-8")
    conclusion = md.split("## Conclusion", 1)[1].split("\n## ", 1)[0]
    assert "**This is a consistency check, and circular, not further evidence:**" in conclusion
    assert "holds by definition" in conclusion
    for claim in ("the run adds only that", "the bound is loose", "nearly circular", "inside the bound of Theorem 2"):
        assert claim not in md, claim


def test_claims_are_sized_to_one_run_per_cell_and_to_the_same_window(run: Path):
    md = (run / "report.md").read_text(encoding="utf-8")
    s = json.loads((run / "metrics.json").read_text())["studies"]
    # the quick sensing study runs a cell without randomness once: no "every run stops" about such cells
    assert "The one run (a cell without randomness is run once) stops at:" in md
    assert "changes how fast the runs break, not whether they do" not in md
    # issue 23 item 6: the filter starts' peaks over the same window (the stopped run's span)
    f = s["filters"]
    zc, sc = f["zero"]["common"], f["steady_state"]["common"]
    assert zc["horizon_s"] == sc["horizon_s"] == f["zero"]["horizon_s"] < f["steady_state"]["horizon_s"]
    assert sc["e_c_px"] <= f["steady_state"]["e_c_px"]
    from avservo.output.numbers import g
    assert (f"over the same first {g(zc['horizon_s'])} s, the peaks are |e_c| = {g(zc['e_c_px'])} px" in md
            and f"against {g(sc['e_c_px'])} px, {g(sc['tau_Nm'])} N m" in md)
