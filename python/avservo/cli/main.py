"""The ``avservo`` command line: the parser with every command, and `main()`.
"""
from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from avservo.cli.options import Parser, preset_names
from avservo.output.errors import UsageError


def build_parser() -> argparse.ArgumentParser:
    """The ``avservo`` parser with every command's subparser."""
    p = Parser(prog="avservo", description=(
        "Adaptive visual servoing of a planar two-link arm without image velocity "
        "(Rust core, Python front end). Run 'avservo reproduce' to reproduce Section 6 of the paper."))
    import avservo
    ver = avservo.__version__
    p.add_argument("--version", action="version", version=f"avservo {ver}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    presets = preset_names()
    # one module per command, each with its register(sub): python/avservo/cli/<command>.py
    from . import animate, compare, design, mujoco, reproduce, simulate, sweep

    reproduce.register(sub, presets)
    for command in (simulate, sweep, mujoco, compare, design, animate):
        command.register(sub)
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``avservo ARGV`` (default: sys.argv[1:]); the exit status (2: a usage error, 130: interrupted)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors (already printed)
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        rc: int = args.func(args, argv)
        return rc
    except UsageError as e:
        print(f"avservo {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"avservo {args.command}: interrupted", file=sys.stderr)
        return 130
    except ImportError as e:  # an optional dependency the command needs: name its extra
        from avservo._extras import missing_optional
        msg = missing_optional(e, f"avservo {args.command}")
        if msg is None:
            raise
        print(f"avservo {args.command}: error: {msg}", file=sys.stderr)
        return 2

