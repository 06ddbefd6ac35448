"""Ctrl-C as a terminal sends it (issue 19): SIGINT to the whole process group of the command (started in a
session of its own, then ``os.killpg``), for every long-running command, in-process and on Dask. Each must exit
130 within seconds with one line on stderr and no traceback (of its own or of a Dask worker), keep what it
finished (a sweep resumes to every run exactly once) and leave no staging directory behind."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pyarrow.parquet as pq
import pytest

# 600 runs of 1 s: a few seconds of work on 2 cores, long enough to be interrupted mid-sweep
SPEC = """\
[base]
preset = "default"
set = { "solver.duration" = 1.0 }

[[axis]]
field = "camera.phi"
linspace = [-0.5, 1.0, 40]

[[axis]]
field = "initial.a_hat_ratio"
linspace = [0.8, 1.0, 15]

[sweep]
metrics = ["rms_e_c_last", "peak_tau"]
"""


def start(tmp_path: Path, *argv: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "avservo.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env, start_new_session=True)


def wait_for(p: subprocess.Popen, cond: Callable[[], bool], timeout: float = 90.0) -> None:
    t0 = time.monotonic()
    while not cond():
        if p.poll() is not None:
            raise AssertionError(f"the command ended first: {p.communicate()}")
        if time.monotonic() - t0 > timeout:
            os.killpg(p.pid, signal.SIGKILL)
            raise AssertionError("timeout waiting for the command to start its work")
        time.sleep(0.02)


def ctrl_c(p: subprocess.Popen, within: float = 30.0) -> tuple[str, str, float]:
    """SIGINT to the process group; (stdout, stderr, seconds to exit). A command still running after
    ``within`` seconds is killed and the test fails (the hang of issue 19, item 1)."""
    t0 = time.monotonic()
    os.killpg(p.pid, signal.SIGINT)
    try:
        so, se = p.communicate(timeout=within)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        so, se = p.communicate()
        raise AssertionError(f"still running {within:g} s after one Ctrl-C: {se[-2000:]}")
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)  # any worker left in the group
        except ProcessLookupError:
            pass
    return so, se, time.monotonic() - t0


def one_line_130(p: subprocess.Popen, se: str) -> str:
    lines = [ln for ln in se.splitlines() if ln.strip() and ": warning: " not in ln]  # the plan's own warnings
    assert p.returncode == 130, (p.returncode, se[-2000:])
    assert len(lines) == 1, se[-3000:]
    assert "Traceback" not in se and "KeyboardInterrupt" not in se, se[-3000:]
    return lines[0]


def staged(out: Path) -> bool:
    return any(x.name.startswith(f".{out.name}.avservo-staging-") for x in out.parent.iterdir())


@pytest.mark.parametrize("argv", [("simulate", "--preset", "default", "--duration", "2000", "--no-figures"),
                                  ("reproduce",)], ids=["simulate", "reproduce"])
def test_simulate_and_reproduce(tmp_path, argv):
    out = tmp_path / "out"
    p = start(tmp_path, *argv, "--out", str(out))
    wait_for(p, lambda: staged(out))
    time.sleep(1.0)                                    # into the run itself
    _, se, _ = ctrl_c(p)
    assert one_line_130(p, se).endswith("interrupted")
    assert not out.exists() and not staged(out)        # nothing half-made


def _parts(d: Path) -> int:
    return len(list(d.glob("part-*.parquet"))) if d.is_dir() else 0


@pytest.mark.parametrize("engine", [(), ("--dask", "local")], ids=["in-process", "dask"])
def test_sweep_stops_and_resumes_to_every_run_once(tmp_path, engine):
    (tmp_path / "spec.toml").write_text(SPEC)
    out = tmp_path / "out"
    argv = ("sweep", "spec.toml", "--out", str(out), "--workers", "2", "--no-figures", *engine)
    p = start(tmp_path, *argv)
    wait_for(p, lambda: _parts(out / "parts") >= 3)
    _, se, took = ctrl_c(p)
    line = one_line_130(p, se)
    assert "interrupted:" in line and "re-run the same command" in line, line
    assert took < 20, took
    assert not (out / "results.parquet").exists()
    p = start(tmp_path, *argv[:6])                     # resumed to the end, in-process (the same numbers)
    so, se = p.communicate(timeout=240)
    assert p.returncode == 0, se[-2000:]
    assert "runs already done" in so
    rid = pq.read_table(out / "results.parquet").column("run_id").to_numpy()
    assert np.array_equal(np.sort(rid), np.arange(600))


def test_compare(tmp_path):
    (tmp_path / "cmp.toml").write_text("[grid]\nduration = 5.0\nseeds = 2\n")
    out = tmp_path / "out"
    p = start(tmp_path, "compare", "--quick", "--config", "cmp.toml", "--out", str(out), "--workers", "2")
    wait_for(p, lambda: _parts(out / "store" / "parts") >= 2)
    _, se, _ = ctrl_c(p)
    line = one_line_130(p, se)
    assert "interrupted:" in line and "re-run the same command" in line, line
