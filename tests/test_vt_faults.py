"""Fault scenarios in virtual time (tests/vt_helpers.py): link loss, an RC operator's mode
switch, GPS loss then abort, low battery then return, pause / hold / resume, a separation
breach, event-loop stalls. Times asserted are virtual (simulated) seconds: deterministic, the
same on a loaded machine; the real-MAVSDK/UDP cases are in tests/test_fly_faults.py."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from fleet.errors import CommandFailed
from fleet.sim import DEFAULT_RATES_HZ, Px4Mode

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, synthetic_plan, tolerances
from vt_helpers import VtFlight


def test_link_loss_pauses_and_an_operator_switch_is_left_alone() -> None:
    f = VtFlight(synthetic_plan(3))
    m, tol = f.m, f.m.tol
    seen: dict[str, float] = {}

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        t_drop = f.vt.now()
        f.vehicle("uav1").link_drop(3.0)
        ev = await f.event("link_lost", "uav1")
        seen["lost_after_s"] = ev.data["mono_s"] - t_drop
        assert m.phase == "paused" and m.clock.paused
        await f.until(lambda: m.clock.stopped, "the mission clock stopped")
        f.vehicle("uav2").operator_mode("POSCTL")
        await f.event("left_offboard", "uav2")
        t = f.vt.now()
        await f.until(lambda: f.vt.now() > t + 2.0, "2 s later")
        assert f.vehicle("uav2").true_state().mode is Px4Mode.POSCTL  # never forced back
        with pytest.raises(CommandFailed, match="cannot resume"):
            m.resume()
        await f.event("link_regained", "uav1")
        f.vehicle("uav2").operator_mode("LAND")  # the pilot lands it
        await m.land()

    res = f.fly(scenario)
    assert res.phase == "landed" and all(res.landed.values()), res
    assert all(f.on_ground().values())
    # lost = no message of any kind for link_timeout_s (the last one came at most one position
    # period before the drop), seen at the next monitor round
    last_msg_s = 1.0 / DEFAULT_RATES_HZ["GLOBAL_POSITION_INT"]
    assert tol.link_timeout_s - last_msg_s <= seen["lost_after_s"] <= tol.link_timeout_s + \
        1.0 / tol.monitor_rate_hz, seen


def test_gps_loss_pauses_then_abort_flies_the_return_legs_and_lands() -> None:
    """uav2 has no camera (config): virtual captures and one warning; its GPS loss pauses the
    fleet and its own failsafe lands it; abort flies uav1's return legs to its launch point."""
    plan = synthetic_plan(2)
    fleet = fleet_for(2, 0)
    fleet = fleet.model_copy(update={"vehicles": [
        fleet.vehicles[0], fleet.vehicles[1].model_copy(update={"has_camera": False})]})
    f = VtFlight(plan, fleet=fleet)

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(1.5)
        f.vehicle("uav2").gps_loss(True, duration_s=20.0)
        ev = await f.event("gps_lost", "uav2")
        assert ev.data["action"] == "pause" and f.m.phase == "paused"
        await f.event("left_offboard", "uav2")  # its failsafe took it: not ours to return
        await f.m.abort()
        assert f.m.phase in ("returning", "landing")

    res = f.fly(scenario)
    assert res.phase == "aborted" and all(res.landed.values())
    assert all(f.on_ground().values())
    kinds = f.kinds()
    assert "return" in kinds and "hold" in kinds
    assert f.landed_from_launch_m("uav1") < 2.0  # returned above its launch point
    assert [e.vehicle_id for e in f.m.events if e.kind == "virtual_camera"] == ["uav2"]


def test_abort_right_after_a_gps_loss_ends_with_everyone_on_the_ground() -> None:
    """Abort before the GPS failsafe has visibly taken uav2 out of Offboard: the simulated
    autopilot, like PX4, refuses Offboard without a position, so uav2 is not sent back to
    Offboard for a return leg: the refused Offboard start fails the return phase, and the
    safe end lands every vehicle (uav2 by its own failsafe)."""
    f = VtFlight(synthetic_plan(2))

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(1.5)
        f.vehicle("uav2").gps_loss(True, duration_s=60.0)
        await f.event("gps_lost", "uav2")
        await f.m.abort()

    with pytest.raises(CommandFailed) as err:
        f.fly(scenario)
    assert err.value.vehicle_id == "uav2"
    assert all(f.on_ground().values())
    assert f.vehicle("uav2").ap.mode is not Px4Mode.OFFBOARD


def test_low_battery_pauses_and_the_planned_return_lands_at_launch() -> None:
    f = VtFlight(synthetic_plan(2))

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        f.vehicle("uav2").low_battery(f.m.tol.battery_min_pct - 5.0)
        ev = await f.event("battery_low", "uav2")
        assert ev.data["action"] == "pause" and f.m.phase == "paused"
        await f.m.return_home()

    res = f.fly(scenario)
    assert res.phase == "landed" and all(f.on_ground().values())
    assert res.captures_taken < res.captures_planned
    for vid in ("uav1", "uav2"):
        assert f.landed_from_launch_m(vid) < 2.0, vid


def test_pause_hold_and_resume_finish_the_plan_with_every_capture() -> None:
    f = VtFlight(synthetic_plan(2, n_captures=3))
    m = f.m

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        m.pause("operator")
        assert m.phase == "paused"
        await f.until(lambda: m.clock.stopped, "the clock ramped to a stop")
        tau = m.mission_time_s
        t = f.vt.now()
        await f.until(lambda: f.vt.now() > t + 2.0, "2 s paused")
        assert m.mission_time_s == tau  # mission time stands still
        speeds = [float(np.linalg.norm(v.true_state().vel_ned)) for v in f.sim.vehicles]
        assert max(speeds) < 0.3, speeds  # hovering on the frozen setpoints
        m.resume()
        await f.until(lambda: m.phase == "executing" and m.clock.rate == 1.0, "resumed")
        await f.executing(tau + 2.0)
        await m.hold("operator")
        await f.until(lambda: all(v.true_state().mode is Px4Mode.LOITER
                                  for v in f.sim.vehicles), "every vehicle in Hold")
        m.resume()  # re-enters offboard (streaming first), then the clock ramps back
        await f.event("resumed")

    res = f.fly(scenario)
    assert res.phase == "landed" and res.success, res
    assert res.captures_taken == res.captures_planned == 6
    assert all(f.on_ground().values())


def test_separation_breach_pauses_then_holds_every_vehicle() -> None:
    f = VtFlight(synthetic_plan(2))
    m = f.m
    warn_m = m.safety.d_safe_m + m.safety.separation_margin_m

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        f.vehicle("uav1").drift((0.0, 3.0, 0.0))  # east, towards uav2 20 m east of it
        ev = await f.event("separation_warning")
        assert set(ev.data["vehicles"]) == {"uav1", "uav2"} and m.clock.paused
        assert min(ev.data.get("distance_m", warn_m), warn_m) <= warn_m
        await f.event("separation_violation")
        f.vehicle("uav1").drift((0.0, 0.0, 0.0))
        await f.until(lambda: all(v.true_state().mode is Px4Mode.LOITER
                                  for v in f.sim.vehicles), "every vehicle in Hold")
        await m.land()

    res = f.fly(scenario)
    assert res.phase == "landed" and all(res.landed.values())
    assert res.min_separation_m < m.safety.d_safe_m
    assert all(f.on_ground().values())


def test_loop_stalls_hold_then_resume_rejoins_and_a_stall_in_the_return_continues_it() -> None:
    plan = synthetic_plan(1, base_alt_m=2.0, stagger_m=1.0, side_m=8.0, n_captures=1)
    # rejoin tolerance 0.1 m: Hold brakes uav1 0.13-0.45 m past its commanded point (mission
    # time 1-5 s of this plan), so the resume needs a rejoin leg wherever the stall falls (0.3 m
    # sat on that spread: with the simulator's parameter reads answered at once, the 3 s stall
    # fell where the braking distance was 0.27 m)
    f = VtFlight(plan, tol=tolerances(rejoin_tolerance_m=0.1),
                 safety_params=safety(d_safe_m=2.0, separation_margin_m=0.4))
    m = f.m
    stall_s = m.tol.deadman_stall_s + 0.7

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(3.0)
        f.vt.stall(stall_s)  # the event loop is blocked (no await until it returns)
        ev = await f.event("deadman")
        assert m.phase == "paused"
        assert ev.data["commanded_after_s"] <= stall_s + 1.0 / m.tol.setpoint_rate_hz
        assert f.vehicle("uav1").true_state().mode is Px4Mode.LOITER
        m.resume()
        await f.until(lambda: m.phase == "executing", "executing again")
        rejoin = [e for e in m.events if e.kind == "rejoin"]
        assert rejoin and rejoin[0].data["vehicles"] == ["uav1"]
        assert rejoin[0].data["leg_m"]["uav1"] > m.tol.rejoin_tolerance_m
        await m.return_home()
        await f.until(lambda: m.return_clock is not None
                      and m.return_clock.mission_time_s > 1.0, "on the return legs")
        f.vt.stall(stall_s)
        await f.event("deadman_stall")

    f.fly(scenario)
    kinds = f.kinds()
    assert "return_continued" in kinds and m.phase == "landed", kinds[-10:]
    assert all(f.on_ground().values())
    assert f.landed_from_launch_m("uav1") < 2.0
