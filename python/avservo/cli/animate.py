"""`avservo animate RESULT_OR_DIR --out FILE.gif|mp4`: the arm in its plane beside the camera image,
with the desired and the measured image points and their trails (argparse glue around
[`avservo.animate`][avservo.animate]).

Exit status: 0 written; 1 the rendering or encoding failed (nothing left at FILE); 2 a bad option, a
path that holds no saved run, an unknown extension or an output that cannot be written (checked before
anything is rendered); 130 interrupted (nothing left at FILE).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from avservo.cli.options import add_force, add_out, positive_seconds, workers
from avservo.output.errors import UsageError, one_line


#: Show a progress bar from this many frames on.
PROGRESS_FROM = 60


def _size(s: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in s.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not WIDTHxHEIGHT in pixels, e.g. 640x320") from None
    if not (160 <= w <= 7680 and 90 <= h <= 4320):
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected 160x90 to 7680x4320 pixels")
    return w, h


def _fps(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number; expected frames per second > 0") from None
    if not (math.isfinite(v) and 0 < v <= 240):
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected frames per second in (0, 240]")
    return v


def _seconds(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number of seconds") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{s} is not a finite number of seconds")
    return v


def _nonneg_seconds(s: str) -> float:
    v = _seconds(s)
    if v < 0:
        raise argparse.ArgumentTypeError(f"{s} is out of range; expected seconds >= 0")
    return v


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the `animate` subcommand to the subparsers of ``avservo``."""
    from avservo.animate import DEFAULT_FPS, DEFAULT_SIZE, MAX_DEFAULT_VIDEO_S

    a: argparse.ArgumentParser = sub.add_parser(
        "animate", help="animate a saved run: the arm in its plane beside the camera image (GIF or MP4)",
        description=(
            "Draw a saved run as a video: left, the arm in its plane (links, the end effector's trail, the desired "
            "point mapped through the true camera); right, the camera image with the desired point y_cd (green "
            "cross, dashed trail) and the measured one (blue circle, solid trail; the frame the controller used in "
            "sampled mode). RESULT_OR_DIR is a Result saved by Result.save (read with avservo.load_result), the output "
            "directory of `avservo simulate` or `avservo reproduce` (its signals.npz and config.toml), or that "
            "signals.npz. The format comes from FILE's extension: .gif "
            "(Pillow) or .mp4 (H.264, needs imageio-ffmpeg). FILE is written to a temporary name, then renamed."),
        epilog=(
            "examples:  avservo animate run1 --out run1.gif  |  avservo animate run1 --out run1.mp4 --fps 30 "
            "--duration 20  |  avservo animate avservo-out --out first10s.gif --end 10 --stride 5.  "
            "Exit status: 0 written, 1 rendering failed, 2 bad option, path or output, 130 interrupted."))
    a.add_argument("source", metavar="RESULT_OR_DIR", help="a saved run: a file or directory written by Result.save, "
                   "an output directory of `avservo simulate` or `avservo reproduce`, or its signals.npz")
    add_out(a, help="the video to write (.gif or .mp4); missing parent directories are made", metavar="FILE.gif|mp4",
            required=True)
    add_force(a, "replace FILE if it exists")
    a.add_argument("--fps", metavar="N", type=_fps, default=DEFAULT_FPS,
                   help=f"frames per second of the video (default: {DEFAULT_FPS:g}; a GIF stores frame times in "
                   "1/100 s, so 10, 20, 25 or 50 play exactly)")
    span = a.add_mutually_exclusive_group()
    span.add_argument("--duration", metavar="S", type=positive_seconds, default=None,
                      help="length of the video in seconds: duration x fps frames spread evenly over the window "
                      f"(default: the window in real time, at most {MAX_DEFAULT_VIDEO_S:g} s of video)")
    span.add_argument("--stride", metavar="N", type=workers, default=None,
                      help="one frame every N output samples of the run instead (the video then lasts frames / fps)")
    a.add_argument("--start", metavar="S", type=_seconds, default=None,
                   help="first simulated time to show [s] (default: the start of the run)")
    a.add_argument("--end", metavar="S", type=_seconds, default=None,
                   help="last simulated time to show [s] (default: the end of the run)")
    a.add_argument("--trail", metavar="S", type=_nonneg_seconds, default=None,
                   help="length of the trails in simulated seconds (default: a quarter of the window, at most 5 s)")
    a.add_argument("--size", metavar="WxH", type=_size, default=DEFAULT_SIZE,
                   help=f"frame size in pixels (default: {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}; odd sides are rounded up)")
    a.set_defaults(func=cmd_animate)
    return a


def check_output(out: Path, force: bool) -> None:
    """Refuse (UsageError) an output file that cannot be written, before anything is rendered: an existing
    directory, an existing file without ``force``, a parent that is a file or is not writable."""
    if out.is_dir():
        raise UsageError(f"--out '{out}' is a directory; give a file name ending in .gif or .mp4")
    if out.exists() and not force:
        raise UsageError(f"--out '{out}' already exists; use --force to replace it, or choose another --out")
    anc = out.parent
    while not anc.exists():
        if anc.is_symlink():  # a dangling link
            raise UsageError(f"--out '{out}': '{anc}' is a broken symbolic link")
        anc = anc.parent
    if not anc.is_dir():
        raise UsageError(f"--out '{out}': '{anc}' is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"--out '{out}': cannot write into '{anc}' (permission denied)")


def _make_parent(out: Path) -> None:
    """Make FILE's directory and prove that a file can be created in it (a read-only file system, ...)."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".probe", dir=out.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise UsageError(f"--out '{out}': cannot write there ({one_line(e)})") from None


def cmd_animate(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """`avservo animate`: render the video; its exit status (a UsageError: one line, 2)."""
    try:
        return _run(args)
    except UsageError as e:  # also caught by cli.main; here too for `python -m avservo.cli` (a second cli module)
        print(f"avservo animate: error: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from avservo import animate as AN

    out = Path(args.out)
    try:
        fmt = AN.output_format(out)
        check_output(out, args.force)
        run = AN.load_run(args.source)
        idx = AN.frame_indices(run.t, fps=args.fps, duration=args.duration, stride=args.stride, start=args.start,
                               end=args.end)
    except AN.AnimationError as e:
        raise UsageError(str(e)) from None
    _make_parent(out)

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True, highlight=False)
    n = len(idx)
    t0 = time.perf_counter()
    kw = dict(fps=args.fps, duration=args.duration, stride=args.stride, start=args.start, end=args.end,
              trail=args.trail, size=args.size)
    try:
        if n >= PROGRESS_FROM:
            with Progress(TextColumn("[bold]animating[/]"), BarColumn(), MofNCompleteColumn(), TextColumn("frames"),
                          TimeElapsedColumn(), console=console, transient=True) as prog:
                task = prog.add_task("frames", total=n)
                info = AN.animate(run, out, progress=lambda i, total: prog.update(task, completed=i), **kw)
        else:
            info = AN.animate(run, out, **kw)
    except AN.AnimationError as e:
        raise UsageError(str(e)) from None
    except (OSError, RuntimeError, ValueError) as e:  # an encoder failure, a full disk: nothing is left at FILE
        print(f"avservo animate: error: could not write '{out}': {type(e).__name__}: {one_line(e)}", file=sys.stderr)
        return 1
    w, h = info["size"]
    print(f"wrote {out} ({fmt[1:]}, {info['frames']} frames {w}x{h} at {info['fps']:g} fps, {info['video_s']:.3g} s of "
          f"video for t = {info['t0']:g} to {info['t1']:g} s, {info['speed']:.3g}x real time; "
          f"{info['bytes'] / 1e3:.0f} kB in {time.perf_counter() - t0:.1f} s)")
    return 0
