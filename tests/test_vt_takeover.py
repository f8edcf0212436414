"""A vehicle that leaves offboard in the air and that nothing brings back (fleet.mission.takeover),
in virtual time: ``takeover_land_after_s`` later the fleet lands it and ends the mission with
every vehicle on the ground, while flying the plan and during the planned return (the CI failure
of test_px4_second_mission_pause_resume_abort_returns_and_lands: a vehicle switched to TAKEOFF
during the return legs, the fleet held, and nothing ended the hold)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from fleet.sim import Px4Mode
from planner.frames import geodetic_to_enu

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan, tolerances
from vt_helpers import VtFlight

LAND_AFTER_S = 10.0


def _xy(f: VtFlight, vid: str) -> np.ndarray:
    """``vid``'s true horizontal position (plan ENU, m)."""
    return np.asarray(geodetic_to_enu(f.vehicle(vid).true_state().lla, f.plan.origin))[:2]


def _mono(ev: object) -> float:
    return float(ev.data["mono_s"])  # type: ignore[attr-defined]


def test_a_vehicle_switched_to_hold_while_flying_the_plan_is_landed_and_the_others_return() -> None:
    f = VtFlight(synthetic_plan(3), tol=tolerances(takeover_land_after_s=LAND_AFTER_S))
    seen: dict[str, float] = {}
    held: list[np.ndarray] = []

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        f.vehicle("uav2").operator_mode(Px4Mode.LOITER)  # from a GCS: not a pilot's manual mode
        left = await f.event("left_offboard", "uav2")
        assert left.data["land_after_s"] == LAND_AFTER_S  # announced
        assert f.m.phase == "paused"
        timeout = await f.event("takeover_timeout", "uav2")  # no operator acts
        seen["after_s"] = _mono(timeout) - _mono(left)
        held.append(_xy(f, "uav2"))

    res = f.fly(scenario)
    assert res.phase == "aborted" and all(res.landed.values()), res
    assert all(f.on_ground().values())
    assert LAND_AFTER_S <= seen["after_s"] <= LAND_AFTER_S + 1.0 / f.m.tol.monitor_rate_hz, seen
    kinds = f.kinds()
    assert "return" in kinds and "return_skipped" in kinds, kinds
    for vid in ("uav1", "uav3"):
        assert f.landed_from_launch_m(vid) < 2.0  # their planned return
    assert float(np.linalg.norm(_xy(f, "uav2") - held[0])) < 1.5  # landed where it held
    assert kinds.index("takeover_timeout") < kinds.index("return")


def test_a_vehicle_switched_to_takeoff_during_the_return_is_landed_and_the_return_goes_on() -> None:
    f = VtFlight(synthetic_plan(3), tol=tolerances(takeover_land_after_s=LAND_AFTER_S))

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        await f.m.abort()
        await f.event("return")
        f.vehicle("uav1").operator_mode(Px4Mode.TAKEOFF)
        await f.event("left_offboard", "uav1")
        await f.until(lambda: f.m.return_clock is not None and f.m.return_clock.stopped,
                      "the return legs paused")
        await f.event("takeover_timeout", "uav1")
        await f.event("return_resumed")

    res = f.fly(scenario)
    assert res.phase == "aborted" and all(res.landed.values()), res
    assert all(f.on_ground().values())
    for vid in ("uav2", "uav3"):
        assert f.landed_from_launch_m(vid) < 2.0


def test_without_the_timeout_the_fleet_waits_for_an_operator() -> None:
    f = VtFlight(synthetic_plan(2), tol=tolerances(takeover_land_after_s=None))

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        f.vehicle("uav2").operator_mode(Px4Mode.LOITER)
        left = await f.event("left_offboard", "uav2")
        t = f.vt.now()
        await f.until(lambda: f.vt.now() > t + 3 * LAND_AFTER_S, "three timeouts later")
        assert f.m.phase == "paused" and "takeover_timeout" not in f.kinds()
        assert left.data["land_after_s"] is None
        await f.m.land()  # the operator

    res = f.fly(scenario)
    assert res.phase == "landed" and all(res.landed.values()), res
    assert all(f.on_ground().values())
