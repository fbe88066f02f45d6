"""Atomic replacement of files and folders, for every writer of the package: a reader sees the
old version or the complete new one, never half of one, and a crash leaves at most a hidden temp
entry (`is_temp_entry`) that its writer's next start can sweep.

`durable=True` (run files, checkpoints, stored checks, exports) also fsyncs the data and the
folder's entry, so the new version survives a power cut; caches that can be redrawn (rendered
frames, thumbnails) skip that cost.
"""

from __future__ import annotations

import os
import shutil
import threading
from collections.abc import Callable
from pathlib import Path


def temp_path_for(path: Path) -> Path:
    """A hidden temp name beside `path`, unique per process and thread: readers' name patterns
    never match it, and two writers of one path never share it."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}")


def is_temp_entry(path: Path) -> bool:
    return path.name.startswith(".") and ".tmp-" in path.name


def fsync_path(path: Path) -> None:
    """Make a file's data durable, or a rename or unlink in a folder (the entry lives in the
    folder)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_file(path: Path, write: Callable[[Path], None], *, durable: bool = True) -> None:
    """Have `write` fill a temp file, then rename it over `path`."""
    path = Path(path)
    temp = temp_path_for(path)
    try:
        write(temp)
        if durable:
            fsync_path(temp)
        os.replace(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    if durable:
        fsync_path(path.parent)


def write_bytes(path: Path, data: bytes, *, durable: bool = True) -> None:
    replace_file(path, lambda temp: temp.write_bytes(data), durable=durable)


def staging_dir(target: Path) -> Path:
    """A new, empty, hidden staging folder beside `target` (a temp entry, `is_temp_entry`), to
    fill and then rename into place with `replace_dir`."""
    import tempfile

    return Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))


def replace_dir(staging: Path, target: Path, *, keep_existing: bool) -> None:
    """Rename a complete staging folder into place. With `keep_existing`, a target another writer
    finished first is kept (the caller then discards its staging folder)."""
    try:
        os.replace(staging, target)
    except OSError:
        if not target.is_dir():
            raise
        if keep_existing:
            return
        # A rename cannot replace a non-empty folder: move the old one aside first.
        retired = temp_path_for(target)
        os.replace(target, retired)
        os.replace(staging, target)
        shutil.rmtree(retired, ignore_errors=True)


def discard_dir(directory: Path) -> None:
    """Remove a staging folder, renamed first: a process that still holds its path can then
    write nothing more into it while it is being deleted."""
    if not directory.exists():
        return
    trash = directory.with_name(f"{directory.name}-discarded")
    try:
        os.rename(directory, trash)
    except OSError:
        trash = directory
    shutil.rmtree(trash, ignore_errors=True)
