"""Atomic file writes: a temporary file in the same directory, then ``os.replace``, so a killed
command never leaves a half-written result."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np


def _umask() -> int:
    """The process umask, read without changing it where the system allows (Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    m = os.umask(0o022)
    os.umask(m)
    return m


@contextlib.contextmanager
def _temp_beside(path: Path, suffix: str) -> Iterator[Path]:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix + ".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the mode open() would
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_with(path: str | Path, writer: Callable[[Path], Any], suffix: str = "") -> Path:
    """``writer(tmp_path)`` writes the file; it then replaces ``path`` atomically. ``suffix`` keeps
    an extension on the temporary name for writers that infer the format from it."""
    path = Path(path)
    with _temp_beside(path, suffix) as tmp:
        writer(tmp)
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (a temporary name, then renamed); the path."""
    return write_with(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (a temporary name, then renamed); the path."""
    return write_with(path, lambda p: p.write_bytes(data))


def savez(path: str | Path, **arrays: Any) -> Path:
    """``numpy.savez`` of ``arrays`` to ``path``, atomically; the path."""
    def w(p: Path) -> None:
        with open(p, "wb") as f:
            np.savez(f, **arrays)
    return write_with(path, w)


def savez_compressed(path: str | Path, **arrays: Any) -> Path:
    """``numpy.savez_compressed`` of ``arrays`` to ``path``, atomically; the path."""
    def w(p: Path) -> None:
        with open(p, "wb") as f:
            np.savez_compressed(f, **arrays)
    return write_with(path, w)


def savetxt(path: str | Path, data: np.ndarray, **kw: Any) -> Path:
    """``numpy.savetxt`` of ``data`` (keywords ``kw``) to ``path``, atomically; the path."""
    def w(p: Path) -> None:
        with open(p, "wb") as f:
            np.savetxt(f, data, **kw)
    return write_with(path, w)


def write_csv(path: str | Path, names: list[str], data: np.ndarray) -> Path:
    """A table as CSV: one header line of names, full float precision; gzip-compressed when ``path`` ends in
    ``.gz`` (no file name and a zero timestamp in its header, so that the same table gives the same bytes)."""
    kw: dict[str, Any] = dict(delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    if not str(path).endswith(".gz"):
        return savetxt(path, data, **kw)

    def w(p: Path) -> None:
        import gzip
        with open(p, "wb") as f, gzip.GzipFile(filename="", fileobj=f, mode="wb", mtime=0) as z:
            np.savetxt(z, data, **kw)
    return write_with(path, w)


def savefig(fig: Any, path: str | Path, **kw: Any) -> Path:
    """A matplotlib figure, format from ``path``'s extension."""
    path = Path(path)
    fmt = kw.pop("format", path.suffix.lstrip(".") or None)
    return write_with(path, lambda p: fig.savefig(p, format=fmt, **kw))
