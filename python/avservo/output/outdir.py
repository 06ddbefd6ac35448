"""The output directory of a command (``reproduce``, ``simulate``, ``mujoco``), written as a whole.

- Before anything is computed, `OutputSet` checks ``--out`` (not a regular file, not under
  one, not holding files unless ``--force``) and creates a staging directory beside it
  (``.NAME.avservo-staging-PID-XXXX``), which proves the place writable.
- The command writes every file into the staging directory, each through [`avservo.atomic`][avservo.atomic].
- `OutputSet.commit()` writes ``manifest.json`` into the staging directory (so a full disk fails
  before DIR changes), checks that no path leads out of DIR through a symlink, then moves the files
  into DIR by renames and the manifest last: every file of
  the set with its size and SHA-256, the command and the avservo version. A DIR without a manifest is
  incomplete. Before the move, the files of the previous set that its manifest lists are removed, so
  ``--force`` replaces the whole output set: no file of an earlier run stays beside the new ones.
  Files no avservo manifest lists (yours) are left alone.
- A command that fails, or is interrupted, before the commit leaves DIR as it was and removes the
  staging directory (a SIGKILL leaves it; the next command on the same DIR removes it).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional

from avservo import atomic

MANIFEST = "manifest.json"
GENERATOR = "avservo"
_STAGING = ".avservo-staging-"


class OutputError(Exception):
    """A bad or unwritable ``--out``: one line, exit status 2."""


def _nearest_existing(p: Path) -> Path:
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(out: str | Path) -> Optional[dict[str, Any]]:
    """DIR's manifest if it is one avservo wrote, else None."""
    p = Path(out) / MANIFEST
    try:
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or m.get("generator") != GENERATOR or not isinstance(m.get("files"), list):
        return None
    return m


def _safe_rel(s: Any) -> Optional[Path]:
    """A manifest entry as a path inside DIR, or None for anything else (absolute, '..')."""
    if not isinstance(s, str) or not s:
        return None
    p = Path(s)
    return None if p.is_absolute() or ".." in p.parts else p


def check_out(path: Path, force: bool) -> None:
    """Refuse an --out that cannot be used, before anything is computed."""
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise OutputError(f"--out '{path}' exists and is not a directory")
        if not force and any(path.iterdir()):
            raise OutputError(f"output directory '{path}' already exists and is not empty; "
                              "use --force to overwrite, or choose another --out")
        return
    anc = _nearest_existing(path.parent)
    if not anc.is_dir():
        raise OutputError(f"--out '{path}': '{anc}' is not a directory")


def check_writable(path: Path) -> None:
    """For commands that write in place (``avservo sweep``, resumable): DIR, or the nearest directory
    above it that exists, is a directory where files can be created. Creates nothing."""
    anc = _nearest_existing(path)
    if not anc.is_dir():
        what = f"--out '{path}' exists and" if anc == path else f"--out '{path}': '{anc}'"
        raise OutputError(f"{what} is not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".avservo-probe-", dir=anc))
    except OSError as e:
        raise OutputError(f"cannot write to --out '{path}': {e.strerror or e} ('{anc}')") from None


class OutputSet:
    """``OutputSet(DIR, force)``: check DIR and stage the files of one command's run.

    ``work`` is the directory to write into; `run()` calls the command's body with it and
    commits what it wrote (or discards it on an exception)."""

    def __init__(self, path: str | Path, force: bool):
        self.path = Path(path)
        check_out(self.path, force)
        full = self.path.resolve()
        if full == full.parent:
            raise OutputError(f"--out '{path}': the root directory cannot be an output directory")
        self._made: list[Path] = []
        try:
            p = full.parent
            missing = []
            while not p.exists():
                missing.append(p)
                p = p.parent
            for d in reversed(missing):
                d.mkdir()
                self._made.append(d)
            _sweep_stale(full)
            self.work = Path(tempfile.mkdtemp(prefix=f".{full.name}{_STAGING}{os.getpid()}-", dir=full.parent))
        except OSError as e:
            self._unmake()
            raise OutputError(f"cannot write to --out '{path}': {e.strerror or e}") from None
        self._full = full

    # -- the command's body
    def run(self, body: Callable[[Path], int], command: str) -> int:
        """``rc = body(work)``; then commit the files it wrote (none: DIR is left alone). An
        exception discards them; an OSError of a write becomes an OutputError (one line)."""
        try:
            rc = body(self.work)
            if any(self.work.iterdir()):
                self.commit(command)
            else:
                self.discard()
            return rc
        except OSError as e:
            self.discard()
            where = f" ({e.filename})" if getattr(e, "filename", None) else ""
            raise OutputError(f"cannot write the output into '{self.path}': {e.strerror or e}{where}") from None
        except BaseException:
            self.discard()
            raise

    def discard(self) -> None:
        """Remove the staging directory and the parents this set created."""
        shutil.rmtree(self.work, ignore_errors=True)
        self._unmake()

    def _unmake(self) -> None:
        for d in reversed(self._made):  # parents this set created, if still empty
            try:
                d.rmdir()
            except OSError:
                break
        self._made = []

    # -- commit
    def files(self) -> list[Path]:
        """The files staged so far, relative to the staging directory, sorted."""
        return sorted(p.relative_to(self.work) for p in self.work.rglob("*") if p.is_file() or p.is_symlink())

    def commit(self, command: str) -> Path:
        """Move the staged files into DIR, the old set's files out of it, and write the manifest last."""
        from avservo._version import __version__

        for lock in self.work.rglob(".lock"):  # a sweep's run-time lock is not part of the result
            lock.unlink()
        rels = [r for r in self.files() if r != Path(MANIFEST)]
        man = {"generator": GENERATOR, "version": __version__, "command": command,
               "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               "files": [{"path": r.as_posix(), "bytes": (self.work / r).stat().st_size, "sha256": _sha256(self.work / r)}
                         for r in rels]}
        text = json.dumps(man, indent=1) + "\n"
        dest = self._full
        # the manifest is written in the staging directory first: from here on only renames, which need no space
        # (a full disk fails here, before DIR changes)
        atomic.write_text(self.work / MANIFEST, text)
        if not dest.exists():
            try:
                os.rename(self.work, dest)  # the whole set appears at once
                self._made = []
                return self.path
            except OSError:
                pass  # DIR appeared meanwhile: move file by file below
        dest.mkdir(exist_ok=True)
        old = read_manifest(dest)
        new = {r.as_posix() for r in rels}
        olds = [rel for e in (old["files"] if old is not None else [])
                if (rel := _safe_rel(e.get("path") if isinstance(e, dict) else None)) is not None]
        for rel in [*olds, *rels]:  # before anything changes: no path may lead out of DIR through a symlink
            _inside(dest, rel, self.path)
        if old is not None:
            (dest / MANIFEST).unlink()  # from here DIR is incomplete until the new manifest
            for rel in olds:
                if rel.as_posix() in new:
                    continue
                target = dest / rel
                if target.is_file() or target.is_symlink():
                    target.unlink()
                    _prune(target.parent, dest)
        for r in rels:
            target = dest / r
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.work / r, target)
        os.replace(self.work / MANIFEST, dest / MANIFEST)  # last: DIR holds the new set
        shutil.rmtree(self.work, ignore_errors=True)
        self._made = []
        return self.path


def _inside(dest: Path, rel: Path, shown: Path) -> None:
    """OutputError unless DIR/rel's directory, every symlink resolved, is DIR or inside it (the entry itself
    may be a symlink: replacing or removing it touches only the link)."""
    top = os.path.realpath(dest)
    parent = os.path.realpath(dest / rel.parent)
    if parent != top and not parent.startswith(top + os.sep):
        raise OutputError(f"--out '{shown}': '{rel.as_posix()}' leads outside the directory (through a symbolic link, "
                          f"to '{parent}'); nothing was changed: remove the link, or choose another --out")


def _prune(d: Path, top: Path) -> None:
    """Remove d and its parents up to (not including) top while they are empty."""
    while d != top and top in d.parents:
        try:
            d.rmdir()
        except OSError:
            return
        d = d.parent


def _sweep_stale(full: Path) -> None:
    """Remove staging directories of DIR left by commands that no longer run (e.g. killed)."""
    prefix = f".{full.name}{_STAGING}"
    try:
        entries = list(full.parent.iterdir())
    except OSError:
        return
    for p in entries:
        if not p.name.startswith(prefix) or not p.is_dir():
            continue
        try:
            pid = int(p.name[len(prefix):].split("-", 1)[0])
        except ValueError:
            continue
        if pid == os.getpid() or _alive(pid):
            continue
        shutil.rmtree(p, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True
