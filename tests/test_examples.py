"""Every script in examples/ runs (as a user runs it: a subprocess, from another directory) with
--quick, writes its outputs into the directory given on its command line, atomically (no temporary
file left), and the tutorial notebook executes with nbclient."""
from __future__ import annotations

import json
import os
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


def test_tutorial_notebook_executes(tmp_path: Path, monkeypatch):
    import nbclient
    import nbformat
    # a kernel spec for this interpreter, whatever kernels the machine has installed
    kdir = tmp_path / "jupyter" / "kernels" / "avservo-test"
    kdir.mkdir(parents=True)
    (kdir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "avservo test", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("JUPYTER_PLATFORM_DIRS", "1")
    monkeypatch.delenv("MPLBACKEND", raising=False)   # the kernel then uses the inline backend
    nb = nbformat.read(EXAMPLES / "tutorial.ipynb", as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit the notebook without outputs"
    work = tmp_path / "work"
    work.mkdir()
    client = nbclient.NotebookClient(nb, kernel_name="avservo-test", timeout=120,
                                     resources={"metadata": {"path": str(work)}})
    client.execute()
    outs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outs)        # a figure was shown
    assert any("text/html" in o.get("data", {}) for o in outs)        # the animation
