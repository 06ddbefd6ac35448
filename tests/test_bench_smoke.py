"""Smoke run of the benchmark harness (bench/run.py --quick): it runs, writes every section, the
three contenders simulate the same loop (same RHS count, same errors), the hybrid run completes,
and every Controller.step contender returns the torques of the hybrid run it replays. No speed is
asserted."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_OUT: dict = {}


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory) -> str:
    """The markdown of one `bench/run.py --quick` run, shared by the tests of this module."""
    out = tmp_path_factory.mktemp("bench") / "results.md"
    _OUT["path"] = out
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    return out.read_text()


def test_bench_quick_runs_and_contenders_agree(quick_results):
    text = quick_results
    for head in ("## Machine", "## Summary", "## 1. Paper run", "## 2. Work-precision",
                 "## 3. Batch throughput", "## 4. Rust-side numbers", "## 5. Hybrid",
                 "## 6. `avservo.Controller.step`"):
        assert head in text, head
    section1 = text.split("## 1. Paper run")[1].split("## 2.")[0]
    rows = {}
    for line in section1.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] in ("avservo", "scipy-ref", "python-control"):
            rows[cells[0]] = cells
    assert set(rows) == {"avservo", "scipy-ref", "python-control"}, rows
    # columns: contender, tol, wall, CPU, RHS evals, us/RHS, err q, err e_c, ...
    assert len({r[4] for r in rows.values()}) == 1, "contenders took different numbers of RHS evaluations"
    assert len({r[6] for r in rows.values()}) == 1 and len({r[7] for r in rows.values()}) == 1, \
        "contenders reached different accuracy"
    assert float(rows["avservo"][6]) < 1e-6 and re.fullmatch(r"\d+", rows["avservo"][4])


def _table(section: str) -> dict[str, list[str]]:
    rows = {}
    for line in section.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows[cells[0]] = cells
    return rows


def test_bench_quick_sampled_sections(quick_results):
    """Sections 5-6 of the quick run: the hybrid run completes; Controller.step through the
    binding gives exactly the torques the hybrid run recorded, and numba/numpy agree with them."""
    text = quick_results
    s5 = _table(text.split("## 5. Hybrid")[1].split("## 6.")[0])
    # columns: loop, wall, CPU, RHS evals, steps, ticks, exposures, completed, events, e_c
    assert s5["hybrid"][7] == "yes" and s5["continuous"][7] == "yes", s5
    assert int(s5["hybrid"][5]) > 0 and int(s5["hybrid"][3]) > int(s5["hybrid"][5]), s5
    assert "safe_stop" not in s5["hybrid"][8], s5
    s6 = _table(text.split("## 6. `avservo.Controller.step`")[1].split("Total benchmark time")[0])
    av = {k: v for k, v in s6.items() if k.startswith("avservo")}
    assert len(av) == 4, s6
    for name, cells in av.items():
        assert cells[-1] == "0 (bit-identical)", (name, cells)  # the same Rust object as simulate's
    others = {k: v for k, v in s6.items() if k.startswith(("numba @njit,", "numpy reference"))}
    assert any(k.startswith("numpy reference") for k in others), s6
    for name, cells in others.items():
        assert float(cells[-1].split()[0]) < 1e-8, (name, cells)


def test_bench_quick_work_precision_section(quick_results):
    """bench/work_precision.py's marked section (issue 12) is written by run.py --quick, with every
    avservo method and the contenders scripts/setup installs, the targets table and the figure."""
    text = quick_results
    assert "<!-- work_precision:start -->" in text and "<!-- work_precision:end -->" in text
    sec = text.split("<!-- work_precision:start -->")[1].split("<!-- work_precision:end -->")[0]
    for head in ("### Wall time to reach an achieved accuracy", "### Targets of issue 12",
                 "### RHS evaluations", "### Batch:"):
        assert head in sec, head
    rows = _table(sec.split("### Wall time to reach an achieved accuracy")[1].split("### Targets")[0])
    from avservo.config import Solver
    import typing
    for m in typing.get_args(Solver.model_fields["method"].annotation):
        assert f"avservo {m}" in rows, m
    for n in ("scipy LSODA, Python RHS", "scipy Radau, numba RHS", "python-control RK45"):
        assert n in rows, n
    assert "![work-precision](work_precision.png)" in sec
    for name in ("work_precision.png", "work_precision.svg"):   # beside --out, not in bench/
        assert (_OUT["path"].parent / name).stat().st_size > 1000, name
    assert "avservo simulate_many, workers=2" in sec


def test_work_precision_replot_draws_every_contender_of_the_committed_section(tmp_path):
    """`bench/work_precision.py --replot` redraws the figure from the committed section's scan points
    alone: one line per contender of that table, with its family."""
    sys.path.insert(0, str(ROOT / "bench"))
    import work_precision as W

    src = (ROOT / "bench" / "results.md").read_text()
    (tmp_path / "results.md").write_text(src)
    sec = src[src.index("<!-- work_precision:start -->"):src.index("<!-- work_precision:end -->")]
    names = {ln.split("|")[1].strip() for ln in sec[sec.index("Every scan point"):].splitlines()
             if ln.startswith("| ") and not ln.startswith("| contender")}
    captured = {}
    real = W.figure

    def spy(cs, pts, path, title):
        captured.update(cs=cs, pts=pts)
        return real(cs, pts, path, title)

    W.figure = spy
    try:
        written = W.replot(tmp_path / "results.md")
    finally:
        W.figure = real
    assert [p.name for p in written] == ["work_precision.png", "work_precision.svg"]
    assert all(p.stat().st_size > 10_000 for p in written)
    assert set(captured["cs"]) == names and len(names) >= 10
    assert {c.family for n, c in captured["cs"].items() if n.startswith("avservo")} == {"avservo"}
    assert all(len(captured["pts"][n]) >= 2 for n in names)
