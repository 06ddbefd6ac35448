"""Every fenced code block of README.md and docs/*.md runs as written (a page added to docs/ is picked up).

A reader runs a page's blocks top to bottom, so each page runs in one fresh process, in a new temporary
directory, with this virtualenv's bin/ first on PATH (an activated virtualenv: `python`, `avservo`, `pip`):

- ```python blocks run in one namespace (a name defined in one block is there in the next);
- ```bash / ```sh blocks run with `bash -e` in the same directory (files carry over both ways);
- a ```toml block whose first line is `# NAME.toml` is written to NAME.toml there, as a reader saves it
  before the command that reads it; every ```toml block must parse;
- every other language (text, console, c, cmake, rust, ...) is shown, not run; a fence must name its
  language (a bare fence is either code or output, and the test cannot tell which).

The directory holds links to the clone's examples/ and docs/, so a block that reads them as a reader in a
clone does (`python examples/camera.py out --quick`) runs; what it writes goes to the temporary directory.

Excused, and only with a reason that names the file which runs the block instead (the test checks the file
exists): a block right after a line `<!-- docs-test: skip, run by FILE (why) -->`, e.g. the wheel's install
(scripts/wheel-smoke) or the test suite itself (scripts/test). A ```python block that only includes
an example script (`--8<-- "examples/x.py"`) is that script, which tests/test_examples.py runs.
An indented (unfenced) block holding a command line fails: fence it as bash (run) or text (not run).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN = {"python": "python", "bash": "bash", "sh": "bash"}
SKIP = re.compile(r"<!--\s*docs-test:\s*skip,\s*run by\s+(\S+)\s*\(([^)]+)\)\s*-->")
SNIPPET = re.compile(r'^\s*--8<--\s+"([^"]+)"\s*$')
COMMAND = re.compile(r"^\s*(\$ )?(\.venv/bin/|avservo |python |pip |scripts/|cargo |maturin )")
TOML_NAME = re.compile(r"^#\s*([\w.-]+\.toml)\s*$")
PAGE_TIMEOUT_S = 600
LINKED = ("examples", "docs")   # the clone's directories a page's commands read


@dataclass
class Block:
    page: str
    line: int          # 1-based line of the opening fence
    lang: str
    code: str
    skip: tuple[str, str] | None = None   # (file that runs it, why)


def blocks(page: Path, root: Path = ROOT) -> tuple[list[Block], list[str]]:
    """The page's fenced blocks, and the problems found while reading them."""
    text = page.read_text(encoding="utf-8")
    lines = text.splitlines()
    rel = page.relative_to(root).as_posix()
    out: list[Block] = []
    problems: list[str] = []
    for tok in MarkdownIt("commonmark").parse(text):
        if tok.map is None:
            continue
        start = tok.map[0]
        if tok.type == "code_block":
            cmd = [ln for ln in tok.content.splitlines() if COMMAND.match(ln)]
            if cmd:
                problems.append(f"{rel}:{start + 1}: an indented code block with a command line ({cmd[0].strip()!r}); "
                                "fence it as ```bash (run by this test) or ```text (not run)")
            continue
        if tok.type != "fence":
            continue
        lang = (tok.info.split() or [""])[0].lower()
        if not lang:
            problems.append(f"{rel}:{start + 1}: a fence without a language; say ```python / ```bash (run) or "
                            "```text / ```toml (not run)")
            continue
        prev = next((lines[i] for i in range(start - 1, -1, -1) if lines[i].strip()), "")
        m = SKIP.search(prev)
        skip = (m.group(1), m.group(2)) if m else None
        out.append(Block(rel, start + 1, lang, tok.content, skip))
    return out, problems


def _page_ids() -> list[str]:
    return [p.relative_to(ROOT).as_posix() for p in PAGES]


# The page's blocks run by this driver in a fresh interpreter: python blocks exec'd in one namespace, shell
# blocks through bash -e, each timed; the first failure names its page and line and stops the page.
DRIVER = r'''
import json, subprocess, sys, time, traceback
blocks = json.load(open(sys.argv[1]))
ns = {"__name__": "__main__"}
for b in blocks:
    where = f"{b['page']}:{b['line']} ({b['lang']})"
    t0 = time.perf_counter()
    if b["lang"] == "python":
        try:
            exec(compile(b["code"], where, "exec"), ns)
        except BaseException:
            traceback.print_exc()
            print(f"FAILED {where}", file=sys.stderr)
            sys.exit(1)
    else:
        r = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", b["code"]])
        if r.returncode != 0:
            print(f"FAILED {where}: exit status {r.returncode}", file=sys.stderr)
            sys.exit(1)
    print(f"ran {where} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
'''


def test_every_page_is_collected():
    """README.md and every docs/*.md, the pages other engineers add included."""
    names = _page_ids()
    assert names[0] == "README.md" and len(names) == 1 + len(list((ROOT / "docs").glob("*.md")))


def test_a_failing_block_fails_the_page(tmp_path: Path):
    """The page fails on a failing block (state carries over between blocks), a shell block stops at its first
    failing command, and a bare fence or an indented command line is a problem."""
    page = tmp_path / "p.md"
    page.write_text("```python\nx = 1\n```\n\ntext\n\n```python\nassert x == 2, 'x is 1'\n```\n", encoding="utf-8")
    r = _run_blocks(blocks(page, tmp_path)[0], tmp_path / "work")
    assert r.returncode == 1 and "x is 1" in r.stderr and "FAILED p.md:7" in r.stderr, r.stderr
    page.write_text("```python\nx = 1\n```\n\n```python\nassert x == 1\n```\n", encoding="utf-8")
    assert _run_blocks(blocks(page, tmp_path)[0], tmp_path / "work1").returncode == 0
    page.write_text("```bash\ntrue\nfalse\necho after\n```\n", encoding="utf-8")
    r = _run_blocks(blocks(page, tmp_path)[0], tmp_path / "work2")
    assert r.returncode == 1 and "after" not in r.stdout
    page.write_text("```\nbare\n```\n\n    avservo simulate x\n", encoding="utf-8")
    assert len(blocks(page, tmp_path)[1]) == 2


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["VIRTUAL_ENV"] = sys.prefix
    env["MPLBACKEND"] = "Agg"
    env["PYTHONUNBUFFERED"] = "1"
    env.pop("PYTHONPATH", None)
    return env


def _run_blocks(bs: list[Block], work: Path) -> subprocess.CompletedProcess[str]:
    """Write the page's toml files and run its python and shell blocks in order, in ``work``."""
    work.mkdir(parents=True, exist_ok=True)
    for d in LINKED:
        if not (work / d).exists():
            (work / d).symlink_to(ROOT / d, target_is_directory=True)
    todo = []
    for b in bs:
        if b.lang == "toml":
            first = b.code.splitlines()[0] if b.code.strip() else ""
            m = TOML_NAME.match(first)
            if m:   # the reader saves it under that name; written in order, before the blocks that follow
                todo.append({"page": b.page, "line": b.line, "lang": "bash",
                             "code": f"cat > {m.group(1)} <<'AVSERVO_TOML_EOF'\n{b.code}AVSERVO_TOML_EOF\n"})
        elif b.lang in RUN and b.skip is None:
            todo.append({"page": b.page, "line": b.line, "lang": RUN[b.lang], "code": b.code})
    spec = work / ".blocks.json"
    spec.write_text(json.dumps(todo), encoding="utf-8")
    try:
        return subprocess.run([sys.executable, "-c", DRIVER, str(spec)], cwd=work, env=_env(), capture_output=True,
                              text=True, timeout=PAGE_TIMEOUT_S)
    finally:
        spec.unlink(missing_ok=True)


@pytest.mark.parametrize("name", _page_ids())
def test_page_code_blocks_run(name: str, tmp_path: Path):
    page = ROOT / name
    bs, problems = blocks(page)
    for b in bs:
        if b.lang == "toml":
            try:
                tomllib.loads(b.code)
            except tomllib.TOMLDecodeError as e:
                problems.append(f"{b.page}:{b.line}: the ```toml block does not parse: {e}")
        if b.skip is not None and not (ROOT / b.skip[0]).exists():
            problems.append(f"{b.page}:{b.line}: skipped as run by {b.skip[0]}, which does not exist")
        if b.lang == "python" and b.skip is None:
            inc = [SNIPPET.match(ln) for ln in b.code.splitlines() if ln.strip()]
            if inc and all(inc):
                from test_examples import OUTPUTS
                for m in inc:
                    f = m.group(1)  # type: ignore[union-attr]
                    if not (f.startswith("examples/") and Path(f).name in OUTPUTS):
                        problems.append(f"{b.page}:{b.line}: includes {f}, which tests/test_examples.py does not run")
                b.skip = ("tests/test_examples.py", "an example script")
    assert not problems, "\n".join(problems)
    r = _run_blocks(bs, tmp_path / "work")
    print(r.stderr[-4000:])
    assert r.returncode == 0, f"{name}: a code block failed\n--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-6000:]}"


def test_the_readmes_headline_numbers_are_the_committed_reports():
    """The README's headline numbers are those of docs/reproduction-output (metrics.json), to their digits."""
    text = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    met = json.loads((ROOT / "docs" / "reproduction-output" / "metrics.json").read_text(encoding="utf-8"))
    last, long = met["main"]["windows"][-1], met["studies"]["long"]["windows"][-1]
    assert f"{last['rms']:.2g} px rms over {last['t0']:g}-{last['t1']:g} s" in text
    assert f"{long['rms']:.2g} px over {long['t0']:g}-{long['t1']:g} s" in text


def test_the_readmes_tool_lines_parse():
    """Each tool line of the README (`- `avservo ...`: ...`) is a command line the parser accepts."""
    import shlex

    from avservo.cli.main import build_parser
    lines = re.findall(r"^- `(avservo [^`]+)`", (ROOT / "README.md").read_text(encoding="utf-8"), re.M)
    assert {ln.split()[1] for ln in lines} >= {"reproduce", "simulate", "sweep", "compare", "mujoco", "design",
                                               "animate"}
    for ln in lines:
        build_parser().parse_args(shlex.split(ln)[1:])   # argparse exits (SystemExit 2) on a bad line
