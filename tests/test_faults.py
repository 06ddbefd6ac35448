"""Issue 19: the bad outcomes found by trying the package as an adversarial user would, one test each (items 2-14;
item 1, Ctrl-C on Dask, is in test_signals.py). Each fails on the code before the fix: a traceback, a panic, a
silently accepted bad file, a deleted outside file, or an hour of work. Commands whose failure mode was a hang or
unbounded memory run in a subprocess under a time and address-space limit."""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import avservo
from avservo import sweep
from avservo.cli.main import main
from avservo.controller import Controller

SPEC = """\
[base]
preset = "default"
set = { "solver.duration" = 1.0 }

[[axis]]
field = "camera.phi"
linspace = [-0.5, 1.0, 3]

[[axis]]
field = "control.gamma_1"
values = [1e-6, 3e-6]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau"]
"""


def write(d: Path, text: str, name: str = "spec.toml") -> Path:
    p = d / name
    p.write_text(text)
    return p


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def cli(*argv: str, timeout: float = 60, cwd: Path | None = None, mem_gb: float = 3.0) -> subprocess.CompletedProcess:
    """`avservo ARGV` in a subprocess with a time limit and an address-space limit (a command that builds an
    unbounded list fails there instead of taking the machine)."""
    def limit() -> None:
        lim = int(mem_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    env = dict(os.environ, PYTHONUNBUFFERED="1", RAYON_NUM_THREADS="2")
    return subprocess.run([sys.executable, "-m", "avservo.cli", *argv], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=env, preexec_fn=limit)


def one_line_error(r: subprocess.CompletedProcess, rc: int = 2) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == rc, (r.returncode, r.stderr[-3000:])
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-3000:]
    return lines[0]


def one_line_in_process(capsys, *argv: str, rc: int = 2) -> str:
    """`avservo ARGV` in this process (for inputs that cannot take the machine): exit status rc, one line."""
    got, _, err = run_cli(capsys, *argv)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert got == rc and len(lines) == 1, (got, err[-3000:])
    return lines[0]


def no_wall(tab: pa.Table) -> pa.Table:
    return tab.drop(["wall_s"])


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, pa.Table]:
    """A finished 6-run sweep in 3 parts (2 runs each), and its table."""
    d = tmp_path_factory.mktemp("finished")
    spec = write(d, SPEC)
    assert main(["sweep", str(spec), "--out", str(d / "ref"), "--chunk-size", "2", "--no-figures"]) == 0
    return spec, pq.read_table(d / "ref" / "results.parquet")


def copy_sweep(src: Path, dst: Path) -> Path:
    import shutil
    shutil.copytree(src, dst)
    return dst


# ---------------------------------------------------------------- item 2: Controller.step(out=...)

BAD_OUT = {
    "read-only": lambda: _readonly(),
    "frombuffer": lambda: np.frombuffer(bytes(16)),
    "float32": lambda: np.zeros(2, np.float32),
    "int64": lambda: np.zeros(2, np.int64),
    "shape (3,)": lambda: np.zeros(3),
    "shape (2, 1)": lambda: np.zeros((2, 1)),
    "non-contiguous": lambda: np.zeros(4)[::2],
    "a list": lambda: [0.0, 0.0],
    "a string": lambda: "out",
}


def _readonly() -> np.ndarray:
    o = np.zeros(2)
    o.flags.writeable = False
    return o


@pytest.mark.parametrize("label", list(BAD_OUT))
def test_step_bad_out_is_a_clear_error_and_changes_nothing(label):
    c = Controller(avservo.preset("default"))
    q = np.array([0.5, 1.2])
    with pytest.raises((ValueError, TypeError)) as ei:   # not pyo3's PanicException (a BaseException)
        c.step(0.01, q, np.zeros(2), out=BAD_OUT[label]())
    msg = str(ei.value)
    assert msg.startswith("out:") and "not an instance" not in msg, msg
    good = np.zeros(2)
    tau = c.step(0.01, q, np.zeros(2), out=good)        # the same t again: the bad call did not advance it
    assert tau is good and np.all(np.isfinite(good))


def test_step_bad_out_prints_no_panic(tmp_path):
    code = ("import numpy as np, avservo\nfrom avservo.controller import Controller\n"
            "c = Controller(avservo.preset('default'))\n"
            "try:\n    c.step(0.01, np.zeros(2), np.zeros(2), out=np.frombuffer(bytes(16)))\n"
            "except ValueError as e:\n    print('refused', e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "refused out:" in r.stdout, r.stderr
    assert "panicked" not in r.stderr and "PanicException" not in r.stderr


# ---------------------------------------------------------------- items 3, 4: damaged and inconsistent parts

def _corrupt_column(part: Path, column: str) -> None:
    """Overwrite the first page of one column chunk with garbage; the footer (and so the run_id column) is intact."""
    md = pq.ParquetFile(part).metadata
    rg = md.row_group(0)
    j = [rg.column(i).path_in_schema for i in range(rg.num_columns)].index(column)
    off = rg.column(j).data_page_offset
    data = bytearray(part.read_bytes())
    data[off:off + 24] = b"\xff" * 24
    part.write_bytes(bytes(data))
    pq.read_table(part, columns=["run_id"])          # still readable where the old resume looked


def test_part_with_a_damaged_data_page_is_set_aside(tmp_path, capsys, finished):
    spec, ref = finished
    out = copy_sweep(spec.parent / "ref", tmp_path / "out")
    part = sorted((out / "parts").glob("part-*.parquet"))[1]
    _corrupt_column(part, "status")
    rc, so, se = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert rc == 0, se
    assert "4 of 6 runs already done" in so and "set aside" in so
    assert no_wall(pq.read_table(out / "results.parquet")).equals(no_wall(ref))
    assert (out / "parts" / (part.name + ".bad")).exists()                # kept, not deleted


def _rewrite(part: Path, fn) -> None:
    tab = pq.read_table(part)
    pq.write_table(fn(tab), part)


def test_part_with_run_ids_outside_the_plan_is_set_aside(tmp_path, capsys, finished):
    spec, ref = finished
    out = copy_sweep(spec.parent / "ref", tmp_path / "out")
    part = sorted((out / "parts").glob("part-*.parquet"))[0]
    # the right fingerprint (schema metadata kept), run ids of another, larger plan
    _rewrite(part, lambda t: t.set_column(0, "run_id", pa.array(np.asarray(t.column("run_id")) + 100, pa.int64())))
    (out / "results.parquet").unlink()
    rc, so, se = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert rc == 0, se
    tab = pq.read_table(out / "results.parquet")
    assert tab.num_rows == 6 and sorted(tab.column("run_id").to_pylist()) == list(range(6))
    assert no_wall(tab).equals(no_wall(ref))
    assert "outside the plan" in so


def test_part_with_a_dropped_column_is_set_aside(tmp_path, capsys, finished):
    spec, ref = finished
    out = copy_sweep(spec.parent / "ref", tmp_path / "out")
    part = sorted((out / "parts").glob("part-*.parquet"))[2]
    _rewrite(part, lambda t: t.drop(["peak_tau"]))
    rc, so, se = run_cli(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert rc == 0, se
    assert "missing column 'peak_tau'" in so
    assert no_wall(pq.read_table(out / "results.parquet")).equals(no_wall(ref))


def test_results_file_that_is_a_directory_is_refused_in_one_line(tmp_path, capsys, finished):
    spec, _ = finished
    out = copy_sweep(spec.parent / "ref", tmp_path / "out")
    (out / "results.parquet").unlink()
    (out / "results.parquet").mkdir()
    (out / "results.parquet" / "mine.txt").write_text("keep me")
    msg = one_line_in_process(capsys, "sweep", str(spec), "--out", str(out), "--no-figures")
    assert "is not a regular file" in msg
    assert (out / "results.parquet" / "mine.txt").read_text() == "keep me"
    assert len(list((out / "parts").glob("part-*.parquet"))) == 3


# ---------------------------------------------------------------- items 5, 6, 7: sizes and seeds

def _axes(*lines: str) -> str:
    return '[base]\nset = { "solver.duration" = 1.0 }\n' + "".join(lines)


def test_huge_grid_is_refused_before_any_point_is_made(tmp_path):
    spec = write(tmp_path, _axes('[[axis]]\nfield = "camera.phi"\nlinspace = [-1, 1, 10000]\n',
                                 '[[axis]]\nfield = "control.gamma_1"\nlinspace = [1e-7, 1e-5, 10000]\n',
                                 '[[axis]]\nfield = "initial.a_hat_ratio"\nlinspace = [0.5, 1.0, 10000]\n'))
    t0 = time.perf_counter()
    with pytest.raises(sweep.SpecError, match="most runs of one sweep"):
        sweep.load_spec(spec)
    assert time.perf_counter() - t0 < 10
    msg = one_line_error(cli("sweep", str(spec), "--dry-run", timeout=60))
    assert "1,000,000,000,000 runs" in msg


def test_dry_run_of_a_million_points_is_quick(tmp_path):
    spec = write(tmp_path, _axes('[[axis]]\nfield = "camera.phi"\nlinspace = [-1, 1, 1000]\n',
                                 '[[axis]]\nfield = "initial.a_hat_ratio"\nlinspace = [0.5, 1.0, 1000]\n'))
    t0 = time.perf_counter()
    r = cli("sweep", str(spec), "--dry-run", timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "1000000 points x 1 seed = 1000000 runs" in r.stdout and "1000 of 1000000 points checked" in r.stdout
    assert time.perf_counter() - t0 < 45


DEEP = "a = " + "[" * 4000 + "]" * 4000 + "\n"

SIZE_SPECS = {
    "linspace 1e9": _axes('[[axis]]\nfield = "camera.phi"\nlinspace = [-1, 1, 1000000000]\n'),
    "num 2^63-1": _axes('[[axis]]\nfield = "camera.phi"\nlinspace = [-1, 1, 9223372036854775807]\n'),
    "lhs 1e12": _axes('[[axis]]\nfield = "camera.phi"\nrange = [-1, 1]\n[sweep]\ndesign = "lhs"\nsamples = 1000000000000\n'),
    "seeds 1e9": _axes('[[axis]]\nfield = "camera.phi"\nvalues = [0.1]\n[sweep]\nseeds = 1000000000\n'),
    "base config = 5": '[base]\nconfig = 5\n[[axis]]\nfield = "camera.phi"\nvalues = [0.1]\n',
    "deep TOML": DEEP,
}


@pytest.mark.parametrize("label", list(SIZE_SPECS))
def test_sizes_and_bad_types_in_a_spec_are_one_line(tmp_path, label):
    spec = write(tmp_path, SIZE_SPECS[label])
    one_line_error(cli("sweep", str(spec), "--out", str(tmp_path / "out"), timeout=60))
    assert not (tmp_path / "out").exists()


def test_compare_seeds_1e12_and_deep_toml_are_one_line(tmp_path, capsys):
    for i, text in enumerate(("[grid]\nseeds = 1000000000000\n", DEEP)):
        cfg = write(tmp_path, text, f"c{i}.toml")
        msg = one_line_in_process(capsys, "compare", "--config", str(cfg), "--out", str(tmp_path / f"o{i}"))
        assert "seeds" in msg or "nested" in msg


def test_simulate_deep_toml_is_one_line(tmp_path, capsys):
    cfg = write(tmp_path, DEEP, "deep.toml")
    assert "nested more than" in one_line_in_process(capsys, "simulate", str(cfg), "--out", str(tmp_path / "o"))


@pytest.mark.parametrize("where", ["seeds", "base", "axis"])
def test_seeds_at_or_above_2_63_are_refused_before_running(tmp_path, capsys, where):
    big = 2**63
    body = {"seeds": _axes('[[axis]]\nfield = "camera.phi"\nvalues = [0.1]\n', f"[sweep]\nseeds = [1, {big}]\n"),
            "base": f'[base]\nset = {{ "solver.duration" = 1.0, "sampling.seed" = {big} }}\n'
                    '[[axis]]\nfield = "camera.phi"\nvalues = [0.1]\n',
            "axis": _axes(f'[[axis]]\nfield = "sampling.seed"\nvalues = [3, {big}]\n')}[where]
    spec = write(tmp_path, body)
    msg = one_line_in_process(capsys, "sweep", str(spec), "--out", str(tmp_path / "out"))
    assert "2^63 - 1" in msg
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- item 8: --signals, estimated and bounded

def test_signals_are_estimated_up_front_and_chunks_capped(tmp_path, capsys, monkeypatch):
    spec = write(tmp_path, SPEC)
    rc, so, _ = run_cli(capsys, "sweep", str(spec), "--signals", "all", "--dry-run")
    assert rc == 0 and "--signals: about" in so and "per run" in so
    plan = sweep.make_plan(sweep.load_spec(spec), signals=["e_c"])
    est = sweep.plan.signal_estimate(plan, ["e_c"])
    # t and e_c (2 columns) at 101 samples of 8 bytes: the estimate is exact for this plan
    assert est.per_run_bytes == 3 * 101 * 8 and est.total_bytes == 6 * est.per_run_bytes
    monkeypatch.setattr("avservo.sweep.plan.SIGNAL_CHUNK_BYTES", 2 * est.per_run_bytes)
    store = sweep.Store(tmp_path / "out")
    store.lock()
    try:
        store.start(plan, signals=["e_c"], command="test")
        runner = sweep.ThreadRunner(1)
        st = sweep.execute(plan, store, runner, list(range(6)), signals=["e_c"], fixed_chunk=6)
        runner.close()
    finally:
        store.unlock()
    assert st.chunk_sizes == [2, 2, 2]
    assert len(sweep.load_signals(tmp_path / "out", 5)["e_c_1"]) == 101


def test_signals_larger_than_the_free_space_are_warned_of(tmp_path, capsys, monkeypatch):
    import shutil
    spec = write(tmp_path, SPEC)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    rc, _, err = run_cli(capsys, "sweep", str(spec), "--signals", "all", "--dry-run")
    assert rc == 0 and "warning: --signals may need more than the 1 kB free" in err, err


# ---------------------------------------------------------------- item 9: load_result

@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> tuple[Path, dict]:
    p = tmp_path_factory.mktemp("res") / "r.npz"
    avservo.simulate(avservo.preset("default", {"solver": {"duration": 0.3}})).save(p)
    with np.load(p) as z:
        return p, {k: z[k] for k in z.files}


def test_load_result_refuses_a_compression_bomb_unread(tmp_path, saved):
    _, arrays = saved
    p = tmp_path / "bomb.npz"
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            if k != "t":
                with zf.open(k + ".npy", "w") as f:
                    np.lib.format.write_array(f, v, allow_pickle=False)
        n = 25_000_000                                  # 200 MB of zeros in about 0.2 MB
        with zf.open("t.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array_header_2_0(f, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
            block = bytes(8 << 20)
            for _ in range(n * 8 // len(block)):
                f.write(block)
            f.write(bytes(n * 8 % len(block)))
    assert p.stat().st_size < 2e6
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="unpacks to"):
            avservo.load_result(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, peak


def _edited(tmp_path: Path, arrays: dict, **changes) -> Path:
    a = dict(arrays)
    a.update(changes)
    p = tmp_path / "edited.npz"
    np.savez(p, **a)
    return p


INCONSISTENT = {
    "q shorter than t": (lambda a: {"q": a["q"][:-3]}, "'q' has shape"),
    "NaN in t": (lambda a: {"t": np.where(np.arange(len(a["t"])) == 5, np.nan, a["t"])}, "non-finite"),
    "decreasing t": (lambda a: {"t": a["t"][::-1].copy()}, "strictly increasing"),
    "7-column q": (lambda a: {"q": np.zeros((len(a["t"]), 7))}, "'q' has shape"),
    "string signal": (lambda a: {"e_c": np.array([["x", "y"]] * len(a["t"]))}, "'e_c' has dtype"),
    "events of different lengths": (lambda a: {"events_t": np.zeros(3), "events_value": np.zeros(2),
                                               "events_kind": np.array(["a", "b", "c"])}, "one length"),
    "missing signal": (lambda a: {k: v for k, v in a.items() if k != "tau"} | {"__drop__": "tau"}, "'tau' is missing"),
    "bad meta": (lambda a: {"meta_json": np.array("[1, 2]")}, "meta_json"),
}


@pytest.mark.parametrize("label", list(INCONSISTENT))
def test_load_result_refuses_inconsistent_files_naming_the_array(tmp_path, saved, label):
    p0, arrays = saved
    change, needle = INCONSISTENT[label]
    ch = change(arrays)
    a = dict(arrays)
    if "__drop__" in ch:
        a.pop(ch["__drop__"])
    else:
        a.update(ch)
    p = tmp_path / "edited.npz"
    np.savez(p, **a)
    with pytest.raises(ValueError) as ei:
        avservo.load_result(p)
    assert needle in str(ei.value), str(ei.value)
    r = avservo.load_result(p0)                        # the file as saved still loads, bit for bit
    assert np.array_equal(r.t, arrays["t"]) and np.array_equal(r.q, arrays["q"])


# ---------------------------------------------------------------- items 10, 11: animate, arm.I1 = 1e300

@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("anim") / "run"
    assert main(["simulate", "--preset", "default", "--duration", "0.5", "--out", str(d), "--no-figures"]) == 0
    return d


@pytest.mark.parametrize("arm", ["arm = 3", "arm = { l1 = nan }", "arm = { l1 = inf }", "arm = { l2 = 1e308 }",
                                 "arm = { l1 = -1.0 }", "a = " + "[" * 3000 + "]" * 3000])
def test_animate_bad_config_is_exit_2_one_line(tmp_path, capsys, run_dir, arm):
    import shutil
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    (d / "config.toml").write_text(arm + "\n")
    rc, _, se = run_cli(capsys, "animate", str(d), "--out", str(tmp_path / "v.gif"))
    assert rc == 2 and len(se.strip().splitlines()) == 1, se
    assert not (tmp_path / "v.gif").exists()


def test_huge_inertia_is_reported_as_what_happened(tmp_path):
    cfg = write(tmp_path, "[arm]\nI1 = 1e300\n[solver]\nduration = 0.5\n", "c.toml")
    r = cli("simulate", str(cfg), "--out", str(tmp_path / "o"), "--no-figures")
    line = one_line_error(r, rc=1)
    assert "stopped early at t = 0 s" not in line and "reached t = 0.5 s of 0.5 s" in line, line
    assert "non-finite from t = 0 s" in line and "RuntimeWarning" not in r.stderr
    assert "did not complete" in (tmp_path / "o" / "report.md").read_text()


# ---------------------------------------------------------------- items 12, 13, 14: security

def test_local_dask_cluster_listens_on_loopback_only():
    import psutil
    runner = sweep.DaskRunner.local(1)
    try:
        me = psutil.Process()
        procs = [me, *me.children(recursive=True)]
        listening = [c.laddr for p in procs for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
        assert listening, "the cluster listens somewhere"
        assert all(a.ip in ("127.0.0.1", "::1") for a in listening), listening
    finally:
        runner.close()


def test_force_does_not_follow_a_symlink_out_of_the_directory(tmp_path, capsys):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.txt").write_text("not yours")
    d = tmp_path / "DIR"
    d.mkdir()
    (d / "link").symlink_to(outside, target_is_directory=True)
    (d / "manifest.json").write_text(json.dumps({"generator": "avservo", "version": "0", "command": "x",
                                                 "files": [{"path": "link/x.txt", "bytes": 9, "sha256": ""}]}))
    msg = one_line_in_process(capsys, "simulate", "--preset", "default", "--duration", "0.2", "--out", str(d), "--force",
                              "--no-figures")
    assert (outside / "x.txt").read_text() == "not yours"
    assert "leads outside" in msg


def test_base_config_outside_the_working_directory_is_recorded_and_said(tmp_path, capsys, monkeypatch):
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "base.toml").write_text("[solver]\nduration = 1.0\n")
    work = tmp_path / "work"
    work.mkdir()
    write(work, '[base]\nconfig = "../shared/base.toml"\n[[axis]]\nfield = "camera.phi"\nvalues = [0.1, 0.2]\n')
    monkeypatch.chdir(work)
    rc, so, se = run_cli(capsys, "sweep", "spec.toml", "--out", "out", "--no-figures")
    assert rc == 0, se
    where = str((tmp_path / "shared" / "base.toml").resolve())
    assert "outside the working directory" in so and where in so
    man = json.loads((work / "out" / "sweep.json").read_text())
    import hashlib
    assert man["base_file"] == {"path": where, "outside_working_directory": True,
                                "sha256": hashlib.sha256((tmp_path / "shared" / "base.toml").read_bytes()).hexdigest()}
