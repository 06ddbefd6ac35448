"""`avservo reproduce`: the command line; the work is `avservo.reproduce.pipeline`.
"""
from __future__ import annotations

import argparse
from typing import Sequence

from avservo.cli.options import (FORMATS, DEFAULT_OUT, Parser, add_config, add_duration, add_force, add_format, add_out,
                                 add_preset, add_workers, default_duration)
from avservo.reproduce.pipeline import Reproduce


def cmd_reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo reproduce`: run `avservo.reproduce.pipeline.Reproduce`; its exit status."""
    return Reproduce(args, argv).main()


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
    add_out(r, DEFAULT_OUT)
    add_force(r)
    src = r.add_mutually_exclusive_group()
    add_preset(src, presets, f"start from a named preset, one of: {', '.join(presets)}. 'paper' is Section 6 literally "
               "(gamma = 10, filters start at zero; numerically intractable), 'default' is the paper with our "
               "choices where it is silent or intractable (default: default)")
    add_config(src, "read the configuration from a TOML file, e.g. the config.toml of an earlier run (keys it "
               "omits come from the preset named by its top-level 'preset' key, default 'default'); cannot be "
               "combined with --preset")
    add_duration(r, "simulated time of the main run in seconds, a finite number > 0 (default: solver.duration "
                 f"of the preset or config file{default_duration()})")
    add_format(r, f"figure file format, one of: {', '.join(FORMATS)}. Every figure is always written as a "
               "300 dpi PNG and an SVG (report.html embeds the PNGs); pdf adds a PDF of each (default: png)")
    r.add_argument("--quick", action="store_true",
                   help="shorten the studies to a few simulated seconds (smoke tests; numbers are not meaningful)")
    r.add_argument("--no-studies", action="store_true", help="skip the studies; the report covers the main run only")
    add_workers(r, "parallel workers for the studies (default: one per CPU core)")
    r.set_defaults(func=cmd_reproduce)
    return r
