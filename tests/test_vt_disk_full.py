"""The disk fills up mid-flight (a real, tiny tmpfs holds the mission directory; root only,
skipped otherwise): the events, state.json, telemetry and capture-manifest writes fail with
ENOSPC. Recording is not flying: the flight goes on and ends with every vehicle landed, the
records lost are named (``MissionRecorder.write_errors``, the ``record_failed`` event, ERROR in
the log), nothing is raised into the flight code. In virtual time (tests/vt_helpers.py)."""

from __future__ import annotations

import asyncio
import contextlib
import sys
from pathlib import Path

import pytest

from daemon.cli.fly import _fly
from fleet.mission import MissionRecorder
from fleet.stream import run_virtual

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan
from fs_helpers import small_tmpfs
from vt_helpers import VtFlight


def _fill(disk: Path) -> None:
    """Fill the file system at ``disk`` to the last byte (someone else's data)."""
    with contextlib.suppress(OSError), open(disk / "filler", "wb") as f:
        while True:
            f.write(b"\0" * 4096)
            f.flush()


def test_disk_full_mid_flight_lands_every_vehicle_and_names_what_was_lost(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Flown by ``reconfleet fly``'s runner (daemon.cli.fly): its summary.json cannot be written
    either, which is said (ENOSPC named) instead of a traceback that hid the flight's outcome."""
    plan = synthetic_plan(2, n_captures=3)
    with small_tmpfs(tmp_path / "disk", "256k") as disk:
        rec = MissionRecorder.create(disk / "missions", "full")
        f = VtFlight(plan, recorder=rec)

        async def main() -> int:
            async with f.sim.running():
                async def fill() -> None:
                    await f.until(lambda: f.m.phase == "executing" and f.m.mission_time_s
                                  > plan.vehicles[0].trajectory.duration_s / 8, "executing")
                    _fill(disk)

                filler = asyncio.ensure_future(fill())
                try:
                    return await _fly(f.m, rec, disk / "c.sock", keys=False, report=False)
                finally:
                    filler.cancel()

        try:
            code = run_virtual(main(), f.vt)
        finally:
            rec.close()
        err = capsys.readouterr().err
        assert all(f.on_ground().values()), f.on_ground()
        res = f.m.result()
        assert code == 0, (code, err)  # every vehicle landed, every photo taken
        assert res.phase == "landed", (res.phase, res.error)
        assert res.vehicle_state == dict.fromkeys(f.m.ids, "landed")
        # the geotags are in memory, only the files lost them
        assert res.captures_taken == res.captures_planned == 6
        assert len(f.m.captures.manifest) == 6
        assert "ENOSPC" in " ".join(rec.write_errors.values()), rec.write_errors
        assert {"events.jsonl", "state.json"} <= set(rec.write_errors), rec.write_errors
        lost = [e for e in f.m.events if e.kind == "record_failed"]
        assert lost and "ENOSPC" in lost[0].message, lost
        assert not (rec.dir / "summary.json").exists()
        assert "summary.json" in err and "ENOSPC" in err, err
