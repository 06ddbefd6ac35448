"""The scheduler loop shared by both back ends ([`execute()`][avservo.sweep.execute.execute]): chunks sized to about ``CHUNK_TARGET_S``
of work each from the measured cost per run, at most two chunks in flight per worker, a part written as
each chunk finishes, a clean stop on request; and [`sweep()`][avservo.sweep.execute.sweep], a whole sweep from Python.
"""
from __future__ import annotations

import math
import queue
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

import numpy as np

from avservo.sweep.chunk import run_chunk
from avservo.sweep.plan import Plan, make_plan, signal_estimate
from avservo.sweep.runners import ThreadRunner
from avservo.sweep.spec import Spec, load_spec
from avservo.sweep.store import Store, StoreError

if TYPE_CHECKING:
    import pyarrow as pa


CHUNK_TARGET_S = 1.0       # wall seconds of work per chunk (see chunk_size())


CHUNK_FIRST = 4            # runs per chunk before any cost is measured


CHUNK_MAX = 2000


INFLIGHT_PER_WORKER = 2


STOP_GRACE_S = 10.0        # after a stop request, chunks still in flight this long are abandoned


def chunk_size(remaining: int, workers: int, per_run_s: Optional[float], fixed: Optional[int] = None,
               cap: Optional[int] = None) -> int:
    """Runs in the next chunk.

    - before any chunk has finished: CHUNK_FIRST runs (the first wave measures the cost per run);
    - then about CHUNK_TARGET_S (1 s) of one worker's time at the measured cost per run (an exponential
      average of finished chunks' wall time / runs). What a chunk costs besides its runs, measured here: about
      10 ms of the client's CPU on Dask (task, transfer, the scheduler's share; 5 ms of it the Parquet part,
      also in-process), so about 1 %; a kill loses at most INFLIGHT_PER_WORKER chunks per worker (about 2 s of
      work), and the progress bar moves about once a second per worker;
    - never more than remaining / (2 workers), so the end of the sweep still keeps every worker busy,
      and never more than CHUNK_MAX (2000) runs, so a chunk's result stays small.
    ``fixed`` (--chunk-size) overrides all of this; ``cap`` (the signals' memory, `signal_estimate`)
    bounds every chunk, fixed or not."""
    if fixed:
        n = int(fixed)
    else:
        n = CHUNK_FIRST if per_run_s is None else int(CHUNK_TARGET_S / max(per_run_s, 1e-6))
        n = min(n, CHUNK_MAX, math.ceil(remaining / (2 * max(workers, 1))))
    if cap is not None:
        n = min(n, int(cap))
    return max(1, min(n, remaining))


@dataclass
class ExecStats:
    """What one execution of a sweep did: runs run and failed, wall time, chunks, stopped by Ctrl-C."""

    ran: int = 0
    failed: int = 0
    wall_s: float = 0.0
    chunks: int = 0
    chunk_sizes: list[int] = field(default_factory=list)
    stopped: bool = False
    by_status: dict[str, int] = field(default_factory=dict)


def execute(plan: Plan, store: Store, runner: Any, todo: Sequence[int], *, signals: Optional[Sequence[str]] = None,
            fixed_chunk: Optional[int] = None, on_chunk: Optional[Callable[[int, int], None]] = None,
            should_stop: Callable[[], bool] = lambda: False) -> ExecStats:
    """Run the run ids in ``todo`` on ``runner``, a part file per finished chunk.

    ``on_chunk(n_runs, n_failed)`` is called after each part is written. When ``should_stop()`` turns true,
    no chunk is submitted any more; the chunks in flight are waited for and written, then it returns with
    ``stopped = True``. An exception in a chunk (not a diverged run: a crashed worker) propagates after
    the other in-flight chunks are written."""
    st = ExecStats()
    t0 = time.perf_counter()
    pending = list(todo)
    pos = 0
    done_q: "queue.Queue[Any]" = queue.Queue()
    inflight: dict[Any, int] = {}
    per_run: Optional[float] = None
    workers = runner.workers
    metrics = tuple(plan.spec.metrics)
    sig = tuple(signals) if signals else None
    cap = signal_estimate(plan, sig).chunk_cap if sig else None
    error: Optional[BaseException] = None

    def submit_more() -> None:
        nonlocal pos
        while pos < len(pending) and len(inflight) < INFLIGHT_PER_WORKER * workers and not should_stop() \
                and error is None:
            n = chunk_size(len(pending) - pos, workers, per_run, fixed_chunk, cap)
            ids = pending[pos:pos + n]
            pos += n
            items = []
            for rid in ids:
                p, _s, ov = plan.run(rid)
                items.append((rid, ov, plan.window[p]))
            fut = runner.submit(run_chunk, plan.base_json, items, metrics, sig, dict(plan.spec.converged),
                                plan.spec.record)
            inflight[fut] = len(ids)
            fut.add_done_callback(done_q.put)
            st.chunks += 1
            st.chunk_sizes.append(len(ids))

    submit_more()
    t_stop: Optional[float] = None   # when the stop was first seen
    while inflight:
        if t_stop is None and should_stop():
            t_stop = time.perf_counter()
        if t_stop is not None and time.perf_counter() - t_stop > STOP_GRACE_S:
            for f in inflight:  # a lost worker, a chunk far longer than planned: their runs are run on resume
                f.cancel()
            inflight.clear()
            st.stopped = True
            break
        try:
            fut = done_q.get(timeout=0.2)
        except queue.Empty:
            if should_stop():
                st.stopped = True
            continue
        n = inflight.pop(fut, None)
        if n is None:
            continue
        try:
            out = fut.result()
        except BaseException as e:  # noqa: BLE001 - a crashed chunk: write what finished, then raise
            if error is None:
                error = e
            continue
        cols = out["columns"]
        try:
            store.write_part(plan, cols, out.get("signals"))
        except OSError as e:  # a full disk, a lost mount: no more chunks; the parts written so far are kept
            if error is None:
                error = StoreError(f"cannot write to '{store.out}' ({e.strerror or e}); free space there (or choose "
                                   "another --out)")
            continue
        nf = sum(1 for s in cols["status"] if s != "ok")
        for s in cols["status"]:
            st.by_status[s] = st.by_status.get(s, 0) + 1
        st.ran += n
        st.failed += nf
        el = float(out["elapsed_s"]) / max(n, 1)
        per_run = el if per_run is None else 0.5 * per_run + 0.5 * el
        if on_chunk is not None:
            on_chunk(n, nf)
        if should_stop():
            st.stopped = True
        submit_more()
    st.stopped = st.stopped or (pos < len(pending) and error is None)
    st.wall_s = time.perf_counter() - t0
    if error is not None:
        raise error
    return st


def record_invalid(plan: Plan, store: Store, done: set[int]) -> int:
    """Rows for the points kept as config errors (spec.invalid = "record") not yet in a part."""
    ids = [p * plan.spec.n_seeds + k for p in sorted(plan.invalid) for k in range(plan.spec.n_seeds)]
    ids = [i for i in ids if i not in done]
    if not ids:
        return 0
    n = len(ids)
    cols = {"run_id": np.array(ids, dtype=np.int64), "status": ["config_error"] * n, "converged": np.zeros(n, dtype=bool),
            "reason": [plan.invalid[i // plan.spec.n_seeds] for i in ids], "t_stop": np.full(n, np.nan),
            "wall_s": np.full(n, np.nan), "n_rhs": np.full(n, -1, dtype=np.int64)}
    for m in plan.spec.metrics:
        cols[m] = np.full(n, np.nan)
    store.write_part(plan, cols, None)
    done.update(ids)
    return n


def sweep(spec: Spec | str | Path, out: str | Path, *, runner: Any = None, workers: Optional[int] = None,
          signals: Optional[Sequence[str]] = None, force: bool = False, chunk: Optional[int] = None) -> pa.Table:
    """Run (or resume) a sweep from Python; returns the results table (pyarrow.Table).

    ``runner``: a ThreadRunner (default, ``workers`` threads) or a DaskRunner; it is not closed here when
    given."""
    sp = load_spec(spec) if isinstance(spec, (str, Path)) else spec
    plan = make_plan(sp, signals=signals)
    store = Store(out)
    store.lock()
    own = runner is None
    try:
        prev = store.existing()
        if prev is not None and (force or prev.get("fingerprint") != plan.fingerprint):
            if not force:
                raise StoreError(f"'{out}' holds another sweep (fingerprint {prev.get('fingerprint')}); "
                                 "use force=True to start over")
            store.clear()
            prev = None
        if prev is None:
            store.start(plan, signals=signals, command="avservo.study.sweep")
        done = store.done_ids(plan=plan)
        record_invalid(plan, store, done)
        todo = [i for i in range(plan.n_runs) if i not in done]
        if todo:
            runner = runner or ThreadRunner(workers)
            execute(plan, store, runner, todo, signals=signals, fixed_chunk=chunk)
        return store.merge(plan)
    finally:
        if own and runner is not None:
            runner.close()
        store.unlock()
