"""How a flight runs and ends: the phase sequence, landing every vehicle, and the safe end.

``fly_sequence`` runs the phases of ``fleet.mission.phases`` in order, then ``land_all``; a plan
with sorties repeats them per sortie with a SWAP on the ground in between
(``fleet.mission.sorties``). Any
exception after the first arm goes through ``safe_end``: the vehicles in the air return on their
planned separated legs when the mission clock ran (else, or when that fails, they land where they
are), and every vehicle is waited for on the ground, bounded by ``land_timeout_s``; a vehicle
not down by then is named with its state (``vehicle_state``, ``land_timeout`` event,
``FlightResult.vehicle_state``). Then the exception propagates to the caller.
"""

from __future__ import annotations

import asyncio
import logging

from fleet.errors import CommandFailed, FleetError
from fleet.link.px4_rules import HOLDING_MODES, MANUAL_MODES
from fleet.mission.core import MissionCore
from fleet.mission.flight_watch import twins_down
from fleet.mission.operator_requests import _Interrupted
from fleet.mission.phases import (
    _execute,
    _fly_return,
    _takeoff_all,
    _wait_hover,
    _wait_until,
    enter_offboard,
)
from fleet.mission.report import vehicle_state as _vehicle_state
from fleet.mission.sortie_dropout import _pending
from fleet.mission.sorties import _end_sortie, _swap
from fleet.mission.state import FleetPhase

log = logging.getLogger(__name__)

# modes land_all commands a vehicle still in the air out of again (its own or PX4's holding)
_RELAND_MODES = HOLDING_MODES


async def _fly_sequence(m: MissionCore) -> None:
    """The phases, then land. Any exception after the first arm ends in ``safe_end``: the
    vehicles in the air return on their planned separated legs when the mission clock ran (else
    they land in place), and every vehicle is waited for on the ground (bounded by
    ``land_timeout_s``, reported per vehicle); then the exception propagates."""
    try:
        # continued between two sorties after a restart (fleet.mission.sortie_resume)
        if m.phase is FleetPhase.SWAP and not await _swap(m):
            return
        while True:  # one pass per sortie (fleet.mission.sorties; a plan without sorties: one pass)
            final, flown = "landed", False
            try:
                await _takeoff_all(m)
                await enter_offboard(m)
                await _wait_hover(m)
                m.clock.start()
                m.set_phase(FleetPhase.EXECUTING)
                m.emit("clock_started", "mission clock started", duration_s=m.duration_s)
                await _execute(m)
                m.emit("plan_complete", "end of the planned trajectories reached",
                       captures_taken=m.captures.taken, captures_planned=m.captures.planned)
                flown = True
            except _Interrupted as intr:
                if intr.request in ("abort", "return"):
                    final = "aborted" if intr.request == "abort" else "landed"
                    try:
                        await _fly_return(m)
                    except _Interrupted as again:
                        if again.request != "land":
                            raise FleetError(f"unexpected request {again.request}") from None
                elif intr.request != "land":
                    raise FleetError(f"unknown request {intr.request}") from None
            # (a vehicle dropped out of this sortie: its work is re-split in SWAP, maybe into
            # sorties appended after the last one, fleet.mission.sortie_dropout)
            more = flown and (m.sorties.has_next() or bool(_pending(m)))
            await _land_all(m, "swap" if more else final)
            if m.sorties.n > 1:
                _end_sortie(m)
            if not (more and m.phase is FleetPhase.SWAP and await _swap(m)):
                break
    except Exception as err:
        if not m.armed_once or m.safe_end_done:
            raise
        await _safe_end(m, err)
        raise
    finally:
        m.deadman.disarm()


async def _safe_end(m: MissionCore, err: BaseException, setpoints: bool = True) -> None:
    """End the flight on every vehicle after a failure (see ``fly_sequence``); never raises
    (but for cancellation). ``setpoints`` False: the setpoint loop is gone, land in place."""
    was = m.phase
    m.safe_end_done = True
    m.emit("safe_end", f"failure in phase {was} after arming ({err}): ending the flight "
           "on every vehicle", level=logging.ERROR, error=str(err), failed_phase=was)
    airborne = [vid for vid in m.ids if m.vehicles[vid].in_air]
    if setpoints and airborne and m.clock.started and \
            was not in (FleetPhase.RETURNING, FleetPhase.LANDING):
        try:
            await m.hold_all(f"failure: {err}")
            await _fly_return(m, interruptible_by_land=True)
        except _Interrupted:
            pass  # an operator asked to land now
        except Exception as again:
            m.emit("return_failed", f"planned return failed ({again}): landing in place",
                   level=logging.ERROR)
    try:
        await _land_all(m, "failed")
    except Exception as again:  # land_all handles vehicles one by one; this is a bug
        log.exception("landing after a failure: %s", again)
    m.set_phase(FleetPhase.FAILED)


async def _land_all(m: MissionCore, final: str) -> None:
    """Land every vehicle we may command (one without a link when asked: once its link is
    back, still in the air in a mode of ours); wait (``land_timeout_s``) until all are disarmed
    on the ground. On timeout the phase is ``failed`` and a ``land_timeout`` event names each
    vehicle not down with its state (``vehicle_state``)."""
    m.set_phase(FleetPhase.LANDING)
    m.deadman.disarm()
    for vid in m.ids:
        m.stop_stream(vid)
    targets = [vid for vid in m.ids if m.vehicles[vid].link_ok and not (
        not m.runs[vid].controllable and m.vehicles[vid].flight_mode in MANUAL_MODES)]
    others = [vid for vid in m.ids if vid not in targets]
    if others:
        m.emit("land_skipped", f"not commanding {', '.join(others)} to land (an RC pilot "
               "flies it, or no link)", level=logging.WARNING)
    # armed counts as maybe airborne: in_air comes at 1 Hz and lags a take-off by up to 1 s
    res = await asyncio.gather(*(m.vehicles[vid].land() for vid in targets
                                 if m.vehicles[vid].in_air or m.vehicles[vid].armed),
                               return_exceptions=True)
    for r in res:
        if isinstance(r, BaseException):
            m.emit("land_failed", str(r), level=logging.ERROR)
    ground_since: dict[str, float] = {}
    landing_asked: dict[str, float | None] = dict.fromkeys(targets, m.clock.now_s())
    # skipped for want of a link: told to land once the link is back (an RC pilot's is not)
    landing_asked.update(dict.fromkeys((vid for vid in others
                                        if not m.vehicles[vid].link_ok), None))
    disarms: set[asyncio.Task[None]] = set()

    t_start = m.clock.now_s()

    def down() -> bool:
        now = m.clock.now_s()
        all_down = True
        for vid in m.ids:
            v = m.vehicles[vid]
            if vid in m.dropped and not v.link_ok:
                continue  # left the mission without a link: its failsafe has it (not landed)
            if max(v.age_s("armed"), v.age_s("in_air")) >= now - t_start and v.link_ok:
                all_down = False  # wait for telemetry newer than the land command
                continue
            if not twins_down(m, vid, now):
                all_down = False  # two autopilots on its link: one may still fly
                continue
            if v.in_air:
                all_down = False
                # still hovering in a mode of ours (Hold, take-off, offboard): ask again (the
                # first time for one whose link came back)
                asked = landing_asked.get(vid, -1.0)
                if vid in landing_asked and v.link_ok and v.flight_mode in _RELAND_MODES and (
                        asked is None or now - asked >= m.tol.land_retry_s):
                    landing_asked[vid] = now
                    disarms.add(asyncio.get_running_loop().create_task(_reland(m, vid)))
                continue
            if v.armed:
                all_down = False
                t0 = ground_since.setdefault(vid, now)
                if now - t0 > 4.0 and v.link_ok:
                    ground_since[vid] = now + 1e9  # one disarm request
                    disarms.add(asyncio.get_running_loop().create_task(_disarm(m, vid)))
        return all_down

    try:
        await _wait_until(m, down, m.tol.land_timeout_s, "landing", interruptible=False)
    except FleetError as err:
        states = {vid: vehicle_state(m, vid) for vid in m.ids}
        stuck = {vid: s for vid, s in states.items() if s != "landed"}
        m.emit("land_timeout", f"{err}: " + "; ".join(f"{k} {s}" for k, s in stuck.items()),
               level=logging.ERROR, vehicles=states)
        m.set_phase(FleetPhase.FAILED)
        return
    finally:
        if disarms:
            _, late = await asyncio.wait(disarms, timeout=m.tol.offboard_confirm_timeout_s)
            for t in late:
                t.cancel()
            await asyncio.gather(*disarms, return_exceptions=True)
    seen_down, unsure = _down_or_not(m)
    if unsure:
        m.emit("landed", f"landed and disarmed: {', '.join(seen_down) or 'none'}; not "
               "confirmed down: " + "; ".join(f"{vid} {why}" for vid, why in unsure.items()),
               level=logging.WARNING, confirmed_down=seen_down, not_confirmed=unsure)
    else:
        m.emit("landed", "every vehicle landed and disarmed", confirmed_down=seen_down,
               not_confirmed={})
    m.set_phase(final)


def _down_or_not(m: MissionCore) -> tuple[list[str], dict[str, str]]:
    """The vehicles seen disarmed on the ground, and what each other one is doing (one that
    never answered reads as disarmed by its telemetry defaults: it is not confirmed down; one
    that left the mission without a link: its failsafe has it)."""
    states = {vid: vehicle_state(m, vid) for vid in m.ids}
    return ([vid for vid, s in states.items() if s == "landed"],
            {vid: s for vid, s in states.items() if s != "landed"})


def vehicle_state(m: MissionCore, vid: str) -> str:
    """``landed`` (disarmed on the ground), else what the vehicle is doing, for reports."""
    return _vehicle_state(m.vehicles[vid])


async def _reland(m: MissionCore, vid: str) -> None:
    m.emit("land_again", f"still in the air in {m.vehicles[vid].flight_mode}: land again", vid,
           logging.WARNING)
    try:
        await m.vehicles[vid].land()
    except CommandFailed as err:
        m.emit("land_failed", str(err), vid, logging.ERROR)


async def _disarm(m: MissionCore, vid: str) -> None:
    try:
        await m.vehicles[vid].disarm()
    except CommandFailed as err:
        m.emit("disarm_failed", str(err), vid, logging.WARNING)
