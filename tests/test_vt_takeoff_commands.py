"""Operator commands during the take-off (phase ``takeoff``: arming, the climb, offboard entry and
the hover wait, before the mission clock runs), in virtual time (tests/vt_helpers.py).

A Hold there cannot be honoured (on the ground it was followed by the arm and take-off anyway,
the whole mission flown as if nothing was asked; in the climb the take-off timed out in Hold and
the flight "failed" with "takeoff altitude not reached"), and a pause has no clock to stop:
both are refused with a reason naming land / abort. ``reconfleet fly``'s Ctrl-C / SIGTERM during
the take-off therefore lands at once, as the daemon's stop sequence does in TAKEOFF. A land or
abort asked before the arm arms nothing."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

from daemon.cli.fly import _fly
from daemon.cli.fly_control import FlyControl
from fleet.errors import CommandFailed
from fleet.mission import MissionRecorder
from fleet.stream import run_virtual

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan
from vt_helpers import VtFlight


@pytest.mark.parametrize("where", ["ground", "climb"])
def test_hold_and_pause_during_takeoff_are_refused_with_a_reason(where: str) -> None:
    plan = synthetic_plan(2, n_captures=1)
    f = VtFlight(plan)
    m = f.m
    replies: list[str] = []

    async def scenario(f: VtFlight, task: object) -> None:
        if where == "ground":  # before the arm (the take-off parameters settle)
            await f.until(lambda: m.phase == "takeoff", "phase takeoff")
            assert not m.armed_once
        else:
            await f.event("takeoff")
            await f.until(lambda: all(v.in_air for v in m.vehicles.values()), "in the air")
        with pytest.raises(CommandFailed, match=r"take-off.*land or abort"):
            await m.hold("operator")
        ctl = FlyControl(m, lambda: None)
        replies.extend([await ctl.run("hold"), await ctl.run("pause")])

    res = f.fly(scenario)
    assert all(r.startswith("error") and "take-off" in r for r in replies), replies
    assert "hold" not in f.kinds() and "paused" not in f.kinds(), f.kinds()
    assert res.phase == "landed" and res.success, (res.phase, res.error)


def test_fly_ctrl_c_during_takeoff_lands_at_once(tmp_path: Path) -> None:
    plan = synthetic_plan(2, n_captures=1)
    rec = MissionRecorder.create(tmp_path / "missions", "ctrl-c")
    f = VtFlight(plan, recorder=rec)
    m = f.m

    async def main() -> int:
        async with f.sim.running():
            async def interrupt() -> None:
                await f.event("takeoff")
                await f.until(lambda: all(v.in_air for v in m.vehicles.values()), "in the air")
                signal.raise_signal(signal.SIGINT)

            fut = __import__("asyncio").ensure_future(interrupt())
            try:
                return await _fly(m, rec, tmp_path / "c.sock", keys=False, report=False)
            finally:
                fut.cancel()

    code = run_virtual(main(), f.vt)
    kinds = f.kinds()
    assert code == 1, code  # landed, the mission not complete
    assert all(f.on_ground().values()), f.on_ground()
    assert m.phase == "landed" and "hold" not in kinds and "safe_end" not in kinds, kinds
    assert "clock_started" not in kinds  # never went on to fly the plan
    summary = (rec.dir / "summary.json").read_text()
    assert '"outcome": "landed"' in summary and '"error": null' in summary, summary


@pytest.mark.parametrize("verb", ["land", "abort"])
def test_land_or_abort_before_the_arm_arms_nothing(verb: str) -> None:
    """Asked in phase ``takeoff`` before the arm (the take-off parameters settle for a second):
    nothing is armed. The request used to wait until after the arm and take-off command, so
    the fleet left the ground only to come down again."""
    plan = synthetic_plan(2, n_captures=1)
    f = VtFlight(plan)
    m = f.m
    ever_armed: list[str] = []

    async def scenario(f: VtFlight, task: object) -> None:
        await f.until(lambda: m.phase == "takeoff", "phase takeoff")
        assert not m.armed_once
        f.sim.on_step.append(lambda: ever_armed.extend(
            v.id for v in f.sim.vehicles if v.true_state().armed))
        await (m.land() if verb == "land" else m.abort())

    res = f.fly(scenario)
    assert not ever_armed, sorted(set(ever_armed))
    assert "armed" not in f.kinds() and "takeoff" not in f.kinds(), f.kinds()
    assert res.phase == ("landed" if verb == "land" else "aborted"), res.phase
    assert all(f.on_ground().values())
