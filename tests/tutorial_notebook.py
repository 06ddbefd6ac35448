"""The tutorial notebook (examples/tutorial.ipynb), executed with nbclient: regenerated with its outputs by
`scripts/notebook` (this file with --write, the file replaced atomically), and compared with a fresh execution
by tests/test_examples.py (the same cells, the same numbers within a tolerance, the same figures).

    .venv/bin/python tests/tutorial_notebook.py --write     # what scripts/notebook runs
"""
from __future__ import annotations

import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

import nbclient
import nbformat

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "tutorial.ipynb"
TIMEOUT_S = 180
# a number in a text output; the core's wall time is not a result and is never compared
NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
WALL = re.compile(r"'wall_time_s': [^,}]+")
REL_TOL, ABS_TOL = 1e-6, 1e-9


def execute(path: Path = NOTEBOOK, timeout: int = TIMEOUT_S) -> Any:
    """The notebook at ``path`` executed in a fresh kernel of this interpreter, in a new empty directory
    (a kernel spec for ``sys.executable`` in a temporary JUPYTER_PATH, whatever kernels the machine has)."""
    nb = nbformat.read(path, as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
    with tempfile.TemporaryDirectory() as tmp:
        kdir = Path(tmp) / "jupyter" / "kernels" / "avservo-notebook"
        kdir.mkdir(parents=True)
        (kdir / "kernel.json").write_text(json.dumps({
            "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
            "display_name": "avservo", "language": "python"}))
        work = Path(tmp) / "work"
        work.mkdir()
        saved = {k: os.environ.get(k) for k in ("JUPYTER_PATH", "JUPYTER_PLATFORM_DIRS", "MPLBACKEND")}
        os.environ.update(JUPYTER_PATH=str(Path(tmp) / "jupyter"), JUPYTER_PLATFORM_DIRS="1")
        os.environ.pop("MPLBACKEND", None)   # the kernel then uses the inline backend (figures as PNG)
        try:
            client = nbclient.NotebookClient(nb, kernel_name="avservo-notebook", timeout=timeout,
                                             resources={"metadata": {"path": str(work)}})
            client.execute()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return nb


def summary(nb: Any) -> list[dict[str, Any]]:
    """Per code cell: its text outputs (the wall time masked), their numbers, and its kinds of rich output."""
    cells = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        text, kinds = [], []
        for o in c.get("outputs", []):
            if o.get("output_type") == "stream" and o.get("name") == "stdout":
                text.append(o["text"])
            elif o.get("output_type") in ("execute_result", "display_data"):
                data = o.get("data", {})
                kinds += sorted(k for k in data if k in ("image/png", "text/html"))
                if "text/plain" in data and not kinds:
                    text.append(data["text/plain"])
            elif o.get("output_type") == "error":
                kinds.append("error")
        t = WALL.sub("'wall_time_s': <wall>", "".join(text))
        cells.append({"words": NUMBER.sub("#", t), "numbers": [float(x) for x in NUMBER.findall(t)], "kinds": kinds})
    return cells


def differences(committed: Any, fresh: Any) -> list[str]:
    """How a fresh execution differs from the committed outputs: a cell's text other than in its numbers, a
    number outside the tolerance, a figure or animation missing or added, an error."""
    out = []
    a, b = summary(committed), summary(fresh)
    if len(a) != len(b):
        return [f"{len(a)} code cells committed, {len(b)} executed"]
    for i, (x, y) in enumerate(zip(a, b)):
        if "error" in y["kinds"]:
            out.append(f"cell {i}: raised an error")
        if x["kinds"] != y["kinds"]:
            out.append(f"cell {i}: rich outputs {x['kinds']} committed, {y['kinds']} now")
        if x["words"] != y["words"]:
            out.append(f"cell {i}: text differs:\n  committed: {x['words'][:300]!r}\n  now:       {y['words'][:300]!r}")
            continue
        for u, v in zip(x["numbers"], y["numbers"]):
            if not math.isclose(u, v, rel_tol=REL_TOL, abs_tol=ABS_TOL):
                out.append(f"cell {i}: {u!r} committed, {v!r} now")
    return out


def write(nb: Any, path: Path = NOTEBOOK) -> None:
    """Write the executed notebook over ``path`` atomically."""
    from avservo import atomic
    atomic.write_text(path, nbformat.writes(nb) + "\n")


def main(argv: list[str]) -> int:
    if argv != ["--write"]:
        print(__doc__, file=sys.stderr)
        return 2
    nb = execute()
    bad = [i for i, c in enumerate(summary(nb)) if "error" in c["kinds"]]
    if bad:
        print(f"tests/tutorial_notebook.py: cells {bad} raised an error; {NOTEBOOK} left as it was", file=sys.stderr)
        return 1
    write(nb)
    print(f"wrote {NOTEBOOK} with its outputs ({NOTEBOOK.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
