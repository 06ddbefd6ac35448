"""Back ends of a sweep: [`ThreadRunner`][avservo.sweep.runners.ThreadRunner] (in-process threads) and [`DaskRunner`][avservo.sweep.runners.DaskRunner] (a Dask
cluster; dask is imported only here).
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import TYPE_CHECKING, Any, Callable, Iterator, Optional

from avservo.sweep.chunk import worker_info
from avservo.sweep.store import StoreError

if TYPE_CHECKING:
    from concurrent.futures import Future


class ThreadRunner:
    """In-process: ``workers`` threads, each running whole chunks through simulate_many(workers=1). The core
    releases the GIL while it integrates, so the threads use the cores; the Python work of one chunk
    (configs, metrics) overlaps the integration of another."""

    kind = "in-process"

    def __init__(self, workers: Optional[int] = None) -> None:
        from concurrent.futures import ThreadPoolExecutor
        self.workers = int(workers or os.cpu_count() or 1)
        self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="avservo-sweep")

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        """Run ``fn(*args)`` on the pool; its future."""
        return self._pool.submit(fn, *args)

    def describe(self) -> str:
        """The runner in words, for the console."""
        return f"in-process, {self.workers} thread{'s' if self.workers != 1 else ''}"

    def close(self, wait: bool = True) -> None:
        """Shut the pool down, cancelling what has not started."""
        self._pool.shutdown(wait=wait, cancel_futures=True)  # idempotent


LOOPBACK = "127.0.0.1"


@contextlib.contextmanager
def _sigint_ignored_by_children() -> Iterator[None]:
    """SIGINT ignored while the LocalCluster starts its worker processes, which inherit that (an ignored
    signal stays ignored across exec, and Python then installs no KeyboardInterrupt handler): a Ctrl-C from
    a terminal, sent to the whole process group, reaches only this process, which stops the sweep cleanly
    instead of the workers dying mid-chunk. Outside the main thread nothing is changed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class DaskRunner:
    """A dask.distributed cluster: a LocalCluster started here (``local(n)``: n worker processes with one
    thread each) or an existing scheduler (``connect(address)``). Each task is one chunk."""

    kind = "dask"

    def __init__(self, client: Any, cluster: Any = None, label: str = "") -> None:
        self.client, self.cluster, self.label = client, cluster, label

    # Dask's own background work on an idle LocalCluster of 2 workers (measured here, client + nannies +
    # workers): 156 ms of CPU per second by default, 8 % of a 2-core machine, mostly the workers' statistical
    # profiler (every 10 ms), the event loops' 20 ms tick and the 100 ms memory monitors. With these settings
    # 28 ms/s. Chunks are few and long, so none of it is needed; no work stealing either (two chunks in flight
    # per worker already balance the load).
    LOCAL_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                    "distributed.scheduler.work-stealing": False, "distributed.admin.system-monitor.interval": "2s",
                    "distributed.worker.memory.monitor-interval": "1s",
                    "distributed.scheduler.active-memory-manager.start": False}

    @classmethod
    def local(cls, workers: Optional[int] = None) -> "DaskRunner":
        """A runner on a LocalCluster started here: ``workers`` processes (default: one per CPU core), one thread each."""
        import logging

        import dask
        from dask.distributed import Client, LocalCluster
        n = int(workers or os.cpu_count() or 1)
        with dask.config.set(cls.LOCAL_CONFIG), _sigint_ignored_by_children():
            # every server on loopback: the scheduler, the workers, and the scheduler's HTTP server (the dashboard
            # routes, /info, /json: ":0" would listen on every interface); docs/security.md
            cluster = LocalCluster(  # type: ignore[no-untyped-call]  # distributed leaves it unannotated
                n_workers=n, threads_per_worker=1, processes=True, host=LOOPBACK, dashboard_address=f"{LOOPBACK}:0",
                worker_dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)  # type: ignore[no-untyped-call]  # as LocalCluster
        return cls(client, cluster, f"dask LocalCluster, {n} worker process{'es' if n != 1 else ''}")

    @classmethod
    def connect(cls, address: str, timeout: float = 10.0) -> "DaskRunner":
        """A runner on the existing Dask scheduler at ``address``."""
        from dask.distributed import Client
        client = Client(address, timeout=timeout)  # type: ignore[no-untyped-call]  # distributed leaves it unannotated
        return cls(client, None, f"dask scheduler {address}")

    @property
    def workers(self) -> int:
        """The number of worker threads of the cluster."""
        info = self.client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))

    def check_workers(self) -> None:
        """Every worker runs the same avservo (same core build), or the results would not be comparable.
        (Calling it also imports avservo in every worker, so the first chunk does not pay for that.)"""
        mine = worker_info()
        theirs = self.client.run(worker_info)
        if not theirs:
            raise StoreError(f"{self.label}: the cluster has no workers")
        for addr, info in theirs.items():
            if info != mine:
                raise StoreError(f"{self.label}: worker {addr} runs {info}, this process {mine}; install the same "
                                 "avservo build on every worker")

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:  # a distributed.Future
        """Run ``fn(*args)`` on the cluster; its distributed future."""
        return self.client.submit(fn, *args, pure=False)

    def describe(self) -> str:
        """The runner in words, for the console."""
        return f"{self.label} ({self.workers} thread{'s' if self.workers != 1 else ''})"

    def close(self, wait: bool = True) -> None:
        """Close the client and, for a LocalCluster, the cluster."""
        if self.client is None:
            return
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()
