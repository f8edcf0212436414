"""No failure after the first arm leaves a vehicle armed or in the air (issue 10.2), in virtual
time (tests/vt_helpers.py): one injected failure per phase (arm, takeoff, offboard entry, hover,
execute, return) through ``FleetMission.fault_hook``; ``hover`` fails in the safety-monitor loop
(a TaskGroup child: the setpoint loop dies with it), the others in the phase itself. Every
flight ends with each vehicle disarmed on the ground (the simulator's truth), the error
propagated, the phase ``failed`` and a ``safe_end`` event; after ``execute`` the vehicles fly
their planned return legs before they land, after ``return`` they land where they are."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from fleet.errors import FleetError
from fleet.mission import FleetMission
from planner.frames import geodetic_to_enu

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import safety, synthetic_plan
from vt_helpers import VtFlight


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


@pytest.mark.parametrize("name", list(CASES))
def test_a_failure_in_every_phase_lands_every_vehicle(name: str) -> None:
    case = CASES[name]
    plan = synthetic_plan(case.n, base_alt_m=2.0, stagger_m=1.0, side_m=8.0, n_captures=1)
    f = VtFlight(plan, safety_params=safety(d_safe_m=case.d_safe_m,
                                            separation_margin_m=case.d_safe_m / 5))
    m = f.m
    raised: list[str] = []

    def hook(point: str) -> None:
        if point == case.point and not raised and case.when(m):
            raised.append(point)
            raise InjectedFailure(f"injected failure in {name}")

    m.fault_hook = hook

    async def scenario(f: VtFlight, task: object) -> None:
        if case.ask_return:
            await f.executing(1.0)
            await m.return_home()

    with pytest.raises(InjectedFailure):
        f.fly(scenario)
    kinds = f.kinds()
    assert raised, "the fault point was never reached"
    assert m.phase == "failed", m.phase
    assert "safe_end" in kinds and "landed" in kinds
    res = m.result()
    assert res.error and "injected failure" in res.error
    assert res.vehicle_state == dict.fromkeys(m.ids, "landed"), res.vehicle_state
    assert all(f.on_ground().values()), f.on_ground()
    if name == "arm":  # armed, never left the ground
        assert "takeoff" not in kinds
    if name == "execute":  # the planned separated return legs, then land
        assert kinds.index("safe_end") < kinds.index("return") < kinds.index("landed")
        for vid in m.ids:
            assert f.landed_from_launch_m(vid) < 2.0, vid
    if name == "return":  # failed on the way back: landed in place, no second return
        assert kinds.count("return") == 1 and kinds.index("return") < kinds.index("safe_end")
