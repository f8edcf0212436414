"""No failure after the first arm leaves a vehicle armed or in the air (issue 10.2).

One injected failure per phase (arm, takeoff, offboard entry, hover, execute, return), each on
its own simulated fleet over real MAVSDK UDP on 127.0.0.1; the six short flights run at once.
The failure is raised through ``FleetMission.fault_hook`` at the named point; ``hover`` fails
in the safety-monitor loop (a TaskGroup child: the setpoint loop dies with it), the others in
the phase itself. Every flight must end with each vehicle disarmed on the ground, the error
propagated, the phase ``failed`` and a ``safe_end`` event; after ``execute`` the vehicles fly
their planned return legs before they land, after ``return`` they land where they are.
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fleet.errors import FleetError
from fleet.mission import FleetMission
from fleet.sim import SimFleet, sim_specs_for
from planner.frames import geodetic_to_enu

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import FAST_SIM, fleet_for, launch_points, safety, synthetic_plan, tolerances
from sim_helpers import free_base_port


class InjectedFailure(FleetError):
    """The failure a test injects."""


@dataclass
class Case:
    point: str  # fault point that raises
    n: int  # vehicles
    when: Callable[[FleetMission], bool]  # raise once this holds at the point
    ask_return: bool = False  # ask for the planned return once executing
    d_safe_m: float = 5.0  # smaller: lower transit altitudes, shorter return legs


def _alt_above_home(m: FleetMission, vid: str) -> float:
    v = m.vehicles[vid]
    pv, home = v.pos_vel_enu(), v.home_lla()
    if pv is None or home is None:
        return 0.0
    return float(pv[0][2] - geodetic_to_enu(np.asarray(home), m.plan.origin)[2])


CASES = {
    "arm": Case("arm", 2, lambda m: True),
    "takeoff": Case("takeoff", 1, lambda m: _alt_above_home(m, "uav1") > 0.4),
    "offboard": Case("offboard", 1, lambda m: True),
    "hover": Case("monitor", 1, lambda m: m.phase == "takeoff" and bool(m.offboard_ok)),
    "execute": Case("execute", 2, lambda m: m.mission_time_s > 1.0, d_safe_m=2.0),
    "return": Case("return", 1, lambda m: m.return_clock is not None
                   and m.return_clock.mission_time_s > 1.0, ask_return=True),
}


async def _fly_one(name: str, case: Case, sim: SimFleet, base: int) -> tuple[FleetMission, Any]:
    plan = synthetic_plan(case.n, base_alt_m=2.0, stagger_m=1.0, side_m=8.0, n_captures=1)
    m = FleetMission(plan, fleet_for(case.n, base), tolerances(),
                     safety(d_safe_m=case.d_safe_m, separation_margin_m=case.d_safe_m / 5))
    raised: list[str] = []

    def hook(point: str) -> None:
        if point == case.point and not raised and case.when(m):
            raised.append(point)
            raise InjectedFailure(f"injected failure in {name}")

    m.fault_hook = hook
    await m.connect()
    await m.preflight()
    task = asyncio.create_task(m.run())
    if case.ask_return:
        while not (m.phase == "executing" and m.mission_time_s > 1.0) and not task.done():
            await asyncio.sleep(0.05)
        await m.return_home()
    with pytest.raises(InjectedFailure):
        await asyncio.wait_for(task, 150.0)
    truth = {vid: sim.vehicle(vid).true_state() for vid in m.ids}  # when run() returned
    await m.close()
    return m, (raised, truth)


def test_every_phase_failure_lands_every_vehicle() -> None:
    sims: dict[str, tuple[SimFleet, int]] = {}
    try:
        for name, case in CASES.items():
            plan = synthetic_plan(case.n, base_alt_m=2.0, stagger_m=1.0, side_m=8.0, n_captures=1)
            base = free_base_port(case.n)
            sim = SimFleet(sim_specs_for(launch_points(plan), plan.origin), base_port=base,
                           params=FAST_SIM)
            sim.start()
            sims[name] = (sim, base)

        async def main() -> dict[str, tuple[FleetMission, Any]]:
            names = list(CASES)
            res = await asyncio.gather(*(_fly_one(n, CASES[n], *sims[n]) for n in names))
            return dict(zip(names, res, strict=True))

        flown = asyncio.run(main())
        for name, (m, (raised, truth)) in flown.items():
            sim = sims[name][0]
            kinds = [e.kind for e in m.events]
            assert raised, f"{name}: the fault point was never reached"
            assert m.phase == "failed", (name, m.phase)
            assert "safe_end" in kinds and "landed" in kinds, (name, [
                e.message for e in m.events if e.kind in ("land_timeout", "safe_end")])
            res = m.result()
            assert res.error and "injected failure" in res.error, name
            assert res.vehicle_state == dict.fromkeys(m.ids, "landed"), (name, res.vehicle_state)
            for vid, st in truth.items():
                assert not st.armed and not st.in_air, (name, vid, st)
            if name == "arm":  # armed, never left the ground
                assert "takeoff" not in kinds
            if name == "execute":  # the planned separated return legs, then land
                assert kinds.index("safe_end") < kinds.index("return") < kinds.index("landed")
                for vid, vp in zip(m.ids, m.plan.vehicles, strict=True):
                    at = geodetic_to_enu(sim.vehicle(vid).true_state().lla, m.plan.origin)
                    assert np.linalg.norm(at[:2] - vp.launch_enu[:2]) < 2.0, (vid, at)
            if name == "return":  # failed on the way back: landed in place, no second return
                assert kinds.count("return") == 1 and kinds.index("return") < \
                    kinds.index("safe_end")
    finally:
        for sim, _ in sims.values():
            sim.stop()
