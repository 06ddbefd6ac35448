"""`avservo simulate CONFIG.toml --out DIR`: the command line of one run; the work is
`avservo.run.simulate`.
"""
from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Sequence

from avservo.cli.options import (FORMATS, add_config, add_duration, add_force, add_format, add_out, add_preset,
                                 preset_names)
from avservo.run.simulate import DEFAULT_OUT, Simulate

if TYPE_CHECKING:
    from avservo.cli.options import Parser


def register(sub: argparse._SubParsersAction[Parser]) -> argparse.ArgumentParser:
    """Add the `simulate` subcommand to the subparsers of ``avservo``."""
    presets = preset_names()
    s = sub.add_parser(
        "simulate", help="run one configuration (continuous or sampled) and write its data, figures and a report",
        description=(
            "Run ONE configuration and write into DIR: signals.csv and signals.npz (every signal, one CSV column per "
            "component; the npz also holds K_p, y_c0, sgn_d, a and, in sampled mode, the frames table as frames_* and "
            "the supervisor events as events_t, events_kind, events_value), config.toml (pass it back to repeat the "
            "run exactly), metrics.json, figures/, report.md and a self-contained report.html. The loop is chosen by "
            "the config: [sampling] mode = \"continuous\" (the paper's ODE) or \"sampled\" (controller ticks, camera "
            "frames with latency, noise, drops and outliers, encoders, supervisor, actuator limits; "
            "docs/architecture.md). In sampled mode DIR also gets frames.csv (one row per camera exposure) and "
            "events.csv (t,kind,value)."),
        epilog=(
            "examples:  avservo simulate my.toml --out run1  |  avservo simulate --preset default --duration 5  |  "
            "avservo simulate run1/config.toml --out rerun.  A config file may hold only what differs from a preset, "
            "e.g. 'preset = \"default\"' then '[sampling]' 'mode = \"sampled\"' and '[vision]' 'latency = 0.01'.  "
            "Exit status: 0 the run completed (also when the supervisor made a safe stop: a warning is printed and "
            "the report says when and why), 1 the simulation stopped early (divergence, singular arm, step budget): "
            "the partial result is written, 2 bad option, missing file or bad config value."))
    src = s.add_mutually_exclusive_group()
    add_config(src, "the configuration, a TOML file (keys it omits come from the preset named by its top-level "
               "'preset' key, default 'default'), e.g. the config.toml of an earlier run", positional=True)
    add_preset(src, presets, f"run a named preset instead of a file, one of: {', '.join(presets)}"
               f"{_preset_modes(presets)}; for a sampled run write a file with [sampling] mode = \"sampled\"")
    add_out(s, DEFAULT_OUT)
    add_force(s)
    add_duration(s, "simulated time in seconds, a finite number > 0 (default: solver.duration of the config); "
                 "the config.toml written records it")
    add_format(s, f"figure file format, one of: {', '.join(FORMATS)} (default: png; report.html always embeds "
               "the figures)")
    s.add_argument("--no-figures", action="store_true",
                   help="write no figures (faster; the report then has none)")
    s.set_defaults(func=cmd_simulate)
    return s


def _preset_modes(names: Sequence[str]) -> str:
    try:
        import avservo
        modes = {n: str(avservo.preset(n).sampling.mode) for n in names}
    except Exception:  # noqa: BLE001 - help must work even if the extension is broken
        return ""
    if len(set(modes.values())) == 1:
        return f" (all {next(iter(modes.values()))})"
    return " (" + ", ".join(f"{n}: {m}" for n, m in modes.items()) + ")"


def cmd_simulate(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo simulate`: run `avservo.run.simulate.Simulate`; its exit status."""
    return Simulate(args, argv).main()
