"""The state of a fleet mission and the primitive operations every phase uses.

``MissionCore`` holds what a flight knows: the plan and its vehicles, the phase (set only by
``set_phase``, checked against ``fleet.mission.state.PHASE_TRANSITIONS``), one ``VehicleRun`` per
vehicle (``runs``), the clocks, the safety monitor, the captures, the dead-man and the events.
Its public methods are what the phase functions (fleet.mission.phases, sequence, watch, rejoin,
recovery) may do to it: emit an event, set the phase, wait for a condition (``wait_until``, woken
by telemetry and by operator requests), run a task in the mission's TaskGroup, stop streaming to
a vehicle, Hold every vehicle. The operator requests are an object of their own (``requests``, a
fleet.mission.operator_requests.OperatorRequests: post, take, check, wait; its ``_Interrupted``
is re-exported here). Its answer to a ground-process stall is ``stall`` (fleet.mission.stall);
what is measured and planned now is computed in fleet.mission.planned.
``fleet.mission.fleet_mission.FleetMission`` builds the run and the operator commands on it.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.errors import AutopilotEvidence, CommandFailed, FleetError
from fleet.link.config import FleetConfig, VehicleConfig
from fleet.link.protocol import CameraLink, LinkFactory, VehicleLink
from fleet.link.px4_rules import MANUAL_MODES
from fleet.link.vehicle import mavsdk_link
from fleet.mission.captures import _CaptureScheduler, wall_time_of
from fleet.mission.operator_requests import OperatorRequests
from fleet.mission.operator_requests import _Interrupted as _Interrupted
from fleet.mission.planned import _planned_pair_separation, _planned_positions, _vehicle_samples
from fleet.mission.records import MissionRecorder
from fleet.mission.sorties import _SortieRun
from fleet.mission.stall import _StallResponse
from fleet.mission.state import FleetPhase, check_transition
from fleet.mission.types import FlightEvent, match_vehicles
from fleet.mission.vehicle_run import _flags, _VehicleRun, _view
from fleet.params import FlightTolerances
from fleet.safety.deadman import DeadMan
from fleet.safety.monitor import SafetyMonitor, VehicleSample
from fleet.safety.single_autopilot import WatchMargin
from fleet.stream.clock import Clock
from fleet.stream.off_beat import OffBeat
from fleet.stream.send_gate import SendGate
from fleet.stream.time_source import MonotonicTime, TimeSource
from fleet.stream.waits import wait_for_condition
from planner.arrays import FloatArray
from planner.params import SafetyParams

if TYPE_CHECKING:
    from fleet.mission.replanner import _Replanner
    from planner.io import Plan
    from planner.mission import SortieContext
    from planner.search import Keepout

log = logging.getLogger(__name__)
#: how far the mission's time source may be off the event loop's clock (s)
_TIME_SOURCE_SKEW_S = 0.5


class MissionCore:
    """A fleet mission's state and primitives (see the module docstring)."""

    def __init__(self, plan: Plan, fleet: FleetConfig, tol: FlightTolerances,
                 safety: SafetyParams, recorder: MissionRecorder | None = None,
                 clock: Clock | None = None, time_source: TimeSource | None = None,
                 links: LinkFactory = mavsdk_link) -> None:
        """``time_source``: the one clock of the mission (its clocks, the vehicles' telemetry
        times, the dead-man); it must be the event loop's clock (``MonotonicTime`` with
        asyncio's loop, ``fleet.stream.virtual_time.VirtualTime`` with its loop). ``links``
        makes each vehicle's ``VehicleLink`` (default: MAVSDK)."""
        self.plan = plan
        self.fleet = fleet
        self.tol = tol
        self.safety = safety
        self.recorder = recorder
        if recorder is not None:  # a failed record write is named, never raised (records)
            recorder.on_write_error = self._record_failed
        self._loop: asyncio.AbstractEventLoop | None = None
        if time_source is None:
            time_source = clock.time_source if clock is not None else MonotonicTime()
        self.time_source: TimeSource = time_source
        # virtual time (fleet.stream.virtual_time): no thread takes part (no dead-man thread,
        # setpoints from the loop), the loop's clock moves only when it is idle
        self.virtual_time = bool(getattr(time_source, "virtual", False))
        self.clock = clock or Clock(time_source, pause_decel_s=tol.pause_decel_s,
                                    resume_accel_s=tol.resume_accel_s)
        # what the setpoint thread's prepared round depends on bumps this one epoch
        # (fleet.stream.send_gate): the clock's schedule, the runs' stream modes and plan
        # generators (and their inputs), the dead-man's trips; its lock is every run's send lock
        self.gate = SendGate()
        self.clock.gate = self.gate
        # the event loop's own ticks beside the setpoint thread (fleet.mission.fleet_mission):
        # only their timing statistics are read (the loop's lateness, bench/bench_fleet.py)
        self.loop_clock = Clock(self.clock.time_source)
        # the loop's periodic tasks between the setpoint thread's deadlines (fleet.stream.off_beat)
        self.off_beat = OffBeat(self.clock.time_source)
        self.pairs: list[tuple[Any, VehicleConfig]] = match_vehicles(plan, fleet)
        self.ids = [vc.id for _, vc in self.pairs]
        self.sorties = _SortieRun(plan)  # a plan with sorties: fleet.mission.sorties
        split = self.sorties.has_sorties
        self.vplans = {vc.id: self.sorties.current.vehicle(vc.id) if split else vp
                       for vp, vc in self.pairs}
        self.launch_enu = {vc.id: np.asarray(vc.launch_enu_m if vc.launch_enu_m is not None
                                             else vp.launch_enu, dtype=np.float64)
                           for vp, vc in self.pairs}
        self.vehicles: dict[str, VehicleLink] = {vc.id: links(vc, tol, time_source)
                                                 for _, vc in self.pairs}
        self.requests = OperatorRequests()  # the operator's abort / return / land, pending
        self.runs: dict[str, _VehicleRun] = {
            vid: _VehicleRun(vid, self.gate) for vid in self.ids}
        self.on_event: list[Callable[[FlightEvent], None]] = []
        self._phase = FleetPhase.IDLE
        self.monitor = SafetyMonitor(self.ids, safety, tol)
        self.cameras: dict[str, CameraLink] = {}
        self.captures = _CaptureScheduler(plan.origin, self.cameras, tol.capture_timeout_s,
                                         record=recorder.capture if recorder else None)
        if tol.virtual_capture_at_planned_time:  # virtual cameras fire at the planned time
            self.captures.time_of_tau = lambda tau_s: wall_time_of(
                self.clock.state_at, tau_s, self.clock.now_s())
            self.captures.closest_window_s = tol.virtual_capture_window_s
            self.captures.min_interval_s = tol.camera_min_interval_s
        for vid, vp in self.vplans.items():
            self.captures.add_vehicle(vid, list(vp.captures))
        period_s = 1.0 / tol.setpoint_rate_hz
        self.stall = _StallResponse(self)  # a ground-process stall: fleet.mission.stall
        self.deadman = DeadMan(list(self.vehicles.values()), tol.deadman_stall_s,
                               on_trip=self.stall.tripped_threadsafe,
                               # with the setpoint thread the stream bridges a stall itself
                               bridge=None if tol.setpoint_thread else self._bridge_setpoints,
                               bridge_after_s=tol.stall_bridge_after_ticks * period_s,
                               bridge_period_s=period_s, time_fn=time_source.now,
                               thread=not self.virtual_time, gate=self.gate)
        self.events: list[FlightEvent] = []
        self.rejoin_clock: Clock | None = None
        self.return_clock: Clock | None = None
        # failure handling: set once arming was asked for; safe_end ran; injected failures
        # (tests: called with a point name "arm", "takeoff", "offboard", "hover", "execute",
        # "return", "monitor"; raising there is a failure in that phase)
        self.armed_once = False
        self.safe_end_done = False
        self.fault_hook: Callable[[str], None] | None = None
        # a dead-man trip during the return legs: fly_return continues them (no operator wait)
        self.return_stalled = False
        # re-planning when a vehicle drops out (fleet.mission.dropout): the re-planner (a
        # fleet.mission.replanner._Replanner; None: a drop pauses the fleet), dropped vehicles,
        # their keep-outs (planner.search.kernels.Keepout), the re-plans
        self.replanner: _Replanner | None = None
        # a mission with sorties re-split inline after a dropout when there is no planning
        # worker: a planner.mission.SortieContext (fleet.mission.sortie_dropout), else None
        self.sortie_context: SortieContext | None = None
        self.dropped: dict[str, dict[str, Any]] = {}
        self.link_lost_since: dict[str, float] = {}
        self.link_lost_tau: dict[str, float] = {}  # mission time of the link loss
        self.dropout_paused: set[str] = set()  # the fleet paused for its pending dropout
        self.keepouts: list[Any] = []
        # vehicles whose link heard two autopilots (fleet.mission.flight_watch, recovery_guard):
        # landing, out of mission control; when either of them last reported armed / in the air
        self.duplicates: dict[str, AutopilotEvidence] = {}
        self.twin_airborne_s: dict[str, float] = {}
        # per vehicle, how close the in-flight watch's readings came to its thresholds
        self.watch_margin: dict[str, WatchMargin] = {}
        self.replans: list[dict[str, Any]] = []
        # vehicles on their own battery return, until landed and re-planned around
        # (fleet.mission.battery_return): the mission does not end before they are done
        self.battery_returns: set[str] = set()
        # captures of the plan no vehicle will fly (a battery return without a re-plan):
        # still counted as planned in the result
        self.captures_not_flown = 0
        self._phase_changed = asyncio.Event()
        self._tg: asyncio.TaskGroup | None = None
        self.duration_s = max(float(vp.trajectory.duration_s) for vp in self.vplans.values())

    # --- per-vehicle views: the names of the parallel dicts ``runs`` replaced (writable) ------
    stream = _view("stream")  # {vid: StreamMode | None}
    hover_enu = _view("hover_enu", sparse=True)
    ctl_ok = _view("controllable")
    failsafe_held = _view("failsafe_mode", sparse=True)
    generators = _view("generator", sparse=True)
    return_paths = _view("return_path", sparse=True)
    return_gens = _view("return_gen", sparse=True)
    rejoin_paths = _view("rejoin_path", sparse=True)
    rejoin_gens = _view("rejoin_gen", sparse=True)
    tracking = _view("tracking")
    offboard_ok = _flags("offboard_ok")  # {vid with the flag set}
    held_by_us = _flags("held_by_us")

    # --- events and phase ----------------------------------------------------------------
    @property
    def phase(self) -> FleetPhase:
        return self._phase

    @property
    def mission_time_s(self) -> float:
        return self.clock.mission_time_s

    def emit(self, kind: str, message: str, vehicle_id: str | None = None,
             level: int = logging.INFO, **data: Any) -> FlightEvent:
        data.setdefault("mono_s", self.clock.now_s())
        ev = FlightEvent(kind, message, vehicle_id, data, self.sorties.offset_s
                         + self.mission_time_s)
        self.events.append(ev)
        log.log(level, "%s%s", f"{vehicle_id}: " if vehicle_id else "", message)
        if self.recorder is not None:
            self.recorder.event(ev.as_dict())
        for fn in list(self.on_event):
            try:
                fn(ev)
            except Exception:
                log.exception("on_event callback failed")
        return ev

    def _record_failed(self, name: str, error: str) -> None:
        """The recorder could not write ``name`` (fleet.mission.records): a ``record_failed``
        event, on the event loop (the capture manifest is written from a worker thread)."""
        args = ("record_failed", f"cannot write {name} in the mission directory: {error}; the "
                "flight goes on, these records are lost", None, logging.ERROR)
        try:
            asyncio.get_running_loop()
        except RuntimeError:
            if self._loop is not None and not self._loop.is_closed():
                self._loop.call_soon_threadsafe(lambda: self.emit(*args, file=name))
            return
        self.emit(*args, file=name)

    def set_phase(self, phase: str) -> None:
        """The one place the phase changes: ``IllegalPhaseTransition`` for a move the table
        (fleet.mission.state) does not allow, ``ValueError`` for an unknown name."""
        nxt = check_transition(self._phase, phase)
        if nxt is self._phase:
            return
        old, self._phase = self._phase, nxt
        self._phase_changed.set()
        self.emit("phase", f"phase {old} -> {nxt}", phase=nxt.value, previous=old.value)
        if self.recorder is not None and self.recorder.phase_states:
            self.recorder.state(nxt.value, self.sorties.offset_s + self.mission_time_s)

    async def wait_phase(self, phases: frozenset[FleetPhase], timeout_s: float) -> bool:
        """Until the phase is one of ``phases`` (True) or ``timeout_s`` passed (False)."""
        return await wait_for_condition(lambda: self._phase in phases, self._phase_changed,
                                        timeout_s)

    def fault(self, point: str) -> None:
        """The injected-failure hook at ``point`` (tests); raising there fails that phase."""
        if self.fault_hook is not None:
            self.fault_hook(point)

    async def wait_until(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Until ``cond()`` (True) or ``timeout_s`` passed (False). ``cond`` is checked again at
        every telemetry arrival from any vehicle (fleet.link.telemetry.WAKES), at every operator
        request (``requests``) and, for what a clock drives, at least every
        ``tol.wait_recheck_s``."""
        ev = asyncio.Event()
        links = list(self.vehicles.values())
        for v in links:
            v.add_waker(ev)
        self.requests.add_waker(ev)
        try:
            return await wait_for_condition(cond, ev, timeout_s, self.tol.wait_recheck_s)
        finally:
            self.requests.remove_waker(ev)
            for v in links:
                v.remove_waker(ev)

    # --- the run's lifetime ----------------------------------------------------------------
    def bind_loop(self) -> None:
        """Remember the running event loop (the dead-man's thread calls back into it); a
        ``FleetError`` when the mission's time source is not the loop's clock (asyncio's waits
        and the mission clock would disagree)."""
        loop = asyncio.get_running_loop()
        self._loop = loop
        self.stall.bind(loop)
        skew_s = abs(loop.time() - self.time_source.now())
        if skew_s > _TIME_SOURCE_SKEW_S:
            raise FleetError(f"the mission's time source is {skew_s:.1f} s off the event "
                             "loop's clock: use MonotonicTime with asyncio's loop, VirtualTime "
                             "with fleet.stream.virtual_time's")

    @property
    def running(self) -> bool:
        """True while ``run()``'s TaskGroup is open (``spawn`` works)."""
        return self._tg is not None

    def spawn(self, coro: Coroutine[Any, Any, None]) -> asyncio.Task[None]:
        """Run ``coro`` in the mission's TaskGroup; ``CommandFailed`` when it is not running."""
        if self._tg is None:
            coro.close()
            raise CommandFailed("the mission is not running")
        return self._tg.create_task(coro)

    # --- what is measured and planned now (fleet.mission.planned) -------------------------
    def samples(self) -> dict[str, VehicleSample]:
        """The monitor's input: one sample per vehicle with a position (plan ENU)."""
        return _vehicle_samples(self.vehicles, self.tol.heartbeat_timeout_s)

    def planned_now(self) -> dict[str, FloatArray]:
        """Per streaming vehicle, where its setpoints say it should be now ((3,) plan ENU)."""
        return _planned_positions(self.runs, self.clock, self.return_clock, self.rejoin_clock)

    def home_clocks(self) -> list[Clock]:
        """The clocks of the vehicles flying their own return (fleet.mission.battery_return)."""
        return [r.home_clock for r in self.runs.values()
                if r.home_clock is not None and r.home_path is not None]

    def planned_separation(self, n: int = 9) -> dict[tuple[str, str], float]:
        """Per pair (sorted ids) of vehicles both on a planned path (plan or return legs), the
        plan's own minimum distance over the next ``prediction_horizon_s`` of path time."""
        return _planned_pair_separation(self.runs, self.clock, self.return_clock,
                                       self.safety.prediction_horizon_s, n)

    def position_ages_s(self) -> dict[str, float]:
        """Seconds since each vehicle's last position sample arrived (inf: none yet)."""
        return {vid: v.age_s("position_velocity_ned") for vid, v in self.vehicles.items()}

    # --- primitive commands ----------------------------------------------------------------
    def stop_stream(self, vid: str) -> None:
        """No more setpoints to ``vid`` (before Hold / Land, or when it left offboard)."""
        self.runs[vid].stop_stream()

    def flag_duplicate(self, vid: str, ev: AutopilotEvidence) -> None:
        """``vid``'s link hears two autopilots (fleet.mission.flight_watch, recovery_guard): it
        leaves mission control and gets no more setpoints, is never held, and counts as down
        only after a quiet spell (fleet.mission.flight_watch.twins_down)."""
        self.duplicates[vid] = ev
        self.twin_airborne_s[vid] = self.clock.now_s()
        self.runs[vid].controllable = False
        self.stop_stream(vid)

    def keepout_at(self, pos_enu: FloatArray) -> Keepout:
        """The column kept clear below a vehicle that left the plan at ``pos_enu`` ((3,) plan
        ENU, m): planner.mission.drop_keepout down to the lowest launch point, ReplanParams'
        margins (a dropout, a sortie dropout, a vehicle with two autopilots)."""
        from planner.mission import drop_keepout
        from planner.params import ReplanParams

        ground = float(min(self.launch_enu[v][2] for v in self.ids))
        return drop_keepout(np.asarray(pos_enu, dtype=np.float64), ground, ReplanParams())

    async def land_vehicle(self, vid: str) -> None:
        """PX4 Land on ``vid`` now, its setpoint stream stopped first (the daemon's stop
        sequence, daemon.service.keep_landing); ``CommandFailed`` when refused."""
        self.stop_stream(vid)
        await self.vehicles[vid].land()

    def pause(self, reason: str = "operator") -> None:
        """Ramp the active clock (return legs' while returning) to a stop; EXECUTING -> PAUSED."""
        active = self.return_clock if self._phase is FleetPhase.RETURNING else self.clock
        if active is None or not active.started or active.paused:
            return
        active.pause()  # (a vehicle's own return decides for itself: battery_return)
        if self._phase is FleetPhase.EXECUTING:
            self.set_phase(FleetPhase.PAUSED)
        self.emit("paused", f"pausing ({reason})", reason=reason)

    async def hold_all(self, why: str) -> None:
        """PX4 Hold on every reachable vehicle at once; streaming stops first (a vehicle an RC
        pilot flies, or one landing with a second autopilot on its link, is left alone)."""
        self.clock.freeze()
        for c in (self.return_clock, self.rejoin_clock, *self.home_clocks()):
            if c is not None:
                c.freeze()
        for r in self.runs.values():
            if r.stream is not None:
                r.stop_stream()
                r.held_by_us = True
        piloted = [vid for vid in self.ids if not self.runs[vid].controllable
                   and self.vehicles[vid].flight_mode in MANUAL_MODES]
        # a vehicle with two autopilots is landing (a Hold would stop both in the air)
        res = await asyncio.gather(*(self.vehicles[vid].hold() for vid in self.ids
                                     if self.vehicles[vid].link_ok and vid not in piloted
                                     and vid not in self.duplicates),
                                   return_exceptions=True)
        bad = [str(r) for r in res if isinstance(r, BaseException)]
        if self._phase is FleetPhase.EXECUTING:
            self.set_phase(FleetPhase.PAUSED)
        self.emit("hold", f"Hold commanded on every vehicle: {why}", level=logging.WARNING,
                  failures=bad)

    # --- telemetry and the dead-man's bridge (a stall: fleet.mission.stall) ------------------
    def on_telemetry_change(self, vid: str, stream: str, value: Any) -> None:
        """The vehicles' listener (fleet.link.vehicle.Vehicle.add_listener), on the event loop."""
        if vid in self.duplicates and stream in ("armed", "in_air") and value is True:
            # its mixed stream flips between the two autopilots' values (fleet.mission
            # .flight_watch.twins_down): each flip to True is fanned out
            self.twin_airborne_s[vid] = self.clock.now_s()
        if stream == "status_text":
            self.emit("status_text", f"{getattr(value, 'type', '')}: "
                      f"{getattr(value, 'text', value)}", vid, logging.DEBUG)
        elif stream == "flight_mode":
            mode = self.vehicles[vid].flight_mode
            self.emit("flight_mode", f"flight mode {mode}", vid, logging.DEBUG,
                      flight_mode=mode)
            run = self.runs[vid]
            if run.failsafe_mode is not None and mode != run.failsafe_mode:
                # a mode change after the failsafe (an RC pilot, or the autopilot): final
                run.failsafe_mode = None

    def _bridge_setpoints(self) -> None:
        """The dead-man thread's round during a short loop stall (fleet.safety.deadman): the
        setpoints
        the loop would send now. FleetMission sends them; the core has no streams."""
