"""Input paths as the user gave them: the real path (a link loop is no crash), and in words
why one is not a readable file."""

from __future__ import annotations

import os
from pathlib import Path

DANGLING = "a symbolic link that leads nowhere (a loop, or its target is gone)"


def real(path: str | Path) -> Path:
    """``path`` with its links and ``..`` resolved as far as they go (``Path.resolve`` raises
    on a link loop; a loop is reported where the file is read)."""
    return Path(os.path.realpath(Path(path).expanduser()))


def reached(path: Path) -> Path:
    """The path an output written at ``path`` will reach: a ``..`` after a folder not made
    yet (``new/../runs``) is resolved as the kernel will once the folder is made, so every
    check sees the file or folder that is really written."""
    return real(path) if ".." in path.parts else path


def missing(path: Path, absent: str = "no such file") -> str:
    """Why ``path`` (not a regular file) cannot be read: ``absent`` if nothing is there."""
    if path.is_dir():
        return "a folder"
    if path.exists():
        return "a device, FIFO or socket"
    return DANGLING if path.is_symlink() else absent


__all__ = ["DANGLING", "missing", "reached", "real"]
