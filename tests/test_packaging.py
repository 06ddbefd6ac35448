"""Packaging: the core API with numpy and pydantic alone, a clear error naming the extra for every
optional dependency, ``python -m avservo``, and the metadata of pyproject.toml."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OPTIONAL = ("matplotlib", "rich", "pyarrow", "scipy", "pandas", "dask", "distributed", "mujoco", "imageio",
            "imageio_ffmpeg", "numba", "control", "tomli_w")

# A finder that makes the optional modules look uninstalled in a child interpreter.
BLOCK = textwrap.dedent("""
    import sys
    BLOCKED = set({blocked!r})
    class Blocker:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            return None
    sys.meta_path.insert(0, Blocker())
""")


def _run(code: str, blocked=OPTIONAL, args=()) -> subprocess.CompletedProcess:
    src = BLOCK.format(blocked=tuple(blocked)) + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", src, *args], capture_output=True, text=True, timeout=120)


def test_core_api_imports_and_runs_with_numpy_and_pydantic_alone():
    p = _run("""
        import sys
        import avservo
        cfg = avservo.preset("default", {"solver": {"duration": 0.2}})
        res = avservo.simulate(cfg)
        assert res.completed and len(res.t) == 21
        out = avservo.simulate_many([cfg, cfg], workers=1)
        assert all(isinstance(r, avservo.Result) for r in out)
        ctrl = avservo.Controller(avservo.preset("default", {"sampling": {"mode": "sampled"}}))
        tau = ctrl.step(0.0, [0.1, 1.0], [0.0, 0.0], [300.0, 300.0])
        assert tau.shape == (2,)
        avservo.sdu(res.K_p); avservo.theta_star(res.K_p); avservo.provenance("paper")
        loaded = [m for m in sys.modules if m.split(".")[0] in BLOCKED]
        assert not loaded, loaded
        print("ok")
    """)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


@pytest.mark.parametrize("module, extra, code", [
    ("matplotlib", "plot", "import avservo.figures"),
    ("matplotlib", "plot", "import avservo; avservo.simulate(avservo.preset('default', {'solver': {'duration': 0.1}})).plot()"),
    ("pandas", "pandas", "import avservo; avservo.simulate(avservo.preset('default', {'solver': {'duration': 0.1}})).to_pandas()"),
    ("pyarrow", "report", "import avservo.study as S; S.load_results('nowhere')"),
    ("mujoco", "mujoco", "import avservo.mujoco"),
])
def test_a_missing_optional_dependency_names_its_extra(module, extra, code):
    p = _run(code, blocked=(module,))
    assert p.returncode == 1
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("avservo._extras.MissingExtraError:"), p.stderr
    assert f"pip install 'avservo[{extra}]'" in last and module in last


def test_cli_without_the_report_extra_is_one_line_exit_2(tmp_path):
    p = _run("import sys; from avservo.cli import main; sys.exit(main(sys.argv[1:]))", blocked=("rich",),
             args=("simulate", "--preset", "default", "--duration", "0.1", "--no-figures", "--out", str(tmp_path / "o")))
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "avservo[report]" in p.stderr and "rich" in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()


def test_python_m_avservo():
    p = subprocess.run([sys.executable, "-m", "avservo", "--help"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "usage: avservo" in p.stdout and "reproduce" in p.stdout
    p = subprocess.run([sys.executable, "-m", "avservo", "--version"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.startswith("avservo ")


def test_metadata():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["readme"] == "README.md" and meta["license"] == "MIT" and (ROOT / "LICENSE").is_file()
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    assert any(c.startswith("Programming Language :: Python :: 3.11") for c in meta["classifiers"])
    names = {d.split(">")[0].split("<")[0].split("=")[0].strip() for d in meta["dependencies"]}
    assert names == {"numpy", "pydantic", "tomli-w"}, names
    extras = meta["optional-dependencies"]
    for e in ("plot", "report", "dask", "mujoco", "all"):
        assert e in extras, e
    every = {d for k, v in extras.items() if k not in ("all", "test", "bench") for d in v}
    assert every <= set(extras["all"]), every - set(extras["all"])


def test_no_runtime_import_of_scipy():
    """scipy is for the tests and benchmarks only (extras test, bench)."""
    hits = [p.name for p in (ROOT / "python" / "avservo").glob("*.py")
            if any(line.strip().startswith(("import scipy", "from scipy")) for line in p.read_text().splitlines())]
    assert hits == []


def test_the_mujoco_tool_imports_without_mujoco():
    """avservo.run.mujoco (and the command line that registers `avservo mujoco`) import without the extra;
    MuJoCo is imported when the command runs."""
    p = _run("import avservo.run.mujoco, avservo.cli.mujoco; from avservo.cli.main import build_parser; "
             "build_parser(); print('ok')", blocked=("mujoco", "imageio", "imageio_ffmpeg"))
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


def test_classifiers_claim_only_what_is_built_and_tested():
    """scripts/wheel-smoke builds and tests the Linux x86_64 wheel on CPython 3.11 alone: the classifiers say no
    more (macOS and Windows wheels come from .github/workflows/release.yml, untested)."""
    cls = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["classifiers"]
    assert [c for c in cls if c.startswith("Operating System")] == ["Operating System :: POSIX :: Linux"]
    versions = [c for c in cls if c.startswith("Programming Language :: Python :: 3.")]
    assert versions == ["Programming Language :: Python :: 3.11"], versions


def test_the_release_workflow_builds_every_platform_and_says_it_is_not_run_here():
    text = (ROOT / ".github" / "workflows" / "release.yml").read_text()
    assert "NOT RUN HERE" in text and text.count("PyO3/maturin-action@v1") >= 4
    for job in ("linux:", "macos:", "windows:", "sdist:"):
        assert f"\n  {job}" in text, job
    assert 'manylinux: "2014"' in text and "aarch64" in text
    smoke = (ROOT / "scripts" / "wheel-smoke").read_text()
    assert "--zig --compatibility manylinux2014" in smoke and "auditwheel show" in smoke and "maturin sdist" in smoke
    assert "maturin build --release --zig --compatibility manylinux2014" in (ROOT / "README.md").read_text()
