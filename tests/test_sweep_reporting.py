"""Sweeps that say what they did (issue 20, item 5): a warning when seeds change nothing, the converged
column beside status with thresholds the spec sets, and the stop reasons of the summary with their numbers."""
from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import avservo
from avservo import sweep
from avservo.cli.main import main


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


SAMPLED = '[base]\nset = { "solver.duration" = 0.3, "sampling.mode" = "sampled"%s }\n' \
          '[[axis]]\nfield = "camera.phi"\nvalues = [0.9, 1.0]\n[sweep]\nseeds = 2\n'


def test_random_sources_name_what_the_seed_drives() -> None:
    base = avservo.preset("default", {"sampling.mode": "sampled"})
    assert avservo.config.random_sources(base) == ()
    assert avservo.config.random_sources(avservo.preset("default", {"vision.noise_std": 0.5})) == ()  # continuous
    cfg = avservo.with_overrides(base, {"vision.noise_std": 0.5, "vision.drop_rate": 0.1})
    assert avservo.config.random_sources(cfg) == ("vision.noise_std", "vision.drop_rate")
    assert avservo.config.random_sources(avservo.with_overrides(base, {"vision.outlier_rate": 0.1,
                                                                        "vision.outlier_std": 0.0})) == ()
    # the premise of the warning: without a random source two seeds give the same run, bit for bit; with one, not
    a, b = (avservo.simulate(avservo.with_overrides(base, {"solver.duration": 0.3, "sampling.seed": s})) for s in (0, 1))
    assert np.array_equal(a.e_c, b.e_c, equal_nan=True)
    noisy = avservo.with_overrides(base, {"solver.duration": 0.3, "vision.noise_std": 0.5})
    a, b = (avservo.simulate(avservo.with_overrides(noisy, {"sampling.seed": s})) for s in (0, 1))
    assert not np.array_equal(a.e_c, b.e_c, equal_nan=True)


def test_seeds_without_a_random_source_warn(tmp_path: Path) -> None:
    spec = sweep.load_spec(write(tmp_path, SAMPLED % ""))
    with pytest.warns(sweep.SweepWarning, match=r"seeds = 2, but 2 of 2 points have no random source"):
        plan = sweep.make_plan(spec)
    assert len(plan.notes) == 1 and "identical copies" in plan.notes[0]
    # a random source: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", sweep.SweepWarning)
        plan = sweep.make_plan(sweep.load_spec(write(tmp_path, SAMPLED % ', "vision.noise_std" = 0.2')))
    assert plan.notes == []
    # one seed: nothing to warn about
    with warnings.catch_warnings():
        warnings.simplefilter("error", sweep.SweepWarning)
        sweep.make_plan(sweep.load_spec(write(tmp_path, (SAMPLED % "").replace("seeds = 2", "seeds = 1"))))


def test_cli_prints_the_seed_warning_and_keeps_it_in_the_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write(tmp_path, SAMPLED % "")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--no-figures", "--workers", "1"]) == 0
    cap = capsys.readouterr()
    assert "warning: [sweep] seeds = 2, but 2 of 2 points have no random source" in cap.err
    assert "no random source" in (out / "summary.md").read_text()


CONV = """[base]\nset = { "solver.duration" = 2.0 }
[[axis]]\nname = "gamma"\nfield = ["control.gamma_1", "control.gamma_2"]\nvalues = [3e-6, 1e-3]
[sweep]\nmetrics = ["rms_e_c_last", "peak_tau"]\nwindow = 1.0\n%s"""


def test_converged_column_by_the_default_thresholds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, CONV % "")), "--out", str(out), "--no-figures", "--workers", "1"]) == 0
    capsys.readouterr()
    tab = pq.read_table(out / "results.parquet")
    names = tab.column_names
    assert names[names.index("status") + 1] == "converged"  # beside status
    rows = tab.to_pylist()
    for r in rows:
        expect = (r["status"] == "ok" and r["rms_e_c_last"] is not None and r["rms_e_c_last"] <= 2.0
                  and r["peak_tau"] <= 1000.0)
        assert r["converged"] is expect, r
    # the two points differ: the preset's gamma converges; gamma = 1e-3 does not (it diverges or rings)
    by = {r["gamma"]: r for r in rows}
    assert by[3e-6]["converged"] is True and by[1e-3]["converged"] is False
    summ = json.loads((out / "summary.json").read_text())
    assert summ["n_converged"] == 1
    md = (out / "summary.md").read_text()
    assert "| converged | 1 of 2 (status ok, rms_e_c_last <= 2 px, peak_tau <= 1000 N m) |" in md


def test_converged_thresholds_from_the_spec(tmp_path: Path) -> None:
    spec = sweep.load_spec(write(tmp_path, CONV % "converged = { rms_e_c_last = 1e-9, peak_tau = inf }\n"))
    assert spec.converged == {"rms_e_c_last": 1e-9}
    tab = sweep.sweep(spec, tmp_path / "out", workers=1)
    assert tab.column("converged").to_pylist() == [False, False]  # no run reaches 1e-9 px
    spec2 = sweep.load_spec(write(tmp_path, CONV % "converged = { settle_1px = 5.0 }\n", "b.toml"))
    assert spec2.converged == {"rms_e_c_last": 2.0, "peak_tau": 1000.0, "settle_1px": 5.0}
    assert sweep.make_plan(spec).fingerprint != sweep.make_plan(spec2).fingerprint
    for bad, needle in (("converged = { rms = 1.0 }", "unknown metric 'rms'"),
                        ("converged = { peak_tau = \"big\" }", "expected a number"),
                        ("converged = 3", "expected a table")):
        with pytest.raises(sweep.SpecError, match=needle):
            sweep.load_spec(write(tmp_path, CONV % (bad + "\n"), "c.toml"))


def test_converged_rule() -> None:
    thr = sweep.CONVERGED_DEFAULTS
    assert sweep.converged("ok", {"rms_e_c_last": 0.3, "peak_tau": 65.0}, thr)
    assert not sweep.converged("ok", {"rms_e_c_last": 486.0, "peak_tau": 32796.0}, thr)  # the run
    assert not sweep.converged("ok", {"rms_e_c_last": 0.3, "peak_tau": 2000.0}, thr)
    assert not sweep.converged("ok", {"rms_e_c_last": math.nan, "peak_tau": 1.0}, thr)
    assert not sweep.converged("diverged", {"rms_e_c_last": 0.3, "peak_tau": 65.0}, thr)


def test_stop_reasons_keep_their_numbers() -> None:
    reasons = ["arm Jacobian near singular (|sin q2| = 9.990e-4, assumption A2)",
               "arm Jacobian near singular (|sin q2| = 9.995e-4, assumption A2)",
               "arm Jacobian near singular (|sin q2| = 9.991e-4, assumption A2)",
               "step budget of 2000000 steps exhausted", "step budget of 2000000 steps exhausted", None]
    g = sweep.group_reasons(reasons)
    assert g == {"arm Jacobian near singular (|sin q2| = 9.990e-4..9.995e-4, assumption A2)": 3,
                 "step budget of 2000000 steps exhausted": 2}
    assert not any("#" in k for k in g)


def test_summary_of_a_singular_sweep_names_q2_and_A2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The bug: the summary printed 'arm Jacobian near singular (|sin q#| = #, assumption A#)'."""
    text = """[base]\nset = { "solver.duration" = 2.0, "solver.singular_tol" = 0.99 }
[[axis]]\nfield = "camera.phi"\nvalues = [0.9, 1.0]\n"""
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out), "--no-figures", "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    md = (out / "summary.md").read_text()
    assert "#" not in md.split("| quantity | value |")[1].split("Table:")[0]
    line = [ln for ln in md.splitlines() if "stop reason" in ln]
    assert line and "\\|sin q2\\| = " in line[0] and "assumption A2" in line[0], md  # pipes escaped in the table
    assert "|sin q2| = " in printed
    assert "q#" not in printed and "A#" not in printed
