"""The sensing study of `avservo reproduce` (avservo.sensing): its numbers come from the runs it lists."""
from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import metrics as M
from avservo import metrics
from avservo.reproduce import sensing
from avservo.cli.main import main
from avservo.output.numbers import g
from avservo.reproduce.studies import StudyPlan

SENSING_STEMS = ("sensing_noise", "sensing_rate", "sensing_latency", "sensing_drops", "sensing_convergence",
                 "sensing_vs_update")


def _tiny_plan() -> StudyPlan:
    return dataclasses.replace(
        StudyPlan.quick_plan(), sensing_duration=2.0, sensing_window=1.0, sensing_seeds=3,
        sensing_noise_px=(0.0, 0.5), sensing_rates_hz=(60.0, 250.0), sensing_latency_frames=(0.0, 1.0),
        sensing_drop_rates=(0.0, 0.05), conv_duration=1.0, vs_rates_hz=(30.0, 60.0), vs_duration=2.0, vs_seeds=2)


@pytest.fixture(scope="module")
def study():
    base = avservo.preset("default")
    plan = _tiny_plan()
    runs, layout, wall = sensing.run_sensing(base, plan, workers=2)
    return base, plan, runs, layout, sensing.analyse_sensing(runs, layout, plan)


def _all_cells(an):
    for f in sensing.FACTORS:
        for c in an["factors"][f]["cells"]:
            yield c
    yield from an["diagnostic"]["cells"]
    yield from an["vs_update"]["cells"]


def test_cell_mean_and_interval_are_those_of_the_listed_seeds(study):
    from scipy.stats import t as student_t
    *_, an = study
    for c in _all_cells(an):
        vals = [x for x in c["rms_per_seed_px"] if x is not None]
        assert len(c["rms_per_seed_px"]) == c["n_runs"] == len(c["seeds"])
        assert c["n_broken"] == sum(x is None for x in c["rms_per_seed_px"])
        if not vals:
            assert c["mean_rms_px"] is None and c["ci95_lo_px"] is None
            continue
        assert c["mean_rms_px"] == pytest.approx(float(np.mean(vals)), rel=1e-12)
        if len(vals) > 1:
            half = student_t.ppf(0.975, len(vals) - 1) * np.std(vals, ddof=1) / math.sqrt(len(vals))
            assert c["ci95_lo_px"] == pytest.approx(np.mean(vals) - half, rel=1e-12)
            assert c["ci95_hi_px"] == pytest.approx(np.mean(vals) + half, rel=1e-12)
        else:
            assert c["ci95_lo_px"] is None and c["ci95_hi_px"] is None


def test_per_seed_rms_is_recomputed_from_a_fresh_run(study):
    base, plan, runs, layout, an = study
    cell = next(c for c in an["factors"]["noise"]["cells"] if c["value"] == 0.5)
    assert cell["n_runs"] == plan.sensing_seeds and len(set(cell["rms_per_seed_px"])) > 1  # seeds differ
    cfgs, _ = sensing.build_sensing_configs(base, plan)
    k = next(i for i, x in enumerate(cell["rms_per_seed_px"]) if x is not None)
    cfg = cfgs[cell["runs"][k]]
    assert cfg.sampling.mode == "sampled" and cfg.vision.noise_std == 0.5 and cfg.sampling.seed == cell["seeds"][k]
    res = avservo.simulate(cfg)
    t = np.asarray(res.t)
    e = np.hypot(res.e_c[:, 0], res.e_c[:, 1])
    last = t >= t[-1] - sensing.sensing_window(plan)
    assert cell["rms_per_seed_px"][k] == pytest.approx(math.sqrt(float(np.mean(e[last] ** 2))), rel=1e-12)


def test_a_cell_without_randomness_is_run_once_and_does_not_depend_on_the_seed(study):
    base, plan, runs, layout, an = study
    for f in ("rate", "latency"):
        for c in an["factors"][f]["cells"]:
            assert c["n_runs"] == 1 and c["deterministic"]
    cfgs, _ = sensing.build_sensing_configs(base, plan)
    c0 = cfgs[an["factors"]["rate"]["cells"][0]["runs"][0]]
    assert not sensing.is_random(c0)
    a, b = avservo.simulate_many([c0, avservo.with_overrides(c0, {"sampling": {"seed": 7}})], workers=2)
    assert np.array_equal(a.e_c, b.e_c) and np.array_equal(a.tau, b.tau)


def test_a_broken_cell_is_reported_as_broken(study):
    *_, an = study
    lat = {c["value"]: c for c in an["factors"]["latency"]["cells"]}
    c = lat[1.0]  # one frame of latency at 60 Hz: measured to stop within a fraction of a second
    assert c["n_broken"] == c["n_runs"] == 1
    assert c["mean_rms_px"] is None and c["rms_per_seed_px"] == [None]
    assert c["reasons"] and c["t_stop_max_s"] < 2.0
    assert lat[0.0]["n_broken"] == 0 and lat[0.0]["mean_rms_px"] > 0


def test_a_latched_safe_stop_counts_as_broken():
    base = avservo.preset("default")
    plan = _tiny_plan()
    # measured: gamma / 10 at 60 Hz (every_tick) makes the supervisor latch a singularity stop at t = 0.603 s
    cfg = sensing._sampled(base, plan, noise=0.0, rate=60.0, lat_frames=0.0, drop=0.0, gf=0.1, vs="every_tick", duration=1.0)
    res = avservo.simulate(cfg)
    assert res.completed and any(e.kind == "safe_stop" for e in res.events)
    s = sensing.summarize_run("x", cfg, res, 0.5)
    assert s["broken"] and s["rms_e_c_last_px"] is None
    assert s["reason_kind"].startswith("supervisor safe stop") and s["t_stop_s"] == pytest.approx(
        next(e.t for e in res.events if e.kind == "safe_stop"))
    c = sensing.cell_stats([s, {**s, "broken": False, "rms_e_c_last_px": 1.0, "seed": 1, "name": "y"}])
    assert c["n_broken"] == 1 and c["mean_rms_px"] == 1.0


def test_convergence_order_is_one(study):
    *_, an = study
    cv = an["convergence"]
    errs = [r["max_diff_e_c_px"] for r in cv["rows"]]
    assert all(e is not None and e > 0 for e in errs)
    orders = [r["observed_order"] for r in cv["rows"][1:]]
    for r, (a, b) in zip(cv["rows"][1:], zip(errs, errs[1:])):
        assert r["observed_order"] == pytest.approx(math.log2(a / b), rel=1e-12)
    assert all(0.8 <= o <= 1.3 for o in orders), orders
    assert cv["on_frame_check"]["max_diff_e_c_px"] is not None


# ---------------------------------------------------------------- through the command

@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("sensing") / "out"
    assert main(["reproduce", "--out", str(out), "--duration", "2", "--quick", "--workers", "2"]) == 0
    return out


def test_report_has_one_figure_per_factor_and_the_study_figures(repro: Path):
    md = (repro / "report.md").read_text(encoding="utf-8")
    html = (repro / "report.html").read_text(encoding="utf-8")
    for stem in SENSING_STEMS:
        f = repro / "figures" / f"{stem}.png"
        assert f.is_file() and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
        assert md.count(f"](figures/{stem}.png)") == 1, stem
    assert "## Sensing study" in md and "Sensing study" in html
    for f in sensing.FACTORS:
        assert f"figures/sensing_{f}.png" in md


def test_report_tables_match_metrics_json(repro: Path):
    se = json.loads((repro / "metrics.json").read_text())["studies"]["sensing"]
    md = (repro / "report.md").read_text(encoding="utf-8").replace("\\|", "|")
    plan = StudyPlan.quick_plan()
    assert se["duration_s"] == plan.sensing_duration and se["seeds"] == plan.sensing_seeds
    rows = 0
    for line in md.splitlines():
        m = re.match(r"\| (σ = [^|]+) \| (\d+) \| (\d+) \| ([^|]+) \| ([^|]+) \| ([^|]+) \|", line)
        if not m:
            continue
        rows += 1
        seeds = [None if x.strip() == "stopped" else float(x) for x in m.group(6).split(",")]
        assert len(seeds) == int(m.group(2)) and sum(x is None for x in seeds) == int(m.group(3))
        ok = [x for x in seeds if x is not None]
        if ok:  # the printed mean is the mean of the printed per-seed values (to printing precision)
            assert float(m.group(4)) == pytest.approx(np.mean(ok), rel=2e-2)
        else:
            assert m.group(4).strip() == "n/a"
    assert rows == len(plan.sensing_noise_px)
    for c in se["factors"]["noise"]["cells"]:
        assert f"| {g(c['mean_rms_px'])} |" in md
    # every cell whose runs all stopped is said so in words
    for f in sensing.FACTORS:
        for c in se["factors"][f]["cells"]:
            if c["n_runs"] and c["n_broken"] == c["n_runs"]:
                assert (f"**{c['n_broken']} of {c['n_runs']} run" in md or "**every run stops**" in md
                        or (c["n_runs"] == 1 and "**the run stops** (one run per cell: no randomness)" in md))


def test_no_studies_skips_the_sensing_study(tmp_path: Path):
    out = tmp_path / "o"
    assert main(["reproduce", "--out", str(out), "--duration", "0.5", "--no-studies"]) == 0
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "Sensing study" not in md and not (out / "figures" / "sensing_noise.png").exists()


def test_t_quantile_matches_scipy_without_importing_it():
    """The interval's quantile is computed without scipy (a test-only dependency)."""
    from scipy.stats import t as student_t
    for df in list(range(1, 40)) + [57, 100, 1000]:
        for level in (0.5, 0.9, 0.95, 0.99):
            assert metrics.t_quantile_two_sided(level, df) == pytest.approx(student_t.ppf(0.5 + level / 2, df), rel=1e-13)
    with pytest.raises(ValueError):
        metrics.t_quantile_two_sided(1.0, 3)
    with pytest.raises(ValueError):
        metrics.t_quantile_two_sided(0.95, 0)


def test_the_designed_cells_are_the_design_of_the_paper_cells_with_the_same_seeds(study):
    base, plan, runs, layout, an = study
    cfgs, lay = sensing.build_sensing_configs(base, plan)
    for f in sensing.FACTORS:
        for cp, cd in zip(lay["factors"][f], lay["designed"][f]):
            assert cp["value"] == cd["value"] and len(cp["runs"]) == len(cd["runs"])
            for rp, rd in zip(cp["runs"], cd["runs"]):
                want = avservo.design(avservo.with_overrides(cfgs[rp], {"sampling": {"seed": 0}}))
                assert cfgs[rd] == avservo.with_overrides(want, {"sampling": {"seed": cfgs[rp].sampling.seed}})
    got = an["designed"]["noise"]["cells"]
    assert [c["n_runs"] for c in got] == [c["n_runs"] for c in an["factors"]["noise"]["cells"]]
