"""`avservo` command line: help texts and one-line errors (exit code 2, no traceback)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import avservo
from avservo.cli.main import main

OPTIONS = ("--out", "--force", "--preset", "--config", "--duration", "--format", "--quick", "--no-studies", "--workers")


def _err(capsys, argv) -> tuple[int, str]:
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.err


def _one_line_error(rc: int, err: str):
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert "error" in lines[0]
    return lines[0]


def test_top_level_help(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "reproduce" in out and "usage: avservo" in out


def test_reproduce_help_explains_every_option(capsys):
    assert main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in OPTIONS:
        assert opt in out, opt
    for name in avservo.PRESETS:
        assert name in out
    for fmt in ("png", "svg", "pdf"):
        assert fmt in out
    assert "avservo-out" in out  # the default DIR


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "reproduce" in capsys.readouterr().out


def test_unknown_preset(capsys, tmp_path):
    line = _one_line_error(*_err(capsys, ["reproduce", "--preset", "nosuch", "--out", str(tmp_path / "o")]))
    assert "nosuch" in line
    for name in avservo.PRESETS:
        assert name in line


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf", "abc"])
def test_bad_duration(capsys, tmp_path, value):
    line = _one_line_error(*_err(capsys, ["reproduce", f"--duration={value}", "--out", str(tmp_path / "o")]))
    assert "--duration" in line and value in line
    assert "> 0" in line
    assert not (tmp_path / "o").exists()


def test_bad_format(capsys, tmp_path):
    line = _one_line_error(*_err(capsys, ["reproduce", "--format", "jpg", "--out", str(tmp_path / "o")]))
    assert "jpg" in line and "png" in line and "svg" in line and "pdf" in line


def test_existing_dir_without_force(capsys, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    line = _one_line_error(*_err(capsys, ["reproduce", "--out", str(out), "--duration", "1"]))
    assert str(out) in line and "--force" in line
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_force_overwrites_into_existing_dir(capsys, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    assert main(["reproduce", "--out", str(out), "--duration", "0.5", "--no-studies", "--force"]) == 0
    assert (out / "keep.txt").read_text() == "x"
    assert (out / "report.html").is_file()


def test_bad_toml_value(capsys, tmp_path):
    cfg = tmp_path / "bad.toml"
    text = avservo.dump_config(avservo.preset("default"))
    text = text.replace("phi = 1.0", "phi = 3.0")
    assert "phi = 3.0" in text
    cfg.write_text(text)
    line = _one_line_error(*_err(capsys, ["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o")]))
    assert "camera.phi" in line and "3" in line
    assert "pi" in line.lower() or "1.57" in line  # names the valid range (-pi/2, pi/2)


def test_unknown_toml_key(capsys, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(avservo.dump_config(avservo.preset("default")) + "\n[extra]\nfoo = 1\n")
    line = _one_line_error(*_err(capsys, ["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o")]))
    assert "extra" in line


def test_toml_syntax_error(capsys, tmp_path):
    cfg = tmp_path / "broken.toml"
    cfg.write_text("[camera\nf = ")
    line = _one_line_error(*_err(capsys, ["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o")]))
    assert "broken.toml" in line and "TOML" in line


def test_missing_config_file(capsys, tmp_path):
    line = _one_line_error(*_err(capsys, ["reproduce", "--config", str(tmp_path / "none.toml"),
                                          "--out", str(tmp_path / "o")]))
    assert "none.toml" in line and "not found" in line


def test_preset_and_config_are_exclusive(capsys, tmp_path):
    line = _one_line_error(*_err(capsys, ["reproduce", "--preset", "default", "--config", "x.toml"]))
    assert "--config" in line and "--preset" in line


def test_subprocess_error_has_no_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "avservo.cli", "reproduce", "--preset", "nosuch",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert "nosuch" in p.stderr


def test_config_file_preset_key_sets_provenance_base(tmp_path):
    import argparse

    from avservo.cli.options import config_from_args
    f = tmp_path / "p.toml"
    f.write_text('preset = "paper"\n')
    cfg, source, base = config_from_args(argparse.Namespace(config=str(f), preset=None, duration=None))
    assert base == "paper" and "p.toml" in source
    assert cfg.control.gamma_1 == avservo.preset("paper").control.gamma_1
    f.write_text(avservo.dump_config(avservo.preset("default")))
    assert config_from_args(argparse.Namespace(config=str(f), preset=None, duration=None))[2] == "default"


@pytest.mark.parametrize("command", ["sweep", "compare", "simulate", "reproduce"])
def test_help_is_wrapped_to_the_terminal_width(command):
    """Every command's help fits the terminal (COLUMNS) as argparse's own does; the TOML examples of sweep
    and compare are kept as written (their lines are short), the paragraphs are refilled."""
    def help_lines(columns: int) -> list[str]:
        env = {k: v for k, v in __import__("os").environ.items() if k != "COLUMNS"}
        p = subprocess.run([sys.executable, "-m", "avservo", command, "--help"], capture_output=True, text=True,
                           timeout=60, env={**env, "COLUMNS": str(columns)})
        assert p.returncode == 0, p.stderr
        return p.stdout.splitlines()

    from avservo.cli import compare, sweep
    verbatim = {"    " + ln for ln in (compare.CONFIG_EXAMPLE + sweep.SPEC_EXAMPLE).splitlines()}
    narrow, wide = help_lines(70), help_lines(160)
    prose = [ln for ln in narrow if ln not in verbatim]
    assert max(len(ln) for ln in prose) <= 70, max(prose, key=len)
    assert max(len(ln) for ln in wide) > 110         # refilled to the wider terminal, not to a fixed width
    if command in ("sweep", "compare"):
        assert any(ln.startswith("    [base]") for ln in narrow)   # the TOML example, verbatim


def test_compare_defaults_its_output_directory(capsys):
    assert main(["compare", "--help"]) == 0
    assert "(default: avservo-compare)" in " ".join(capsys.readouterr().out.split())
    from avservo.cli.main import build_parser
    args = build_parser().parse_args(["compare", "--quick"])
    assert args.out == "avservo-compare"
