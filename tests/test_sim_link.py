"""The simulator's MAVLink surface seen by a raw pymavlink ground station on 127.0.0.1."""

from __future__ import annotations

import itertools
import os
import struct
from collections import Counter
from typing import Any

import numpy as np
import pytest
from mavlink_gcs import RawGcs
from sim_helpers import GUARD_SCALE, free_base_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

from fleet.params import SimParams
from fleet.sim import (
    FaultSpecError,
    SimFleet,
    int_to_wire_float,
    parse_fault,
    sim_specs_for,
    wire_float_to_int,
)
from planner.params import GeoOrigin


@pytest.fixture()
def gcs_fleet():  # type: ignore[no-untyped-def]
    base = free_base_port(1)
    gcs = RawGcs(base)
    fleet = SimFleet(sim_specs_for(np.zeros((1, 3)), GeoOrigin()), base_port=base,
                     params=SimParams(boot_s=0.5)).start()
    try:
        yield gcs, fleet
    finally:
        fleet.stop()
        gcs.close()


#: PX4 SIH's stream rates (Hz) the simulator keeps (fleet.sim.telemetry); ATTITUDE 50, not 100
SIH_RATES_HZ = {"LOCAL_POSITION_NED": 30.0, "GLOBAL_POSITION_INT": 50.0, "ATTITUDE": 50.0,
                "SYS_STATUS": 5.0, "HEARTBEAT": 1.0}
#: the span of simulator time the rates are counted over (s)
RATE_WINDOW_S = 1.5
#: messages a count may be off rate * window: one at the window's ends (the schedule is
#: absolute, each message leaves at the first physics step at or after its time)
RATE_SLACK = 1.0
#: the messages that carry the simulator's clock (``time_boot_ms``)
STAMPED = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
#: a hang guard on the boot and the window (wall time), not a bound
RATES_GUARD_S = 30.0


def sim_times_s(msgs: list[Any]) -> list[float | None]:
    """Each message's time on the simulator's clock (s since its boot): its own
    ``time_boot_ms``, or for one without (HEARTBEAT, SYS_STATUS) that of the next stamped one
    (one socket sends them in order, loopback delivers them in order); None after the last."""
    out: list[float | None] = [None] * len(msgs)
    nxt: float | None = None
    for i in range(len(msgs) - 1, -1, -1):
        if msgs[i].get_type() in STAMPED:
            nxt = msgs[i].time_boot_ms / 1000.0
        out[i] = nxt
    return out


def test_streams_rates_and_heartbeat(gcs_fleet) -> None:  # type: ignore[no-untyped-def]
    """Stream rates counted on the simulator's own clock (the messages' ``time_boot_ms``), so a
    loaded machine that delays the messages does not change the count; a wrong rate does."""
    gcs, _fleet = gcs_fleet

    def autopilot(got: list[tuple[float, Any]]) -> list[Any]:
        return [m for _, m in got if m.get_srcComponent() == 1]

    def window_start_s(ap: list[Any]) -> float | None:  # the first position after boot
        return next((m.time_boot_ms / 1000.0 for m in ap
                     if m.get_type() == "LOCAL_POSITION_NED"), None)

    def window_seen(got: list[tuple[float, Any]]) -> bool:
        ap = autopilot(got)
        t0 = window_start_s(ap)
        last = next((m.time_boot_ms / 1000.0 for m in reversed(ap)
                     if m.get_type() in STAMPED), None)
        return t0 is not None and last is not None and last > t0 + RATE_WINDOW_S + 0.1

    msgs = gcs.recv_until(window_seen, RATES_GUARD_S)
    ap = autopilot(msgs)
    t0 = window_start_s(ap)
    assert t0 is not None
    in_window = [m for m, t in zip(ap, sim_times_s(ap), strict=True)
                 if t is not None and t0 <= t < t0 + RATE_WINDOW_S]
    counts = Counter(m.get_type() for m in in_window)
    # messages lost on the way (gaps in the autopilot's MAVLink sequence) may be missing
    lost = sum((b.get_seq() - a.get_seq() - 1) % 256 for a, b in itertools.pairwise(in_window))
    for name, hz in SIH_RATES_HZ.items():
        want = hz * RATE_WINDOW_S
        assert want - RATE_SLACK - lost <= counts[name] <= want + RATE_SLACK, \
            (name, lost, counts)
    hb = next(m for _, m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1)
    assert (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode) == (2, 12, 0x1D, 50593792)
    assert any(m.get_type() == "GPS_GLOBAL_ORIGIN" for _, m in msgs)  # once at boot
    cams = [m for _, m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 100]
    assert cams and cams[0].type == mavlink2.MAV_TYPE_CAMERA


def _param(gcs: RawGcs) -> Any:
    pv, _ = gcs.first(lambda m: m.get_type() == "PARAM_VALUE", "PARAM_VALUE")
    return pv


def test_commands_params_and_ping(gcs_fleet) -> None:  # type: ignore[no-untyped-def]
    gcs, fleet = gcs_fleet
    gcs.booted()
    ack = gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148)
    assert ack.result == 0
    assert gcs.command(31999).result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 259).result == mavlink2.MAV_RESULT_DENIED
    gcs.send(gcs.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148,
                                         0, 0, 0, 0, 0, 0))
    av, _ = gcs.first(lambda m: m.get_type() == "AUTOPILOT_VERSION", "AUTOPILOT_VERSION")
    assert av.capabilities == 0xE8FF
    # SET_MESSAGE_INTERVAL: LOCAL_POSITION_NED to 5 Hz, counted over 1 s of the simulator's
    # clock (the messages' time_boot_ms; the interval takes effect at once)
    assert gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 200000).result == 0

    def positions_s(got: list[tuple[float, Any]]) -> list[float]:
        return [m.time_boot_ms / 1000.0 for _, m in got if m.get_type() == "LOCAL_POSITION_NED"]

    lpn = positions_s(gcs.recv_until(lambda got: (t := positions_s(got)) != [] and
                                     t[-1] >= t[0] + 1.0))
    n = sum(1 for t in lpn if t < lpn[0] + 1.0)
    assert abs(n - 5) <= RATE_SLACK, lpn
    # parameters: ints bytewise in the float, unknown names get no answer
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"COM_OBL_RC_ACT", -1))
    pv = _param(gcs)
    assert pv.param_type == 6 and wire_float_to_int(pv.param_value) == 0
    gcs.send(gcs.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", int_to_wire_float(5), 6))
    assert wire_float_to_int(_param(gcs).param_value) == 5
    assert fleet.vehicle(1).store.get_int("COM_OBL_RC_ACT") == 5
    # the feed-forward's parameters are answered (no drag, no D term: the dynamics' own)
    for name, want in (("SIH_KDV", 0.0), ("MPC_XY_VEL_D_ACC", 0.0), ("SIH_MASS", 1.0)):
        gcs.send(gcs.mav.param_request_read_encode(1, 1, name.encode(), -1))
        pv = _param(gcs)
        assert pv.param_type == 9 and pv.param_value == want, name
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
    assert not [m for m in gcs.ping(76) if m.get_type() == "PARAM_VALUE"]
    gcs.send(gcs.mav.param_request_list_encode(1, 1))
    allp = [m for m in gcs.ping(77) if m.get_type() == "PARAM_VALUE"]  # all of them, once
    assert len(allp) == allp[0].param_count and len(allp) >= 16
    names = {m.param_id for m in allp}
    for required in ("MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "COM_RCL_EXCEPT", "NAV_DLL_ACT",
                     "COM_DL_LOSS_T", "COM_LOW_BAT_ACT", "GF_ACTION", "COM_DISARM_PRFLT",
                     "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_XY_P",
                     "RTL_RETURN_ALT", "SYS_FAILURE_EN", "MAV_SYS_ID"):
        assert required in names
    # PING request -> reply with the same seq to us (checked in RawGcs.ping)


def test_link_drop_stops_heartbeats_for_its_duration(gcs_fleet) -> None:  # type: ignore[no-untyped-def]
    """Silent for the drop's 2 s of simulated time (the messages' own clock), then back."""
    gcs, fleet = gcs_fleet
    gcs.booted()
    v = fleet.vehicle(1)
    before_s = v.t
    v.link_drop(2.0)
    after_s = v.t  # the drop began between the two (in simulated time)

    def stamp_s(m: Any) -> float | None:
        return m.time_boot_ms / 1000.0 if m.get_type() in STAMPED else None

    def heartbeat_back(got: list[tuple[float, Any]]) -> bool:
        back = [i for i, (_, m) in enumerate(got) if (t := stamp_s(m)) is not None
                and t > after_s]
        return bool(back) and any(m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                                  for _, m in got[back[0]:])

    got = [m for _, m in gcs.recv_until(heartbeat_back)]
    stamps = [t for m in got if (t := stamp_s(m)) is not None]
    resumed = [t for t in stamps if t > after_s]
    assert resumed[0] >= before_s + 2.0 - 1e-3, (before_s, after_s, resumed[:3])
    # back at the end of the drop (+ one physics step and one 50 Hz period)
    assert resumed[0] <= after_s + 2.0 + 0.03, (before_s, after_s, resumed[:3])
    assert all(t <= after_s or t >= before_s + 2.0 - 1e-3 for t in stamps)


def test_scheduled_fault_from_spec() -> None:
    base = free_base_port(1)
    gcs = RawGcs(base)
    fleet = SimFleet(sim_specs_for(np.zeros((1, 3)), GeoOrigin()), base_port=base,
                     params=SimParams(boot_s=0.3), faults=[parse_fault("uav1:gps_loss:0.8")])
    try:
        fleet.start()
        # 1.6 s of the simulator's clock (0.8 s after the loss: GPS_RAW_INT at 8 Hz, SYS_STATUS
        # at 5 Hz have spoken since)
        msgs = gcs.recv_until(lambda got: any(m.get_type() == "ATTITUDE" and
                                              m.time_boot_ms >= 1600 for _, m in got))
    finally:
        fleet.stop()
        gcs.close()
    raws = [(t, m) for t, m in msgs if m.get_type() == "GPS_RAW_INT"]
    assert any(m.fix_type == 3 for _, m in raws) and raws[-1][1].fix_type == 0
    stat = [m for _, m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert not stat.onboard_control_sensors_health & 0x20  # GPS health bit cleared
    texts = [m.text for _, m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("GPS lost" in t for t in texts)


@pytest.mark.parametrize("bad", ["uav1:link_drop:5", "uav1:warp:1:2", "uav1:slow:3:2",
                                 "uav1:drift:1:1,2", "x", "uav1:low_battery:-1:50",
                                 "uav1:operator_mode:1:fly"])
def test_bad_fault_specs_name_the_problem(bad: str) -> None:
    with pytest.raises(FaultSpecError, match="bad fault spec"):
        parse_fault(bad)


def test_int_params_travel_bytewise() -> None:
    assert struct.pack("<f", int_to_wire_float(4)) == struct.pack("<i", 4)
    for v in (0, 1, 5, 21196, -1, 2**31 - 1):
        assert wire_float_to_int(int_to_wire_float(v)) == v


def test_setpoint_decoding_local_body_and_global() -> None:
    from fleet.sim import global_setpoint, local_setpoint
    from planner.frames import VehicleFrame, enu_to_geodetic

    mav = mavlink2.MAVLink(None, 245, 190)
    m = mav.set_position_target_local_ned_encode(0, 1, 1, 1, 2048, 1.0, 2.0, -3.0, 0.5, 0, 0,
                                                 0, 0, 0, 0.7, 0)
    sp = local_setpoint(m, 0.0)
    assert sp is not None
    assert sp.pos_ned.tolist() == [1.0, 2.0, -3.0] and sp.yaw_rad == pytest.approx(0.7)
    m = mav.set_position_target_local_ned_encode(0, 1, 1, 8, 0b110111000111, 0, 0, 0, 2.0, 0,
                                                 0, 0, 0, 0, 0, 0)
    sp = local_setpoint(m, np.pi / 2)  # body forward while heading east
    assert sp is not None and np.isnan(sp.pos_ned).all()
    assert sp.vel_ned[:2] == pytest.approx([0.0, 2.0], abs=1e-9)
    origin = GeoOrigin(lat=47.1, lon=8.2, alt=500.0)
    lla = enu_to_geodetic([10.0, 20.0, 5.0], origin)
    g = mav.set_position_target_global_int_encode(0, 1, 1, 6, 0b110111111000,
                                                  round(lla[0] * 1e7),
                                                  round(lla[1] * 1e7), 5.0, 0, 0, 0,
                                                  0, 0, 0, 0, 0)
    sp = global_setpoint(g, origin, 500.0, 0.0)
    assert sp is not None
    want = VehicleFrame(origin, origin).plan_enu_to_ned([10.0, 20.0, 5.0])
    assert sp.pos_ned == pytest.approx(want, abs=0.02)
    assert local_setpoint(mav.set_position_target_local_ned_encode(
        0, 1, 1, 1, 0b110111111111, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0), 0.0) is None


def test_garbage_and_malformed_commands_do_not_hurt(gcs_fleet) -> None:  # type: ignore[no-untyped-def]
    gcs, fleet = gcs_fleet
    gcs.booted()
    rng = np.random.default_rng(5)
    assert gcs.peer is not None
    for _ in range(50):
        gcs.sock.sendto(bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8)),
                        gcs.peer)
    good = gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs.mav)
    gcs.sock.sendto(good[: len(good) // 2], gcs.peer)  # truncated
    nan = float("nan")
    for cmd in (176, 511, 512, 22, 1000, 2000, 400):
        ack = gcs.command(cmd, nan, float("inf"), -1e30, nan, nan, nan, nan)
        assert ack.result in (0, 1, 2, 3, 4)
    ack = gcs.command(2000, 0, nan, nan, nan, comp=100)
    assert ack.result in (0, 2, 3)
    gcs.send(gcs.mav.param_set_encode(1, 1, b"\xff\xfe", 1.0, 9))
    gcs.recv(0.2)
    assert gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 148).result == 0  # still answering
    assert not fleet.errors


# passes of a vehicle thread (each: its physics steps due, its socket) watched with the clock
# standing still: the vehicle had that many chances to step
_IDLE_PASSES = 50


def _passes(fleet: SimFleet, n: int) -> None:
    """Until the vehicle threads made ``n`` more passes (a hang guard, not a bound)."""
    p0 = fleet.passes
    assert fleet.wait_until(lambda: fleet.passes >= p0 + n, GUARD_SCALE * 30.0)


def test_injected_clock_and_speed_drive_simulated_time() -> None:
    now = [100.0]
    fleet = SimFleet(sim_specs_for(np.zeros((1, 3)), GeoOrigin()), base_port=free_base_port(1),
                     clock=lambda: now[0])
    with fleet:
        _passes(fleet, _IDLE_PASSES)
        assert fleet.vehicle(1).t == 0.0  # the clock stands still: so does the vehicle
        now[0] += 1.5
        assert fleet.wait_until(lambda: fleet.vehicle(1).t >= 1.49, GUARD_SCALE * 30.0)
        assert fleet.vehicle(1).t == pytest.approx(1.5, abs=0.011)
    # speed 4 on the same injected clock: 0.5 s of it is 2 s of simulated time (whether the
    # physics keeps up with the wall clock at x4 is a matter of CPU, not asserted here)
    now[0] = 200.0
    fast = SimFleet(sim_specs_for(np.zeros((1, 3)), GeoOrigin()), base_port=free_base_port(1),
                    clock=lambda: now[0], speed=4.0)
    with fast:
        _passes(fast, _IDLE_PASSES)
        assert fast.vehicle(1).t == 0.0
        now[0] += 0.5
        assert fast.wait_until(lambda: fast.vehicle(1).t >= 1.99, GUARD_SCALE * 30.0)
        assert fast.vehicle(1).t == pytest.approx(2.0, abs=0.011)
