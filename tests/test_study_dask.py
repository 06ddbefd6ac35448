"""`avservo sweep` on Dask: a LocalCluster with 2 worker processes (one thread each) gives results bit-identical
to the in-process path, through --scheduler and through --dask local; a part per finished chunk, as in-process."""
from __future__ import annotations

import logging

import numpy as np
import pyarrow.parquet as pq
import pytest
from dask.distributed import Client, LocalCluster

from avservo import sweep
from avservo.cli.main import main

# sampled loop with noise and 2 seeds per point, a run that exhausts its step budget (gamma = 10) and a point
# kept as a config error (phi = 1.6): every status and every source of randomness
SPEC = """\
[base]
preset = "default"

[base.set]
"solver.duration" = 1.0
"solver.max_steps" = 3000
sampling.mode = "sampled"
vision = { noise_std = 0.3, drop_rate = 0.05 }

[[axis]]
name = "gamma"
field = ["control.gamma_1", "control.gamma_2"]
values = [1e-6, 3e-6, 10.0]

[[axis]]
field = "camera.phi"
values = [0.6, 1.0, 1.6]

[[axis]]
field = "initial.a_hat_ratio"
linspace = [0.8, 1.0, 12]

[sweep]
seeds = 2
invalid = "record"
metrics = ["rms_e_c_last", "peak_e_c", "peak_tau", "settle_1px", "rel_err_theta_2", "t_end"]
"""


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as lc:
        yield lc


@pytest.fixture(scope="module")
def spec_and_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("daskref")
    spec = d / "spec.toml"
    spec.write_text(SPEC)
    rc = main(["sweep", str(spec), "--out", str(d / "ref"), "--no-figures", "--signals", "e_c"])
    assert rc == 0
    return spec, d / "ref", pq.read_table(d / "ref" / "results.parquet")


def _same(a, b):
    return a.drop(["wall_s"]).equals(b.drop(["wall_s"]))


def test_scheduler_bit_identical_to_in_process(tmp_path, cluster, spec_and_reference, capsys):
    spec, ref_dir, ref = spec_and_reference
    st = set(ref.column("status").to_pylist())
    assert st == {"ok", "diverged", "config_error"} and ref.num_rows == 216
    out = tmp_path / "dask"
    rc = main(["sweep", str(spec), "--out", str(out), "--no-figures", "--signals", "e_c", "--chunk-size", "7",
               "--scheduler", cluster.scheduler_address])
    so = capsys.readouterr().out
    assert rc == 0 and "dask scheduler" in so
    tab = pq.read_table(out / "results.parquet")
    assert _same(tab, ref)
    # the metrics are bit for bit the same, not merely close
    for m in ("rms_e_c_last", "peak_e_c", "rel_err_theta_2"):
        a, b = tab.column(m).to_numpy(zero_copy_only=False), ref.column(m).to_numpy(zero_copy_only=False)
        assert np.array_equal(a, b, equal_nan=True)
    # one part for the 72 recorded config errors, then one per chunk of at most 7 runs
    n_parts = len(list((out / "parts").glob("part-*.parquet")))
    assert n_parts == 1 + -(-144 // 7)
    ok = tab.filter(tab.column("status").to_numpy(zero_copy_only=False) == "ok").column("run_id").to_pylist()
    for rid in ok[:3] + ok[-3:]:
        a, b = sweep.load_signals(out, rid), sweep.load_signals(ref_dir, rid)
        assert all(np.array_equal(a[k], b[k]) for k in a)


def test_dask_local_two_workers(tmp_path, spec_and_reference, capsys):
    spec, _, ref = spec_and_reference
    out = tmp_path / "local"
    rc = main(["sweep", str(spec), "--out", str(out), "--dask", "local", "--workers", "2"])
    so = capsys.readouterr().out
    assert rc == 0 and "LocalCluster, 2 worker processes" in so
    assert _same(pq.read_table(out / "results.parquet"), ref)
    assert (out / "figures" / "scatter.png").is_file()


def test_dask_runner_api_resume_across_back_ends(tmp_path, cluster, spec_and_reference):
    """Half the sweep in-process, the rest on the cluster: the same table."""
    spec, _, ref = spec_and_reference
    sp = sweep.load_spec(spec)
    plan = sweep.make_plan(sp)
    store = sweep.Store(tmp_path / "mixed")
    store.lock()
    try:
        store.start(plan, signals=None, command="test")
        done = store.done_ids()
        sweep.record_invalid(plan, store, done)
        todo = [i for i in range(plan.n_runs) if i not in done]
        th = sweep.ThreadRunner(1)
        sweep.execute(plan, store, th, todo[: len(todo) // 2])
        th.close()
        with Client(cluster) as client:
            dr = sweep.DaskRunner(client, None, "test cluster")
            dr.check_workers()
            assert dr.workers == 2
            rest = [i for i in range(plan.n_runs) if i not in store.done_ids()]
            st = sweep.execute(plan, store, dr, rest)
        assert st.ran == len(rest) and not st.stopped
        tab = store.merge(plan)
    finally:
        store.unlock()
    assert _same(tab, ref.drop([]))
