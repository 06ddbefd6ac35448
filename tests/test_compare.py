"""`avservo compare`: the quick grid end to end (outputs consistent with the runs table), the CLI's one-line
errors, and the verdict logic on synthetic cell statistics (every branch)."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import avservo
from avservo import compare
from avservo.cli.main import main
from avservo.output.numbers import g

STEMS = ("compare_noise", "compare_scale_error", "compare_phi_error", "compare_a_hat_ratio", "compare_rate_latency",
         "compare_effort", "compare_failures")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "out"
    assert main(["compare", "--quick", "--out", str(out)]) == 0
    import pyarrow.parquet as pq
    tab = pq.read_table(out / "runs.parquet").to_pydict()
    cols = {k: np.array(v, dtype=object if isinstance(v[0], str) or v[0] is None else None) for k, v in tab.items()}
    summ = json.loads((out / "summary.json").read_text())
    return out, cols, summ


def _md_table(md: str, heading: str) -> list[list[str]]:
    """Rows of the first table after the heading (cells stripped, header and rule dropped)."""
    lines = md.split(heading, 1)[1].splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("|"))
    rows = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", ln)[1:-1]])
    return rows[2:]


# ---------------------------------------------------------------- the quick run

def test_outputs_exist_and_the_html_is_self_contained(quick):
    out, cols, summ = quick
    for f in ("report.md", "report.html", "runs.parquet", "runs.csv", "summary.json", "config.toml", "compare.toml"):
        assert (out / f).is_file(), f
    for stem in STEMS:
        assert (out / "figures" / f"{stem}.png").is_file(), stem
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(STEMS)
    assert 'src="figures/' not in html
    assert not list(out.rglob(".*.tmp"))  # every file went through a temporary name and a rename


def test_every_cell_has_every_controller_with_20_seeds(quick):
    out, cols, summ = quick
    an = summ["analysis"]
    grid = compare.Grid.quick_grid()
    cells, _ = compare.layout(grid)
    assert len(cols["run_id"]) == len(cells) * len(compare.CONTROLLERS) * 20 == an["n_runs"]
    for c in cells:
        for k in compare.CONTROLLERS:
            m = (cols["cell"] == c.key) & (cols["controller"] == k)
            assert sorted(cols["seed"][m].tolist()) == list(range(20))
    csv_rows = (out / "runs.csv").read_text().strip().splitlines()
    assert len(csv_rows) == len(cols["run_id"]) + 1


def test_failed_is_safe_stop_or_early_stop_or_nonfinite(quick):
    _, cols, _ = quick
    ss = np.array([x is not None and math.isfinite(x) for x in cols["safe_stop_t"]])
    nf = np.array([x is not None and x > 0 for x in cols["n_nonfinite"]])
    rms_ok = np.array([x is not None and math.isfinite(x) for x in cols["rms_e_c_last"]])
    expect = (cols["status"] != "ok") | ss | nf | ~rms_ok
    assert np.array_equal(cols["failed"].astype(bool), expect)
    assert cols["failed"].astype(bool).any()  # the quick grid has failures (latency 2 frames for the paper)


def test_report_failure_rates_match_the_table(quick):
    out, cols, summ = quick
    md = (out / "report.md").read_text()
    rows = _md_table(md, "## Failures")
    assert len(rows) == len(compare.CONTROLLERS)
    by_label = {compare.label(k): k for k in compare.CONTROLLERS}
    for r in rows:
        k = by_label[r[0]]
        m = cols["controller"] == k
        n, nf = int(m.sum()), int(cols["failed"][m].astype(bool).sum())
        assert (int(r[1]), int(r[2])) == (n, nf)
        assert r[3] == f"{g(100 * nf / n)} %"
        kinds = [x for x in cols["fail_kind"][m] if x is not None]
        assert [int(x) for x in r[4:]] == [kinds.count(x) for x in compare.FAIL_KINDS]


def test_report_nominal_means_match_the_table(quick):
    out, cols, summ = quick
    md = (out / "report.md").read_text()
    rows = _md_table(md, "## Summary table")
    nom = compare.Grid.quick_grid().nominal.key
    by_label = {compare.label(k): k for k in compare.CONTROLLERS}
    for r in rows:
        k = by_label[r[0]]
        m = (cols["cell"] == nom) & (cols["controller"] == k) & ~cols["failed"].astype(bool)
        vals = np.array(cols["rms_e_c_last"][m], dtype=float)
        assert r[1].split(" ")[0] == g(float(vals.mean()))
        assert r[2] == f"{20 - int(m.sum())}/20"


def test_verdict_sentences_in_the_report_are_those_of_the_analysis(quick):
    out, _, summ = quick
    md = (out / "report.md").read_text()
    v = summ["analysis"]["verdict"]
    assert len(v["summary"]) == len(compare.CONTROLLERS) - 1
    for s in v["summary"]:
        assert s["sentence"] in md
    for cell in v["cells"].values():
        for s in cell["sentences"]:
            assert s in md


def test_a_run_of_the_table_is_recomputed_from_a_fresh_simulation(quick):
    out, cols, _ = quick
    grid, var = compare.Grid.quick_grid(), compare.Variants()
    base = avservo.load_config(out / "config.toml")
    i = int(np.flatnonzero((cols["controller"] == "paper") & (cols["cell"] == grid.nominal.key) & (cols["seed"] == 3))[0])
    cell = grid.nominal
    cfg = avservo.with_overrides(compare.prepared_base(base, grid), {**compare.cell_overrides(cell),
                                 **compare.controller_overrides("paper", cell, base, var), "sampling": {"seed": 3}})
    r = avservo.simulate(cfg)
    t, e, tau = r.t, np.linalg.norm(r.e_c, axis=1), r.tau
    last = t >= t[-1] - grid.window
    assert cols["rms_e_c_last"][i] == pytest.approx(np.sqrt(np.mean(e[last] ** 2)), rel=1e-12)
    fin = np.all(np.isfinite(tau), axis=1)
    assert cols["rms_tau"][i] == pytest.approx(np.sqrt(np.mean(np.sum(tau[fin] ** 2, axis=1))), rel=1e-12)
    rate = np.linalg.norm(np.diff(tau, axis=0), axis=1) / np.diff(t)
    assert np.allclose(np.diff(t), 1.0 / cfg.sampling.controller_rate)  # rows at the ticks: the held torque
    rl = rate[last[1:]]
    assert cols["chatter_last"][i] == pytest.approx(np.sqrt(np.mean(rl[np.isfinite(rl)] ** 2)), rel=1e-12)


def test_the_paper_ignores_the_calibration_and_a_noise_free_cell_is_deterministic(quick):
    _, cols, _ = quick
    grid = compare.Grid.quick_grid()
    nom = grid.nominal
    from dataclasses import replace
    for k in compare.PAPER_VARIANTS:
        a = (cols["controller"] == k) & (cols["cell"] == nom.key)
        b = (cols["controller"] == k) & (cols["cell"] == replace(nom, scale_error=0.5).key)
        assert np.array_equal(np.array(cols["rms_e_c_last"][a], dtype=float),
                              np.array(cols["rms_e_c_last"][b], dtype=float))
    z = replace(nom, noise=0.0).key
    for k in compare.CONTROLLERS:
        v = np.array(cols["rms_e_c_last"][(cols["controller"] == k) & (cols["cell"] == z)], dtype=float)
        assert np.all(v == v[0]) or np.all(np.isnan(v))


def test_compare_toml_repeats_the_same_plan(quick):
    out, _, _ = quick
    doc = tomllib.loads((out / "compare.toml").read_text())
    base, _, grid, var = compare.parse_doc(doc, out)
    p1, _ = compare.make_plan(base, grid, var)
    p0, _ = compare.make_plan(avservo.preset("default"), compare.Grid.quick_grid(), compare.Variants())
    assert p1.fingerprint == p0.fingerprint


def test_importing_the_compare_modules_leaves_matplotlib_alone():
    code = ("import matplotlib, sys; b = matplotlib.rcParams._get('backend'); "
            "import avservo.compare, avservo.compare_cmd, avservo.compare_figures, avservo.compare_report; "
            "assert matplotlib.rcParams._get('backend') == b; assert 'matplotlib.pyplot' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------- CLI errors

def _one_line(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_bad_config_key_is_one_line(capsys, tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[grid]\nnoize = [0.0, 1.0]\n")
    line = _one_line(capsys, ["compare", "--config", str(f), "--out", str(tmp_path / "o")])
    assert "noize" in line and "noise" in line and str(f) in line
    f.write_text("[gird]\nnoise = [0.0]\n")
    assert "gird" in _one_line(capsys, ["compare", "--config", str(f), "--out", str(tmp_path / "o")])
    f.write_text("[base]\nset = { \"control.gama_1\" = 1.0 }\n")
    assert "gama_1" in _one_line(capsys, ["compare", "--config", str(f), "--out", str(tmp_path / "o")])
    f.write_text("[grid]\nnoise = [-1.0]\n")
    assert "noise" in _one_line(capsys, ["compare", "--config", str(f), "--out", str(tmp_path / "o")])
    f.write_text("[grid]\ncontrollers = [\"kelly\"]\n")
    assert "paper" in _one_line(capsys, ["compare", "--config", str(f), "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists()


def test_out_under_a_regular_file_is_one_line(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert "regular file" in _one_line(capsys, ["compare", "--quick", "--out", str(f / "sub")])
    assert "not a directory" in _one_line(capsys, ["compare", "--quick", "--out", str(f)])
    d = tmp_path / "full"
    d.mkdir()
    (d / "keep.txt").write_text("x")
    assert "--force" in _one_line(capsys, ["compare", "--quick", "--out", str(d)])


# ---------------------------------------------------------------- verdict logic (synthetic statistics)

def _st(mean=None, lo=None, hi=None, n=20, failed=0):
    fl, fh = compare.wilson(failed, n)
    done = n - failed
    return {"n_runs": n, "n_broken": failed, "n_completed": done, "failure_rate": failed / n,
            "failure_lo": fl, "failure_hi": fh, "mean_rms_px": mean if done else None,
            "ci95_lo_px": lo if done > 1 else None, "ci95_hi_px": hi if done > 1 else None}


@pytest.mark.parametrize("a, b, outcome, word", [
    (_st(1.0, 0.9, 1.1), _st(2.0, 1.8, 2.2), "wins", "**paper wins** against Kelly"),
    (_st(2.0, 1.8, 2.2), _st(1.0, 0.9, 1.1), "loses", "**paper loses** against Kelly"),
    (_st(1.0, 0.8, 1.3), _st(1.2, 1.1, 1.4), "indistinguishable", "not distinguishable"),
    (_st(1.0, n=20, failed=19), _st(2.0, 1.9, 2.1), "loses_failures", "fewer than 5 completed runs"),
    (_st(1.0, 0.9, 1.1), _st(failed=20), "wins_b_failed", "Kelly failed in all 20 runs"),
    (_st(failed=20), _st(1.0, 0.9, 1.1), "loses_a_failed", "paper failed in all 20 runs"),
    (_st(failed=20), _st(failed=20), "both_failed", "both failed in every run"),
    (_st(1.0, 1.0, 1.0), _st(1.0, 1.0, 1.0), "indistinguishable", "ratio paper / Kelly = 1"),
])
def test_pair_outcome_every_branch(a, b, outcome, word):
    o = compare.pair_outcome(a, b)
    assert o["outcome"] == outcome
    s = compare.pair_sentence("paper", "kelly", a, b, o)
    assert word in s
    if outcome in ("wins", "loses", "indistinguishable") and a["n_completed"] and b["n_completed"]:
        assert o["ratio"] == pytest.approx(a["mean_rms_px"] / b["mean_rms_px"])
        assert f"ratio paper / Kelly = {g(o['ratio'])}" in s
    if outcome not in compare.WIN:
        assert "wins" not in s
    if outcome not in compare.LOSE:
        assert "loses" not in s


def test_failure_rates_are_compared_only_when_their_intervals_separate():
    a, b = _st(1.0, 0.9, 1.1, failed=0), _st(2.0, 1.9, 2.1, failed=15)
    o = compare.pair_outcome(a, b)
    assert o["fail"] == "less" and o["outcome"] == "wins"
    s = compare.pair_sentence("paper", "kelly", a, b, o)
    assert "paper fails less often: 0 of 20 against 15 of 20" in s and "Kelly failed in 15 of 20 runs" in s
    assert compare.pair_outcome(b, a)["fail"] == "more"
    assert compare.pair_outcome(_st(1.0, 0.9, 1.1, failed=1), _st(1.0, 0.9, 1.1, failed=3))["fail"] is None


def test_best_outcome_separated_tied_and_all_failed():
    by = {"paper": _st(1.0, 0.9, 1.1), "kelly": _st(2.0, 1.9, 2.1), "ibvs": _st(failed=20)}
    o = compare.best_outcome(by)
    assert o == {"best": "paper", "tied": [], "all_failed": ["ibvs"]}
    s = compare.best_sentence(by, o)
    assert "paper, 1 px [0.9, 1.1]; its interval separates" in s and "IBVS (20 of 20 failed)" in s
    by["kelly"] = _st(1.05, 1.0, 1.2)
    o = compare.best_outcome(by)
    assert o["tied"] == ["kelly"] and "not distinguishable from Kelly" in compare.best_sentence(by, o)
    assert compare.best_outcome({"paper": _st(failed=20)})["best"] is None
    assert compare.best_sentence({"paper": _st(failed=20)}) == "Every controller failed in every run of this cell."


def test_summary_sentence_counts_and_spans():
    an = {"nominal": "n", "factors": {"noise": {"levels": [{"value": 0.0, "cell": "n"}, {"value": 2.0, "cell": "x"},
                                                           {"value": 1.0, "cell": "y"}, {"value": 3.0, "cell": "z"}]}}}
    res = [("n", {"outcome": "wins", "ratio": 0.5}), ("x", {"outcome": "loses", "ratio": 2.0}),
           ("y", {"outcome": "wins_b_failed", "ratio": None}), ("z", {"outcome": "indistinguishable", "ratio": 1.1})]
    s = compare.summary_sentence("paper", "kelly", res, an)
    assert s == ("paper against Kelly: **wins in 2 of 4 cells** (ratio 0.5 at the nominal cell; in 1 of them Kelly "
                 "failed in every run), **loses in 1** (ratio 2 at noise 2 px), is not distinguishable in 1.")
    res = [("n", {"outcome": "indistinguishable", "ratio": 1.0})]
    assert compare.summary_sentence("paper", "kelly", res, an) == ("paper against Kelly: wins in none of the 1 cells, "
                                                             "loses in none, is not distinguishable in 1.")


def test_failure_kind_and_wilson():
    nan = math.nan
    assert compare.failure_kind("ok", nan, 0.0, 1.0) is None
    assert compare.failure_kind("diverged", 0.3, 0.0, nan) == "safe_stop"
    assert compare.failure_kind("diverged", nan, 0.0, nan) == "diverged"
    assert compare.failure_kind("error", nan, nan, nan) == "error"
    assert compare.failure_kind("ok", nan, 3.0, 1.0) == "nonfinite"
    assert compare.failure_kind("ok", nan, 0.0, nan) == "nonfinite"
    lo, hi = compare.wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.16113, abs=1e-5)
    lo, hi = compare.wilson(10, 20)
    assert (lo, hi) == pytest.approx((0.29929, 0.70071), abs=1e-5)


def test_projection_box_keeps_the_signs_and_contains_the_start():
    base = avservo.preset("default")
    cell = compare.Grid().nominal
    box = compare.projection_box(base, cell, 5.0)
    th0 = list(base.initial.theta_1) + list(base.initial.theta_2)
    assert all(lo <= x <= hi for lo, x, hi in zip(box["theta_min"], th0, box["theta_max"]))
    assert box["theta_min"][0] > 0 and box["theta_max"][4] < 0
    cfg = avservo.with_overrides(base, {"sampling": {"mode": "sampled"}, "robust": box})  # the core accepts it
    assert cfg.robust.theta_min is not None


def test_the_help_example_is_the_default_grid():
    from avservo.cli.compare import CONFIG_EXAMPLE
    base, _, grid, var = compare.parse_doc(tomllib.loads(CONFIG_EXAMPLE))
    assert grid == compare.Grid() and var == compare.Variants()
    assert base.model_dump() == avservo.preset("default").model_dump()


def test_report_html_shows_the_markdown(quick):
    from test_report_html import assert_html_shows_markdown  # noqa: E402
    assert_html_shows_markdown(quick[0])  # the same text and tables, every figure embedded


# ---------------------------------------------------------------- "paper, designed for the camera" and drops

def _stm(mean=None, lo=None, hi=None, failed=0, peak=None, chatter=None, kinds=None):
    st = _st(mean, lo, hi, failed=failed)
    st["fail_kinds"] = kinds or ({"safe_stop": failed} if failed else {})
    for key, v in (("peak_tau", peak), ("chatter_last", chatter)):
        st[key] = {"mean": v if st["n_completed"] else None, "lo": None, "hi": None}
    return st


def test_designed_overrides_give_the_design_of_the_cell_and_skip_the_calibration():
    base = avservo.preset("default")
    grid, var = compare.Grid.quick_grid(), compare.Variants()
    cell = compare.Cell(rate=30.0, latency=2.0, noise=0.5, scale_error=0.5, phi_error=0.0, a_hat_ratio=0.9,
                        drop_model="gilbert", drop_rate=0.2)
    cache: dict = {}
    ov = compare.designed_overrides(base, grid, cell, var, cache)
    pb = compare.prepared_base(base, grid)
    cc = avservo.with_overrides(pb, {**compare.cell_overrides(cell, grid.burst_length),
                                     **compare.controller_overrides(compare.PAPER, cell, base, var)})
    assert avservo.with_overrides(cc, ov) == avservo.design(cc)
    assert cc.vision.drop_model == "gilbert" and cc.vision.burst_length == grid.burst_length
    assert "calibration" not in ov and ov["compensation"]["predictor"] is True
    # a cell that differs only in the calibration shares the design (the designer does not read it)
    from dataclasses import replace
    assert compare.designed_overrides(base, grid, replace(cell, scale_error=0.0), var, cache) is ov


def test_drops_factor_levels_keys_and_spec():
    grid = compare.Grid()
    cells, fac = compare.layout(grid)
    drops = fac["drops"]
    assert drops[0][1] == grid.nominal and len(drops) == len(grid.drops)
    assert [c.key.endswith(f"drops={m}:{r:g}") for (m, r), c in drops[1:]] == [True] * (len(drops) - 1)
    assert compare.Grid().nominal.key == "rate=60,lat=0,noise=0.5,scale=0,phi=0,ahat=0.9"  # keys of the old cells
    assert compare.cell_overrides(grid.nominal)["vision"].keys() == {"rate", "latency", "noise_std"}
    assert compare.level_name("drops", ("gilbert", 0.2)) == "20 % dropped, in bursts (Gilbert)"
    assert compare.level_name("drops", ("bernoulli", 0.0)) == "no dropped frames"
    _, _, g2, _ = compare.parse_doc({"grid": {"drops": [["gilbert", 0.1]], "burst_length": 3.0}})
    assert g2.drops == (("gilbert", 0.1),) and g2.burst_length == 3.0
    for bad in ([["poisson", 0.1]], [["gilbert", 1.0]], [], [["gilbert", 0.1], ["gilbert", 0.1]]):
        with pytest.raises(ValueError, match="drops"):
            compare.parse_doc({"grid": {"drops": bad}})


def test_best_sentence_when_every_other_controller_failed():
    by = {"paper": _st(failed=20), "kelly": _st(failed=20), "paper_designed": _st(0.5, 0.45, 0.55)}
    s = compare.best_sentence(by)
    assert "the only controller that completed any run: every other controller failed in every run" in s
    assert "paper 20 of 20" in s and "Kelly 20 of 20" in s and "separates" not in s


def test_designed_targets_met_missed_and_alone():
    D = compare.DESIGNED
    cells = {
        "n": {"paper": _stm(1.5, 1.4, 1.6, peak=20, chatter=900), "kelly": _stm(0.9, 0.85, 0.95, peak=27, chatter=400),
              D: _stm(0.5, 0.45, 0.55, peak=14, chatter=250)},
        "a": {"paper": _stm(1.5, 1.4, 1.6), "kelly": _stm(0.9, 0.85, 0.95, peak=27, chatter=400),
              D: _stm(1.9, 1.8, 2.0, peak=14, chatter=500, failed=2)},
        "b": {"paper": _stm(failed=20), "kelly": _stm(failed=20), D: _stm(0.6, 0.5, 0.7, peak=14, chatter=200)},
    }
    an = {"controllers": ["paper", "kelly", D], "nominal": "n", "cells": {k: {"by_controller": v} for k, v in cells.items()},
          "factors": {"noise": {"levels": [{"value": 0.5, "cell": "n"}, {"value": 2.0, "cell": "a"},
                                           {"value": 3.0, "cell": "b"}]}}}
    t = compare.designed_targets(an)
    c = t["cells"]
    assert c["n"]["lowest"] and c["n"]["zero_fails"] and c["n"]["peak_tau_le_kelly"] and not c["n"]["limits"]
    assert not c["a"]["lowest"] and not c["a"]["zero_fails"] and c["a"]["chatter_last_le_kelly"] is False
    lim = " ".join(c["a"]["limits"])
    assert "2 of 20 runs failed (2 safe_stop)" in lim and "Kelly 0.9 px against 1.9 px" in lim
    assert "3.8 × its value at the nominal cell" in lim and "chatter 500 against Kelly's 400" in lim
    assert c["b"]["lowest"] and c["b"]["others_all_failed"] and c["b"]["peak_tau_le_kelly"] is None
    s = " ".join(t["sentences"])
    assert "**No failed run: missed** — in 2 of 3 cells; runs failed at noise 2 px (2 of 20)." in s
    assert "in 2 of 3 cells (target: 2); in 1 of them every other controller failed in every run (noise 3 px)" in s
    assert "**Nominal cell at most 0.7 px: met** — 0.5 px [0.45, 0.55]." in s
    assert "**Torque chatter (last window) no higher than Kelly's: missed** — in 1 of the 2 cells" in s
    assert compare.designed_targets({**an, "controllers": ["paper", "kelly"]}) is None


# ------------------------------------------- verdict rules on constructed runs tables (issue 23, items 2 and 3)

def _runs(rms, failed=None, seeds=None, **metrics):
    """A runs table of one controller in one cell: rms per seed (NaN where failed), the other metrics constant."""
    n = len(rms)
    failed = np.zeros(n, dtype=bool) if failed is None else np.asarray(failed, dtype=bool)
    cols = {"seed": np.arange(n) if seeds is None else np.asarray(seeds), "failed": failed,
            "fail_kind": np.array(["safe_stop" if f else None for f in failed], dtype=object),
            "wall_s": np.full(n, 0.01)}
    for m in compare.METRIC_NAMES:
        cols[m] = np.asarray(metrics.get(m, np.full(n, math.nan if m == "safe_stop_t" else 1.0)), dtype=float)
    cols["rms_e_c_last"] = np.where(failed, math.nan, np.asarray(rms, dtype=float))
    cols["safe_stop_t"] = np.where(failed, 0.2, math.nan)
    return cols


def test_a_cell_of_identical_runs_is_one_deterministic_run_compared_by_value():
    a = compare.cell_stats(_runs([1.0] * 20))
    b = compare.cell_stats(_runs([1.1] * 20))
    assert a["deterministic"] and b["deterministic"]
    assert not compare.cell_stats(_runs([1.0] * 19 + [1.0000001]))["deterministic"]
    o = compare.pair_outcome(a, b)
    assert o["outcome"] == "wins" and o["basis"] == "deterministic"
    s = compare.pair_sentence("paper", "kelly", a, b, o)
    assert "one deterministic run each" in s and "values compared" in s and "interval" not in s
    assert compare.pair_outcome(a, compare.cell_stats(_runs([1.0] * 20)))["outcome"] == "indistinguishable"


def test_too_few_completed_runs_compare_failure_rates_with_wilson_intervals():
    # issue 23 item 2: 0 of 20 against 1 of 20 completed; Wilson [0.839, 1] and [0.764, 0.991] overlap
    a = compare.cell_stats(_runs([1.0] * 20, failed=[True] * 20, seeds=range(20)))
    b = compare.cell_stats(_runs([2.0] + [1.0] * 19, failed=[False] + [True] * 19))
    o = compare.pair_outcome(a, b)
    assert o["outcome"] == "indistinguishable" and o["basis"] == "failures"
    s = compare.pair_sentence("paper", "broyden", a, b, o)
    assert f"fewer than {compare.MIN_COMPLETED} completed runs" in s and "[0.839, 1]" in s and "[0.764, 0.991]" in s
    assert "loses" not in s
    # 3 of 20 completed against 20 of 20: the failure rates separate, so paper loses on them, not on its errors
    a = compare.cell_stats(_runs([0.5] * 20, failed=[False] * 3 + [True] * 17, seeds=range(20)))
    b = compare.cell_stats(_runs(np.linspace(1, 2, 20)))
    o = compare.pair_outcome(a, b)
    assert o["outcome"] == "loses_failures" and o["ratio"] < 1
    assert "**paper loses** against Kelly" in compare.pair_sentence("paper", "kelly", a, b, o)


def _an(cells):
    """An analysis dict over named cells ({cell: {controller: runs}}), the first the nominal one."""
    keys = list(cells)
    ctrls = list(cells[keys[0]])
    return {"nominal": keys[0], "controllers": ctrls,
            "factors": {"scale_error": {"levels": [{"value": float(i), "cell": k} for i, k in enumerate(keys)]}},
            "cells": {k: {"by_controller": {c: compare.cell_stats(r) for c, r in v.items()}} for k, v in cells.items()}}


def test_cells_that_repeat_a_schemes_runs_are_counted_once_and_said_so():
    rng = np.random.default_rng(0)
    paper = _runs(1.0 + 0.01 * rng.standard_normal(20))
    cells = {"n": {"paper": paper, "kelly": _runs(2.0 + 0.01 * rng.standard_normal(20))}}
    for i in (1, 2, 3):   # the paper's runs unchanged (its law ignores the factor), Kelly's worse each time
        cells[f"c{i}"] = {"paper": {k: v.copy() for k, v in paper.items()},
                          "kelly": _runs(2.0 + i + 0.01 * rng.standard_normal(20))}
    an = _an(cells)
    dup = compare.duplicate_cells(an, "paper", "kelly")
    assert set(dup) == {"c1", "c2", "c3"} and all(d == {"who": ["paper"], "same_as": "n"} for d in dup.values())
    v = compare.verdict(an)
    s = next(x for x in v["summary"] if x["b"] == "kelly")
    assert s["counts"] == {"wins": 1}
    assert "**wins in 1 of 1 cells counted**" in s["sentence"]
    assert "Not counted: 3 cells" in s["sentence"] and "paper's runs are identical to those of the nominal cell" \
        in s["sentence"]
