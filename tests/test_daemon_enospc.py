"""Disk full at ``start``: the error names ENOSPC and no half-made mission directory is left to be
listed as unfinished. Once with a simulated OSError(ENOSPC) (always runs), once against a real
full file system: the daemon in its own process with its missions directory on a small tmpfs
(needs root for ``mount``; skipped otherwise)."""

from __future__ import annotations

import contextlib
import errno
from pathlib import Path

import pytest
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base
from daemon_waits import PLAN_GUARD_S, wait_daemon_up
from fs_helpers import small_tmpfs
from process_helpers import running_daemon

from daemon.ground import DaemonClient, StatusTracker
from daemon.service import MissionLog, unfinished_missions
from fleet.errors import FleetError
from fleet.mission import MissionRecorder

pytestmark = pytest.mark.timeout(600)  # a hang guard (busy machines)


def test_enospc_while_writing_the_mission_directory_is_named_and_cleaned_up(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "missions"
    plan = tmp_path / "plan.json"
    plan.write_text("{}")

    def full(self: MissionRecorder, *_a: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(self.dir / "config.json"))

    monkeypatch.setattr(MissionRecorder, "write_config_snapshot", full)
    with pytest.raises(FleetError, match=r"no space left on device \(ENOSPC\)"):
        MissionLog.create(root, "fleet", {"config": {}}, plan)
    assert root.is_dir() and list(root.iterdir()) == []
    assert unfinished_missions(root) == []

    # the first stream cannot even be opened: the directory goes too
    monkeypatch.undo()
    real_init = MissionRecorder.__init__

    def no_inode(self: MissionRecorder, directory: Path, run: int = 1) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(directory / "events.jsonl"))

    monkeypatch.setattr(MissionRecorder, "__init__", no_inode)
    with pytest.raises(FleetError, match="ENOSPC"):
        MissionRecorder.create(root, "fleet")
    assert list(root.iterdir()) == []
    monkeypatch.setattr(MissionRecorder, "__init__", real_init)
    ml = MissionLog.create(root, "fleet", {"config": {}}, plan)  # with space: all there
    assert (ml.directory / "plan.json").exists() and (ml.directory / "config.json").exists()
    ml.close()


def test_daemon_start_on_a_full_disk(tmp_path: Path) -> None:
    zport = free_tcp_port()
    with small_tmpfs(tmp_path / "disk", "2m") as disk:
        missions = disk / "missions"
        cfg = daemon_config(tmp_path, zport, free_udp_base(2), n=2, missions_dir=str(missions))
        with running_daemon(cfg, tmp_path / "daemon.log") as d, \
                DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
            tr = StatusTracker(c).start()
            wait_daemon_up(tr, d)
            r = c.command("plan", {"params": {"search": {"max_rounds": 1}}})
            assert r.ok, r
            assert tr.wait_state("PLANNED", PLAN_GUARD_S), (tr.states, d.output()[-2000:])
            # the disk fills up (someone else's data): the plan is there, no room for more
            with contextlib.suppress(OSError), open(disk / "filler", "wb") as f:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            r = c.command("start", timeout_s=60.0)  # replied after the plan check
            assert not r.ok and r.state == "PLANNED", r
            assert "ENOSPC" in (r.error or ""), r.error
            left = [p.name for p in missions.iterdir() if p.name != "plans"]
            assert left == [], left
            st = c.status()
            assert st["state"] == "PLANNED" and st["unfinished"] == []
        assert unfinished_missions(missions) == []
        assert "Traceback" not in (tmp_path / "daemon.log").read_text()
