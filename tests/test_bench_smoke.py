"""Smoke run of the benchmark harness (bench/run.py --quick): it runs, writes every section, and
the three contenders simulate the same loop (same RHS count, same errors). No speed is asserted."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_quick_runs_and_contenders_agree(tmp_path):
    out = tmp_path / "results.md"
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--out", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    text = out.read_text()
    for head in ("## Machine", "## Summary", "## 1. Paper run", "## 2. Work-precision",
                 "## 3. Batch throughput", "## 4. Rust-side numbers"):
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
