"""The output directory of the commands: --out checked before anything runs (one line, exit 2),
--workers validated first, the output written as a whole with manifest.json last, --force replacing
the whole output set, an interrupted or failed write leaving DIR as it was, every write atomic."""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from pathlib import Path

import pytest

from avservo import atomic
from avservo.cli.main import main
from avservo.output.outdir import MANIFEST, read_manifest

PKG = Path(__file__).resolve().parents[1] / "python" / "avservo"
SPEC = """
[base]
preset = "default"
set = { "solver.duration" = 0.2 }
[[axis]]
field = "camera.phi"
values = [0.5, 1.0]
"""
QUICK = {
    "simulate": ["simulate", "--preset", "default", "--duration", "0.2", "--no-figures"],
    "reproduce": ["reproduce", "--duration", "0.2", "--no-studies"],
    "sweep": ["sweep", "SPEC", "--no-figures"],
}


def _argv(cmd: str, tmp_path: Path, out: Path | str, *extra: str) -> list[str]:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    return [str(spec) if a == "SPEC" else a for a in QUICK[cmd]] + ["--out", str(out), *extra]


def _one_line(capsys, argv) -> str:
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 2, (rc, cap.err)
    assert cap.err.count("\n") == 1 and "Traceback" not in cap.err, cap.err
    assert "simulating" not in cap.out and "simulating" not in cap.err  # checked before anything ran
    return cap.err


def _files(d: Path) -> dict[str, bytes]:
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("cmd", sorted(QUICK))
def test_out_under_a_regular_file(cmd, capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    err = _one_line(capsys, _argv(cmd, tmp_path, f / "sub"))
    assert f"'{f}' is not a directory" in err
    err = _one_line(capsys, _argv(cmd, tmp_path, f))
    assert "exists and is not a directory" in err
    assert f.read_text() == "x"


@pytest.mark.parametrize("cmd", sorted(QUICK))
def test_out_in_an_unwritable_place(cmd, capsys, tmp_path):
    err = _one_line(capsys, _argv(cmd, tmp_path, "/proc/avservo-test/out"))  # nothing can be created in /proc, even as root
    assert "cannot write to --out '/proc/avservo-test/out'" in err


@pytest.mark.parametrize("cmd", ["reproduce", "sweep"])
@pytest.mark.parametrize("workers", ["0", "1000", "-3", "many"])
def test_workers_out_of_range_is_refused_first(cmd, workers, capsys, tmp_path):
    out = tmp_path / "o"
    argv = _argv(cmd, tmp_path, out, "--workers", workers)
    if cmd == "reproduce":
        argv.remove("--no-studies")
    err = _one_line(capsys, argv)
    assert "--workers" in err and "1 to 256" in err
    assert not out.exists()


def test_the_output_set_has_a_manifest_written_last(capsys, tmp_path):
    out = tmp_path / "o"
    assert main(_argv("simulate", tmp_path, out)) == 0
    man = read_manifest(out)
    assert man is not None and man["command"].startswith("avservo simulate --preset default")
    listed = {e["path"]: e for e in man["files"]}
    on_disk = _files(out)
    assert set(on_disk) == set(listed) | {MANIFEST}
    for rel, data in on_disk.items():
        if rel != MANIFEST:
            assert listed[rel]["bytes"] == len(data) and listed[rel]["sha256"] == hashlib.sha256(data).hexdigest(), rel
    assert not [p for p in tmp_path.iterdir() if "avservo-staging" in p.name]  # no staging left
    assert out.joinpath(MANIFEST).stat().st_mtime_ns >= max(p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file())


def test_force_replaces_the_whole_output_set(capsys, tmp_path):
    sampled = tmp_path / "sampled.toml"
    sampled.write_text('preset = "default"\n[sampling]\nmode = "sampled"\n[solver]\nduration = 0.3\n')
    out = tmp_path / "o"
    assert main(["simulate", str(sampled), "--out", str(out)]) == 0
    first = set(_files(out))
    assert {"frames.csv", "events.csv", "figures/frames_events.png"} <= first
    (out / "notes.txt").write_text("mine")  # a file of the user's
    (out / "figures" / "mine.png").write_bytes(b"png")
    assert main(["simulate", "--preset", "default", "--duration", "0.2", "--out", str(out), "--force"]) == 0
    now = set(_files(out))
    assert not {"frames.csv", "events.csv", "figures/frames_events.png"} & now  # no stale file of the first run
    assert (out / "notes.txt").read_text() == "mine" and (out / "figures" / "mine.png").read_bytes() == b"png"
    listed = {e["path"] for e in read_manifest(out)["files"]}
    assert now == listed | {MANIFEST, "notes.txt", "figures/mine.png"}
    # a third run without figures removes the figures of the second, not the user's
    assert main(["simulate", "--preset", "default", "--duration", "0.2", "--out", str(out), "--force", "--no-figures"]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["mine.png"]


@pytest.mark.parametrize("exc, rc", [(KeyboardInterrupt, 130), (OSError(28, "No space left on device"), 2)])
def test_a_run_that_fails_while_writing_leaves_the_output_as_it_was(exc, rc, capsys, tmp_path, monkeypatch):
    out = tmp_path / "o"
    argv = _argv("simulate", tmp_path, out)
    assert main(argv) == 0
    before = _files(out)
    capsys.readouterr()

    def boom(*a, **k):
        raise exc

    monkeypatch.setattr(atomic, "write_csv", boom)  # e.g. Ctrl-C or a full disk during signals.csv
    assert main(argv + ["--force", "--duration", "0.3"]) == rc
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    if rc == 2:
        assert "No space left on device" in err
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "spec.toml"]  # no staging directory left
    monkeypatch.undo()
    new = tmp_path / "new"  # a new --out: nothing at all is left
    monkeypatch.setattr(atomic, "write_csv", boom)
    assert main(_argv("simulate", tmp_path, new)) == rc
    assert not new.exists()


def test_a_killed_runs_staging_directory_is_removed_by_the_next_run(capsys, tmp_path):
    stale = tmp_path / ".o.avservo-staging-999999999-abc"  # no such process
    (stale / "figures").mkdir(parents=True)
    (stale / "signals.npz").write_bytes(b"")  # the 0-byte file a SIGKILL left
    live = tmp_path / f".o.avservo-staging-{os.getppid()}-abc"  # a running process's: kept
    live.mkdir()
    assert main(_argv("simulate", tmp_path, tmp_path / "o")) == 0
    assert not stale.exists() and live.is_dir()


def test_nothing_is_written_when_the_main_run_has_too_few_samples(capsys, tmp_path):
    bad = tmp_path / "short.toml"  # the step budget ends the run before its second output sample
    bad.write_text('preset = "default"\n[solver]\nduration = 1.0\nmax_steps = 5\noutput_dt = 0.5\n')
    out = tmp_path / "o"
    assert main(["reproduce", "--config", str(bad), "--no-studies", "--out", str(out)]) == 1
    assert "nothing written" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.toml"]


def test_every_package_write_goes_through_avservo_atomic():
    """No module writes a file directly; avservo.atomic writes to a temporary name and renames."""
    direct = re.compile(r"\.write_text\(|\.write_bytes\(|np\.save[zt]?\(|\bopen\([^)]*[\"'][wax]b?\+?[\"']|"
                        r"\.savefig\(|\.to_csv\(|\.to_parquet\(|pq\.write_table\(|iio\.imwrite\(")
    allowed = {
        "atomic.py": None,  # the implementation itself
        "figures.py": ["fig.savefig(buf"],  # into memory
        "mujoco_cmd.py": ['iio.imwrite("<bytes>"', "iio.imwrite(p,"],  # into memory; inside an atomic writer
        "study.py": ["pq.write_table(st, p", "pq.write_table(tab, p", 'open(self.out / ".lock", "a+")'],  # writers of IO.write_with; the lock
        "api.py": ['fig.savefig("run.png")'],  # a docstring
    }
    bad = []
    for f in sorted(PKG.glob("*.py")):
        ok = allowed.get(f.name, [])
        if ok is None:
            continue
        for i, line in enumerate(f.read_text().splitlines(), 1):
            if direct.search(line) and not line.lstrip().startswith("#") and not any(a in line for a in ok):
                if "IO." in line or "atomic." in line:
                    continue
                bad.append(f"{f.name}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)


def test_sigkill_while_writing_leaves_no_partial_output(tmp_path):
    """A SIGKILL in the middle of the writes (here: once signals.npz is staged, during the figures)
    leaves --out as it was: absent, or the complete earlier set."""
    import signal
    import subprocess
    import time

    out = tmp_path / "o"
    argv = [sys.executable, "-m", "avservo", "simulate", "--preset", "default", "--duration", "20", "--out", str(out)]
    for round_ in ("new", "force"):
        before = _files(out) if out.exists() else None
        p = subprocess.Popen(argv + (["--force"] if round_ == "force" else []), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        t0 = time.monotonic()
        staged = None
        while time.monotonic() - t0 < 120 and p.poll() is None:
            staged = next((d for d in tmp_path.glob(".o.avservo-staging-*") if (d / "signals.npz").is_file()), None)
            if staged is not None:
                break
            time.sleep(0.005)
        assert staged is not None, "the command finished before it could be killed"
        p.send_signal(signal.SIGKILL)
        p.wait()
        if before is None:
            assert not out.exists()
        else:
            assert _files(out) == before
        assert main(argv[3:] + ["--force"]) == 0  # the next run completes and sweeps the staging directory
        assert read_manifest(out) is not None and not list(tmp_path.glob(".o.avservo-staging-*"))


@pytest.mark.parametrize("entry", [["-m", "avservo"], ["-m", "avservo.cli"]])
@pytest.mark.parametrize("cmd", sorted(QUICK))
def test_both_entry_points_give_one_line(entry, cmd, tmp_path):
    import subprocess
    f = tmp_path / "afile"
    f.write_text("x")
    p = subprocess.run([sys.executable, *entry, *_argv(cmd, tmp_path, f / "sub")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "is not a directory" in p.stderr, p.stderr


def test_compare_checks_its_out_first(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    assert "a regular file" in _one_line(capsys, ["compare", "--quick", "--out", str(f / "sub")])
    assert "cannot write to --out '/proc/avservo-test/out'" in _one_line(
        capsys, ["compare", "--quick", "--out", "/proc/avservo-test/out"])
