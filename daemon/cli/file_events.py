"""Wait on what another process writes to files: Linux inotify (through ctypes), not polling.

``FileEvents(*dirs)`` watches the given directories and every directory created below them
(a mission directory appears after the watch starts); ``wait(cond, guard_s)`` re-checks
``cond()`` each time the kernel reports a write, a creation, a rename or a deletion there, and
returns False only when nothing made it true within the hang guard ``guard_s``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import select
import struct
import time
from collections.abc import Callable
from pathlib import Path

IN_MODIFY = 0x002
IN_CLOSE_WRITE = 0x008
IN_MOVED_TO = 0x080
IN_CREATE = 0x100
IN_DELETE = 0x200
IN_ISDIR = 0x40000000
IN_NONBLOCK = 0o4000
IN_CLOEXEC = 0o2000000
_MASK = IN_MODIFY | IN_CLOSE_WRITE | IN_MOVED_TO | IN_CREATE | IN_DELETE
_EVENT = struct.Struct("iIII")  # wd, mask, cookie, len (then len bytes of name)
_READ_BYTES = 65536

_libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


class FileEvents:
    """An inotify watch of directories (and the directories created below them)."""

    def __init__(self, *dirs: Path) -> None:
        self._fd = _libc.inotify_init1(IN_NONBLOCK | IN_CLOEXEC)
        if self._fd < 0:
            raise OSError(ctypes.get_errno(), "inotify_init1 failed")
        self._dirs: dict[int, Path] = {}
        for d in dirs:
            self._watch_tree(Path(d))

    def _watch(self, d: Path) -> None:
        wd = _libc.inotify_add_watch(self._fd, os.fsencode(d), _MASK)
        if wd >= 0:  # a directory removed meanwhile is not watched
            self._dirs[wd] = d

    def _watch_tree(self, d: Path) -> None:
        self._watch(d)
        for sub in (p for p in d.rglob("*") if p.is_dir()):
            self._watch(sub)

    def _drain(self) -> None:
        """Read the pending events; watch every new directory."""
        while True:
            try:
                buf = os.read(self._fd, _READ_BYTES)
            except BlockingIOError:
                return
            off = 0
            while off < len(buf):
                wd, mask, _cookie, n = _EVENT.unpack_from(buf, off)
                name = buf[off + _EVENT.size: off + _EVENT.size + n].rstrip(b"\0")
                off += _EVENT.size + n
                if mask & IN_ISDIR and mask & (IN_CREATE | IN_MOVED_TO) and wd in self._dirs:
                    self._watch_tree(self._dirs[wd] / os.fsdecode(name))

    def wait(self, cond: Callable[[], object], guard_s: float) -> bool:
        """Until ``cond()`` is true, re-checked on every file event; False after ``guard_s``
        without it (a hang guard: the wait ends on the event)."""
        end = time.monotonic() + guard_s
        while not cond():
            left = end - time.monotonic()
            if left <= 0:
                return False
            if select.select([self._fd], [], [], left)[0]:
                self._drain()
        return True

    def close(self) -> None:
        os.close(self._fd)

    def __enter__(self) -> FileEvents:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
