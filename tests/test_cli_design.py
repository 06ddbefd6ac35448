"""`avservo design CONFIG.toml --out DESIGNED.toml`: the written TOML loads as the config avservo.design returns,
reproduces its runs bit for bit, carries a reason for every setting it prints; bad input is one line, exit 2,
nothing written."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo.cli.main import main
from avservo.design import read_reasons

CAMERA = """preset = "default"

[sampling]
mode = "sampled"

[vision]
rate = 30.0
latency = 0.066
noise_std = 0.5

[solver]
duration = 3.0
"""


@pytest.fixture(scope="module")
def designed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    d = tmp_path_factory.mktemp("design")
    cam = d / "camera.toml"
    cam.write_text(CAMERA)
    out = d / "designed.toml"
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["design", str(cam), "--out", str(out)])
    assert rc == 0
    return cam, out, buf.getvalue()


def test_the_written_toml_is_the_design_and_reproduces_bit_for_bit(designed: tuple[Path, Path, str]) -> None:
    cam, out, _ = designed
    loaded = avservo.load_config(out)
    want = avservo.design(avservo.load_config(cam))
    assert loaded == want
    assert loaded.compensation.predictor and loaded.start.theta0 == "identify"
    a, b = avservo.simulate(loaded), avservo.simulate(want)
    for name in ("e_c", "tau", "theta_1", "theta_2", "a_hat"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_the_reasons_are_in_the_file_and_printed(designed: tuple[Path, Path, str]) -> None:
    cam, out, printed = designed
    kept = read_reasons(out.read_text())
    want = avservo.design(avservo.load_config(cam), explain=True)
    assert kept == [r.line() for r in want.reasons] and len(kept) >= 10
    for line in kept:
        assert "  " + line in printed
    assert f"wrote {out}" in printed


@pytest.mark.parametrize("argv, words", [
    (["design", "{dir}/missing.toml", "--out", "{dir}/x.toml"], "not found"),
    (["design", "{cam}", "--out", "{dir}"], "is a directory"),
    (["design", "{cam}", "--out", "{dir}/no/such/x.toml"], "does not exist"),
    (["design", "{cam}", "--out", "{out}"], "exists; use --force"),
    (["design", "{cam}", "--out", "{dir}/x.toml", "--trials", "3"], "add --search"),
    (["design", "{cam}", "--out", "{dir}/x.toml", "--search", "--trials", "0"], "out of range"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(designed: tuple[Path, Path, str], argv: list[str],
                                                         words: str, capsys: pytest.CaptureFixture[str]) -> None:
    cam, out, _ = designed
    before = out.read_text()
    argv = [a.format(dir=out.parent, cam=cam, out=out) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (out.parent / "x.toml").exists() and out.read_text() == before


def test_a_config_the_variant_cannot_run_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cam = tmp_path / "kelly.toml"
    cam.write_text(CAMERA + '\n[controller]\nkind = "kelly"\n')
    assert main(["design", str(cam), "--out", str(tmp_path / "d.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and not (tmp_path / "d.toml").exists()
