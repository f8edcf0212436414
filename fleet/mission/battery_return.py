"""One vehicle's early, planned return when its battery falls below the plan (issue 14).

``check_battery`` compares every vehicle's live battery with the energy model
(fleet.mission.sorties._SortieRun.planned_pct); a vehicle more than ``live_margin_pct`` below
its planned state calls ``begin``: that vehicle alone flies home, the others keep flying
their plans, and its unvisited tasks go to the dropout re-plan (fleet.mission.dropout: the
vehicle has left the mission, issue 14 part 2 names low battery as a dropout cause).

- **Leaving**: from the decision on the vehicle is one of ``MissionCore.dropped`` (reason
  ``battery below plan``): its captures still to come are not triggered, its monitor
  conditions no longer pause the fleet (``SafetyMonitor.ignored``; its telemetry still counts
  for separation), and ``MissionCore.battery_returns`` holds it (and its re-plan) until it has
  landed and the re-plan is done, so the mission does not end (and land it in place) before.
  PX4 Hold brakes it first; its path starts where it stopped.
- **The return path** (a ``LegPath``, rest to rest): hover while offboard is entered, climb (or
  descend) vertically to a transit altitude ``z_t``, fly level to above its launch point,
  descend to its start altitude, then PX4 Land. ``z_t`` is ``d_safe + separation_margin``
  above the highest point of the other vehicles' remaining plans and of the dropped vehicles'
  keep-out columns, so the level leg passes over everyone. The whole path is checked in time
  against the others' plans (their positions at ``tau + s`` for path time ``s``, the mission
  clock running at rate 1), the other own returns and any other vehicle in the air: every
  sample at least ``planned_separation_m`` away, else ``z_t`` one step higher (``HOME_TRIES``
  times). When no altitude is clear the fleet pauses first and the path is checked against
  where the others stop (the fleet resumes once it is home).
- **Its clock**: the path is streamed at the vehicle's own clock (``VehicleRun.home_clock``,
  StreamMode HOME). A fleet pause (the mission clock ramping to a stop) stops it only when the
  rest of the path comes within the planned separation of where the others stop; a Hold or a
  dead-man stall stops it with the fleet, a resume ramps it on. A fleet-wide return or land
  taken up meanwhile (operator, safe end) takes the vehicle over: it joins the fleet's return
  legs. An RC pilot or an autopilot failsafe taking it ends our return (left to them).
- **The re-plan**, as soon as the path is planned and while the vehicle flies it: the remaining
  vehicles get its unvisited tasks (``fleet.mission.dropout._replan_around``) around the columns
  its return climbs and descends in (from the ground to above ``z_t``, at its stop point and
  over its launch point); the new plans are then checked against the rest of its path (the
  fleet pauses when they come too near). No re-plan when there is no re-planner, in a mission
  split into sorties (fleet.mission.sorties: its tasks of this sortie are not flown, it flies
  the next sortie after the swap) or when the others' plans end before a splice: the others fly
  their own plans, an event says why, and its captures count as planned and not taken.
- **Landing**: at the end of the path, once over its end point (``hover_tolerance_m``, bounded
  by ``hover_timeout_s``), PX4 Land; ``battery_return_landed`` says how far from its launch
  point it came down.

Events: ``battery_below_plan``, ``battery_return`` (path, transit altitude, captures it
leaves), ``battery_return_held``, ``battery_return_landed``, ``battery_return_no_replan``,
``battery_return_taken``, ``battery_return_failed`` (landed where it is), and the dropout's
(``replan_started``, ``replanned``, ``replan_failed``). Status (``battery_status``, in the
snapshot's ``dropout.battery_returns``): per vehicle on its way home, its state, path time left
and whether its re-plan is still running.
"""

from __future__ import annotations

import asyncio
import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.errors import CommandFailed, FleetError
from fleet.link.px4_rules import MANUAL_MODES
from fleet.mission import dropout
from fleet.mission.home_path import _clearance_m, _plan_home_path
from fleet.mission.phases import _send_hover_now, _start_offboard_streaming
from fleet.mission.sortie_dropout import _flying
from fleet.mission.sorties import BATTERY_RETURN_REASON
from fleet.mission.vehicle_run import StreamMode
from fleet.stream.clock import Clock
from fleet.stream.setpoints import LegPath, SetpointGenerator
from planner.arrays import FloatArray
from planner.params import ReplanParams
from planner.search import Keepout

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore

log = logging.getLogger(__name__)

_REASON = BATTERY_RETURN_REASON
_END_SETTLE_S = 0.5  # streamed at the path's end before Land
_OFFBOARD_LEAD_S = 1.0  # the path's first hover: offboard entry after its stream starts
_COLUMN_BELOW_GROUND_M = 1.0  # the return columns reach this far below the lowest launch point


def _begin(m: MissionCore, vid: str, detail: dict[str, Any]) -> bool:
    """Start vehicle ``vid``'s own return (see the module docstring); False when it is not on
    its plan under mission control (the caller falls back to the fleet's behaviour)."""
    run = m.runs[vid]
    v = m.vehicles[vid]
    if vid in m.dropped or run.stream != StreamMode.PLAN or not run.offboard_ok \
            or not v.link_ok or v.pos_vel_enu() is None or v.frame is None or not m.running:
        return False
    tau = m.clock.state().tau_s
    m.dropped[vid] = {"reason": _REASON, "t_s": tau, "mono_s": m.clock.now_s()}
    m.battery_returns.add(vid)
    left = _stop_captures(m, vid)
    run.stop_stream()  # PX4 Hold brakes it (_fly_home); its path starts where it stops
    m.monitor.ignored.add(vid)
    m.monitor.active = {(k, vs) for k, vs in m.monitor.active if vid not in vs or len(vs) > 1}
    m.spawn(_fly_home(m, vid, {**detail, "captures_left": left}))
    return True


def _stop_captures(m: MissionCore, vid: str) -> int:
    """No more camera triggers for ``vid``; the number of its captures left untaken."""
    vc = m.captures.per_vehicle.get(vid)
    if vc is None:
        return 0
    left = len(vc.captures) - vc.next_trigger
    vc.captures = vc.captures[:vc.next_trigger]
    vc.next_point = min(vc.next_point, vc.next_trigger)
    return left


async def _stopped(m: MissionCore, vid: str) -> FloatArray:
    """Where ``vid`` has stopped in Hold ((3,) plan ENU), bounded by ``hover_timeout_s``."""
    v = m.vehicles[vid]

    def stopped() -> bool:
        pv = v.pos_vel_enu()
        return pv is not None and float(np.linalg.norm(pv[1])) <= m.tol.hover_speed_max_mps

    if not await m.wait_until(stopped, m.tol.hover_timeout_s):  # still moving: where it is
        await m.wait_until(lambda: v.pos_vel_enu() is not None, math.inf)
    pv = v.pos_vel_enu()
    assert pv is not None
    return np.asarray(pv[0], dtype=np.float64)


async def _fly_home(m: MissionCore, vid: str, detail: dict[str, Any]) -> None:
    """Hold, plan the path from where it stopped, stream it, land, then hand the vehicle's
    tasks to the re-plan; never raises but for cancellation."""
    run = m.runs[vid]
    v = m.vehicles[vid]
    paused_by_us = replanning = False
    try:
        try:
            await v.hold()
            pos = await _stopped(m, vid)
            lead = m.tol.offboard_stream_first_s + _OFFBOARD_LEAD_S
            path, z_t, clear = _plan_home_path(m, vid, pos, m.clock.state().tau_s, lead, False)
            if not clear:  # the others stop first; the path is checked against where they stop
                m.pause(f"battery return of {vid}: no transit altitude clear of the others")
                paused_by_us = True
                await asyncio.sleep(max(0.0, m.clock.ramp_end_s() - m.clock.now_s()))
                path, z_t, clear = _plan_home_path(m, vid, pos, m.clock.state().tau_s, lead, True)
            if m.phase not in ("executing", "paused"):
                return  # a fleet-wide return / land / safe end has taken it over
            if v.frame is None:
                raise FleetError("no local frame to stream the return in", vid)
            gen = SetpointGenerator(vid, path, v.frame, run.gen.drag_per_s)
            gen.acc_xy_gain = run.gen.acc_xy_gain
            run.home_path, run.home_gen, run.hover_enu = path, gen, pos
            run.home_clock = Clock(m.clock.time_source, m.tol.pause_decel_s,
                                   m.tol.resume_accel_s)
            m.emit("battery_return", f"{vid} returns home alone ({_REASON}), via {z_t:.1f} m "
                   f"in {path.duration_s:.0f} s; the others fly on; its "
                   f"{detail['captures_left']} captures still to come go to the re-plan now",
                   vid, logging.WARNING, transit_alt_m=round(z_t, 2),
                   duration_s=round(path.duration_s, 2), fleet_paused=paused_by_us,
                   separated=clear, **detail)
            m.battery_returns.add(_replan_token(vid))  # the re-plan runs meanwhile
            m.spawn(_replan_task(m, vid, pos, z_t, path, int(detail["captures_left"])))
            replanning = True
            run.home_clock.start()
            run.stream = StreamMode.HOME
            _send_hover_now(m, vid)
            await asyncio.sleep(m.tol.offboard_stream_first_s)
            await _start_offboard_streaming(m, [vid])
            run.offboard_ok = True
        except FleetError as err:  # no path home under offboard: land where it is
            m.emit("battery_return_failed", f"{vid}: its planned return failed ({err}): "
                   "landing where it is", vid, logging.ERROR)
            _clear_path(m, vid)
            if not replanning:  # (else the re-plan task counts them)
                m.captures_not_flown += int(detail["captures_left"])
        else:
            end = path.position(path.duration_s)
            deadline = None
            held: list[bool] = [False, False]  # fleet pause seen, our path held for it
            while True:  # the path's end, then over its end point (bounded) before Land
                if m.phase not in ("executing", "paused") or run.home_path is None:
                    return  # a fleet-wide return / land / safe end has taken it over
                if v.flight_mode in MANUAL_MODES or v.failsafe_active:
                    m.emit("battery_return_taken", f"{vid}: an RC pilot or its autopilot's "
                           f"failsafe took it ({v.flight_mode}) on its way home: left to it",
                           vid, logging.WARNING, flight_mode=v.flight_mode)
                    m.runs[vid].controllable = False
                    _clear_path(m, vid)
                    return
                _follow_pause(m, vid, path, held)
                if run.home_clock.state().tau_s >= path.duration_s + _END_SETTLE_S:
                    deadline = deadline or m.clock.now_s() + m.tol.hover_timeout_s
                    pv = v.pos_vel_enu()
                    if m.clock.now_s() > deadline or (pv is not None and float(
                            np.linalg.norm(pv[0] - end)) <= m.tol.hover_tolerance_m and float(
                            np.linalg.norm(pv[1])) <= m.tol.hover_speed_max_mps):
                        break
                await asyncio.sleep(1.0 / m.tol.monitor_rate_hz)
            _clear_path(m, vid)
        await _land(m, vid)
        if paused_by_us and m.phase == "paused" and not m.monitor.blocking_reasons():
            for c in (m.clock, *m.home_clocks()):
                c.resume()
            m.set_phase("executing")
            m.emit("resumed", f"resuming: {vid} is home")
    finally:
        if m.phase in ("executing", "paused") or run.stream != StreamMode.HOME:
            _clear_path(m, vid)  # (else the fleet's return or landing takes its stream over)
        m.battery_returns.discard(vid)


def _follow_pause(m: MissionCore, vid: str, path: LegPath, held: list[bool]) -> None:
    """A fleet pause (the mission clock ramping to a stop): the path flies on when it stays
    clear of where the others stop, else its clock pauses with them (``held``: [pause seen,
    path held]); once the fleet runs again, so does the path (the live monitor watches the
    rest)."""
    run = m.runs[vid]
    c = run.home_clock
    if c is None:
        return
    if m.clock.paused and not held[0]:
        held[0] = True
        tau_stop = m.clock.state_at(m.clock.ramp_end_s()).tau_s
        d = _clearance_m(m, vid, path, c.state().tau_s, tau_stop, True)
        if d < m.safety.planned_separation_m:
            held[1] = True
            c.pause()
            m.emit("battery_return_held", f"{vid}: the fleet pauses and its way home comes "
                   f"{d:.1f} m near where the others stop: it waits with them", vid,
                   logging.WARNING, clearance_m=round(d, 2))
    elif not m.clock.paused and held[0]:
        held[0] = False
        if held[1]:
            held[1] = False
            c.resume()


def _replan_token(vid: str) -> str:
    return f"{vid}/replan"


async def _replan_task(m: MissionCore, vid: str, pos: FloatArray, z_t: float, path: LegPath,
                       captures_left: int) -> None:
    """The re-plan of the others while ``vid`` flies home (``_replan``), then the new plans
    checked against its path (the fleet pauses when they come too near); its captures count as
    not flown when there was no re-plan."""
    try:
        replanned = await _replan(m, vid, pos, z_t)
        run = m.runs[vid]
        if replanned and m.phase == "executing" and run.home_clock is not None:
            d = _clearance_m(m, vid, path, run.home_clock.state().tau_s,
                             m.clock.state().tau_s, False)
            if d < m.safety.planned_separation_m:
                m.pause(f"the re-planned vehicles come {d:.1f} m near {vid}'s way home")
        if not replanned:
            m.captures_not_flown += captures_left
    finally:
        m.battery_returns.discard(_replan_token(vid))


def _clear_path(m: MissionCore, vid: str) -> None:
    run = m.runs[vid]
    if run.stream == StreamMode.HOME:
        run.stop_stream()
    run.home_path = run.home_gen = None
    run.home_clock = None


async def _land(m: MissionCore, vid: str) -> None:
    v = m.vehicles[vid]
    try:
        await v.land()
    except CommandFailed as err:
        m.emit("land_failed", str(err), vid, logging.ERROR)
    t0 = m.clock.now_s()
    # on the ground, as a sample newer than the land command says
    if not await m.wait_until(lambda: not v.in_air and max(v.age_s("in_air"), 0.0)
                              < m.clock.now_s() - t0, m.tol.land_timeout_s):
        m.emit("land_timeout", f"{vid} not on the ground {m.tol.land_timeout_s:.0f} s "
               "after its battery return", vid, logging.ERROR)
        return
    pv = v.pos_vel_enu()
    off = None if pv is None else float(np.linalg.norm(pv[0][:2] - m.launch_enu[vid][:2]))
    m.emit("battery_return_landed", f"{vid} landed after its battery return"
           + ("" if off is None else f", {off:.1f} m from its launch point"), vid,
           launch_offset_m=None if off is None else round(off, 2))


async def _replan(m: MissionCore, vid: str, pos: FloatArray, z_t: float) -> bool:
    """Its unvisited tasks to the remaining vehicles (fleet.mission.dropout._replan_around),
    around the columns its return climbs and descends in (from the ground to above the transit
    altitude ``z_t``, at ``pos`` and over its launch point); or an event why not. True when
    they were re-planned."""
    why = None
    lead = m.tol.replan_splice_lead_s
    rest = [r for r in dropout.remaining(m) if m.vehicles[r].link_ok and m.runs[r].controllable]
    if m.phase not in ("executing", "paused"):
        why = f"the mission is {m.phase}"
    elif m.replanner is None:
        why = "no re-planner"
    elif m.sorties.has_sorties:
        why = ("a mission split into sorties is not re-planned: its captures of this sortie "
               "are not flown, it flies the next sortie after the swap")
    elif not rest:
        why = "no vehicle left to re-plan"
    elif m.clock.state().tau_s + lead >= m.duration_s:
        why = "the others' plans end before a re-plan could be spliced in"
    if why is not None:
        m.emit("battery_return_no_replan", f"{vid}: no re-plan ({why}); the others fly their "
               "own plans", vid, logging.WARNING, reason=why)
        return False
    ground = float(min(m.launch_enu[r][2] for r in m.ids)) - _COLUMN_BELOW_GROUND_M
    top = z_t + ReplanParams().keepout_top_margin_m
    home = m.launch_enu[vid]
    kos = [Keepout(np.asarray(pos[:2], dtype=np.float64).copy(), ground, top),
           Keepout(np.asarray(home[:2], dtype=np.float64).copy(), ground, top)]
    m.runs[vid].home_keepouts = kos
    m.dropped[vid]["transit_alt_m"] = round(z_t, 2)
    return await dropout._replan_around(m, vid, kos)


def _check_battery(m: MissionCore) -> None:
    """The live battery against the model (fleet.mission.sorties._SortieRun.planned_pct), from
    the monitor loop: a vehicle more than ``live_margin_pct`` below its plan returns alone
    (``begin``), once per sortie; one not on its plan under mission control makes the fleet
    fly its planned return (every vehicle)."""
    s = m.sorties
    if m.phase != "executing" or not m.clock.started:
        return
    if s.index not in s.battery_start_pct:  # for the sortie figures (report)
        s.battery_start_pct[s.index] = {vid: v.battery_pct for vid, v in m.vehicles.items()}
    if s.battery.capacity_wh is None:
        return
    tau = m.clock.mission_time_s
    for vid in _flying(m):  # (not those without a part in this sortie)
        if vid in s.battery_returned:
            continue
        want = s.planned_pct(vid, tau)
        have = m.vehicles[vid].battery_pct
        if want is None or not math.isfinite(have) or have >= want - s.battery.live_margin_pct:
            continue
        s.battery_returned.add(vid)
        detail = {"battery_pct": have, "planned_pct": round(want, 1), "sortie": s.index + 1}
        alone = _begin(m, vid, detail)
        m.emit("battery_below_plan", f"battery {have:.0f} % is more than "
               f"{s.battery.live_margin_pct:g} % below the planned {want:.0f} % at "
               f"t = {tau:.0f} s: " + ("it returns alone now (before the reserve)" if alone
                                       else "not on its plan: the fleet returns now"),
               vid, logging.WARNING, alone=alone, **detail)
        if not alone:
            m.requests.post("return")
            return


def _battery_status(m: MissionCore) -> dict[str, Any]:
    """Per vehicle on its own return: path time done and left (JSON-ready)."""
    out: dict[str, Any] = {}
    for vid in sorted(m.battery_returns):
        run = m.runs[vid]
        if run.home_path is not None and run.home_clock is not None:
            s = run.home_clock.state().tau_s
            out[vid] = {"state": "returning", "path_s": round(s, 2),
                        "left_s": round(max(0.0, run.home_path.duration_s - s), 2)}
        else:
            out[vid] = {"state": "landing or re-planning"}
    return out


