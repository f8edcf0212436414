"""``Vehicle.start_offboard`` confirms OFFBOARD only from a report newer than its command.

Measured on PX4 SIH beside five busy loops (load 11.7): after an abort's Hold, PX4's HOLD
heartbeat reached the ground 0.87 s after the switch and the offboard start went out 1.19 s
after the Hold, 0.32 s later. Had the HOLD report come after the start, the OFFBOARD of the
mission, from before the Hold, would have confirmed the start at once, and the HOLD report on
its way would then have read as the vehicle leaving offboard ("switched out of offboard to
HOLD"). Here the reports are fed as MAVSDK's thread would, in that order.
"""

from __future__ import annotations

import asyncio
import json
import threading
from types import SimpleNamespace

from fleet.link import Vehicle, VehicleConfig
from fleet.params import FlightTolerances

OFFBOARD, HOLD = 7, 3  # mavsdk FlightMode values
PX4_MODE = {OFFBOARD: 6 << 16, HOLD: (4 << 16) | (3 << 24)}  # HEARTBEAT.custom_mode
GUARD_S = 30.0  # hang guard only


def _report(v: Vehicle, mode: int) -> None:
    """One PX4 heartbeat in ``mode``: MAVSDK's flight-mode stream and the MAVLink-direct
    heartbeat, in that order (as they arrive on MAVSDK's thread)."""
    v.telemetry.make_callback("flight_mode")(mode, None)
    msg = SimpleNamespace(system_id=1, component_id=1, fields_json=json.dumps(
        {"custom_mode": PX4_MODE[mode], "system_status": 4}))
    v.telemetry.on_heartbeat(msg, None)


def test_a_stale_offboard_report_does_not_confirm_the_offboard_start() -> None:
    v = Vehicle(VehicleConfig(id="uav1", url="udpin://127.0.0.1:9", system_id=1),
                FlightTolerances(offboard_confirm_timeout_s=GUARD_S))
    sent = threading.Event()
    v.setpoints.offboard = SimpleNamespace(start=sent.set)  # type: ignore[assignment]
    v.setpoints.sent = 1  # streaming

    async def main() -> None:
        v.telemetry.bind_loop(asyncio.get_running_loop())
        _report(v, OFFBOARD)  # the mission, before the Hold; the HOLD heartbeat is late
        waiting = asyncio.Event()
        add = v.telemetry.add_waker

        def add_waker(ev: asyncio.Event) -> None:
            add(ev)
            waiting.set()
        v.telemetry.add_waker = add_waker  # type: ignore[method-assign]
        task = asyncio.create_task(v.start_offboard())
        await asyncio.wait_for(waiting.wait(), GUARD_S)  # the command went out, it waits
        await asyncio.sleep(0)
        assert sent.is_set()
        assert not task.done(), "confirmed by the OFFBOARD from before the Hold"
        _report(v, HOLD)  # PX4's HOLD heartbeat, sent before it took the command
        await asyncio.sleep(0)
        assert not task.done()
        _report(v, OFFBOARD)  # the switch
        await asyncio.wait_for(task, GUARD_S)
        assert v.flight_mode == "OFFBOARD"
        _report(v, HOLD)  # a real switch afterwards shows at once, for the monitor
        assert v.flight_mode == "HOLD"

    asyncio.run(main())


def test_without_a_heartbeat_watch_the_flight_mode_stream_confirms() -> None:
    """A link whose heartbeats carry no mode (no MAVLink-direct watch): as before."""
    v = Vehicle(VehicleConfig(id="uav1", url="udpin://127.0.0.1:9", system_id=1),
                FlightTolerances(offboard_confirm_timeout_s=GUARD_S))
    v.setpoints.offboard = SimpleNamespace(start=lambda: None)  # type: ignore[assignment]
    v.setpoints.sent = 1

    async def main() -> None:
        v.telemetry.bind_loop(asyncio.get_running_loop())
        v.telemetry.make_callback("flight_mode")(OFFBOARD, None)
        await asyncio.wait_for(v.start_offboard(), GUARD_S)

    asyncio.run(main())
