"""A vehicle leaves the mission for good; the others are re-planned and fly on (issue 14, part 2).

A vehicle drops out when (FlightTolerances): its link stays lost ``dropout_link_timeout_s``
after the monitor's ``link_lost``; with ``dropout_on_takeover`` when it leaves offboard (an
autopilot failsafe or an RC pilot) or reports a low battery; or when an operator sends
``drop(vehicle)`` (``cmd/drop``). Without a re-planner (``FleetMission.replanner``) or with these
keys at their defaults, today's behaviour stays: the fleet pauses and an operator decides.

In a mission split into sorties the others fly their own legs of the sortie on and the dropped
vehicle's work is re-split in SWAP (fleet.mission.sortie_dropout; no splice). On a drop
(``drop_vehicle``): the vehicle gets no setpoints and no camera triggers any more, its
conditions no longer pause the fleet (``SafetyMonitor.ignored``; its fresh telemetry still counts
for separation), a linked one is commanded to Hold (low battery: Land) and never taken back. Its
keep-out is the column from the ground to above its last known position
(``planner.mission.replan_legs.drop_keepout``: Hold keeps it there, Land brings it down; a Return
failsafe,
``datalink_loss_action`` 2, is not modelled: the fleet pauses instead). When the remaining
vehicles' plans come within the planned separation of that column before the splice could move
them (``replan_splice_lead_s`` plus the monitor's prediction horizon), the fleet pauses first and
is re-planned from where it stopped. The re-planner gets the captures taken, the predicted states
at the splice time ``t_s`` (running: ``tau + replan_splice_lead_s``; paused: the stopped mission
time) and the keep-out; its trajectories equal the old ones before ``t_s``, so they are swapped
in at once and the vehicles change course exactly at ``t_s`` (position, velocity and acceleration
continuous). A re-plan that arrives after ``t_s`` is made once more with the fleet paused first
(from where it stops, so it cannot miss; the fleet resumes on it); one that fails pauses the
fleet (today's behaviour), and an event says why. Events: ``dropout``, ``replan_started``,
``replanned`` (added time, coverage of the full plan and with the re-plan), ``replan_failed``.
The operator can refuse the re-plan with ``return`` (every vehicle flies home).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.errors import CommandFailed
from fleet.mission.replan_apply import _apply as apply
from fleet.mission.replan_apply import _captures_done as captures_done
from fleet.mission.replan_apply import _remaining as remaining
from fleet.mission.sortie_dropout import _in_flight as sortie_in_flight
from fleet.safety.monitor import MonitorEvent
from planner.mission import ReplanResult
from planner.search import Keepout

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore as FleetMission

log = logging.getLogger(__name__)

_DROP_KINDS = ("link_lost", "gps_lost", "battery_low", "left_offboard", "fence_breach")
_RETURN_FAILSAFE = 2  # NAV_DLL_ACT Return: its path is not a column
_CONFLICT_SAMPLES = 100  # plan samples over the look-ahead of ``_conflict_ahead``



def enabled(m: FleetMission) -> bool:
    """Automatic dropouts are on (a re-planner, or a mission with sorties: its dropped
    vehicle's work is re-split in SWAP, fleet.mission.sortie_dropout)."""
    return (m.replanner is not None or m.sorties.has_sorties) and (
        m.tol.dropout_link_timeout_s is not None or m.tol.dropout_on_takeover)


def _on_monitor_event(m: FleetMission, ev: MonitorEvent) -> bool:
    """Called before the fleet acts on a monitor event: True when the event is handled here
    (it concerns a dropped vehicle, or it starts a dropout), so the fleet does not pause."""
    vid = ev.vehicles[0] if len(ev.vehicles) == 1 else None
    if vid is None or ev.kind not in _DROP_KINDS:
        return False
    if vid in m.dropped:
        return True
    if not enabled(m) or m.phase not in ("executing", "paused") or not m.clock.started:
        return False
    if ev.kind == "link_lost" and m.tol.dropout_link_timeout_s is not None:
        m.link_lost_since[vid] = m.clock.now_s()
        m.link_lost_tau[vid] = m.mission_time_s
        ko = _keepout_of(m, vid)
        if ko is None or _conflict_ahead(m, ko, m.tol.dropout_link_timeout_s, vid):
            # unknown position, or the others could meet it: the fleet pauses now; the
            # dropout still comes after the timeout and its re-plan resumes the fleet
            m.dropout_paused.add(vid)
            return False
        m.emit("dropout_pending", f"{vid}: link lost; the others fly on, it leaves the mission "
               f"if the link stays lost {m.tol.dropout_link_timeout_s:.0f} s", vid,
               logging.WARNING, timeout_s=m.tol.dropout_link_timeout_s)
        return True
    if m.tol.dropout_on_takeover and ev.kind in ("left_offboard", "battery_low"):
        return _start_safely(m, vid, "low battery" if ev.kind == "battery_low" else
                             f"left offboard ({m.vehicles[vid].flight_mode})")
    return False


def _start_safely(m: FleetMission, vid: str, reason: str) -> bool:
    """``start`` from the monitor loop: a refusal (the phase moved on) is logged, never raised
    into the loop (the fleet then acts as today)."""
    try:
        _start(m, vid, reason)
        return True
    except CommandFailed as err:
        log.warning("%s: no dropout (%s): %s", vid, reason, err)
        return False


def _tick(m: FleetMission) -> None:
    """Monitor-rate check: a link lost longer than ``dropout_link_timeout_s`` drops its vehicle;
    a link back before that cancels the pending dropout."""
    timeout = m.tol.dropout_link_timeout_s
    for vid, since in list(m.link_lost_since.items()):
        if vid in m.dropped:
            m.link_lost_since.pop(vid, None)
        elif m.vehicles[vid].link_ok:
            m.link_lost_since.pop(vid, None)
            m.emit("dropout_cancelled", f"{vid}: link back before the dropout timeout", vid)
        elif timeout is not None and m.clock.now_s() - since >= timeout:
            m.link_lost_since.pop(vid, None)
            if not _start_safely(m, vid, f"link lost for more than {timeout:.0f} s"):
                m.pause("link lost")


def _start(m: FleetMission, vid: str, reason: str) -> None:
    """Drop ``vid`` (a task in the mission's TaskGroup). Raises CommandFailed when refused."""
    if vid not in m.vehicles:
        raise CommandFailed(f"unknown vehicle {vid!r}")
    if vid in m.dropped:
        raise CommandFailed(f"{vid} has left the mission already", vid)
    if m.phase not in ("executing", "paused") or not m.clock.started:
        raise CommandFailed(f"cannot drop a vehicle in phase {m.phase}", vid)
    if not m.running:
        raise CommandFailed("the mission is not running", vid)
    m.dropped[vid] = {"reason": reason, "t_s": m.mission_time_s, "mono_s": m.clock.now_s()}
    m.spawn(_drop_vehicle(m, vid, reason))


def _keepout_of(m: FleetMission, vid: str) -> Keepout | None:
    pv = m.vehicles[vid].pos_vel_enu()
    if pv is None:
        return None
    return m.keepout_at(pv[0])


def _conflict_ahead(m: FleetMission, ko: Keepout, ahead_s: float, lost: str | None = None
                    ) -> bool:
    """Do the remaining vehicles' plans (but ``lost``'s own) come within the planned separation
    of ``ko`` over the next ``ahead_s`` + splice lead + prediction horizon of mission time?"""
    tau = m.clock.state().tau_s
    horizon = ahead_s + m.tol.replan_splice_lead_s + m.safety.prediction_horizon_s
    sep = m.safety.planned_separation_m
    for vid in remaining(m):
        if vid == lost or m.stream.get(vid) != "plan":
            continue
        traj = m.generators[vid].trajectory
        ts = np.linspace(tau, min(tau + horizon, traj.duration_s), _CONFLICT_SAMPLES)
        pts = np.array([traj.position(float(t)) for t in ts])
        if len(pts) and float(np.min(ko.distance(pts))) < sep:
            return True
    return False


def _leave(m: FleetMission, vid: str) -> None:
    """Everything that makes ``vid`` no part of the mission any more."""
    m.stop_stream(vid)
    m.ctl_ok[vid] = False
    m.held_by_us.discard(vid)
    m.failsafe_held.pop(vid, None)
    m.monitor.ignored.add(vid)
    m.monitor.active = {(k, v) for k, v in m.monitor.active if vid not in v or len(v) > 1}
    vc = m.captures.per_vehicle.get(vid)
    if vc is not None:  # its captures still to come are not triggered
        vc.captures = vc.captures[:vc.next_trigger]
        vc.next_point = min(vc.next_point, vc.next_trigger)


async def _drop_vehicle(m: FleetMission, vid: str, reason: str) -> None:
    """The dropout of ``vid`` (see the module docstring); never raises but for cancellation."""
    v = m.vehicles[vid]
    ko = _keepout_of(m, vid)
    _leave(m, vid)
    if v.link_ok and v.in_air:
        try:
            await (v.land() if reason == "low battery" else v.hold())
        except Exception as err:  # reported, the re-plan goes on
            m.emit("dropout_command_failed", f"{vid}: {err}", vid, logging.WARNING)
    m.emit("dropout", f"{vid} leaves the mission for good ({reason})", vid, logging.WARNING,
           reason=reason, keepout=None if ko is None else
           {"xy": [round(float(x), 2) for x in ko.xy], "z_low_m": round(ko.z_low_m, 2),
            "z_high_m": round(ko.z_high_m, 2)}, remaining=remaining(m))
    rest = [r for r in remaining(m) if m.vehicles[r].link_ok and m.ctl_ok[r]]
    if m.sorties.has_sorties and rest and ko is not None:
        # the others fly their own legs; its work is re-split in SWAP
        sortie_in_flight(m, vid, _conflict_ahead(m, ko, m.duration_s))
        return
    why = None
    if not rest:
        why = "no vehicle left to re-plan"
    elif m.replanner is None:
        why = "no re-planner"
    elif ko is None:
        why = f"no known position of {vid}"
    elif m.tol.datalink_loss_action == _RETURN_FAILSAFE and "link" in reason:
        why = "its link-loss failsafe is Return, a path the re-plan does not model"
    if why is not None or ko is None:
        _fail(m, vid, why or "no keep-out")
        return
    await _replan(m, vid, rest, ko)


async def _replan_around(m: FleetMission, vid: str, keepouts: list[Keepout]) -> bool:
    """Re-plan the remaining vehicles without ``vid`` (already in ``dropped``, off the
    mission, e.g. on its own return: fleet.mission.battery_return) around ``keepouts`` (the
    first is its column); True when a re-plan was applied (else ``replan_failed``, the fleet
    pauses)."""
    rest = [r for r in remaining(m) if m.vehicles[r].link_ok and m.ctl_ok[r]]
    if not rest or m.replanner is None or not keepouts:
        _fail(m, vid, "no vehicle left to re-plan" if not rest else "no re-planner")
        return False
    m.keepouts.extend(keepouts[1:])
    n = len(m.replans)
    await _replan(m, vid, rest, keepouts[0])
    return len(m.replans) > n


def _fail(m: FleetMission, vid: str, why: str) -> None:
    m.emit("replan_failed", f"no re-plan after {vid} left: {why}; the fleet pauses",
           vid, logging.ERROR, reason=why)
    m.pause("dropout")


async def _replan(m: FleetMission, vid: str, rest: list[str], ko: Keepout) -> None:
    t_drop = m.clock.now_s()
    paused_by_us = vid in m.dropout_paused
    if not m.clock.paused and _conflict_ahead(m, ko, 0.0):
        m.pause("dropout: the others' plans come near its position")
        paused_by_us = True
    try:
        for attempt in (1, 2):  # a splice missed: once more, from the fleet paused (cannot miss)
            if attempt == 2 and not m.clock.paused and m.phase == "executing":
                m.pause("re-planning: the first re-plan missed its splice")
                paused_by_us = True
            res = await _replan_once(m, vid, rest, ko, attempt)
            if res is not None:
                break
        else:
            return
    finally:
        m.keepouts.append(ko)
        m.dropout_paused.discard(vid)
    m.emit("replanned", f"re-planned {', '.join(sorted(res.trajectories))}: "
           f"{res.added_time_s:+.0f} s, coverage {res.coverage_reachable:.1%} reachable "
           f"(full plan {res.coverage_full:.1%}); 'return' refuses it", level=logging.WARNING,
           **res.summary(),
           drop_to_applied_s=round(m.clock.now_s() - t_drop, 3),
           splice_in_s=round(res.t_splice_s - m.clock.state().tau_s, 3))
    m.replans.append(res.summary())
    if paused_by_us and m.phase == "paused" and not m.monitor.blocking_reasons():
        m.clock.resume()
        m.set_phase("executing")
        m.emit("resumed", "resuming on the re-planned trajectories")
    from fleet.mission.refine import _wanted, refine
    if _wanted(m, res):  # stopped by its work budget: refined from further ahead
        m.spawn(refine(m, vid))


async def _replan_once(m: FleetMission, vid: str, rest: list[str], ko: Keepout,
                       attempt: int) -> ReplanResult | None:
    """One re-plan, applied when it arrives before its splice time; None (an event says why,
    and after the last attempt the fleet pauses) otherwise."""
    if m.clock.paused:  # re-planned from where the fleet stops
        await asyncio.sleep(max(0.0, m.clock.ramp_end_s() - m.clock.now_s()))
        t_s = m.clock.state().tau_s
    else:
        t_s = m.clock.state().tau_s + m.tol.replan_splice_lead_s
    states = {}
    for r in rest:
        traj = m.generators[r].trajectory
        states[r] = (np.asarray(traj.position(t_s)), np.asarray(traj.derivative(t_s, 1)),
                     np.asarray(traj.derivative(t_s, 2)))
    done = captures_done(m, rest, t_s)
    m.emit("replan_started", f"re-planning {', '.join(rest)} without {', '.join(m.dropped)} "
           f"from mission time {t_s:.1f} s", vehicles=rest, t_splice_s=t_s, attempt=attempt)
    plan = dataclasses.replace(m.plan, vehicles=[m.vplans[v] for v in m.ids])
    request = {"plan": plan, "done": done, "states": states, "t_splice_s": t_s,
               "dropped": sorted(m.dropped), "keepouts": [ko, *m.keepouts]}
    assert m.replanner is not None
    t0 = m.clock.now_s()  # the injected clock: virtual in virtual-time flights
    try:
        res = await asyncio.wait_for(m.replanner(request), m.tol.replan_timeout_s)
    except Exception as err:  # the fleet pauses (today's behaviour)
        _fail(m, vid, f"{type(err).__name__}: {err}")
        return None
    tau = m.clock.state().tau_s
    if m.clock.paused and m.clock.stopped and abs(tau - t_s) < 1e-9:
        pass  # stopped where it was planned from: applied, the resume continues on it
    elif tau >= t_s - 1.0 / m.tol.setpoint_rate_hz:
        why = (f"the re-plan took {m.clock.now_s() - t0:.1f} s and missed its splice time "
               f"{t_s:.1f} s (mission time {tau:.1f} s)")
        if attempt == 1:
            m.emit("replan_retry", f"{why}: pausing and re-planning from where the fleet "
                   "stops", vid, logging.WARNING)
        else:
            _fail(m, vid, why)
        return None
    apply(m, res)
    return res


def _status(m: FleetMission) -> dict[str, Any]:
    """What status shows: dropped vehicles and the re-plans (JSON-ready)."""
    return {"dropped": {k: {kk: (round(vv, 3) if isinstance(vv, float) and math.isfinite(vv)
                                 else vv) for kk, vv in d.items()}
                        for k, d in m.dropped.items()},
            "replans": list(m.replans), "sortie_replans": list(m.sorties.replans)}
