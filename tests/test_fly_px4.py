"""The flight scenarios of the simulated-fleet tests, flown on three real PX4 SITL (SIH)
instances, when ``PX4_BUILD_DIR`` points at a PX4 SITL build (``.ci/run`` sets it to
``../shared/px4-sih`` when that exists); skipped otherwise.

PX4 boots once for the module (``CLEAN=1``: fresh parameters) on private instance numbers and
ports (instances 20-22, API link to 14760-14762, or from $RECONFLEET_PX4_INSTANCE_BASE and
$RECONFLEET_PX4_API_PORT_BASE; uav3 through a UDP relay on 14765 that a test
can stop forwarding), never on a developer's fleet at 14540+. Scenarios run in this order, each
leaving the vehicles landed and disarmed near their launch points for the next:
a second PX4 with uav1's system id on uav1's link (the preflight refuses, nothing arms);
nominal mission with every (virtual) capture; a second mission on the same PX4 (PX4 is left in
OFFBOARD on the ground after an offboard landing) with pause / resume and abort -> planned
return -> land; link loss on one vehicle and an operator's mode switch, then land; last, the
daemon process SIGKILLed mid-mission (PX4's own offboard-loss failsafe holds), then a restarted
daemon recovers the fleet and flies it home (last because the long armed hold leaves SIH's
simulated battery "unhealthy" for arming: a following scenario failed its preflight on it).
"""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from fleet.errors import DuplicateAutopilot
from fleet.link import FleetConfig, Vehicle
from fleet.mission import FleetMission, recorded_steps
from planner.frames import enu_to_geodetic
from planner.io import Plan
from planner.params import GeoOrigin

sys.path.insert(0, str(Path(__file__).parent))
from daemon_helpers import daemon_config, free_tcp_port
from daemon_waits import client_for, mission_time_s, start_flying, wait_daemon_up
from fly_helpers import fly_for, safety, synthetic_plan, tolerances, wait_for
from process_helpers import running_daemon
from px4_helpers import Px4Fleet, homes_for, px4_api_port_base, px4_build_dir, px4_instance_base

from daemon.ground import StatusTracker

ROOT = Path(__file__).resolve().parents[1]
# instances 20-22, API ports 14760+ unless RECONFLEET_PX4_INSTANCE_BASE / _API_PORT_BASE say
INSTANCE_BASE = px4_instance_base(20)
API_PORT_BASE = px4_api_port_base(14760)
#: hang guard of one step's event wait (mode seen, phase changed): seconds on an idle machine
STEP_GUARD_S = 30.0
RELAY_PORT = API_PORT_BASE + 5  # uav3's ground side, behind the relay
pytestmark = [pytest.mark.px4, pytest.mark.timeout(900),  # a hang guard: waits end on events
              pytest.mark.skipif(px4_build_dir() is None,
                                 reason="PX4_BUILD_DIR not set (no PX4 SITL build)")]


class UdpRelay:
    """PX4's API link for one vehicle through a relay: PX4 sends to ``listen_port``, the ground
    side listens on ``ground_port``. ``blocked`` drops both directions (a link loss)."""

    def __init__(self, listen_port: int, ground_port: int) -> None:
        self.ground = ("127.0.0.1", ground_port)
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # PX4 side
        self.a.bind(("127.0.0.1", listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # ground side
        self.b.bind(("127.0.0.1", 0))
        for s in (self.a, self.b):
            s.settimeout(0.2)
        self.px4: tuple[str, int] | None = None
        self.heard = threading.Event()  # PX4's first datagram arrived
        self.blocked = False
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._pump, args=(True,), daemon=True),
                         threading.Thread(target=self._pump, args=(False,), daemon=True)]

    def _pump(self, up: bool) -> None:
        src = self.a if up else self.b
        while not self._stop.is_set():
            try:
                data, addr = src.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            if up:
                self.px4 = addr
                self.heard.set()
            if self.blocked:
                continue
            try:
                if up:
                    self.b.sendto(data, self.ground)
                elif self.px4 is not None:
                    self.a.sendto(data, self.px4)
            except OSError:
                pass

    def start(self) -> UdpRelay:
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.a.close()
        self.b.close()


class Rig:
    def __init__(self, px4: Px4Fleet, plan: Plan, relay: UdpRelay) -> None:
        self.px4, self.plan, self.relay = px4, plan, relay
        fleet = px4.fleet()
        v3 = fleet.vehicles[2].model_copy(update={"url": f"udpin://127.0.0.1:{RELAY_PORT}"})
        self.fleet = FleetConfig(vehicles=[*fleet.vehicles[:2], v3])


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    build = px4_build_dir()
    assert build is not None
    plan = synthetic_plan(3, side_m=6.0, n_captures=2)
    run_dir = tmp_path_factory.mktemp("px4")
    px4 = Px4Fleet(build, run_dir, 3, INSTANCE_BASE, API_PORT_BASE, homes_for(plan))
    relay = UdpRelay(API_PORT_BASE + 2, RELAY_PORT).start()
    try:
        px4.start()
        yield Rig(px4, plan, relay)
    finally:
        px4.stop()
        relay.stop()
    assert px4.alive_pids() == [], "PX4 still runs after sih_stop.sh"


#: deploy/px4-sitl.yaml's flight keys the PX4 scenarios fly as deployed (the setpoints' outer
#: loop on PX4's tracking wander, fleet.stream.setpoint_correction, and the virtual camera)
DEPLOYED_PREFIXES = ("tracking_correction", "virtual_capture")


def _tol(**kw: Any) -> Any:
    """deploy/px4-sitl.yaml's lead; the dead-man at 1 s (COM_OF_LOSS_T): on this shared 2-core
    machine (load ~15) event-loop stalls of 0.6-0.8 s were seen, and a dead-man Hold is not
    what these scenarios test (tests/test_fly_faults.py does)."""
    flight = yaml.safe_load((ROOT / "deploy" / "px4-sitl.yaml").read_text())["flight"]
    deployed = {k: v for k, v in flight.items() if k.startswith(DEPLOYED_PREFIXES)}
    return tolerances(connect_timeout_s=30.0, health_timeout_s=60.0, takeoff_timeout_s=45.0,
                      land_timeout_s=60.0, setpoint_lead_s=flight["setpoint_lead_s"],
                      deadman_stall_s=1.0, **{**deployed, **kw})


async def _ground(vehicles: list[Vehicle]) -> None:
    """After a failed scenario: land whatever is still in the air, so that the next scenario
    starts from the ground (PX4 keeps running for the module)."""
    air = [v for v in vehicles if v.in_air and v.link_ok]
    await asyncio.gather(*(v.land() for v in air), return_exceptions=True)
    await wait_for(vehicles, lambda: all(not v.armed for v in vehicles if v.link_ok), 60.0)


def _kinds(m: FleetMission) -> list[str]:
    return [e.kind for e in m.events]


async def _wait_disarmed(m: FleetMission, timeout_s: float = 60.0) -> bool:
    return await wait_for(m, lambda: all(not v.armed and not v.in_air
                                         for v in m.vehicles.values()), timeout_s)


#: a second PX4 with uav1's system id (the single-autopilot guard's test): its instance (after
#: the rig's three and test_sim_fidelity_px4's one) and API port (PX4 listens on it + 40)
SECOND_INSTANCE = INSTANCE_BASE + 4
SECOND_API_PORT = API_PORT_BASE + 10
SECOND_OFFSET_EAST_M = 25.0


def _no_second_autopilot(m: FleetMission) -> None:
    """The single-autopilot watch in flight (fleet.mission.flight_watch) named nobody, and no
    recorded GLOBAL_POSITION_INT step of the flight was impossible (the rule needs 5)."""
    assert "duplicate_autopilot" not in _kinds(m)
    steps = recorded_steps(m)
    assert all(n >= 50 and back == jumps == 0 for n, back, jumps in steps.values()), steps


def _home_east_of(homes: str, east_m: float) -> str:
    """sih_start.sh's HOMES entry ``east_m`` metres east of the first of ``homes``."""
    lat, lon, alt = (float(x) for x in homes.split(";")[0].split(","))
    g = enu_to_geodetic(np.array([east_m, 0.0, 0.0]), GeoOrigin(lat=lat, lon=lon, alt=alt))
    return f"{g[0]:.9f},{g[1]:.9f},{g[2]:.3f}"


def test_px4_a_second_px4_with_uav1s_system_id_fails_the_preflight(rig: Rig,
                                                                   tmp_path: Path) -> None:
    """A second PX4 SIH with system id 1 (uav1's), 25 m east of uav1, sends its API link to
    uav1's ground port through a relay (a duplicated MAV_SYS_ID): the preflight fails with
    DuplicateAutopilot naming uav1 and no other, and neither PX4 is armed. First of the
    module: the nominal mission after it is the guard's false-alarm check on three PX4."""
    build = px4_build_dir()
    assert build is not None
    second = Px4Fleet(build, tmp_path / "second", 1, SECOND_INSTANCE, SECOND_API_PORT,
                      _home_east_of(homes_for(rig.plan), SECOND_OFFSET_EAST_M))
    relay = UdpRelay(SECOND_API_PORT, API_PORT_BASE).start()
    m = FleetMission(rig.plan, rig.fleet, _tol(), safety())

    async def main() -> DuplicateAutopilot:
        try:
            await m.connect()
            with pytest.raises(DuplicateAutopilot) as exc:
                await m.preflight()
            return exc.value
        finally:
            await m.close()

    try:
        second.start()  # talking before the fleet connects: the guard sees what was on the link
        assert relay.heard.wait(STEP_GUARD_S), "the second PX4 sent nothing"
        err = asyncio.run(main())
    finally:
        second.stop()
        relay.stop()
    assert err.vehicle_ids == ["uav1"], err
    ev = err.evidence["uav1"]
    print(f"duplicate PX4: {ev.describe()}")  # the figures (pytest -s)
    assert ev.system_id == 1 and ev.impossible_steps >= _tol().single_autopilot_min_steps
    assert "armed" not in _kinds(m) and m.phase == "failed"
    assert "Armed by external command" not in rig.px4.log(0) + second.log(0)
    assert second.alive_pids() == []


def test_px4_nominal_mission_all_virtual_captures(rig: Rig) -> None:
    m = FleetMission(rig.plan, rig.fleet, _tol(), safety())

    async def main() -> Any:
        try:
            await m.connect()
            await m.preflight()
            return await m.run()
        finally:
            await _ground(list(m.vehicles.values()))
            await m.close()

    res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values()), res
    assert res.captures_taken == res.captures_planned == 6
    kinds = _kinds(m)
    assert "link_lost" not in kinds  # PX4's 1 Hz heartbeat is no link loss
    confirmed = [e for e in m.events if e.kind == "takeoff_altitude"]
    assert {e.vehicle_id for e in confirmed} == {"uav1", "uav2", "uav3"}, kinds
    assert "takeoff_altitude_mismatch" not in kinds
    report = next(e for e in m.events if e.kind == "preflight_ok").data["failsafe_params"]
    assert report["uav1"]["set"]["COM_OBL_RC_ACT"] == [0, 5]  # PX4's default 0 -> Hold
    assert res.tracking_rms_m and max(res.tracking_rms_m.values()) <= 1.0
    assert res.min_separation_m > 15.0
    _no_second_autopilot(m)


def test_px4_second_mission_pause_resume_abort_returns_and_lands(rig: Rig) -> None:
    """PX4 stays in OFFBOARD, disarmed, after the first mission's landing: the preflight
    switches it to Hold (it would refuse to arm). Then pause, resume, abort."""
    m = FleetMission(rig.plan, rig.fleet, _tol(pause_decel_s=1.0, resume_accel_s=1.0),
                     safety())

    async def main() -> Any:
        try:
            await m.connect()
            await wait_for(m, lambda: all(v.flight_mode != "UNKNOWN"
                                          for v in m.vehicles.values()), STEP_GUARD_S)
            was_offboard = [v.id for v in m.vehicles.values() if v.flight_mode == "OFFBOARD"]
            await m.preflight()
            task = asyncio.create_task(m.run())
            assert await wait_for(m, lambda: m.phase == "executing" or task.done(), 60.0)
            await fly_for(m, 2.0)  # mission time flown before the pause
            m.pause("test")
            assert await wait_for(m, lambda: m.clock.stopped, STEP_GUARD_S)
            tau = m.clock.state().tau_s
            await asyncio.sleep(1.5)  # the pause the test holds: the mission clock stands
            assert m.clock.state().tau_s == pytest.approx(tau)
            m.resume()
            assert await wait_for(m, lambda: m.phase == "executing", STEP_GUARD_S)
            await fly_for(m, 1.5)  # the mission clock moves again: the resume took effect
            await m.abort()
            res = await asyncio.wait_for(task, 120.0)
            return was_offboard, res
        finally:
            await _ground(list(m.vehicles.values()))
            await m.close()

    was_offboard, res = asyncio.run(main())
    assert was_offboard == ["uav1", "uav2", "uav3"]  # what PX4 does after an offboard landing
    kinds = _kinds(m)
    assert "preflight_ok" in kinds
    assert res.phase == "aborted" and all(res.landed.values()), kinds
    for k in ("paused", "resumed", "hold", "return", "landed"):
        assert k in kinds, (k, kinds)
    assert "link_lost" not in kinds
    _no_second_autopilot(m)


def test_px4_link_loss_and_operator_mode_switch_pause_then_land(rig: Rig) -> None:
    """uav3's link is cut both ways for ~2.5 s: the fleet pauses (link_lost), resumes after the
    link is back. PX4's own offboard-loss failsafe would act after COM_OF_LOSS_T (1 s) and,
    racing our 1 Hz view of its mode, return to OFFBOARD by itself when setpoints come back;
    COM_OF_LOSS_T is raised to 5 s here so that this test sees our link watch alone (the kill
    test above covers PX4's failsafe)."""
    m = FleetMission(rig.plan, rig.fleet, _tol(pause_decel_s=1.0, resume_accel_s=1.0),
                     safety())
    seen: dict[str, Any] = {}

    async def main() -> Any:
        try:
            await m.connect()
            await m.preflight()  # sets COM_OF_LOSS_T to 1 s: raised after it, for this test
            await asyncio.gather(*(v.set_param("COM_OF_LOSS_T", 5.0, "float")
                                   for v in m.vehicles.values()))
            task = asyncio.create_task(m.run())
            assert await wait_for(m, lambda: m.phase == "executing" or task.done(), 60.0)
            await fly_for(m, 1.0)  # in flight before the link is cut
            rig.relay.blocked = True
            assert await wait_for(m, lambda: "link_lost" in _kinds(m), STEP_GUARD_S)
            seen["paused"] = m.phase == "paused"
            await asyncio.sleep(1.0)  # the cut the test holds (~2.5 s with the detection)
            rig.relay.blocked = False
            assert await wait_for(m, lambda: "link_regained" in _kinds(m), STEP_GUARD_S)
            m.resume()
            assert await wait_for(m, lambda: m.phase == "executing", STEP_GUARD_S)
            # an operator switches uav2 to Hold (PX4's own commander, as from a GCS)
            k = INSTANCE_BASE + 1
            client = rig.px4.run_dir / "px4-build" / "bin" / "px4-commander"
            exe = client if client.exists() else rig.px4.build / "bin" / "px4-commander"
            subprocess.run([str(exe), "--instance", str(k), "mode", "auto:loiter"],
                           capture_output=True, timeout=10, check=False)
            assert await wait_for(m, lambda: any(e.kind == "left_offboard" and
                                                 e.vehicle_id == "uav2" for e in m.events),
                                  STEP_GUARD_S)
            # PX4's mode, as its telemetry reports it (the mode switch arrives at 1 Hz)
            await wait_for(m, lambda: m.vehicles["uav2"].flight_mode == "HOLD", STEP_GUARD_S)
            seen["uav2_mode"] = m.vehicles["uav2"].flight_mode
            with pytest.raises(Exception, match="cannot resume"):
                m.resume()
            await m.land()
            return await asyncio.wait_for(task, 90.0)
        finally:
            rig.relay.blocked = False
            await _ground(list(m.vehicles.values()))
            await m.close()

    res = asyncio.run(main())
    assert seen == {"paused": True, "uav2_mode": "HOLD"}
    ev = next(e for e in m.events if e.kind == "link_lost")
    assert ev.vehicle_id == "uav3"
    assert [e.vehicle_id for e in m.events if e.kind == "link_lost"] == ["uav3"]
    assert res.phase == "landed" and all(res.landed.values())
    _no_second_autopilot(m)  # uav3's 2.5 s gap is one long step, not an impossible one


def _daemon_config(rig: Rig, tmp: Path, zport: int) -> Path:
    """The daemon on the rig's PX4 (uav3 behind the relay), launch points = PX4's homes; the
    quick planning worker of tests/daemon_helpers.py (squares over the launch points)."""
    vehicles = [{**v.model_dump(), "launch_enu_m": [float(x) for x in vp.launch_enu]}
                for v, vp in zip(rig.fleet.vehicles, rig.plan.vehicles, strict=True)]
    flight = _tol().model_dump()
    flight = {k: v for k, v in flight.items() if k.startswith(DEPLOYED_PREFIXES) or k in (
        "connect_timeout_s", "health_timeout_s", "takeoff_timeout_s", "land_timeout_s",
        "setpoint_lead_s", "deadman_stall_s")}
    # the scenario before this one lands uav2 where an operator held it, and PX4 moves its
    # home to the landing spot (3 m off the launch point)
    flight["home_tolerance_m"] = 8.0
    # PX4 SIH flies the planner's default limits (daemon_helpers.QUICK_LIMITS are the quick
    # simulator profile's)
    return daemon_config(tmp, zport, 0, n=3, fleet={"vehicles": vehicles}, flight=flight,
                         planner={"limits": {}})


async def _land_what_flies(rig: Rig) -> None:
    """After a failed scenario (no daemon running): land every vehicle still in the air."""
    vs = [Vehicle(vc, _tol()) for vc in rig.fleet.vehicles]
    try:
        await asyncio.gather(*(v.connect() for v in vs), return_exceptions=True)
        await wait_for(vs, lambda: all(v.flight_mode != "UNKNOWN" for v in vs), STEP_GUARD_S)
        await _ground(vs)
    finally:
        await asyncio.gather(*(v.close() for v in vs), return_exceptions=True)


def test_px4_daemon_killed_px4_failsafe_holds_restarted_daemon_recovers(rig: Rig,
                                                                       tmp_path: Path) -> None:
    """The daemon process (zenoh, mission state) SIGKILLed once the mission executes: no
    setpoints, no Hold from us; PX4's own offboard-loss failsafe (COM_OBL_RC_ACT = 5, set by
    the preflight) holds every vehicle. A restarted daemon goes RECOVERING, reconnects to the
    mission's vehicles and reports each one holding in the air, refuses to start, and on
    ``return`` flies the planned return legs and lands; the mission's summary is the recovered
    run's."""
    zport = free_tcp_port()
    cfg = _daemon_config(rig, tmp_path, zport)
    ok = False
    try:
        with client_for(zport) as c:
            tr = StatusTracker(c).start()
            with running_daemon(cfg, tmp_path / "daemon1.log") as d:
                start_flying(c, tr, d)
                assert tr.wait_for(lambda t: mission_time_s(t) > 1.0, STEP_GUARD_S), \
                    d.output()[-2000:]
                mid = c.status()["mission_id"]
                d.signal(signal.SIGKILL)
                d.wait(10)  # woken by its exit
            mdir = tmp_path / "missions" / mid
            assert not (mdir / "summary.json").exists()
            assert json.loads((mdir / "state.json").read_text())["state"] == "executing"
            with running_daemon(cfg, tmp_path / "daemon2.log") as d2:
                wait_daemon_up(tr, d2)

                def recovered(s: dict | None) -> bool:
                    return bool(s) and s["state"] == "RECOVERING" and all(
                        v["connected"] and v["in_air"] and v["state"] == "hold"
                        for v in s["vehicles"].values())

                # the recovered state in a published status (the tracker follows the new daemon)
                assert tr.wait_for(lambda t: recovered(t.latest), 60), (tr.latest,
                                                                        d2.output()[-3000:])
                st = c.status()
                assert st["mission_id"] == mid and st["recovery"]["run"] == 2
                assert set(st["recovery"]["vehicles"]) == {"uav1", "uav2", "uav3"}
                r = c.command("start")
                assert not r.ok and r.state == "RECOVERING", r
                r = c.command("return", {"reason": "recover the fleet"})
                assert r.ok and r.state == "RETURNING", r
                assert tr.wait_state("LANDED", 150), (tr.states, d2.output()[-3000:])
                assert tr.wait_for(lambda t: (t.latest or {}).get("unfinished") == [],
                                   STEP_GUARD_S), tr.latest
        summary = json.loads((mdir / "summary.json").read_text())
        assert summary["outcome"] == "landed" and summary["recovered"] is True, summary
        kinds = [json.loads(line)["kind"] for line in
                 (mdir / "events.jsonl").read_text().splitlines()
                 if json.loads(line).get("run") == 2]
        assert "recovered" in kinds and "return" in kinds and "landed" in kinds, kinds
        # the recovery's single-autopilot guard (fleet.mission.recovery_guard) read each link
        # over its window in the air: no false alarm on three PX4 SIH holding
        assert "duplicate_autopilot" not in kinds, kinds
        ok = True
    finally:
        if not ok:
            asyncio.run(_land_what_flies(rig))
