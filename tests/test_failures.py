"""Failures found by trying avservo as a hostile user would (issue 8, item 7): each fixed in the
core or the binding, each shown here. Runs that must be interrupted run in a subprocess, which
gets a real SIGINT (a Ctrl-C)."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

import avservo


def _interrupted(script: str, after_s: float, budget_s: float = 10.0):
    """Run `script` in a fresh interpreter, send SIGINT once it printed 'go' plus `after_s`;
    returns (seconds from SIGINT to exit, stdout, stderr)."""
    p = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "go"
    time.sleep(after_s)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=budget_s)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"no exit within {budget_s} s of SIGINT; stderr: {err[-500:]}")
    return time.perf_counter() - t0, out, err


def test_ctrl_c_during_a_first_simulate_many_raises_keyboardinterrupt_without_panic_text():
    # was: a Rust panic "Failed to access NumPy array API capsule" and an internal error
    dt, out, err = _interrupted("""
        import avservo
        cfgs = [avservo.preset("default", {"solver": {"duration": 100.0}}) for _ in range(400)]
        print("go", flush=True)
        try:
            avservo.simulate_many(cfgs, workers=2)
        except KeyboardInterrupt:
            print("KeyboardInterrupt")
        """, after_s=0.5)
    assert "KeyboardInterrupt" in out, (out, err)
    assert "panick" not in err and "internal error" not in err and "capsule" not in err, err
    assert dt < 3.0, f"{dt:.2f} s from SIGINT to exit"


def test_ctrl_c_stops_a_run_that_hardly_advances():
    # was: arm.l1 = 1e300 with a huge step budget ignored Ctrl-C: interrupts were checked only
    # every 0.5 % of the run's duration, which such a run never reached. Here a 1e9 s run: 0.5 %
    # of it is about 10 minutes of wall time, so only the wall-clock check can stop it in time.
    dt, out, err = _interrupted("""
        import avservo
        cfg = avservo.preset("default", {"solver": {"duration": 1e9, "max_steps": 10**15, "output_dt": 1e4}})
        print("go", flush=True)
        try:
            avservo.simulate(cfg)
        except KeyboardInterrupt:
            print("KeyboardInterrupt")
        """, after_s=1.0)
    assert "KeyboardInterrupt" in out, (out, err)
    assert dt < 2.0, f"{dt:.2f} s from SIGINT to exit"


def test_a_nan_step_size_ends_the_run_instead_of_looping():
    # arm.l1 = 1e300: non-finite derivatives at the start gave a NaN step size that never
    # "collapsed" (NaN < h_min is false): an endless loop of rejected steps
    t0 = time.perf_counter()
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(avservo.preset("default", {"arm": {"l1": 1e300}, "solver": {"max_steps": 10**15}}))
    assert "step size collapsed" in str(ei.value)
    assert time.perf_counter() - t0 < 5.0


def test_a_grid_too_large_for_memory_is_refused_naming_the_field():
    # was: "memory allocation failed" and SIGABRT under a 2 GB address-space limit
    r = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        import resource, avservo
        resource.setrlimit(resource.RLIMIT_AS, (2 * 1024**3, 2 * 1024**3))
        try:
            avservo.simulate(avservo.preset("default", {"solver": {"duration": 1.0, "output_dt": 2e-7}}))
        except avservo.ConfigError as e:
            print("ConfigError:", e)
        """)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, (r.returncode, r.stderr[-500:])
    assert "ConfigError: solver.output_dt" in r.stdout and "bytes" in r.stdout, r.stdout


def test_a_finished_run_with_a_non_finite_signal_is_reported_as_stopped():
    # was: arm.I1 = 1e300 "completed" with V_r infinite at every sample
    with pytest.raises(avservo.DivergenceError) as ei:
        avservo.simulate(avservo.preset("default", {"arm": {"I1": 1e300}, "solver": {"duration": 0.2}}))
    assert "V_r" in str(ei.value) and "non-finite" in str(ei.value)
    assert len(ei.value.partial.t) > 0


def test_a_zero_singularity_tolerance_is_refused():
    # was: singular_tol = 0 with a start at q2 = 0 completed with |tau| up to 3e17 N m
    with pytest.raises(avservo.ConfigError, match="solver.singular_tol"):
        avservo.preset("default", {"solver": {"singular_tol": 0.0}})
