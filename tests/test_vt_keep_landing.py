"""The end of the daemon's stop sequence, in virtual time (tests/vt_daemon_helpers.py): a vehicle
still in the air when the flight ended is not given up (daemon.service.keep_landing).

A slow vehicle (the ``slow`` fault caps its descent) is not down when the fleet's own land
timeout ends the flight (FAILED). The stop sequence returned 0 then, with the vehicle in the
air and the daemon about to exit; now the daemon commands it to land again, at most once per
``flight.land_retry_s``, says which vehicle is not down and why (``not_down`` event, the
status's ``last_error``) and ends only once it is down."""

from __future__ import annotations

import asyncio
import logging
import signal
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from vt_daemon_helpers import VtDaemon

from daemon.service import LAND_GRACE_S

PLAN = {"params": {"search": {"max_rounds": 1}}, "request_id": "plan-1"}
SLOW_FACTOR = 0.5  # uav1's descent: half PX4's
LAND_TIMEOUT_S = 2.0  # the fleet's land wait: uav1 is far from down by then
LAND_RETRY_S = 3.0


def test_a_vehicle_still_in_the_air_after_the_flight_is_landed_before_the_daemon_exits(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    vd = VtDaemon(tmp_path, n=2, daemon={"on_signal": "land", "signal_hold_s": 0.5},
                  flight={"land_timeout_s": LAND_TIMEOUT_S, "land_retry_s": LAND_RETRY_S})
    seen: dict[str, object] = {}

    async def scenario(vd: VtDaemon) -> int:
        await vd.plan_and_fly(PLAN, 1.0)
        vd.sim.vehicle("uav1").slow(SLOW_FACTOR)
        vd.shutdown.request(signal.SIGTERM)
        rc = await vd.shutdown.run()
        seen["state"] = vd.state
        seen["last_error"] = vd.status().get("last_error")
        return rc

    with caplog.at_level(logging.DEBUG, logger="daemon.service"):
        rc = vd.run(scenario)
    assert rc == 0
    assert vd.on_ground(), [v.true_state() for v in vd.sim.vehicles]
    assert seen["state"] == "FAILED", seen  # the fleet's land timed out: said so
    # "vehicles not down: ..." while it was not; then again what ended the flight
    assert "not down" not in str(seen["last_error"]) and seen["last_error"], seen
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith(
        "event not_down")]
    assert said and "uav1 in the air (mode" in said[0], said
    assert said[-1].endswith("every vehicle is down"), said
    again = [r for r in caplog.records if "land commanded again" in r.getMessage()]
    per = {vid: [r.levelno for r in again if r.getMessage().startswith(vid + " ")]
           for vid in ("uav1", "uav2")}
    assert len(per["uav1"]) >= 2, per  # once a vehicle: WARNING, then DEBUG
    assert all(lv[:1] == [logging.WARNING] and set(lv[1:]) <= {logging.DEBUG}
               for lv in per.values() if lv), per


def test_a_flight_not_down_in_time_is_stopped_and_its_vehicle_landed_by_the_daemon(
        tmp_path: Path) -> None:
    """The flight does not end within ``land_timeout_s`` + ``LAND_GRACE_S`` of the stop (the
    return legs' clock was stopped: the vehicle hovers on them). The stop sequence cancelled the
    flight and exited 1, the vehicle left in Hold in the air; now the cancelled flight's vehicle
    is landed by the daemon itself."""
    vd = VtDaemon(tmp_path, n=1, daemon={"on_signal": "return", "signal_hold_s": 0.5},
                  flight={"land_timeout_s": LAND_TIMEOUT_S, "land_retry_s": LAND_RETRY_S,
                          # the fleet's own wait for the end of the return legs: longer than
                          # the stop sequence's (land_timeout_s + LAND_GRACE_S)
                          "hover_timeout_s": 2.0 * LAND_GRACE_S})

    async def scenario(vd: VtDaemon) -> int:
        m = await vd.plan_and_fly(PLAN, 1.0)
        vd.shutdown.request(signal.SIGTERM)
        stop = asyncio.ensure_future(vd.shutdown.run())
        await vd.state_is("RETURNING")
        await vd.until(lambda: m.return_clock is not None and m.return_clock.started,
                       "the return legs flown")
        m.pause("the return legs' clock stops")  # the flight cannot end by itself now
        return await stop

    assert vd.run(scenario) == 0
    assert vd.on_ground(), [v.true_state() for v in vd.sim.vehicles]
    assert vd.state == "FAILED", vd.states()  # cancelled with a vehicle in the air: said so
    said = [e["message"] for e in vd.recorded_events() if e["kind"] == "shutdown"]
    assert any("the daemon lands each vehicle itself" in s for s in said), said


def test_a_vehicle_in_the_air_without_a_link_is_named_and_left_to_its_failsafe(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Its link is down: the daemon cannot tell it anything. It says so (``not_down``: no link,
    left to PX4's failsafe) and exits 1, instead of 0 as if the fleet were down."""
    vd = VtDaemon(tmp_path, n=1, daemon={"on_signal": "land", "signal_hold_s": 0.5},
                  flight={"land_timeout_s": LAND_TIMEOUT_S, "land_retry_s": LAND_RETRY_S})

    async def scenario(vd: VtDaemon) -> int:
        await vd.plan_and_fly(PLAN, 1.0)
        vd.sim.vehicle("uav1").slow(SLOW_FACTOR)
        vd.shutdown.request(signal.SIGTERM)
        stop = asyncio.ensure_future(vd.shutdown.run())
        await vd.state_is("RETURNING")  # land commanded
        vd.sim.vehicle("uav1").link_drop(10 * LAND_GRACE_S)
        return await stop

    with caplog.at_level(logging.WARNING, logger="daemon.service"):
        assert vd.run(scenario) == 1
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith(
        "event not_down")]
    assert said and said[-1].endswith("uav1 in the air, no link: left to PX4's failsafe"), said
