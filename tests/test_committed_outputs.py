"""The committed outputs (docs/reproduction-output, docs/compare-output) hold the data they cite, and their
headline numbers recompute from those data files with plain numpy / pyarrow, apart from the report code
(docs/how-reports-reason.md, section 5)."""
from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = ("docs/reproduction-output", "docs/compare-output")
# a backticked token that names a file of an output: a relative path with one of these extensions, or a dir/
FILE_TOKEN = re.compile(r"`([A-Za-z0-9_.\-/]+?(?:\.(?:npz|csv|csv\.gz|parquet|json|toml|png|svg|gif|md|html|mp4)|/))`")


def _tracked() -> set[str]:
    """The files of the repository: git's index, or (outside a git checkout) the files on disk."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", *OUTPUTS], cwd=ROOT, capture_output=True, check=True).stdout
        return set(out.decode().split("\0")) - {""}
    except (OSError, subprocess.CalledProcessError):
        return {p.relative_to(ROOT).as_posix() for d in OUTPUTS for p in (ROOT / d).rglob("*") if p.is_file()}


def _cited(md: str) -> set[str]:
    """Every file name a report writes in backticks (commands, with spaces, are not matched)."""
    return set(FILE_TOKEN.findall(md))


def _exists(tracked: set[str], base: str, name: str) -> bool:
    if name.startswith("docs/"):
        return name in tracked
    rel = f"{base}/{name}"
    if name.endswith("/"):
        return any(t.startswith(rel) for t in tracked)
    if "NAME" in name:   # a pattern such as maps/NAME/results.parquet: at least one file of it
        pat = re.compile(re.escape(rel).replace("NAME", "[^/]+") + "$")
        return any(pat.match(t) for t in tracked)
    return rel in tracked


@pytest.mark.parametrize("base", OUTPUTS)
def test_every_file_a_committed_report_or_manifest_names_is_committed(base):
    tracked = _tracked()
    md = (ROOT / base / "report.md").read_text(encoding="utf-8")
    names = _cited(md)
    man = ROOT / base / "manifest.json"
    if man.is_file():
        names |= {f["path"] for f in json.loads(man.read_text())["files"]}
    assert names, "no file named"
    missing = sorted(n for n in names if not _exists(tracked, base, n))
    assert not missing, f"{base}: named but not committed: {missing}"


def test_the_file_check_sees_a_missing_file():
    tracked = {"docs/x/report.md", "docs/x/maps/a/results.parquet"}
    assert _cited("see `signals.npz` and `maps/NAME/results.parquet`, run `avservo x --out DIR`") == {
        "signals.npz", "maps/NAME/results.parquet"}
    assert not _exists(tracked, "docs/x", "signals.npz")
    assert _exists(tracked, "docs/x", "maps/NAME/results.parquet") and _exists(tracked, "docs/x", "maps/")


def _g(x: float) -> str:
    """A number as the reports print it (3 significant digits)."""
    return f"{x:.3g}"


def _row(md: str, first: str) -> list[str]:
    """The cells of the first markdown table row whose first cell is ``first``."""
    for ln in md.splitlines():
        if ln.startswith("| "):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", ln)[1:-1]]
            if cells and cells[0] == first:
                return cells
    raise AssertionError(f"no row {first!r}")


# ------------------------------------------------------------------ reproduction

REP = ROOT / "docs/reproduction-output"


def test_reproduction_headline_numbers_recompute_from_signals_npz():
    md = (REP / "report.md").read_text(encoding="utf-8")
    z = np.load(REP / "signals.npz")
    t = z["t"]
    e = np.sqrt(np.sum(z["e_c"] ** 2, axis=1))
    last = t >= t[-1] - 10.0
    assert _row(md, "rms \\|e_c\\|, last 10 s")[1] == f"{_g(np.sqrt(np.mean(e[last] ** 2)))} px"
    assert _row(md, "max \\|e_c\\| (whole run)")[1] == f"{_g(e.max())} px"
    assert _row(md, "final \\|e_c\\|")[1] == f"{_g(e[-1])} px"
    above = np.nonzero(e >= 1.0)[0]
    assert _row(md, "time after which \\|e_c\\| stays < 1 px")[1] == f"{_g(t[above[-1] + 1])} s"
    V = z["V_r"]
    assert _row(md, "V_r range [min, max]; initial → final")[1] == (
        f"[{_g(V.min())}, {_g(V.max())}]; {_g(V[0])} → {_g(V[-1])}")
    tau = np.abs(z["tau"]).max(axis=0)
    assert _row(md, "peak \\|τ₁\\|, \\|τ₂\\| on the output grid")[1] == f"{_g(tau[0])}, {_g(tau[1])} N m"


def test_the_gzip_csv_holds_the_same_signals():
    import gzip
    with gzip.open(REP / "signals.csv.gz", "rt", encoding="utf-8") as fh:
        head = fh.readline().strip().split(",")
        data = np.loadtxt(fh, delimiter=",", ndmin=2)
    z = np.load(REP / "signals.npz")
    col = {n: data[:, i] for i, n in enumerate(head)}
    assert np.array_equal(col["t"], z["t"]) and np.array_equal(col["e_c_2"], z["e_c"][:, 1])


def test_robustness_map_counts_recompute_from_the_committed_tables():
    md = (REP / "report.md").read_text(encoding="utf-8")
    tab = pq.read_table(REP / "maps" / "phi_scale" / "results.parquet").to_pydict()
    status = np.array(tab["status"], dtype=object)
    rms = np.array([np.nan if v is None else v for v in tab["rms_e_c_last"]], dtype=float)
    ok = status == "ok"
    n_track = int(np.sum(ok & (rms < 1.0)))
    assert f"{int(ok.sum())} of {status.size} runs completed and {n_track} track" in md


# ------------------------------------------------------------------ comparison

CMP = ROOT / "docs/compare-output"
T_975_19 = 2.093024054408263   # t quantile (0.975, 19 degrees of freedom)


def _runs() -> dict[str, np.ndarray]:
    tab = pq.read_table(CMP / "runs.parquet").to_pydict()
    return {k: np.array([np.nan if v is None and not isinstance(tab[k][0], str) else v for v in vals],
                        dtype=object if any(isinstance(v, str) for v in vals) else float)
            for k, vals in tab.items()}


NOMINAL = {"rate": 60.0, "latency": 0.0, "noise": 0.5, "scale_error": 0.0, "phi_error": 0.0, "a_hat_ratio": 0.9,
           "drop_rate": 0.0}


def _cell(r: dict[str, np.ndarray], **levels: float) -> np.ndarray:
    """The rows of one cell: the nominal levels, with ``levels`` changed."""
    m = np.ones(r["rate"].size, dtype=bool)
    for k, v in {**NOMINAL, **levels}.items():
        m &= r[k] == v
    return m


def _nominal_mask(r: dict[str, np.ndarray]) -> np.ndarray:
    return _cell(r)


def test_compare_summary_numbers_recompute_from_runs_parquet():
    md = (CMP / "report.md").read_text(encoding="utf-8")
    r = _runs()
    ctrl = r["controller"]
    failed = r["failed"].astype(bool)
    nom = _nominal_mask(r)
    for name, label in (("paper", "paper"), ("kelly", "Kelly"), ("ibvs", "IBVS")):
        m = nom & (ctrl == name) & ~failed
        x = r["rms_e_c_last"][m].astype(float)
        assert x.size == 20
        mean, h = x.mean(), T_975_19 * x.std(ddof=1) / np.sqrt(x.size)
        row = _row(md, label)
        assert row[1] == f"{_g(mean)} [{_g(mean - h)}, {_g(mean + h)}]", label
        allm = ctrl == name
        assert row[3] == f"{int(failed[allm].sum())}/{int(allm.sum())}", label


def test_compare_noise_free_cell_is_one_deterministic_run_and_said_so():
    md = (CMP / "report.md").read_text(encoding="utf-8")
    r = _runs()
    z = _cell(r, noise=0.0)
    for name in ("paper", "kelly"):
        x = r["rms_e_c_last"][z & (r["controller"] == name)].astype(float)
        assert x.size == 20 and np.all(x == x[0])
    assert "noise 0 px (one deterministic run each)" in md


def test_compare_calibration_cells_repeat_the_papers_nominal_runs_and_are_not_counted():
    md = (CMP / "report.md").read_text(encoding="utf-8")
    r = _runs()
    nom = _nominal_mask(r) & (r["controller"] == "paper")
    a = r["rms_e_c_last"][nom].astype(float)[np.argsort(r["seed"][nom])]
    for s in np.unique(r["scale_error"]):
        m = _cell(r, scale_error=float(s)) & (r["controller"] == "paper")
        assert np.array_equal(r["rms_e_c_last"][m].astype(float)[np.argsort(r["seed"][m])], a)
    sent = next(ln for ln in md.splitlines() if ln.startswith("- paper against Kelly:"))
    assert "Not counted:" in sent and "paper's runs are identical to those of the nominal cell" in sent
