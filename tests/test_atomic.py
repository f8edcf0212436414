"""planner.atomic, the one atomic-write helper: content, mode, no temp file left, the target
untouched on any error (a real full tmpfs when it can be mounted, an interrupted write), and
the error names the target."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

import pytest
from fs_helpers import small_tmpfs

from planner import atomic


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_write_copy_and_modes(tmp_path: Path) -> None:
    target = tmp_path / "a.json"
    assert atomic.write_text(target, "héllo\n") == target
    assert target.read_text(encoding="utf-8") == "héllo\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~_umask()  # not mkstemp's 0600
    os.chmod(target, 0o640)
    atomic.write_bytes(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640  # a replaced file keeps its mode
    atomic.write_bytes(target, b"x", mode=0o600)
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    copy = atomic.copy_file(target, tmp_path / "b.json", mode=0o644)
    assert copy.read_bytes() == b"x" and stat.S_IMODE(copy.stat().st_mode) == 0o644
    with atomic.atomic_path(tmp_path / "c.png", suffix=".png") as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith(".png")
        tmp.write_bytes(b"png")
    assert (tmp_path / "c.png").read_bytes() == b"png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json", "c.png"]


def test_errors_leave_the_target_and_no_temp_file(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    atomic.write_text(target, "old")
    with pytest.raises(RuntimeError, match="interrupted"), atomic.atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")  # not an OSError: re-raised unchanged
    with pytest.raises(FileNotFoundError) as nf:
        atomic.write_text(tmp_path / "no-such-dir" / "x.json", "new")
    assert nf.value.errno == errno.ENOENT
    assert nf.value.filename == str(tmp_path / "no-such-dir" / "x.json")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "f").write_text("")
    with pytest.raises(IsADirectoryError) as isdir:  # the rename onto a directory fails
        atomic.write_text(tmp_path / "d", "new")
    assert isdir.value.filename == str(tmp_path / "d") and isdir.value.filename2 is None
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "plan.json"]


def test_a_full_disk_raises_enospc_naming_the_file(tmp_path: Path) -> None:
    with small_tmpfs(tmp_path / "disk", "64k") as disk:
        target = disk / "report.html"
        atomic.write_text(target, "old")
        with pytest.raises(OSError) as err:
            atomic.write_bytes(target, b"x" * 1_000_000)
        assert err.value.errno == errno.ENOSPC, err.value
        assert err.value.filename == str(target) and "report.html" in str(err.value)
        assert target.read_text() == "old"
        assert [p.name for p in disk.iterdir()] == ["report.html"]  # the temp file is gone
