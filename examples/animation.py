"""An animation: the arm in its plane beside the camera image, from Python and from the command line.

A sampled-data run (60 Hz camera, 0.5 px noise, 5 % dropped frames) is drawn two ways:

- from Python, `avservo.animate.animate(result, "run.gif")` (or ".mp4");
- from a saved run, as `avservo simulate` writes it: `avservo animate DIR --out run.mp4`.

Desired image point y_cd: green cross, dashed trail; the frame the controller used: blue circle,
solid trail. Writes OUT/run.gif, OUT/saved/ (the saved run) and OUT/saved.mp4 (saved.gif without
imageio-ffmpeg).

    python examples/animation.py [OUT] [--quick]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import avservo
from avservo import animate
from avservo import atomic
from avservo.cli.main import main as avservo_cli


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output directory (default: a new temporary directory)")
    ap.add_argument("--quick", action="store_true", help="a short run and few frames (the tests use it)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="avservo-example-"))
    out.mkdir(parents=True, exist_ok=True)
    T, fps = (2.0, 10) if args.quick else (10.0, 20)

    cfg = avservo.preset("default", {"solver": {"duration": T},
                                     "sampling": {"mode": "sampled", "seed": 3},
                                     "vision": {"rate": 60.0, "noise_std": 0.5, "drop_rate": 0.05}})
    res = avservo.simulate(cfg)

    # 1. from Python: real time (the default), trails of the last second, a small frame
    info = animate.animate(res, out / "run.gif", fps=fps, trail=1.0, size=(560, 280))
    print(f"run.gif: {info['frames']} frames, {info['video_s']:g} s of video for {info['t1'] - info['t0']:g} s "
          f"simulated, {info['bytes'] / 1e3:.0f} kB, {info['wall_s']:.2f} s to render")

    # 2. the command line on a saved run: `avservo simulate` writes it, `avservo animate` draws it
    cfg_file = out / "sampled.toml"
    atomic.write_text(cfg_file, avservo.dump_config(cfg))
    saved = out / "saved"
    rc = avservo_cli(["simulate", str(cfg_file), "--out", str(saved), "--force", "--no-figures"])
    assert rc == 0, rc
    try:
        import imageio_ffmpeg  # noqa: F401  (an .mp4 needs it; a .gif needs only Pillow)
        video = out / "saved.mp4"
    except ImportError:
        video = out / "saved.gif"
    rc = avservo_cli(["animate", str(saved), "--out", str(video), "--force", "--fps", str(fps),
                      "--duration", str(T / 2)])          # twice real time
    assert rc == 0, rc
    return info


if __name__ == "__main__":
    main()
