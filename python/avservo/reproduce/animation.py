"""The animation `avservo reproduce` writes of its main run (animation.gif).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avservo.output.errors import one_line

if TYPE_CHECKING:
    from avservo.output.document import FileEntry


#: The animation `avservo reproduce` writes of its main run: its first REPRO_WINDOW_S simulated seconds at
#: twice real time (at most 5 s of video), small, as a GIF (Pillow only, no ffmpeg needed).
REPRO_FILE, REPRO_WINDOW_S, REPRO_FPS, REPRO_SIZE = "animation.gif", 10.0, 10.0, (560, 280)


def reproduce_animation(res: Any, out: Path, files: list[FileEntry]) -> dict[str, Any]:
    """Write ``out/animation.gif`` of a reproduce main run (a Result, or the partial result of a run that
    stopped) and list it in ``files``; never raises (a failure is returned as {"error": ...} and warned
    about: the animation must not cost the run's other files)."""
    from avservo import animate as AN

    try:
        run = AN.from_result(res)
        window = min(REPRO_WINDOW_S, float(run.t[-1] - run.t[0]))
        info = AN.animate(run, out / REPRO_FILE, fps=REPRO_FPS, duration=max(min(0.5 * window, 5.0), 2 / REPRO_FPS),
                          end=float(run.t[0]) + window, size=REPRO_SIZE)
    except Exception as e:  # noqa: BLE001
        print(f"avservo reproduce: warning: {REPRO_FILE} not written: {one_line(e)}", file=sys.stderr)
        return {"error": one_line(e)}
    files.append((REPRO_FILE, f"animation of the main run's first {info['t1'] - info['t0']:g} s "
                  f"({info['speed']:.2g}x real time): the arm in its plane beside the camera image, desired (green) "
                  "and measured (blue) image points with their trails; `avservo animate DIR --out FILE.mp4` draws "
                  "others"))
    return {k: info[k] for k in ("file", "frames", "fps", "video_s", "t0", "t1", "speed", "bytes", "wall_s")}
