"""One runner for a flight, used by ``reconfleet fly`` (daemon.cli.fly) and the daemon
(daemon.service.mission_ops): connect, preflight, run, then one summary format.

``fly_mission(mission, finish)`` connects, preflights and runs a
``fleet.mission.fleet_mission.FleetMission``
(or a ``fleet.mission.recovery.RecoveryMission``), then ALWAYS calls ``finish(outcome)`` with what
happened (``FlyOutcome``) before it returns, also when the flight failed or was cancelled (a
cancellation propagates after ``finish``). Failures are caught into ``FlyOutcome.error``:
a ``FleetError`` is expected, anything else is logged with its traceback; the caller decides
whether to raise it.

The summary (``flight_summary``, written as summary.json, schema ``reconfleet.summary/1``):

- ``mission_id``, ``outcome`` (``landed``: every vehicle disarmed on the ground and not aborted;
  ``aborted``: cancelled before the take-off or with every vehicle down, or landed after an
  abort; ``failed``: anything else, a cancellation that left a vehicle in the air included),
  ``final_state`` (``LANDED`` / ``ABORTED`` / ``FAILED``), ``error`` (what ended the flight, or
  the vehicles not landed; None when it landed);
- ``phase``, ``landed``, ``vehicle_state``, ``captures_taken``, ``captures_planned``,
  ``per_vehicle_captures``, ``min_separation_m``, ``tracking_rms_m``, ``tracking_max_m``,
  ``tracking_rms_m_overall``, ``capture_error_p95_m``, ``ticks``, ``success``
  (``fleet.mission.types.FlightResult.as_dict``);
- ``events`` (how many), ``mission_time_s`` (mission clock at the end), ``plan_duration_s``,
  ``vehicles`` (ids);
- written by the daemon (daemon.service.persistence.MissionLog.finish) also the telemetry figures
  (``flown_length_m``, ``jerk_energy``, ``flight_time_s``, ...) and ``run`` / ``recovered``.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from fleet.errors import FleetError

if TYPE_CHECKING:
    from fleet import MissionHandle
    from fleet.mission import FlightResult

log = logging.getLogger(__name__)

Outcome = Literal["landed", "aborted", "failed"]
FINAL_STATES: dict[str, str] = {"landed": "LANDED", "aborted": "ABORTED", "failed": "FAILED"}


@dataclass(frozen=True)
class FlyOutcome:
    """What a flight came to. ``result``: the FleetMission's ``run()`` result, or its
    ``result()`` now when run did not return; ``error``: the exception that ended it (None:
    ``run`` returned); ``cancelled``: stopped by a cancellation (before take-off, or by the
    daemon's shutdown)."""

    result: FlightResult
    error: BaseException | None
    cancelled: bool
    armed_once: bool

    @property
    def all_landed(self) -> bool:
        return bool(self.result.landed) and all(self.result.landed.values())

    @property
    def not_landed(self) -> list[str]:
        return [vid for vid, down in self.result.landed.items() if not down]

    def outcome(self, aborting: bool = False) -> Outcome:
        """``aborting``: the operator (or the daemon) aborted the mission."""
        if self.cancelled:  # after the arm with a vehicle not down: it holds in the air
            return "aborted" if not self.armed_once or self.all_landed else "failed"
        if self.error is None and self.all_landed:
            return "aborted" if aborting else "landed"
        return "failed"

    @property
    def error_text(self) -> str | None:
        """The error for the summary: the exception, else the vehicles not landed."""
        if self.cancelled:
            if not self.armed_once:
                return "flight cancelled before take-off"
            return "flight cancelled" if self.all_landed else \
                f"flight cancelled with vehicles not landed: {self.not_landed}"
        if self.error is not None:
            if isinstance(self.error, FleetError):
                return str(self.error)
            return f"{type(self.error).__name__}: {self.error}"
        if not self.all_landed:
            return f"not every vehicle landed: {self.not_landed}"
        return None


Finish = Callable[[FlyOutcome], Awaitable[None]]


async def fly_mission(m: MissionHandle, finish: Finish) -> FlyOutcome:
    """connect, preflight, run ``m``; then ``finish(outcome)`` (see the module docstring)."""
    result: FlightResult | None = None
    error: BaseException | None = None
    cancelled = False
    try:
        await m.connect()
        await m.preflight()
        result = await m.run()
    except asyncio.CancelledError as err:
        cancelled, error = True, err
    except FleetError as err:
        error = err
    except Exception as err:
        log.exception("flight failed")
        error = err
    outcome = FlyOutcome(result or m.result(), error, cancelled, m.armed_once)
    await finish(outcome)
    if cancelled and error is not None:
        raise error
    return outcome


def flight_summary(m: MissionHandle, outcome: FlyOutcome, *, mission_id: str,
                   aborting: bool = False) -> dict[str, Any]:
    """The one summary format (see the module docstring)."""
    oc = outcome.outcome(aborting)
    res = outcome.result.as_dict()
    if not math.isfinite(res.get("min_separation_m") or math.nan):
        res.pop("min_separation_m", None)  # never measured: the telemetry figure stays
    try:
        mission_time_s: float | None = float(m.snapshot()["mission_time_s"])
    except Exception:
        mission_time_s = None
    return {
        "mission_id": mission_id,
        "outcome": oc,
        "final_state": FINAL_STATES[oc],
        **res,
        "error": outcome.error_text,
        "events": len(m.events),
        "mission_time_s": mission_time_s,
        "plan_duration_s": m.duration_s,
        "vehicles": list(m.ids),
    }
