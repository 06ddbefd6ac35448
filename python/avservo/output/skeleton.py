"""The one command skeleton: `avservo reproduce`, `simulate` and `mujoco` are each a `Command`
whose steps the skeleton runs in one order.

::

    load      the config (--preset, --config, --duration), and --out checked before anything runs
    run       the simulation(s) under progress bars; an exit status here stops the command, nothing written
    ...       the command's own steps (Command.steps): data, metrics, figures (reproduce also studies, checks)
    report    the Doc, written as report.md and report.html
              metrics.json (with the total wall time)
    summary   the table on the console and the exit status

Every file goes into the output set's staging directory (`avservo.output.outdir.OutputSet`),
which replaces --out as a whole at the end. A tool subclasses `Command` and fills in the
steps; the command line builds it from the parsed arguments and calls `Command.main()`.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Optional, Sequence

from avservo.output.errors import UsageError, one_line

if TYPE_CHECKING:
    from rich.console import Console

    from avservo.config import Config
    from avservo.output.document import Doc, FileEntry, Figure
    from avservo.output.outdir import OutputSet


def config_from_args(args: argparse.Namespace) -> tuple[Any, str, str]:
    """The config to run, a description of its source, and the preset it is compared against.

    Parameters
    ----------
    args
        ``config`` (a TOML file or None), ``preset`` (a preset name or None: "default") and
        ``duration`` (seconds or None: the config's).

    Raises
    ------
    UsageError
        A missing or invalid file, an unknown preset or a bad value, in one line.
    """
    import avservo.api
    import avservo.config
    import avservo._version
    try:
        if args.config:
            path = Path(args.config)
            if not path.is_file():
                raise FileNotFoundError(f"config file '{path}' not found")
            cfg = avservo.config.load_config(str(path))
            # provenance base: the file's own `preset` key, as load_config reads it
            base = str(avservo.config.parse_toml(path.read_text(encoding="utf-8")).get("preset", "default"))
            source = f"file `{path}`" + (f" (preset `{base}`)" if base != "default" else "")
        else:
            name = args.preset or "default"
            cfg = avservo.config.preset(name)
            source, base = f"preset `{name}`", name
        if args.duration is not None:
            cfg = avservo.config.with_overrides(cfg, {"solver": {"duration": args.duration}})
            source += f", `--duration {args.duration:g}`"
    except FileNotFoundError as e:
        raise UsageError(one_line(e)) from None
    except ValueError as e:  # avservo.config.ConfigError, pydantic ValidationError, unknown preset
        where = f"config file '{args.config}': " if args.config else ""
        raise UsageError(where + one_line(e)) from None
    return cfg, source, base


def output_set(path: Path, force: bool) -> OutputSet:
    """The output set of a command (`avservo.output.outdir.OutputSet`), checked before anything is
    computed (a regular file, a path under one, an unwritable place, a non-empty directory without
    ``force``: UsageError); write into it with `write_out()`."""
    from avservo.output.outdir import OutputError, OutputSet
    try:
        return OutputSet(path, force)
    except OutputError as e:
        raise UsageError(str(e)) from None


def write_out(od: OutputSet, body: Callable[[Path], int], argv: Sequence[str]) -> int:
    """``od.run(body)``: the command's body writes into the staging directory it is given; its files
    then replace the output set in --out, manifest.json last. A failed write is a UsageError."""
    from avservo.output.outdir import OutputError
    try:
        return int(od.run(body, "avservo " + shlex.join(argv)))
    except OutputError as e:
        raise UsageError(str(e)) from None


def save_figures(command: str, out: Path, fmt: str, builders: dict[str, Callable[[], Any]], captions: dict[str, str],
                 files: list[FileEntry], failed: dict[str, str]) -> dict[str, Figure]:
    """Draw and save every figure of ``builders`` (stem: a function that returns the matplotlib figure) as
    OUT/figures/STEM.FMT, in order, each listed in ``files`` with its caption; a figure that cannot be drawn
    or saved is recorded in ``failed`` (stem: why) with a warning on stderr, and costs no other file."""
    from avservo.output import figfiles
    figs: dict[str, Figure] = {}
    for stem, build in builders.items():
        try:
            figs[stem] = figfiles.figure_file(build(), out, stem, fmt, captions[stem])
        except Exception as e:  # noqa: BLE001 - one figure must not cost the run's other files
            failed[stem] = one_line(e)
            print(f"avservo {command}: warning: figure {stem} not drawn: {failed[stem]}", file=sys.stderr)
            continue
        files.append((figs[stem].path, captions[stem]))
    return figs


class Command:
    """One command of the skeleton: override the steps; `main()` runs them in order.

    Attributes set by the skeleton, for the steps: ``args`` and ``argv`` (the command line), ``t_start``
    (``time.perf_counter()`` at the start), ``cfg``, ``source`` and ``base`` (from `load()`), ``out`` (the
    staging directory every file goes into), ``shown`` (--out, for messages), ``console``, and ``files`` (the
    output files with their descriptions, in the order the report lists them).
    """

    #: the command's name, as in `avservo NAME` and its messages
    name: ClassVar[str] = ""
    #: the title of report.html
    report_title: ClassVar[str] = "avservo report"
    #: the steps between `run()` and `report()`, as method names, in order
    steps: ClassVar[tuple[str, ...]] = ("data", "metrics", "figures")

    cfg: Config
    source: str
    base: str
    out: Path
    shown: Path
    console: Console

    def __init__(self, args: argparse.Namespace, argv: Sequence[str]) -> None:
        self.args = args
        self.argv = list(argv)
        self.t_start = time.perf_counter()
        self.files: list[FileEntry] = []

    @property
    def command_line(self) -> str:
        """The command as it was given, for the report and the manifest."""
        return "avservo " + shlex.join(self.argv)

    def main(self) -> int:
        """Run the command: `load()`, check --out, then every step into the output set; the exit status.
        A UsageError is one line on stderr and exit status 2 (caught here too, so that ``python -m
        avservo.cli`` is covered as ``avservo`` is)."""
        try:
            self.cfg, self.source, self.base = self.load()
            od = output_set(Path(self.args.out), self.args.force)
            self.shown = od.path
            return write_out(od, self._into, self.argv)
        except UsageError as e:
            print(f"avservo {self.name}: error: {e}", file=sys.stderr)
            return 2

    def _into(self, out: Path) -> int:
        from rich.console import Console

        from avservo import atomic
        from avservo import metrics as M
        from avservo.output import document

        self.out = out
        self.console = Console(highlight=False)
        rc = self.run()
        if rc is not None:
            return rc
        out.mkdir(parents=True, exist_ok=True)
        for step in self.steps:
            getattr(self, step)()
        document.write(self.report(), out, title=self.report_title)
        doc = self.metrics_json(time.perf_counter() - self.t_start)
        atomic.write_text(out / "metrics.json", json.dumps(M.json_safe(doc), indent=1))
        return self.summary()

    # ---- the steps: a tool overrides them

    def load(self) -> tuple[Config, str, str]:
        """The config to run, a description of its source and its base preset (`config_from_args()`)."""
        return config_from_args(self.args)

    def run(self) -> Optional[int]:
        """The simulation(s), under progress bars; an exit status stops the command with nothing written."""
        raise NotImplementedError

    def data(self) -> None:
        """Write the config and the signals."""

    def metrics(self) -> None:
        """Compute the numbers of the report."""

    def figures(self) -> None:
        """Draw and save the figures."""

    def report(self) -> Doc:
        """The report, as a document (written as report.md and report.html)."""
        raise NotImplementedError

    def metrics_json(self, wall_total: float) -> dict[str, Any]:
        """What metrics.json holds, given the wall time so far."""
        raise NotImplementedError

    def summary(self) -> int:
        """Print the summary on the console; the command's exit status."""
        raise NotImplementedError
