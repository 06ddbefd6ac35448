"""The command line's shared pieces: the argparse parser class, option types, and the options every
command takes (``--out``, ``--force``, ``--format``, ``--preset``, ``--config``, ``--duration``,
``--workers``), each defined once here by a function that adds it to a parser.

Loading the config and the output set are steps of the command skeleton
(`avservo.output.skeleton`); `config_from_args()`, `output_set()` and `write_out()`
are its, re-exported here.
"""
from __future__ import annotations

import argparse
import math
from typing import Any, NoReturn, Optional, Sequence

from avservo.output.skeleton import config_from_args, output_set, write_out

__all__ = [
    "DEFAULT_OUT", "FORCE_HELP", "FORMATS", "MAX_WORKERS", "OUT_HELP", "Parser", "add_config", "add_duration",
    "add_force", "add_format", "add_out", "add_preset", "add_workers", "config_from_args", "default_duration",
    "output_set", "positive_seconds", "preset_names", "workers", "write_out",
]


FORMATS = ("png", "svg", "pdf")


DEFAULT_OUT = "avservo-out"


class Parser(argparse.ArgumentParser):
    """argparse that reports errors on one line (no usage dump) with exit code 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D401
        """Print ``message`` on one line and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def positive_seconds(s: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number; expected seconds > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected a finite number of seconds > 0")
    return v


MAX_WORKERS = 256  # as avservo.simulate_many


def workers(s: str) -> int:
    """argparse type: a count of parallel workers, 1 to `MAX_WORKERS`."""
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer; expected 1 to {MAX_WORKERS}") from None
    if not 1 <= v <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"{v} is out of range; expected 1 to {MAX_WORKERS}")
    return v


def preset_names() -> tuple[str, ...]:
    """The preset names, for --preset's choices (a fallback if the extension cannot be imported)."""
    try:
        import avservo
        return tuple(avservo.PRESETS)
    except Exception:  # noqa: BLE001 - help must work even if the extension is broken
        return ("paper", "default")


def default_duration() -> str:
    """", N s in preset 'default'" for a help text ("" if the extension cannot be imported)."""
    try:
        import avservo
        return f", {avservo.preset('default').solver.duration:g} s in preset 'default'"
    except Exception:  # noqa: BLE001
        return ""


# ---------------------------------------------------------------- the shared options

#: --out's help for a command that writes one output set (default: the command's directory)
OUT_HELP = "output directory (default: {default}); it must not exist or must be empty unless --force is given"

#: --force's help for a command that writes one output set
FORCE_HELP = ("write into DIR even if it already contains files: the files of the earlier run there (as its "
              "manifest.json lists them) are replaced by the new set, other files are left alone")

_Adder = Any  # an ArgumentParser or an argument group of one


def add_out(p: _Adder, default: Optional[str] = None, help: Optional[str] = None, *, metavar: str = "DIR",
            required: bool = False) -> None:
    """Add ``--out``: the output directory (or file); help default `OUT_HELP` with ``default``."""
    p.add_argument("--out", metavar=metavar, default=default, required=required,
                   help=OUT_HELP.format(default=default) if help is None else help)


def add_force(p: _Adder, help: str = FORCE_HELP) -> None:
    """Add ``--force``: write into (or over) an output that holds files."""
    p.add_argument("--force", action="store_true", help=help)


def add_format(p: _Adder, help: Optional[str] = None) -> None:
    """Add ``--format``: the figure file format, one of `FORMATS` (default png)."""
    p.add_argument("--format", metavar="FMT", choices=FORMATS, default="png",
                   help=f"figure file format, one of: {', '.join(FORMATS)} (default: png)" if help is None else help)


def add_preset(p: _Adder, presets: Sequence[str], help: str) -> None:
    """Add ``--preset NAME`` (one of ``presets``; default None: the command's choice)."""
    p.add_argument("--preset", metavar="NAME", choices=presets, default=None, help=help)


def add_config(p: _Adder, help: str, *, positional: bool = False) -> None:
    """Add the config file: ``--config FILE.toml``, or with ``positional`` an optional ``CONFIG.toml``
    argument (default None)."""
    if positional:
        p.add_argument("config", metavar="CONFIG.toml", nargs="?", default=None, help=help)
    else:
        p.add_argument("--config", metavar="FILE.toml", default=None, help=help)


def add_duration(p: _Adder, help: str) -> None:
    """Add ``--duration S``: the simulated time in seconds (default None: the config's)."""
    p.add_argument("--duration", metavar="S", type=positive_seconds, default=None, help=help)


def add_workers(p: _Adder, help: str) -> None:
    """Add ``--workers N``: parallel workers, 1 to `MAX_WORKERS` (default None: one per CPU core)."""
    p.add_argument("--workers", metavar="N", type=workers, default=None, help=help)
