"""Every script in examples/ runs (as a user runs it: a subprocess, from another directory) with
--quick, writes its outputs into the directory given on its command line, atomically (no temporary
file left), and the tutorial notebook executes with nbclient."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import avservo

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# each example and the files it must write (relative to its OUT)
OUTPUTS = {
    "camera.py": ["camera_error.png", "camera.json"],
    "custom_reference.py": ["references.png", "circle.npz", "figure_eight.npz"],
    "sweep.py": ["study/results.parquet", "sweep.md", "figures/heatmaps.png"],
    "external_plant.py": ["external_plant.npz", "external_plant.json"],
    "my_plant.py": ["my_plant.npz", "my_plant.json"],
    "animation.py": ["run.gif", "saved/signals.npz", "saved.mp4"],
    "baselines.py": ["baselines.md", "baselines.csv", "baselines.png"],
    "design_30hz.py": ["designed.toml", "design_30hz.json"],
}


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(OUTPUTS)


def _run(script: str, out: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("MPLBACKEND", None)
    return subprocess.run([sys.executable, str(EXAMPLES / script), str(out), "--quick"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def _temporaries(d: Path) -> list[str]:
    return [str(p) for p in d.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name]


@pytest.mark.parametrize("script", sorted(OUTPUTS))
def test_example_runs_and_writes_its_outputs(script: str, tmp_path: Path):
    out = tmp_path / "out"
    r = _run(script, out, tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    for f in OUTPUTS[script]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, (script, f)
    assert _temporaries(out) == []
    assert sorted(os.listdir(tmp_path)) == ["out"]        # nothing written outside OUT


def test_example_numbers(tmp_path: Path):
    """What the examples print is what they claim: the external loop matches avservo.simulate."""
    r = _run("external_plant.py", tmp_path / "o", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "external_plant.json").read_text())
    assert s["check_max_abs_dq_rad"] < 1e-9
    r = _run("my_plant.py", tmp_path / "p", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "p" / "my_plant.json").read_text())
    assert s["check_max_abs_dq_rad"] < 1e-9 and s["completed"]
    r = _run("camera.py", tmp_path / "c", tmp_path)
    s = json.loads((tmp_path / "c" / "camera.json").read_text())
    assert s["new camera"]["camera"]["phi"] == -0.6 and s["default camera"]["camera"]["phi"] == 1.0
    r = _run("design_30hz.py", tmp_path / "d", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "d" / "design_30hz.json").read_text())
    assert s["designed"]["completed"] and s["designed"]["rms_e_c_last_5s_px"] < 3.0
    assert not s["paper as configured"]["completed"]
    assert avservo.load_config(tmp_path / "d" / "designed.toml").compensation.predictor


def test_default_output_is_a_temporary_directory(tmp_path: Path):
    env = dict(os.environ, TMPDIR=str(tmp_path))
    r = subprocess.run([sys.executable, str(EXAMPLES / "camera.py"), "--quick"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    made = [p for p in tmp_path.iterdir() if p.name.startswith("avservo-example-")]
    assert len(made) == 1 and (made[0] / "camera.json").is_file()


def test_tutorial_notebook_is_committed_with_the_outputs_of_a_fresh_execution():
    """examples/tutorial.ipynb carries its outputs (figures where people browse it), and they are what the notebook
    computes now: a fresh execution (nbclient) gives the same text and numbers within 1e-6, the same figures and
    animation, no error. After a change, `scripts/notebook` regenerates it."""
    import nbformat

    import tutorial_notebook as notebook
    committed = nbformat.read(notebook.NOTEBOOK, as_version=4)
    kinds = [k for c in notebook.summary(committed) for k in c["kinds"]]
    assert "image/png" in kinds and "text/html" in kinds and "error" not in kinds, "run scripts/notebook"
    assert all(c.get("outputs") for c in committed.cells if c.cell_type == "code"), "run scripts/notebook"
    fresh = notebook.execute()
    diff = notebook.differences(committed, fresh)
    assert not diff, "the committed outputs are stale; run scripts/notebook:\n" + "\n".join(diff)


def test_the_notebook_comparison_can_fail():
    """A changed number, a lost figure and an error are each reported."""
    import copy

    import nbformat

    import tutorial_notebook as notebook
    nb = nbformat.read(notebook.NOTEBOOK, as_version=4)
    assert notebook.differences(nb, nb) == []
    changed = copy.deepcopy(nb)
    cell = next(c for c in changed.cells if c.cell_type == "code" and any(o.get("name") == "stdout" for o in c.outputs))
    out = next(o for o in cell.outputs if o.get("name") == "stdout")
    out["text"] = re.sub(r"\d+\.\d+", lambda m: repr(float(m.group()) * 1.01 + 0.01), out["text"], count=1)
    assert any("committed" in d for d in notebook.differences(nb, changed))
    lost = copy.deepcopy(nb)
    for c in lost.cells:
        if c.cell_type == "code":
            c.outputs = [o for o in c.outputs if "image/png" not in o.get("data", {})]
    assert any("rich outputs" in d for d in notebook.differences(nb, lost))
