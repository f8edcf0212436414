"""The single-autopilot guard over real MAVSDK on 127.0.0.1, against the simulated fleet's
seeded ``duplicate`` fault (fleet.sim.faults: a second simulated autopilot with a vehicle's
system id sending to its ground port): the preflight refuses with ``DuplicateAutopilot``
naming that vehicle and nothing is armed, whether the second autopilot is elsewhere (its
boot clock alike) or at the same place on another boot clock; the nominal fleet and the other
seeded faults pass it. With the guard off the same fault lets the preflight pass and an arm
command arms the second autopilot too: what the guard prevents (and the proof that these
tests fail without it). Each test uses its own free ports (tests/sim_helpers.free_base_port).
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from fleet.errors import DuplicateAutopilot, PreflightFailed
from fleet.mission import FleetMission
from fleet.sim import FaultSpecError, InProcessFleet, SimFleet, parse_fault, sim_specs_for
from fleet.sim.faults import DUPLICATE_OFFSET_M
from fleet.stream import MonotonicTime

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, launch_points, safety, sim_for, synthetic_plan
from fly_helpers import tolerances as fly_tolerances
from fly_helpers import wait_for as mission_wait_for
from sim_helpers import free_base_port, wait_for
from test_fly_mission import FLY_GUARD_S, ROOT
from test_fly_mission import _config as fly_config

from planner.io import write_plan


def tolerances(**kw: Any) -> Any:
    return fly_tolerances(health_timeout_s=30.0, **kw)


def _armed(sim: SimFleet) -> list[str]:
    """The simulated autopilots (vehicles and second autopilots) that are armed."""
    return [f"{v.id}{' (second)' if v in sim.twins else ''}"
            for v in [*sim.vehicles, *sim.twins] if v.true_state().armed]


async def _preflight(m: FleetMission) -> PreflightFailed | None:
    """Connect and preflight; the preflight's error (None: passed). The links stay open."""
    await m.connect()
    try:
        await m.preflight()
    except PreflightFailed as err:
        return err
    return None


def _fly_preflight(faults: list[str]) -> tuple[PreflightFailed | None, FleetMission, list[str],
                                                 int]:
    """The 3-vehicle plan's preflight against the simulated fleet with ``faults``: (its error,
    the mission, the armed autopilots after it, the second autopilots that ran)."""
    plan = synthetic_plan(3)
    base = free_base_port(3)
    with sim_for(plan, base, params=QUICK_SIM, faults=[parse_fault(f) for f in faults]) as sim:
        m = FleetMission(plan, fleet_for(3, base), tolerances(), safety())

        async def main() -> PreflightFailed | None:
            try:
                return await _preflight(m)
            finally:
                await m.close()

        err = asyncio.run(main())
        return err, m, _armed(sim), len(sim.twins)


@pytest.mark.parametrize("fault, evidence", [
    ("uav2:duplicate:0", "jumped"),  # 25 m east, booted with the fleet: boot clocks alike
    ("uav2:duplicate:0.5:0,0", "went back in boot time"),  # same place, clock 0.5 s behind
])
def test_a_second_autopilot_on_a_link_fails_the_preflight_and_nothing_arms(
        fault: str, evidence: str) -> None:
    err, m, armed, twins = _fly_preflight([fault])
    assert twins == 1
    assert isinstance(err, DuplicateAutopilot), err
    assert err.vehicle_id == "uav2" and err.vehicle_ids == ["uav2"]
    ev = err.evidence["uav2"]
    assert ev.system_id == 2 and ev.window_s >= tolerances().single_autopilot_window_s
    assert ev.impossible_steps >= tolerances().single_autopilot_min_steps
    assert evidence in ev.describe() and "uav2" in str(err)
    assert armed == []
    assert m.phase == "failed"
    failed = next(e for e in m.events if e.kind == "preflight_failed")
    assert "two autopilots answer with system id 2" in failed.data["failures"]["uav2"][0]
    assert "armed" not in [e.kind for e in m.events]


def test_the_nominal_fleet_and_the_other_seeded_faults_pass_the_guard() -> None:
    """GPS lost and back, a link drop, a drift, a slow vehicle, a half battery and an
    operator's mode switch during the observation: no false alarm, the preflight passes."""
    err, m, armed, twins = _fly_preflight([
        "uav1:gps_loss:1.5:1", "uav2:link_drop:2:0.6", "uav3:drift:0:0.3,0.2,0",
        "uav2:slow:0:0.5", "uav3:low_battery:1:60", "uav1:operator_mode:1:posctl"])
    assert err is None, err
    assert twins == 0 and armed == []
    assert "preflight_ok" in [e.kind for e in m.events]


def test_without_the_guard_the_second_autopilot_is_armed_with_the_vehicle() -> None:
    """What the guard prevents: the preflight passes, and the arm command sent to uav1
    arms the second autopilot with system id 1 as well (1 m away: within the home check's
    tolerance; 25 m away the home check fails when the second one's HOME_POSITION came last,
    which is chance)."""
    plan = synthetic_plan(3)
    base = free_base_port(3)
    with sim_for(plan, base, params=QUICK_SIM,
                 faults=[parse_fault("uav1:duplicate:0.5:1,0")]) as sim:
        m = FleetMission(plan, fleet_for(3, base), tolerances(single_autopilot_guard=False),
                         safety())

        async def main() -> None:
            try:
                assert await _preflight(m) is None
                v = m.vehicles["uav1"]
                await v.arm()
                assert await asyncio.to_thread(sim.wait_until, lambda: len(_armed(sim)) == 2,
                                               30.0), _armed(sim)
                await v.disarm()
                assert await mission_wait_for(m, lambda: not v.armed, 10.0)
                await wait_for(sim, lambda: _armed(sim) == [], 10.0, "both disarmed")
            finally:
                await m.close()

        asyncio.run(main())
        assert sorted(_armed(sim)) == []


def test_the_in_process_fleet_has_no_second_sender() -> None:
    plan = synthetic_plan(1)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    with pytest.raises(Exception, match="second MAVLink sender"):
        InProcessFleet(specs, MonotonicTime(), faults=[parse_fault("uav1:duplicate:0")])


def test_the_duplicate_fault_spec() -> None:
    assert parse_fault("uav1:duplicate:0").offset_en_m() == DUPLICATE_OFFSET_M
    assert parse_fault("2:duplicate:1.5:3,-4").offset_en_m() == (3.0, -4.0)
    for bad in ("uav1:duplicate:0:3", "uav1:duplicate:0:a,b"):
        with pytest.raises(FaultSpecError):
            parse_fault(bad)


@pytest.mark.timeout(FLY_GUARD_S + 60.0)
def test_fly_exits_2_naming_the_vehicle_and_nothing_arms(tmp_path: Path) -> None:
    """``reconfleet fly`` against the simulated fleet with uav2's duplicate: the process
    refuses with exit 2 (nothing armed: a user error), naming uav2 and the evidence."""
    plan = synthetic_plan(3)
    plan_path = tmp_path / "synthetic.plan.json"
    write_plan(plan, plan_path)
    base = free_base_port(3)
    cfg = fly_config(tmp_path, base, 3)
    with sim_for(plan, base, params=QUICK_SIM, faults=[parse_fault("uav2:duplicate:0")]) as sim:
        proc = subprocess.run(
            [sys.executable, "-m", "daemon.cli", "fly", str(plan_path), "-c", str(cfg)],
            cwd=tmp_path, capture_output=True, text=True, timeout=FLY_GUARD_S,
            env={**os.environ, "PYTHONPATH": str(ROOT)})
        armed = _armed(sim)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "uav2: two autopilots answer with system id 2" in proc.stderr, proc.stderr[-3000:]
    assert armed == []
