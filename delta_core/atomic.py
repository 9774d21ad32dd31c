"""Atomic output files: a temporary file in the target's folder, renamed over it when complete.

A run that fails half-way (a full disk, a refused sample, Ctrl-C) then
leaves the previous file untouched instead of a truncated one, and a reader
never sees a half-written file (``os.replace`` is atomic on one file system).
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from .errors import InputError


@contextlib.contextmanager
def atomic_path(path):
    """Yields a temporary path next to ``path``; renamed to ``path`` if the block succeeds.

    For writers that want a file name (``savefig``, a database); the
    temporary file is removed on any failure.  A folder that cannot take the
    file raises ``InputError`` naming the path.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(str(path), "is a directory; an output file name is needed")
    try:
        # the suffix is kept: writers such as savefig choose the format by it
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".part{path.suffix}", dir=path.parent)
    except OSError as exc:
        raise InputError(str(path), f"cannot be written: {exc.strerror or type(exc).__name__}") from None
    os.close(fd)
    try:
        try:
            os.chmod(tmp, _mode_for(path))    # mkstemp's 0600 would make outputs private
            yield Path(tmp)
            os.replace(tmp, path)
        except OSError as exc:                # a full disk, a quota: the old file stays
            raise InputError(str(path), f"cannot be written: {exc.strerror or type(exc).__name__}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _mode_for(path: Path) -> int:
    """The existing file's permissions, else what ``open`` would give (0666 less the umask)."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", **kwargs):
    """``open`` for writing, atomically (see the module docstring); OSError -> InputError."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as fh:
            yield fh


def write_text(path, text: str) -> Path:
    """``Path.write_text``, atomically (UTF-8)."""
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return Path(path)
