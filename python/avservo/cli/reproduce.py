"""`avservo reproduce`: the command; the work is :mod:`avservo.reproduce.pipeline`.
"""
from __future__ import annotations
import argparse
import time
from pathlib import Path
from typing import Any, Sequence
from .options import DEFAULT_OUT, FORMATS, Parser, config_from_args, default_duration, output_set, positive_seconds, workers, write_out
from avservo.reproduce.pipeline import reproduce


def cmd_reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    t_start = time.perf_counter()
    cfg, source, base_name = config_from_args(args)
    od = output_set(Path(args.out), args.force)
    return write_out(od, lambda out: reproduce(args, argv, t_start, cfg, source, base_name, out, od.path), argv)


def register(sub: argparse._SubParsersAction[Parser], presets: Sequence[str]) -> argparse.ArgumentParser:
    """Add `avservo reproduce` and its options to the command line's subparsers."""
    r = sub.add_parser(
        "reproduce", help="simulate the paper's experiment and write figures, data, config and a report",
        description=(
            "Simulate the closed loop of Section 6, run the studies that settle the paper's ambiguities "
            "(gamma sweep, filter start, gamma = 10 probe, cascade reading, sign of d_i), and write into DIR: "
            "figures, an animation of the main run (animation.gif), signals (CSV and .npz), metrics.json, the config used "
            "(config.toml; pass it back with "
            "--config to repeat the run exactly), report.md and a self-contained report.html."),
        epilog=("examples:  avservo reproduce  |  avservo reproduce --out run2 --duration 300 --format svg  |  "
                "avservo reproduce --config avservo-out/config.toml --out rerun.  "
                "Exit status: 0 done, 1 the main run stopped early, 2 bad option or config value."))
    r.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output directory (default: {DEFAULT_OUT}); it must not exist or must be empty unless --force is given")
    r.add_argument("--force", action="store_true", help="write into DIR even if it already contains files: the "
                   "files of the earlier run there (as its manifest.json lists them) are replaced by the new set, "
                   "other files are left alone")
    src = r.add_mutually_exclusive_group()
    src.add_argument("--preset", metavar="NAME", choices=presets, default=None,
                     help=f"start from a named preset, one of: {', '.join(presets)}. 'paper' is Section 6 literally "
                     "(gamma = 10, filters start at zero; numerically intractable), 'default' is the paper with our "
                     "choices where it is silent or intractable (default: default)")
    src.add_argument("--config", metavar="FILE.toml", default=None,
                     help="read the configuration from a TOML file, e.g. the config.toml of an earlier run (keys it "
                     "omits come from the preset named by its top-level 'preset' key, default 'default'); cannot be "
                     "combined with --preset")
    r.add_argument("--duration", metavar="S", type=positive_seconds, default=None,
                   help="simulated time of the main run in seconds, a finite number > 0 (default: solver.duration "
                   f"of the preset or config file{default_duration()})")
    r.add_argument("--format", metavar="FMT", choices=FORMATS, default="png",
                   help=f"figure file format, one of: {', '.join(FORMATS)}. Every figure is always written as a "
                   "300 dpi PNG and an SVG (report.html embeds the PNGs); pdf adds a PDF of each (default: png)")
    r.add_argument("--quick", action="store_true",
                   help="shorten the studies to a few simulated seconds (smoke tests; numbers are not meaningful)")
    r.add_argument("--no-studies", action="store_true", help="skip the studies; the report covers the main run only")
    r.add_argument("--workers", metavar="N", type=workers, default=None,
                   help="parallel workers for the studies (default: one per CPU core)")
    r.set_defaults(func=cmd_reproduce)
    return r
