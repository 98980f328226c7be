"""Atomic file writes: a temporary file in the target's folder, renamed over the target.

A reader never sees a half-written file: either the old one or the new one (``os.replace``).
The temporary file gets the mode a plain ``open`` would give (``0o666`` less the umask).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from adaptrack.io.paths import check_output_file, short_name

__all__ = ["atomic_write_by", "atomic_write_bytes", "atomic_write_text"]


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    Raises:
        OutputError: ``path`` exists and is not a regular file (a device, a FIFO, a symbolic
            link: the rename would replace it), or its name is too long.
    """
    path = Path(path)
    check_output_file(path, "output file")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{short_name(path.name)}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual mode
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_by(path: str | os.PathLike, write) -> None:
    """``write(tmp)`` to a temporary file in the same folder (a writer that streams), then rename to ``path``.

    Raises:
        OutputError: As :func:`atomic_write_bytes`.
    """
    path = Path(path)
    check_output_file(path, "output file")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{short_name(path.name)}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))
