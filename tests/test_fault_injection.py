"""Fault injection for the sweep store and the output directories (issue 19): kill -9 at seeded random moments
(in-process and on Dask), damaged parts of every kind, a full disk (a small tmpfs where the machine allows
mounting one, and an injected OSError(ENOSPC) at every write), concurrent writers.

The invariant, checked after every fault: the next command either completes with every run exactly once (the
table equal, bit for bit but the wall times, to a sweep that never failed), or refuses with one line that says
how to recover; and no result it was not asked to remove is gone (damaged parts are renamed *.bad, never
deleted; the user's files stay). AVSERVO_SOAK=1 runs more kills and more random moments (docs/security.md)."""
from __future__ import annotations

import errno
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from avservo import atomic
from avservo import sweep
from avservo.cli.main import main

SOAK = os.environ.get("AVSERVO_SOAK") == "1"
SEED = int(os.environ.get("AVSERVO_FAULT_SEED", "19"))

# 600 runs of 1 s: about 3 s of work on 2 cores
SPEC = """\
[base]
preset = "default"
set = { "solver.duration" = 1.0 }

[[axis]]
field = "camera.phi"
linspace = [-0.5, 1.0, 30]

[[axis]]
field = "initial.a_hat_ratio"
linspace = [0.8, 1.0, 20]

[sweep]
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau"]
"""
N_RUNS = 600

SMALL = SPEC.replace("linspace = [-0.5, 1.0, 30]", "linspace = [-0.5, 1.0, 3]").replace(
    "linspace = [0.8, 1.0, 20]", "values = [0.9, 1.0]")


def no_wall(tab: pa.Table) -> pa.Table:
    return tab.drop(["wall_s"])


@pytest.fixture(scope="module")
def ref(tmp_path_factory) -> tuple[Path, pa.Table]:
    d = tmp_path_factory.mktemp("ref")
    (d / "spec.toml").write_text(SPEC)
    return d / "spec.toml", sweep.sweep(d / "spec.toml", d / "ref", workers=2)


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> tuple[Path, Path, pa.Table]:
    """A finished 6-run sweep with --signals in 3 parts, and its table."""
    d = tmp_path_factory.mktemp("small")
    (d / "spec.toml").write_text(SMALL)
    assert main(["sweep", str(d / "spec.toml"), "--out", str(d / "done"), "--chunk-size", "2", "--signals", "e_c",
                 "--no-figures"]) == 0
    return d / "spec.toml", d / "done", pq.read_table(d / "done" / "results.parquet")


def start(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "avservo.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                            start_new_session=True)


def kill9(p: subprocess.Popen) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)   # the command and any worker process of its group
    except ProcessLookupError:
        pass
    p.communicate()


def every_run_once(out: Path, reference: pa.Table) -> None:
    tab = pq.read_table(out / "results.parquet")
    rid = tab.column("run_id").to_numpy()
    assert np.array_equal(rid, np.arange(reference.num_rows)), "each run exactly once, in order"
    assert no_wall(tab).equals(no_wall(reference))
    ids = np.concatenate([pq.read_table(f, columns=["run_id"]).column("run_id").to_numpy()
                          for f in (out / "parts").glob("part-*.parquet")])
    assert np.array_equal(np.sort(ids), np.arange(reference.num_rows)), "the parts hold each run once"


def one_line(se: str) -> str:
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in se, se[-3000:]
    return lines[0]


# ---------------------------------------------------------------- kill -9

@pytest.mark.parametrize("engine", [(), ("--dask", "local")], ids=["in-process", "dask"])
def test_kill_9_at_random_moments_then_resume(tmp_path, ref, engine):
    spec, reference = ref
    out = tmp_path / "out"
    rng = random.Random(SEED + len(engine))
    argv = ("sweep", str(spec), "--out", str(out), "--workers", "2", "--no-figures", "--chunk-size", "20")
    kills = 0
    for k in range(8 if SOAK else 2):
        p = start(*argv, *engine)
        t0 = time.monotonic()
        while not (out / "sweep.json").exists() and p.poll() is None and time.monotonic() - t0 < 90:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 2.0))              # a random moment: before, during or between part writes
        if p.poll() is not None:
            p.communicate()
            break                                      # finished first: nothing left to kill
        kill9(p)
        kills += 1
        if k == 0:
            (out / "mine.txt").write_text("a file of the user's")
    assert kills >= 1
    before = set(x.name for x in (out / "parts").glob("*.bad")) if (out / "parts").is_dir() else set()
    r = subprocess.run([sys.executable, "-m", "avservo.cli", *argv], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    every_run_once(out, reference)
    assert (out / "mine.txt").read_text() == "a file of the user's"
    assert before <= set(x.name for x in (out / "parts").glob("*.bad"))


# ---------------------------------------------------------------- damaged parts

def _page(part: Path, column: str) -> None:
    rg = pq.ParquetFile(part).metadata.row_group(0)
    j = [rg.column(i).path_in_schema for i in range(rg.num_columns)].index(column)
    off = rg.column(j).data_page_offset
    b = bytearray(part.read_bytes())
    b[off:off + 24] = b"\xff" * 24
    part.write_bytes(bytes(b))


def _rewrite(part: Path, fn) -> None:
    pq.write_table(fn(pq.read_table(part)), part)


DAMAGE = {
    "truncated": lambda p, _: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
    "zero bytes": lambda p, _: p.write_bytes(b""),
    "garbage": lambda p, _: p.write_bytes(os.urandom(2000)),
    "bad page (status)": lambda p, _: _page(p, "status"),
    "bad page (a metric)": lambda p, _: _page(p, "peak_tau"),
    "foreign run ids": lambda p, _: _rewrite(p, lambda t: t.set_column(0, "run_id", pa.array(
        np.asarray(t.column("run_id")) + 10_000, pa.int64()))),
    "a run id twice": lambda p, _: _rewrite(p, lambda t: t.set_column(0, "run_id", pa.array(
        [int(t.column("run_id")[0].as_py())] * t.num_rows, pa.int64()))),
    "missing column": lambda p, _: _rewrite(p, lambda t: t.drop(["status"])),
    "damaged signals part": lambda p, out: (out / "signals" / p.name).write_bytes(b"PAR1 not really"),
}


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_every_kind_of_damaged_part_is_set_aside_and_rerun(tmp_path, capsys, small, kind):
    spec, done, reference = small
    out = tmp_path / "out"
    shutil.copytree(done, out)
    part = sorted((out / "parts").glob("part-*.parquet"))[1]
    DAMAGE[kind](part, out)
    rc = main(["sweep", str(spec), "--out", str(out), "--signals", "e_c", "--no-figures"])
    so = capsys.readouterr().out
    assert rc == 0
    assert "set aside" in so and "4 of 6 runs already done" in so, so
    every_run_once(out, reference)
    assert (out / "parts" / (part.name + ".bad")).exists()           # kept for the user, not deleted
    for rid in range(6):                                              # every run's signals readable again
        assert len(sweep.load_signals(out, rid)["e_c_1"]) == 101


def test_a_part_of_another_sweep_is_refused_and_nothing_renamed(tmp_path, capsys, small):
    spec, done, _ = small
    out = tmp_path / "out"
    shutil.copytree(done, out)
    part = sorted((out / "parts").glob("part-*.parquet"))[0]
    tab = pq.read_table(part)
    meta = json.loads(tab.schema.metadata[b"avservo.sweep"])
    meta["fingerprint"] = "0" * 32
    pq.write_table(tab.replace_schema_metadata({b"avservo.sweep": json.dumps(meta)}), part)
    rc = main(["sweep", str(spec), "--out", str(out), "--signals", "e_c"])
    assert rc == 2 and "--force" in one_line(capsys.readouterr().err)
    assert sorted(x.name for x in (out / "parts").iterdir()) == sorted(x.name for x in (done / "parts").iterdir())


def test_an_unreadable_manifest_is_refused_with_the_way_out(tmp_path, capsys, small):
    spec, done, _ = small
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "sweep.json").write_text("{ half")
    rc = main(["sweep", str(spec), "--out", str(out)])
    assert rc == 2 and "--force" in one_line(capsys.readouterr().err)
    assert len(list((out / "parts").glob("part-*.parquet"))) == 3


# ---------------------------------------------------------------- a full disk

def _enospc_after(monkeypatch, n: int) -> None:
    """Every atomic write after the first n raises OSError(ENOSPC), as a full disk does."""
    real = atomic.write_with
    count = {"k": 0}

    def write_with(path, writer, suffix=""):
        count["k"] += 1
        if count["k"] > n:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, writer, suffix)
    monkeypatch.setattr(atomic, "write_with", write_with)


@pytest.mark.parametrize("n", [0, 2, 3, 5, 7, 9, 12])
def test_sweep_on_a_full_disk_then_resume(tmp_path, capsys, monkeypatch, small, n):
    spec, _, reference = small
    out = tmp_path / "out"
    _enospc_after(monkeypatch, n)
    rc = main(["sweep", str(spec), "--out", str(out), "--chunk-size", "2", "--workers", "1", "--signals", "e_c"])
    cap = capsys.readouterr()
    if rc != 0:
        line = one_line(cap.err)
        assert rc in (1, 2) and "No space left on device" in line and ("re-run" in line or "--force" in line), line
    monkeypatch.undo()
    rc = main(["sweep", str(spec), "--out", str(out), "--signals", "e_c", "--no-figures"])
    assert rc == 0, capsys.readouterr().err
    every_run_once(out, reference)


@pytest.mark.parametrize("n", [0, 1, 3, 6])
def test_simulate_on_a_full_disk_leaves_the_directory_as_it_was(tmp_path, capsys, monkeypatch, n):
    out = tmp_path / "out"
    argv = ["simulate", "--preset", "default", "--duration", "0.3", "--out", str(out), "--no-figures"]
    assert main(argv) == 0
    (out / "mine.txt").write_text("the user's")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    _enospc_after(monkeypatch, n)
    rc = main([*argv[:-1], "--duration", "0.4", "--force", "--no-figures"])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert rc == 2 and "No space left on device" in one_line(err)
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert not [x for x in tmp_path.iterdir() if "staging" in x.name]


def test_sweep_on_a_real_full_disk_tmpfs(tmp_path, small):
    """A 1 MB tmpfs filled by --signals all; remounted larger, the same command finishes (needs root and a
    kernel that lets this process mount; CI and this machine do)."""
    spec, _, reference = small
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True)
    # not a skip: like the other setup requirements, a machine that cannot mount here fails the setup
    assert r.returncode == 0, (f"mounting a 1 MB tmpfs failed ({r.stderr.strip()}): this test needs root and a kernel "
                               "that lets it mount (as CI runs scripts/test)")
    try:
        out = mnt / "out"
        argv = [sys.executable, "-m", "avservo.cli", "sweep", str(spec), "--out", str(out), "--signals", "all",
                "--chunk-size", "1", "--workers", "1", "--no-figures"]
        big = spec.parent / "big.toml"
        big.write_text(SMALL.replace('"solver.duration" = 1.0', '"solver.duration" = 30.0'))
        argv[4] = str(big)
        r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        assert r.returncode in (1, 2), r.stdout[-1000:]
        assert "warning: --signals may need more than" in r.stderr    # said up front
        err = "\n".join(ln for ln in r.stderr.splitlines() if "warning:" not in ln)
        assert "No space left on device" in one_line(err)
        subprocess.run(["mount", "-o", "remount,size=64m", str(mnt)], check=True)
        r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        tab = pq.read_table(out / "results.parquet")
        assert np.array_equal(tab.column("run_id").to_numpy(), np.arange(6))
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


# ---------------------------------------------------------------- concurrent writers

def test_two_sweeps_on_one_directory_at_once(tmp_path, ref):
    spec, reference = ref
    out = tmp_path / "out"
    argv = ("sweep", str(spec), "--out", str(out), "--workers", "1", "--no-figures")
    a, b = start(*argv), start(*argv)
    (sa, ea), (sb, eb) = a.communicate(timeout=240), b.communicate(timeout=240)
    codes = sorted((a.returncode, b.returncode))
    assert codes in ([0, 0], [0, 2]), (a.returncode, ea[-1500:], b.returncode, eb[-1500:])
    for rc, err in ((a.returncode, ea), (b.returncode, eb)):
        if rc == 2:
            assert "in use by another avservo sweep" in one_line(err) or "holds no sweep" in one_line(err)
    every_run_once(out, reference)


def test_two_simulates_forcing_one_directory_at_once(tmp_path):
    out = tmp_path / "out"
    argv = ("simulate", "--preset", "default", "--duration", "0.5", "--out", str(out), "--force", "--no-figures")
    ps = [start(*argv), start(*argv)]
    for p in ps:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err[-2000:]
    man = json.loads((out / "manifest.json").read_text())
    import hashlib
    for f in man["files"]:                              # a complete set: every file listed, as listed
        assert hashlib.sha256((out / f["path"]).read_bytes()).hexdigest() == f["sha256"]
    assert not [x for x in tmp_path.iterdir() if "staging" in x.name]
