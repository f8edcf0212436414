"""Whole missions in virtual time: the fleet mission on the in-process simulated fleet
(fleet.sim.inprocess), one ``VirtualTime`` for the mission clock, the monitors, the dead-man and
the simulator (tests/vt_helpers.py). What only a real MAVSDK/UDP run can show stays in
tests/test_fly_mission.py."""

from __future__ import annotations

import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fleet.errors import ConnectionFailed, PreflightFailed
from fleet.sim import sim_specs_for

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import launch_points, synthetic_plan
from vt_helpers import VtFlight


def test_three_vehicles_fly_the_plan_take_every_photo_and_land() -> None:
    plan = synthetic_plan(3, n_captures=3)
    f = VtFlight(plan)
    res = f.fly()
    assert res.phase == "landed" and res.success, res
    assert all(f.on_ground().values()), f.on_ground()
    assert res.captures_taken == res.captures_planned == 9
    assert [v.true_state().images_captured for v in f.sim.vehicles] == [3, 3, 3]
    assert all(abs(v.gimbal_pitch_rad + 0.5) < 1e-9 for v in f.sim.vehicles)
    assert res.min_separation_m > 15.0
    assert all(0.0 < rms <= 1.0 for rms in res.tracking_rms_m.values()), res.tracking_rms_m
    rows = f.m.captures.manifest
    assert len(rows) == 9 and {r["vehicle"] for r in rows} == {"uav1", "uav2", "uav3"}
    for r in rows:
        assert r["camera_result"] == "ok" and not r["virtual"]
        assert r["position_error_m"] < 1.0, r
        assert abs(r["mission_time_s"] - r["planned_time_s"]) <= 1.0 / f.m.tol.setpoint_rate_hz
    kinds = f.kinds()
    for k in ("connected", "preflight_ok", "armed", "takeoff", "takeoff_altitude", "offboard",
              "hovering", "clock_started", "plan_complete", "landed"):
        assert k in kinds, k
    assert kinds.index("clock_started") < kinds.index("plan_complete") < kinds.index("landed")
    # virtual time: the flight took its simulated duration, on the loop's clock alone
    assert f.virtual_s > plan.vehicles[0].trajectory.duration_s
    # nothing late, nothing skipped: virtual time does not move while the loop works
    assert f.m.clock.stats.late == 0 and f.m.clock.stats.skipped == 0


def test_same_inputs_fly_the_same_flight() -> None:
    plan = synthetic_plan(1, side_m=6.0, n_captures=2)
    a, b = VtFlight(plan), VtFlight(plan)
    ra, rb = a.fly(), b.fly()
    assert ra.success and rb.success
    pa = [r["actual_e_m"] for r in a.m.captures.manifest]
    pb = [r["actual_e_m"] for r in b.m.captures.manifest]
    assert pa == pb and len(pa) == 2
    assert np.array_equal(a.vehicle("uav1").true_state().pos_ned,
                          b.vehicle("uav1").true_state().pos_ned)


def test_vehicle_that_never_answers_is_named_and_nobody_takes_off() -> None:
    plan = synthetic_plan(3)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    missing = replace(specs[2], vehicle_id="uav9", system_id=9)  # nobody answers for uav3
    f = VtFlight(plan, specs=[specs[0], specs[1], missing])

    async def main(f: VtFlight) -> None:
        with pytest.raises(ConnectionFailed) as exc:
            await f.m.connect()
        assert exc.value.vehicle_id == "uav3" and "uav3" in str(exc.value)

    f.run_async(main)
    assert f.m.phase == "failed"
    assert not any(v.true_state().armed for v in f.sim.vehicles)


def test_wrong_system_id_and_silent_vehicle_are_named() -> None:
    plan = synthetic_plan(2)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    f = VtFlight(plan, specs=[replace(specs[0], system_id=7), specs[1]])
    f.vehicle("uav2").link_drop(1e6)  # uav2 never talks

    async def main(f: VtFlight) -> None:
        with pytest.raises(ConnectionFailed, match="did not connect") as exc:
            await f.m.connect()
        msg = str(exc.value)
        assert "system id 7, expected 1" in msg and "uav2" in msg and "no autopilot" in msg

    f.run_async(main)
    assert f.m.phase == "failed"
    assert not any(v.true_state().armed for v in f.sim.vehicles)


def test_preflight_reports_every_failing_reason_and_sets_failsafes() -> None:
    plan = synthetic_plan(2)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    specs[0] = replace(specs[0], battery_pct=20.0)
    specs[1] = sim_specs_for(launch_points(plan) + np.array([10.0, 0, 0]), plan.origin)[1]
    f = VtFlight(plan, specs=specs)
    f.vehicle("uav1").set_param("COM_OF_LOSS_T", 5.0)

    async def main(f: VtFlight) -> None:
        await f.m.connect()
        with pytest.raises(PreflightFailed) as exc:
            await f.m.preflight()
        fail = exc.value.failures
        assert set(fail) == {"uav1", "uav2"}
        assert any("battery 20 %" in r for r in fail["uav1"])
        off = [float(m.group(1)) for r in fail["uav2"]
               if (m := re.search(r"home is ([0-9.]+) m from the plan's launch point", r))]
        assert off and abs(off[0] - 10.0) < 0.5, fail["uav2"]  # 10 m, plus its GPS error
        assert all("battery" not in r for r in fail["uav2"])

    f.run_async(main)
    for v in f.sim.vehicles:
        assert v.store.get("COM_OBL_RC_ACT") == 5 and int(v.store.get("COM_RCL_EXCEPT")) & 4
        assert v.store.get("NAV_DLL_ACT") == 1
        assert v.store.get("COM_OF_LOSS_T") == pytest.approx(1.0)
        assert not v.true_state().armed
