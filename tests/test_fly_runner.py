"""The one flight runner (daemon.service.fly_runner) shared by ``reconfleet fly`` and the daemon:
``finish`` always runs with what happened, a cancellation propagates after it, and the summary
has one format. Real FleetMissions over real MAVSDK on 127.0.0.1 (no vehicle answers here:
the runner's failure paths before arming)."""

from __future__ import annotations

import asyncio

import pytest
from daemon_helpers import free_udp_base
from fly_helpers import fleet_for, safety, synthetic_plan, tolerances

from daemon.service import FlyOutcome, flight_summary, fly_mission
from fleet.errors import FleetError
from fleet.mission import FleetMission, FlightResult

pytestmark = pytest.mark.timeout(120)


def _mission(connect_timeout_s: float) -> FleetMission:
    return FleetMission(synthetic_plan(2), fleet_for(2, free_udp_base(2)),
                        tolerances(connect_timeout_s=connect_timeout_s), safety())


def test_a_vehicle_that_does_not_answer_ends_in_finish_with_the_error() -> None:
    m = _mission(1.0)
    seen: list[FlyOutcome] = []

    async def finish(outcome: FlyOutcome) -> None:
        seen.append(outcome)
        await m.close()

    outcome = asyncio.run(fly_mission(m, finish))
    assert seen == [outcome]
    assert isinstance(outcome.error, FleetError) and not outcome.cancelled
    assert not outcome.armed_once and outcome.outcome() == "failed"
    s = flight_summary(m, outcome, mission_id="m1")
    assert (s["mission_id"], s["outcome"], s["final_state"]) == ("m1", "failed", "FAILED")
    assert s["error"] == str(outcome.error) and s["success"] is False
    assert s["vehicles"] == ["uav1", "uav2"] and s["plan_duration_s"] == m.duration_s
    assert set(s["landed"]) == {"uav1", "uav2"} and "vehicle_state" in s


def test_a_cancelled_flight_finishes_then_the_cancellation_propagates() -> None:
    m = _mission(60.0)
    seen: list[FlyOutcome] = []
    started = asyncio.Event()

    async def finish(outcome: FlyOutcome) -> None:
        seen.append(outcome)
        await m.close()

    def on_event(ev: object) -> None:
        started.set()

    async def main() -> None:
        m.on_event.append(on_event)  # the phase event "connecting"
        task = asyncio.create_task(fly_mission(m, finish))
        await started.wait()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(main())
    assert len(seen) == 1 and seen[0].cancelled and seen[0].outcome() == "aborted"
    s = flight_summary(m, seen[0], mission_id="m2")
    assert s["final_state"] == "ABORTED" and s["error"] == "flight cancelled before take-off"


def _result(phase: str, landed: dict[str, bool], taken: int = 3) -> FlightResult:
    return FlightResult(phase=phase, landed=landed, captures_taken=taken, captures_planned=3,
                        min_separation_m=float("inf"), tracking_rms_m={}, tracking_max_m={},
                        capture_error_p95_m=0.0, ticks={})


@pytest.mark.parametrize(("result", "error", "aborting", "outcome", "error_text"), [
    (_result("landed", {"a": True}), None, False, "landed", None),
    (_result("landed", {"a": True}), None, True, "aborted", None),
    (_result("landed", {"a": True, "b": False}), None, False, "failed",
     "not every vehicle landed: ['b']"),
    (_result("failed", {"a": True}), FleetError("link lost"), False, "failed", "link lost"),
    (_result("failed", {"a": True}), KeyError("x"), False, "failed", "KeyError: 'x'"),
])
def test_the_outcome_rule(result: FlightResult, error: BaseException | None, aborting: bool,
                          outcome: str, error_text: str | None) -> None:
    o = FlyOutcome(result, error, False, True)
    assert o.outcome(aborting) == outcome and o.error_text == error_text


def test_a_flight_cancelled_with_vehicles_in_the_air_is_not_called_aborted() -> None:
    """A cancellation after the arm (the daemon's stop gave up on the fleet: ``Shutdown``'s
    ``_wait_down``, a cancelled TaskGroup) leaves the vehicles holding where they are: the
    summary and the final state say FAILED and name them, not ABORTED (an abort ends with the
    fleet down). Cancelled with every vehicle down, or before the take-off: ABORTED."""
    up = FlyOutcome(_result("failed", {"a": True, "b": False}), asyncio.CancelledError(), True,
                    True)
    assert up.outcome() == "failed" and up.outcome(aborting=True) == "failed"
    assert up.error_text == "flight cancelled with vehicles not landed: ['b']", up.error_text
    down = FlyOutcome(_result("landed", {"a": True, "b": True}), asyncio.CancelledError(), True,
                      True)
    assert down.outcome() == "aborted" and down.error_text == "flight cancelled"
    before = FlyOutcome(_result("preflight", {"a": True}), asyncio.CancelledError(), True, False)
    assert before.outcome() == "aborted"
    assert before.error_text == "flight cancelled before take-off"
