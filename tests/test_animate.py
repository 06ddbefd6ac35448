"""`avservo animate RESULT_OR_DIR --out FILE.gif|mp4` and avservo.animate: frames, formats, the picture
(blitted frames equal a full draw), one-line errors with exit code 2 before anything is rendered, atomic
writes (an interrupted render leaves nothing), and no pyplot."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import animate as AN
from avservo.cli.main import main

SHORT = {"solver": {"duration": 2.0}}


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("anim") / "run"
    assert main(["simulate", "--preset", "default", "--duration", "2", "--out", str(d), "--no-figures"]) == 0
    return d


def _leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.startswith("."))


def test_gif_real_time_by_default(sim_dir: Path, tmp_path: Path, capsys):
    from PIL import Image
    out = tmp_path / "run.gif"
    assert main(["animate", str(sim_dir), "--out", str(out), "--fps", "10"]) == 0
    assert "wrote" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.size == AN.DEFAULT_SIZE
        assert im.n_frames == 20                      # 2 s at 10 fps, real time
        assert im.info["duration"] == 100 and im.info["loop"] == 0
    assert _leftovers(tmp_path) == []


def test_mp4_with_stride_window_and_size(sim_dir: Path, tmp_path: Path):
    import imageio_ffmpeg
    out = tmp_path / "sub" / "dir" / "run.mp4"           # missing parents are made
    assert main(["animate", str(sim_dir / "signals.npz"), "--out", str(out), "--stride", "10", "--start", "0.5",
                 "--end", "1.5", "--size", "321x181", "--fps", "25"]) == 0
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n == 11 and secs == pytest.approx(11 / 25, abs=0.05)   # samples 50, 60, ..., 150 of the 0.01 s grid
    gen = imageio_ffmpeg.read_frames(str(out))
    meta = next(gen)
    assert tuple(meta["size"]) == (322, 182)          # odd sides rounded up for H.264
    frame = np.frombuffer(next(gen), dtype=np.uint8).reshape(182, 322, 3)
    assert frame.mean() > 200                         # mostly white background, something drawn
    gen.close()


def test_frame_indices():
    t = np.arange(0.0, 100.0 + 1e-9, 0.01)
    k = AN.frame_indices(t, fps=20)                   # a long run: at most 10 s of video
    assert len(k) == 200 and k[0] == 0 and k[-1] == len(t) - 1
    assert np.all(np.diff(k) > 0)
    k = AN.frame_indices(t, fps=10, start=1.0, end=3.0)   # real time within the window
    assert len(k) == 20 and t[k[0]] == pytest.approx(1.0) and t[k[-1]] == pytest.approx(3.0)
    assert np.allclose(t[k], np.linspace(1.0, 3.0, 20), atol=0.005 + 1e-12)  # the nearest samples
    assert list(AN.frame_indices(t, stride=2500)) == [0, 2500, 5000, 7500, 10000]
    for kw in ({"fps": 0}, {"start": 5.0, "end": 5.0}, {"start": 200.0}, {"stride": 0},
               {"duration": 1.0, "stride": 2}, {"duration": -1.0}):
        with pytest.raises(AN.AnimationError):
            AN.frame_indices(t, **kw)


def test_blitted_frames_equal_a_full_draw():
    res = avservo.simulate(avservo.preset("default", SHORT))
    run = AN.from_result(res)
    idx = AN.frame_indices(run.t, fps=5)
    sc = AN._Scene(run, idx, None, AN.DEFAULT_SIZE)
    blitted = [f.copy() for f in sc.frames_rgb()]
    for a in sc.artists:
        a.set_animated(False)
    for j in (1, len(idx) - 1):
        sc.update(idx[j])
        sc.fig.canvas.draw()
        full = np.asarray(sc.fig.canvas.buffer_rgba())[..., :3]
        differ = np.any(full != blitted[j], axis=2).mean()
        assert differ < 2e-3, differ                 # only where a trace crosses a spine or a grid line
    # the picture: the desired (green) and measured (blue) points are drawn
    last = blitted[-1].astype(int)
    green = (last[..., 1] > 120) & (last[..., 0] < 90) & (last[..., 2] < 90)
    blue = (last[..., 2] > 150) & (last[..., 0] < 80)
    assert green.sum() > 20 and blue.sum() > 20


def test_sampled_result_and_animation_object(tmp_path: Path):
    cfg = avservo.preset("default", {**SHORT, "sampling": {"mode": "sampled"},
                                     "vision": {"rate": 120.0, "latency": 0.004, "noise_std": 0.3, "drop_rate": 0.05}})
    res = avservo.simulate(cfg)
    assert np.isnan(res.y_c_meas[0]).all()            # before the first frame: nothing measured yet
    info = AN.animate(res, tmp_path / "s.gif", fps=10, duration=1.0, trail=0.5)
    assert info["frames"] == 10 and info["speed"] == pytest.approx(2.0, rel=0.01) and info["trail_s"] == 0.5
    anim = AN.animation(res, fps=5, duration=1.0)
    html = anim.to_jshtml()                           # what a notebook shows
    assert "<img" in html and html.count("frames[") >= 5


def test_errors_are_one_line_exit_2_and_leave_nothing(sim_dir: Path, tmp_path: Path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    (tmp_path / "exists.gif").write_bytes(b"old")
    cases = [
        ([str(tmp_path / "nope"), "--out", str(tmp_path / "a.gif")], "does not exist"),
        ([str(tmp_path), "--out", str(tmp_path / "a.gif")], "saved run"),   # also once avservo.load_result exists
        ([str(sim_dir / "config.toml"), "--out", str(tmp_path / "a.gif")], "not a saved run"),
        ([str(sim_dir), "--out", str(tmp_path / "a.avi")], "unknown extension '.avi'"),
        ([str(sim_dir), "--out", str(tmp_path / "a")], "unknown extension"),
        ([str(sim_dir), "--out", str(f / "a.gif")], "is not a directory"),
        ([str(sim_dir), "--out", str(f / "deeper" / "a.gif")], "is not a directory"),
        ([str(sim_dir), "--out", "/proc/avservo-test/a.gif"], "cannot write there"),
        ([str(sim_dir), "--out", str(tmp_path / "exists.gif")], "already exists; use --force"),
        ([str(sim_dir), "--out", str(tmp_path / "a.gif"), "--start", "5"], "is empty"),
        ([str(sim_dir), "--out", str(tmp_path / "a.gif"), "--fps", "-1"], "--fps"),
        ([str(sim_dir), "--out", str(tmp_path / "a.gif"), "--size", "10x10"], "--size"),
        ([str(sim_dir), "--out", str(tmp_path / "a.gif"), "--duration", "1", "--stride", "2"], "not allowed"),
    ]
    for args, msg in cases:
        rc = main(["animate", *args])
        err = capsys.readouterr().err
        assert rc == 2, (args, err)
        assert msg in err and err.count("\n") == 1 and err.startswith("avservo animate: error:"), (args, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists.gif", "file.txt"]
    assert (tmp_path / "exists.gif").read_bytes() == b"old"
    assert main(["animate", str(sim_dir), "--out", str(tmp_path / "exists.gif"), "--force", "--fps", "5"]) == 0
    assert (tmp_path / "exists.gif").read_bytes()[:6] == b"GIF89a"


def test_truncated_npz_is_a_usage_error(sim_dir: Path, tmp_path: Path, capsys):
    d = tmp_path / "broken"
    d.mkdir()
    (d / "config.toml").write_bytes((sim_dir / "config.toml").read_bytes())
    (d / "signals.npz").write_bytes((sim_dir / "signals.npz").read_bytes()[:200])
    assert main(["animate", str(d), "--out", str(tmp_path / "a.gif")]) == 2
    assert "not a readable npz file" in capsys.readouterr().err


def test_ctrl_c_leaves_nothing(sim_dir: Path, tmp_path: Path):
    out = tmp_path / "long.gif"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # 3000 frames: far longer than the wait below
    p = subprocess.Popen([sys.executable, "-m", "avservo.cli", "animate", str(sim_dir), "--out", str(out), "--fps", "50",
                          "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    t0 = time.monotonic()
    while not any(n.startswith(".long.gif.") for n in os.listdir(tmp_path)):  # rendering has begun
        assert p.poll() is None and time.monotonic() - t0 < 60
        time.sleep(0.05)
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert os.listdir(tmp_path) == []


def test_no_pyplot_and_backend_untouched(tmp_path: Path):
    code = f"""
import sys, matplotlib
matplotlib.rcParams["backend"] = "svg"
import avservo
from avservo import animate, animate_cmd
from avservo.cli import main
res = avservo.simulate(avservo.preset("default", {{"solver": {{"duration": 0.5}}}}))
animate.animate(res, {str(tmp_path / 'x.gif')!r}, fps=10)
assert "matplotlib.pyplot" not in sys.modules, "pyplot imported"
assert matplotlib.rcParams["backend"] == "svg", matplotlib.rcParams["backend"]
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_other_saved_results_go_to_load_result(tmp_path: Path, monkeypatch):
    """A path that is not a command's output directory is handed to avservo.load_result where it exists."""
    res = avservo.simulate(avservo.preset("default", {"solver": {"duration": 0.5}}))
    saved = tmp_path / "result.bin"
    saved.write_bytes(b"x")
    with pytest.raises(AN.AnimationError, match="not a saved run"):
        AN.load_run(saved)
    seen = []

    def load_result(p):
        seen.append(Path(p))
        if Path(p).name != "result.bin":
            raise ValueError("unknown format")
        return res

    monkeypatch.setattr(avservo, "load_result", load_result, raising=False)
    run = AN.load_run(saved)
    assert seen == [saved] and np.array_equal(run.t, res.t) and run.l1 == res.config.arm.l1
    with pytest.raises(AN.AnimationError, match="not a saved run: unknown format"):
        AN.load_run(tmp_path)


def test_a_result_saved_by_result_save(tmp_path: Path, capsys):
    res = avservo.simulate(avservo.preset("default", {"solver": {"duration": 1.0}}))
    saved = res.save(tmp_path / "result")
    out = tmp_path / "result.gif"
    assert main(["animate", str(saved), "--out", str(out), "--fps", "10"]) == 0, capsys.readouterr().err
    from PIL import Image
    with Image.open(out) as im:
        assert im.n_frames == 10
    run = AN.load_run(saved)
    assert np.array_equal(run.q, res.q) and np.array_equal(run.y_cd, res.y_cd)
