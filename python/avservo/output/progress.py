"""A simulation under a rich progress bar, shared by the commands.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Optional

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress, TaskID

    from avservo.api import Result
    from avservo.config import Config


class ProgressCallback:
    """simulate(progress=...) callback driving a rich progress bar (throttled)."""

    def __init__(self, progress: Progress, task: TaskID) -> None:
        self.p, self.task, self.last = progress, task, -1.0

    def __call__(self, frac: float) -> None:
        f = float(frac)
        if f - self.last >= 0.002 or f >= 1.0:
            self.last = f
            self.p.update(self.task, completed=min(max(f, 0.0), 1.0) * 1000)


def progress_run(console: Console, label: str, fn: Callable[[Callable[[float], object]], Result], *,
                 title: str = "simulating", description: str = "") -> tuple[Optional[Result], Optional[str], float]:
    """``fn(progress)`` (a run that reports its progress as a fraction) under a progress bar: (result or
    partial result, reason it stopped or None, time it stopped). A [`avservo.api.DivergenceError`][avservo.api.DivergenceError] is caught
    and returned; anything else propagates. The bar reads "TITLE DESCRIPTION" (DESCRIPTION default: label)."""
    import avservo.api
    import avservo.config
    import avservo._version
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    failed: Optional[str] = None
    t_fail = float("nan")
    with Progress(TextColumn(f"[bold]{title}[/] {{task.description}}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                  TimeElapsedColumn(), console=console, transient=False) as prog:
        task = prog.add_task(description or label, total=1000)
        res: Optional[Result]
        try:
            res = fn(ProgressCallback(prog, task))
        except avservo.api.DivergenceError as e:
            res = getattr(e, "partial", None)
            failed = str(getattr(e, "reason", e))
            t_fail = float(getattr(e, "t", float("nan")))
        if failed is None:
            prog.update(task, completed=1000)
    return res, failed, t_fail


def run_with_progress(console: Console, cfg: Config, label: str, **simulate_kw: Any) -> tuple[Any, Optional[str], float]:
    """avservo.api.simulate under a progress bar: (result or partial result, reason it stopped or None,
    time it stopped). A ConfigError raised at run time propagates."""
    import avservo.api
    import avservo.config
    import avservo._version

    return progress_run(console, label, lambda cb: avservo.api.simulate(cfg, progress=cb, **simulate_kw))
