"""The command line's shared pieces: the argparse parser class, option types, the config and output
directory every command takes.
"""
from __future__ import annotations
import argparse
import math
import shlex
import tomllib
from pathlib import Path
from typing import Any, NoReturn, Sequence
from avservo.output.errors import UsageError, one_line


FORMATS = ("png", "svg", "pdf")


DEFAULT_OUT = "avservo-out"


class Parser(argparse.ArgumentParser):
    """argparse that reports errors on one line (no usage dump) with exit code 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def positive_seconds(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number; expected seconds > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected a finite number of seconds > 0")
    return v


MAX_WORKERS = 256  # as avservo.simulate_many


def workers(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer; expected 1 to {MAX_WORKERS}") from None
    if not 1 <= v <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"{v} is out of range; expected 1 to {MAX_WORKERS}")
    return v


def preset_names() -> tuple[str, ...]:
    try:
        import avservo
        return tuple(avservo.PRESETS)
    except Exception:  # noqa: BLE001 - help must work even if the extension is broken
        return ("paper", "default")


def default_duration() -> str:
    try:
        import avservo
        return f", {avservo.preset('default').solver.duration:g} s in preset 'default'"
    except Exception:  # noqa: BLE001
        return ""


def config_from_args(args: argparse.Namespace) -> tuple[Any, str, str]:
    """The config to run, a description of its source, and the preset it is compared against."""
    import avservo
    try:
        if args.config:
            path = Path(args.config)
            if not path.is_file():
                raise FileNotFoundError(f"config file '{path}' not found")
            cfg = avservo.load_config(str(path))
            # provenance base: the file's own `preset` key, as load_config reads it
            with open(path, "rb") as fh:
                base = str(tomllib.load(fh).get("preset", "default"))
            source = f"file `{path}`" + (f" (preset `{base}`)" if base != "default" else "")
        else:
            name = args.preset or "default"
            cfg = avservo.preset(name)
            source, base = f"preset `{name}`", name
        if args.duration is not None:
            cfg = avservo.with_overrides(cfg, {"solver": {"duration": args.duration}})
            source += f", `--duration {args.duration:g}`"
    except FileNotFoundError as e:
        raise UsageError(one_line(e)) from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"config file '{args.config}' is not valid TOML: {one_line(e)}") from None
    except ValueError as e:  # avservo.ConfigError, pydantic ValidationError, unknown preset
        where = f"config file '{args.config}': " if args.config else ""
        raise UsageError(where + one_line(e)) from None
    return cfg, source, base


def _prepare_out(path: Path, force: bool) -> Path:
    """Check --out before anything is computed (a regular file, a path under one, an unwritable place,
    a non-empty directory without --force: UsageError); nothing is created. For a command that writes
    in place; the commands that write a whole output set use :func:`_output_set`."""
    from avservo.output.outdir import OutputError, check_out, check_writable
    try:
        check_out(path, force)
        check_writable(path)
    except OutputError as e:
        raise UsageError(str(e)) from None
    return path


def output_set(path: Path, force: bool) -> Any:
    """The output set of a command (avservo.outdir.OutputSet), checked as :func:`_prepare_out` does
    before anything is computed; write into it with :func:`_write_out`."""
    from avservo.output.outdir import OutputError, OutputSet
    try:
        return OutputSet(path, force)
    except OutputError as e:
        raise UsageError(str(e)) from None


def write_out(od: Any, body: Any, argv: Sequence[str]) -> int:
    """``od.run(body)``: the command's body writes into the staging directory it is given; its files
    then replace the output set in --out, manifest.json last. A failed write is a UsageError."""
    from avservo.output.outdir import OutputError
    try:
        return int(od.run(body, "avservo " + shlex.join(argv)))
    except OutputError as e:
        raise UsageError(str(e)) from None
