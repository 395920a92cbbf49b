"""Writing a file so that a kill loses nothing, and the one error for a bad file.

Every file of a run (checkpoints, params, config.json, the best snapshot's row, the demonstration's
cache) is written through :func:`atomic_write`: a temporary name, fsync, rename, so a reader sees
the old file or the new one, never half of one. :class:`FileError` is what every reader raises for a
file that is missing, truncated, of another format or does not match the run: one line, for the
command line to print.
"""

from __future__ import annotations

import os
from pathlib import Path


class FileError(Exception):
    """A params file, checkpoint, config or log that is missing, truncated or does not match."""


def fsync_dir(path: Path) -> None:
    """Make renames and new files in ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, fsync, rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)
