"""The disk fills up mid-flight (a real, tiny tmpfs holds the mission directory; root only,
skipped otherwise): the events, state.json, telemetry and capture-manifest writes fail with
ENOSPC. Recording is not flying: the flight goes on and ends with every vehicle landed, the
records lost are named (``MissionRecorder.write_errors``, the ``record_failed`` event, ERROR in
the log), nothing is raised into the flight code. In virtual time (tests/vt_helpers.py)."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

from fleet.mission import MissionRecorder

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
        tmp_path: Path) -> None:
    plan = synthetic_plan(2, n_captures=3)
    with small_tmpfs(tmp_path / "disk", "256k") as disk:
        rec = MissionRecorder.create(disk / "missions", "full")
        f = VtFlight(plan, recorder=rec)

        async def scenario(f: VtFlight, task: object) -> None:
            await f.executing(plan.vehicles[0].trajectory.duration_s / 8)
            _fill(disk)

        try:
            res = f.fly(scenario)
        finally:
            rec.close()
        assert all(f.on_ground().values()), f.on_ground()
        assert res.phase == "landed", (res.phase, res.error)
        assert res.vehicle_state == dict.fromkeys(f.m.ids, "landed")
        # every photo was taken: the geotags are in memory, only the files lost them
        assert res.captures_taken == res.captures_planned == 6
        assert len(f.m.captures.manifest) == 6
        assert "ENOSPC" in " ".join(rec.write_errors.values()), rec.write_errors
        assert {"events.jsonl", "state.json"} <= set(rec.write_errors), rec.write_errors
        lost = [e for e in f.m.events if e.kind == "record_failed"]
        assert lost and "ENOSPC" in lost[0].message, lost
