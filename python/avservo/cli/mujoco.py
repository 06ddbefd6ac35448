"""`avservo mujoco [--render] [--duration S] --out DIR`: the command line of the runs on MuJoCo; the
work is `avservo.run.mujoco` (which imports MuJoCo only when the command runs).
"""
from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Sequence

from avservo.cli.options import (FORMATS, add_config, add_duration, add_force, add_format, add_out, add_preset,
                                 positive_seconds, preset_names)
from avservo.run.mujoco import DEFAULT_OUT, RENDER_DEFAULT_S, TASKS, Mujoco

if TYPE_CHECKING:
    from avservo.cli.options import Parser


def _resolution(s: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in s.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not WIDTHxHEIGHT, e.g. 320x240") from None
    if not (8 <= w <= 4096 and 8 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"{s} is out of range; each side must be in [8, 4096] pixels")
    return w, h


def _timestep(s: str) -> float:
    v = positive_seconds(s)
    if v > 0.01:
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected a MuJoCo timestep in (0, 0.01] s")
    return v


def register(sub: argparse._SubParsersAction[Parser]) -> argparse.ArgumentParser:
    """Add the `mujoco` subcommand to the subparsers of ``avservo``."""
    presets = preset_names()
    s = sub.add_parser(
        "mujoco", help="the controller on the arm in MuJoCo (optionally with rendered camera frames), compared with "
        "avservo's own plant",
        description=(
            "Run the sampled loop of the config (controller ticks, camera frames, supervisor; docs/architecture.md) "
            "three ways: on avservo's own plant, on the arm in MuJoCo with the exact camera (1)-(2), and with --render "
            "on MuJoCo with frames rendered offscreen (software OpenGL) and the marker detected in the pixels. Writes "
            "into DIR: signals.csv and signals.npz, model.xml (the MJCF), config.toml (`avservo simulate "
            "DIR/config.toml` repeats the avservo-plant run), metrics.json, figures/, report.md and report.html; with "
            "--render also frames.csv (every exposure: detected and true y_c), camera.mp4 (camera view with the "
            "desired and detected points, beside a side view of the arm) and camera_frame.png. Needs the extra "
            "avservo[mujoco] (mujoco, imageio, imageio-ffmpeg)."),
        epilog=("examples:  avservo mujoco --out mj  |  avservo mujoco --render --duration 5 --out mjr  |  "
                "avservo mujoco --render --task setpoint --out mjs.  Exit status: 0 done, 1 a run stopped early "
                "(partial results written), 2 bad option or config value, or avservo[mujoco] missing."))
    src = s.add_mutually_exclusive_group()
    add_preset(src, presets, f"start from a named preset, one of: {', '.join(presets)} (default: default)")
    add_config(src, "read the configuration from a TOML file (keys it omits come from its 'preset'); the run "
               "is always the sampled loop (sampling.mode is set to \"sampled\")")
    add_out(s, DEFAULT_OUT, f"output directory (default: {DEFAULT_OUT}); it must not exist or must be empty unless "
            "--force")
    add_force(s)
    add_duration(s, "simulated time in seconds (default: solver.duration of the config; with --render at most "
                 f"{RENDER_DEFAULT_S:g} s unless given)")
    s.add_argument("--render", action="store_true",
                   help="also run the loop on rendered camera frames (marker detection), and write a video")
    s.add_argument("--task", choices=TASKS, default="tracking",
                   help="tracking: the config's reference (default); setpoint: the reference held at its initial "
                   "value r(0) (regulation, where the loop settles and the detector's error is what is left)")
    s.add_argument("--resolution", metavar="WxH", type=_resolution, default=(320, 240),
                   help="rendered image size in pixels (default 320x240); the paper's sensor is 640x480 pixels of "
                   "alpha_i px/m, so 320x240 bins 2x2 of them")
    s.add_argument("--timestep", metavar="H", type=_timestep, default=1e-3,
                   help="largest MuJoCo RK4 step in seconds (default 0.001, the controller period)")
    add_format(s, f"figure file format, one of: {', '.join(FORMATS)} (default: png)")
    s.add_argument("--video", choices=("mp4", "gif", "none"), default="mp4",
                   help="with --render: the video format (default mp4 via imageio-ffmpeg; gif via imageio)")
    s.set_defaults(func=cmd_mujoco)
    return s


def cmd_mujoco(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo mujoco`: run `avservo.run.mujoco.Mujoco`; its exit status."""
    return Mujoco(args, argv).main()
