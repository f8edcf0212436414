"""Atomic file writing, the one implementation for every layer (planner, fleet, daemon).

A write goes to a temporary file in the target's own directory (so the rename cannot cross file
systems), is flushed and fsynced, gets its final mode, replaces the target with ``os.replace``
and the directory is fsynced (best effort). Readers see the old file or the new one, never a
part. On any error - ENOSPC/EDQUOT included, and KeyboardInterrupt / cancellation - the temporary
file is removed and the target is untouched. An ``OSError`` is re-raised as the same class
(``errno`` and ``strerror`` kept: ENOSPC stays ENOSPC, FileNotFoundError stays one) with
``filename`` the target path, so every caller's message names the file it meant to write.

Mode: ``mode=None`` keeps the replaced file's mode, else 0666 minus the process umask (what
``open()`` gives; ``mkstemp``'s 0600 would hide shared plans and reports from other users).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["atomic_path", "copy_file", "default_mode", "process_umask",
           "write_bytes", "write_text"]


def process_umask() -> int:
    """The process umask, read without changing it (os.umask is not thread safe); 0o022 if
    /proc is not there."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    return 0o022


def default_mode(path: str | os.PathLike[str]) -> int:
    """The mode of the file at ``path`` if there is one, else 0666 minus the process umask."""
    try:
        return stat.S_IMODE(Path(path).stat().st_mode)
    except OSError:
        return 0o666 & ~process_umask()


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def _named(err: OSError, path: Path) -> OSError:
    """``err`` again (same class, errno, strerror) with the target as its filename."""
    if err.filename == str(path) and err.filename2 is None:
        return err
    try:
        return type(err)(err.errno, err.strerror or str(err), str(path))
    except TypeError:  # an OSError subclass with another constructor
        return OSError(err.errno, err.strerror or str(err), str(path))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, mode: int | None = None,
                suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; the caller writes it (by name: savefig,
    copyfile, ...). On normal exit it is fsynced, chmodded and renamed onto ``path``; on any
    exception it is removed (an OSError re-raised naming ``path``)."""
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    final_mode = default_mode(target) if mode is None else mode
    try:
        fd, tmp_name = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=suffix)
    except OSError as err:
        raise _named(err, target) from err
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fchmod(fd, final_mode)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _named(err, target) from err
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(parent)


def _write_with(path: Path, writer: Callable[[int], None], mode: int | None) -> Path:
    with atomic_path(path, mode=mode) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC)
        try:
            writer(fd)
        finally:
            os.close(fd)
    return path


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def write_bytes(path: str | os.PathLike[str], data: bytes, *, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); returns the path."""
    return _write_with(Path(path), lambda fd: _write_all(fd, data), mode)


def write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8",
               mode: int | None = None) -> Path:
    """Write ``text`` (encoded with ``encoding``) to ``path`` atomically; returns the path."""
    return write_bytes(path, text.encode(encoding), mode=mode)


def copy_file(src: str | os.PathLike[str], dst: str | os.PathLike[str], *,
              mode: int | None = None) -> Path:
    """Copy ``src``'s bytes to ``dst`` atomically; returns ``dst``."""
    with atomic_path(dst, mode=mode) as tmp:
        shutil.copyfile(src, tmp)
    return Path(dst)
