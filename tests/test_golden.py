"""Golden outputs: the behaviour a refactor must not change (issue 18).

Recorded on main before the package was reorganised:
- `avservo simulate` of every preset, continuous and sampled, short runs: every array of
  signals.npz bit-identical, and report.md identical except the lines that carry wall times;
- `avservo reproduce --quick --duration 2` and `avservo compare --quick`: report.md identical
  except the lines that carry wall times.

Regenerate only when a change of behaviour is intended and stated:
    .venv/bin/python tests/test_golden.py --record
"""
from __future__ import annotations

import re
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).parent / "golden"

# simulated seconds per preset: short enough for CI, long enough to exercise every block
# (the 'paper' preset's gamma = 10 is stiff: a fraction of a second)
DURATION = {"paper": 0.05}
DEFAULT_DURATION = 2.0
MODES = ("continuous", "sampled")
# presets that run in one loop only (the real-camera variant acts in the sampled loop)
ONLY = {"real_camera": ("sampled",)}


def _modes(preset: str) -> tuple[str, ...]:
    return ONLY.get(preset, MODES)

# wall-clock quantities: masked on the lines that report wall time, and in the table "Cost per run"
_TIME_QTY = re.compile(r"\d+(\.\d+)?(e[+-]?\d+)? ?(min|ms|s)\b")
_WALL_LINE = re.compile(r"wall time|simulation time|command time|runs/s|Total: |\bin \d+(\.\d+)? s\b")
_NUMBER = re.compile(r"\d+(\.\d+)?(e[+-]?\d+)?")


def _presets() -> tuple[str, ...]:
    import avservo
    return tuple(avservo.PRESETS)


def _stable(md: str, out: Path) -> list[str]:
    """report.md with wall-clock quantities masked and the output and work directories replaced by placeholders."""
    lines, in_cost = [], False
    for ln in md.replace(str(out), "<OUT>").replace(str(out.parent), "<WORK>").splitlines():
        if ln.startswith("## "):
            in_cost = ln.strip() == "## Cost per run"
        if in_cost and ln.startswith("| ") and not ln.startswith("| controller"):
            cells = ln.split("|")
            ln = "|".join(cells[:2] + [_NUMBER.sub("<T>", c) for c in cells[2:]])
        elif _WALL_LINE.search(ln):
            ln = re.sub(r"\d+(\.\d+)? runs/s", "<R> runs/s", _TIME_QTY.sub("<T>", ln))
        lines.append(ln)
    return lines


def _simulate(preset: str, mode: str, work: Path) -> Path:
    from avservo.cli import main
    cfg = work / f"{preset}-{mode}.toml"
    dur = DURATION.get(preset, DEFAULT_DURATION)
    cfg.write_text(f'preset = "{preset}"\n\n[sampling]\nmode = "{mode}"\n\n[solver]\nduration = {dur}\n')
    out = work / f"sim-{preset}-{mode}"
    rc = main(["simulate", str(cfg), "--out", str(out), "--no-figures"])
    assert rc in (0, 1), f"avservo simulate {preset} {mode}: exit {rc}"
    return out


def _reproduce(work: Path) -> Path:
    from avservo.cli import main
    out = work / "reproduce"
    assert main(["reproduce", "--out", str(out), "--duration", "2", "--quick"]) in (0, 1)
    return out


def _compare(work: Path) -> Path:
    from avservo.cli import main
    out = work / "compare"
    assert main(["compare", "--quick", "--out", str(out)]) == 0
    return out


def _npz_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def record() -> None:
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if GOLDEN.exists():
            shutil.rmtree(GOLDEN)
        GOLDEN.mkdir()
        for p in _presets():
            for m in _modes(p):
                out = _simulate(p, m, work)
                np.savez_compressed(GOLDEN / f"sim-{p}-{m}.npz", **_npz_arrays(out / "signals.npz"))
                (GOLDEN / f"sim-{p}-{m}.md").write_text("\n".join(_stable((out / "report.md").read_text(), out)) + "\n")
        for name, fn in (("reproduce", _reproduce), ("compare", _compare)):
            out = fn(work)
            (GOLDEN / f"{name}.md").write_text("\n".join(_stable((out / "report.md").read_text(), out)) + "\n")
    print(f"recorded {len(list(GOLDEN.iterdir()))} files in {GOLDEN}")


def _same_lines(got: list[str], want_file: Path) -> None:
    want = want_file.read_text().splitlines()
    if got != want:
        import difflib
        diff = "\n".join(list(difflib.unified_diff(want, got, "golden", "now", lineterm="", n=1))[:60])
        pytest.fail(f"{want_file.name} changed:\n{diff}")


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("golden")


@pytest.mark.parametrize("preset,mode", [(p, m) for p in ("paper", "default") for m in MODES] + [("real_camera", "sampled")])
def test_simulate_is_bit_identical(preset: str, mode: str, work: Path) -> None:
    assert preset in _presets()
    out = _simulate(preset, mode, work)
    got = _npz_arrays(out / "signals.npz")
    want = _npz_arrays(GOLDEN / f"sim-{preset}-{mode}.npz")
    assert sorted(got) == sorted(want), "the set of arrays in signals.npz changed"
    for k, w in want.items():
        g = got[k]
        assert g.dtype == w.dtype and g.shape == w.shape, f"{k}: {g.dtype}{g.shape} against {w.dtype}{w.shape}"
        if g.dtype.kind == "f":
            bad = ~((g == w) | (np.isnan(g) & np.isnan(w)))
            assert not bad.any(), f"{k}: {bad.sum()} values differ, max |diff| {np.nanmax(np.abs(g - w)):.3g}"
        else:
            assert np.array_equal(g, w), f"{k} differs"
    _same_lines(_stable((out / "report.md").read_text(), out), GOLDEN / f"sim-{preset}-{mode}.md")


def test_every_preset_has_a_golden_record() -> None:
    for p in _presets():
        for m in _modes(p):
            assert (GOLDEN / f"sim-{p}-{m}.npz").is_file(), f"no golden record for preset {p!r}, {m}"
            assert zipfile.is_zipfile(GOLDEN / f"sim-{p}-{m}.npz")


def test_reproduce_quick_report_is_unchanged(work: Path) -> None:
    out = _reproduce(work)
    _same_lines(_stable((out / "report.md").read_text(), out), GOLDEN / "reproduce.md")


def test_compare_quick_report_is_unchanged(work: Path) -> None:
    out = _compare(work)
    _same_lines(_stable((out / "report.md").read_text(), out), GOLDEN / "compare.md")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/test_golden.py --record")
    record()
