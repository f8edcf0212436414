"""Sorties in virtual time (issue 14, part 1; tests/vt_helpers.py). A two-vehicle mission split
for a small battery (tests/sortie_helpers.py) flies sortie 1, lands every vehicle and waits in
SWAP; a resume with a battery below the next sortie's need is refused by the preflight (the
mission stays in SWAP), a resume after the swap flies sortie 2; the capture manifest numbers
both sorties' captures in one sequence on one mission clock. A vehicle whose live battery falls
more than the margin below the model makes the fleet return early."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from sortie_helpers import split_looped
from vt_helpers import VtFlight

from planner.params import BatteryParams


def test_two_sorties_with_swap_and_resume() -> None:
    _, plan = split_looped()
    assert plan.sorties is not None and len(plan.sorties) == 2
    n_caps = sum(len(v.captures) for s in plan.sorties for v in s.vehicles)
    f = VtFlight(plan)
    m = f.m

    async def scenario(f: VtFlight, task: object) -> None:
        await f.until(lambda: m.phase == "swap", "SWAP after sortie 1")
        assert not any(v.true_state().armed for v in f.sim.vehicles)
        assert len(m.sorties.figures) == 1
        # not swapped: uav1's battery is below what sortie 2 needs -> stays in SWAP
        f.vehicle("uav1").low_battery(40.0)
        await f.until(lambda: m.vehicles["uav1"].battery_pct < 50.0, "the low battery seen")
        n_fail = f.kinds().count("preflight_failed")
        m.resume()
        await f.until(lambda: f.kinds().count("preflight_failed") > n_fail, "refused")
        await f.until(lambda: m.phase == "swap", "back in SWAP")
        ev = [e for e in m.events if e.kind == "preflight_failed"][-1]
        assert "uav1" in ev.message and "needs more battery" in ev.message
        f.vehicle("uav1").low_battery(100.0)  # the swap
        await f.until(lambda: m.vehicles["uav1"].battery_pct > 90.0, "the fresh battery seen")
        m.resume()

    res = f.fly(scenario)
    assert res.phase == "landed" and all(res.landed.values()), res
    assert res.success and res.captures_taken == res.captures_planned == n_caps
    assert [s["sortie"] for s in res.sorties] == [1, 2] and res.sorties_planned == 2
    assert [s["captures_taken"] for s in res.sorties] == [
        sum(len(v.captures) for v in s.vehicles) for s in plan.sorties]
    rows = m.captures.manifest
    assert [r["index"] for r in rows] == list(range(n_caps))
    d1 = res.sorties[0]["duration_s"]
    late = [r for r in rows if r["mission_time_s"] > d1]  # sortie 2's, on the same clock
    assert len(late) == res.sorties[1]["captures_taken"]
    assert all(abs(r["mission_time_s"] - r["planned_time_s"]) <= 1.0 / m.tol.setpoint_rate_hz
               for r in rows)
    kinds = f.kinds()
    assert kinds.count("swap") == 1 and kinds.count("takeoff") == 2
    assert all(f.on_ground().values())


def test_battery_below_the_model_returns_early() -> None:
    plan, _ = split_looped()  # one flight, planned for a 10 Wh battery (fits)
    params = dict(plan.params)
    params["battery"] = BatteryParams(capacity_wh=10.0, live_margin_pct=10.0).model_dump()
    plan.params = params
    f = VtFlight(plan)

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(3.0)
        f.vehicle("uav2").low_battery(60.0)  # far below the model's ~95 %

    res = f.fly(scenario)
    ev = next(e for e in f.m.events if e.kind == "battery_below_plan")
    assert ev.vehicle_id == "uav2" and ev.data["planned_pct"] > 85.0
    assert "returning" in [e.data.get("phase") for e in f.m.events if e.kind == "phase"]
    assert res.phase == "landed" and all(res.landed.values())
    assert res.captures_taken < res.captures_planned  # the rest of the mission was not flown
    assert not res.success
    assert all(f.on_ground().values())
