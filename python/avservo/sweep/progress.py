"""A sweep run under a progress bar, with Ctrl-C handling (`avservo sweep`, `avservo compare`).
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from types import FrameType
from typing import TYPE_CHECKING, Collection, Literal, Optional, Sequence, Union

from avservo.output.errors import one_line

if TYPE_CHECKING:
    from rich.console import Console

    from avservo.sweep.execute import ExecStats
    from avservo.sweep.plan import Plan
    from avservo.sweep.runners import DaskRunner, ThreadRunner
    from avservo.sweep.store import Store

    _Runner = Union[ThreadRunner, DaskRunner]


class Stop:
    """SIGINT: the first Ctrl-C asks the sweep to stop after the chunks in flight; the second abandons them."""

    def __init__(self, console: Console) -> None:
        self.flag = threading.Event()
        self.console = console
        self.old: signal._HANDLER = None

    def __enter__(self) -> Stop:
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum: int, frame: Optional[FrameType]) -> None:
        if self.flag.is_set():
            raise KeyboardInterrupt
        self.flag.set()
        self.console.print("[bold yellow]stopping[/]: finishing the chunks in flight (Ctrl-C again to abandon them)")

    def __exit__(self, *exc: object) -> Literal[False]:
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False


def run_with_progress(console: Console, plan: Plan, store: Store, runner: _Runner, todo: Sequence[int],
                       done: Collection[int], sig: Optional[Sequence[str]], chunk: Optional[int],
                       command: str = "sweep") -> tuple[Optional[ExecStats], Optional[int]]:
    """execute() under a progress bar; returns (ExecStats, exit status or None when finished). ``command``
    names the avservo command in the bar and the messages (`avservo compare` runs its grid through this too)."""
    from .execute import execute
    from .reading import table_columns
    from .store import StoreError, load_results
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    prior_failed = 0
    if done:
        try:
            cols = table_columns(load_results(store.out))
            prior_failed = int(sum(1 for s in cols["status"] if s != "ok"))
        except Exception:  # noqa: BLE001 - only the counter depends on it
            prior_failed = 0
    t0 = time.perf_counter()
    state = {"ran": 0}
    with Stop(console) as stop, Progress(
            TextColumn(f"[bold]{command}[/]"), BarColumn(), MofNCompleteColumn(), TextColumn("runs"),
            TextColumn("[red]{task.fields[failed]} failed[/]"), TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console) as prog:
        task = prog.add_task(command, total=plan.n_runs, completed=len(done), failed=prior_failed, rate="")

        def on_chunk(n: int, nf: int) -> None:
            state["ran"] += n
            el = time.perf_counter() - t0
            prog.update(task, advance=n, failed=prog.tasks[0].fields["failed"] + nf,
                        rate=f"{state['ran'] / el:.0f} runs/s" if el > 0 else "")

        try:
            ex = execute(plan, store, runner, todo, signals=sig, fixed_chunk=chunk, on_chunk=on_chunk,
                           should_stop=stop.flag.is_set)
        except KeyboardInterrupt:
            prog.stop()
            n = len(store.done_ids())
            print(f"avservo {command}: interrupted: {n} of {plan.n_runs} runs done and kept in '{store.out}'; re-run the "
                  "same command to run the rest", file=sys.stderr)
            runner.close(wait=False)
            return None, 130
        except StoreError as e:  # the store cannot be written (a full disk): say so, keep what is written
            prog.stop()
            n = len(store.done_ids())
            print(f"avservo {command}: error: {e}; {n} of {plan.n_runs} runs done and kept; then re-run the same "
                  "command to resume", file=sys.stderr)
            return None, 1
        except Exception as e:  # noqa: BLE001 - a crashed chunk (worker lost, ...): keep what finished
            prog.stop()
            n = len(store.done_ids())
            print(f"avservo {command}: error: a chunk failed outside the simulation ({type(e).__name__}: {one_line(e)}); "
                  f"{n} of {plan.n_runs} runs done and kept in '{store.out}'; re-run the same command to resume",
                  file=sys.stderr)
            return None, 1
    if ex.stopped:
        n = len(store.done_ids())
        print(f"avservo {command}: interrupted: {n} of {plan.n_runs} runs done and kept in '{store.out}'; re-run the "
              "same command to run the rest", file=sys.stderr)
        return ex, 130
    return ex, None
