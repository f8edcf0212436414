"""FleetMission: fly a plan on the fleet (the object ``reconfleet fly`` and the daemon drive).

Sequence of ``run()``: take off (every vehicle to its start point: the trajectory's position at
t = 0, at rest above its launch point at its staggered altitude), stream the start point for more
than a second, switch every vehicle to OFFBOARD (confirmed from telemetry), wait until all hover
within ``hover_tolerance_m``, start the mission clock, stream the plan (captures included; the
planned return legs are part of the trajectory), land every vehicle and wait until all are
disarmed on the ground.

Concurrency: one TaskGroup for the lifetime of ``run()`` holds the setpoint loop, the safety
monitor, the telemetry logger and every camera action; cancelling ``run()`` cancels them all (and
holds every airborne vehicle). The dead-man thread watches the setpoint loop. What it watches
while flying (monitor and telemetry loops) is in ``fleet.flight_watch``; the phases (connection
included) in ``fleet.flight_phases``.

Commands (same loop, while ``run()`` runs): ``pause()`` / ``resume()`` (clock ramps), ``await
hold()`` (pause, then PX4 Hold), ``await abort()`` (Hold now, then planned return and land),
``await return_home()``, ``await land()``. The awaitable commands return once the mission has
switched to the requested phase, not when the vehicles have landed; ``run()`` returns then.

Planned return (abort / return home): every controllable vehicle climbs vertically to its own
transit altitude (ordered as the vehicles are now, ``d_safe + margin`` apart), all fly level to
above their launch points, descend to their start altitude, then land. Legs are synchronised
(each leg starts when every vehicle finished the previous one), so the level legs never share an
altitude. PX4 RTL is not used: it sends every vehicle to the same return altitude.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from fleet import flight_watch
from fleet.captures import CameraControl, CaptureScheduler
from fleet.clock import Clock, ClockState
from fleet.config import FleetConfig, VehicleConfig
from fleet.deadman import DeadMan
from fleet.errors import CommandFailed, FleetError
from fleet.flight_phases import (
    MANUAL_MODES,
    build_return_legs,
    connect_fleet,
    send_hover_now,
    start_offboard_streaming,
)
from fleet.flight_types import FlightEvent, FlightResult, TrackingStats, match_vehicles
from fleet.monitor import SafetyMonitor, VehicleSample
from fleet.preflight import preflight as run_preflight
from fleet.records import MissionRecorder
from fleet.setpoints import SetpointGenerator, Trajectory
from fleet.vehicle import Vehicle
from planner.params import FlightTolerances, SafetyParams

log = logging.getLogger(__name__)
PHASES = ("idle", "connecting", "preflight", "takeoff", "executing", "paused", "returning",
          "landing", "landed", "aborted", "failed", "recovering", "swap")


def _unwrap(group: BaseExceptionGroup) -> BaseException:
    """The error a TaskGroup wrapped: the first FleetError, else the first exception."""
    flat: list[BaseException] = []

    def walk(g: BaseExceptionGroup) -> None:
        for e in g.exceptions:
            if isinstance(e, BaseExceptionGroup):
                walk(e)
            else:
                flat.append(e)

    walk(group)
    for e in flat:
        if isinstance(e, FleetError):
            return e
    return flat[0] if flat else group


class FleetMission:
    def __init__(self, plan: Any, fleet: FleetConfig, tol: FlightTolerances,
                 safety: SafetyParams, recorder: MissionRecorder | None = None,
                 clock: Clock | None = None) -> None:
        self.plan = plan
        self.fleet = fleet
        self.tol = tol
        self.safety = safety
        self.recorder = recorder
        self.clock = clock or Clock(pause_decel_s=tol.pause_decel_s,
                                    resume_accel_s=tol.resume_accel_s)
        self.pairs: list[tuple[Any, VehicleConfig]] = match_vehicles(plan, fleet)
        self.ids = [vc.id for _, vc in self.pairs]
        from fleet.sorties import SortieRun  # a plan with sorties: fleet.sorties

        self.sorties = SortieRun(plan)
        split = bool(getattr(plan, "sorties", None))
        self.vplans = {vc.id: self.sorties.current.vehicle(vc.id) if split else vp
                       for vp, vc in self.pairs}
        self.launch_enu = {vc.id: np.asarray(vc.launch_enu_m if vc.launch_enu_m is not None
                                             else vp.launch_enu, dtype=np.float64)
                           for vp, vc in self.pairs}
        self.vehicles: dict[str, Vehicle] = {vc.id: Vehicle(vc, tol) for _, vc in self.pairs}
        self.on_event: list[Callable[[FlightEvent], None]] = []
        self.phase = "idle"
        self.monitor = SafetyMonitor(self.ids, safety, tol)
        self.cameras: dict[str, CameraControl] = {}
        self.captures = CaptureScheduler(plan.origin, self.cameras, tol.capture_timeout_s,
                                         record=recorder.capture if recorder else None)
        for vid, vp in self.vplans.items():
            self.captures.add_vehicle(vid, list(vp.captures))
        period_s = 1.0 / tol.setpoint_rate_hz
        self.deadman = DeadMan(list(self.vehicles.values()), tol.deadman_stall_s,
                               on_trip=self._deadman_tripped_threadsafe,
                               bridge=self._bridge_setpoints,
                               bridge_after_s=tol.stall_bridge_after_ticks * period_s,
                               bridge_period_s=period_s)
        self.generators: dict[str, SetpointGenerator] = {}
        self.tracking = {vid: TrackingStats() for vid in self.ids}
        self.events: list[FlightEvent] = []
        # what the setpoint loop does per vehicle: None (not streaming), "hover", "plan", "return"
        self.stream: dict[str, str | None] = dict.fromkeys(self.ids)
        self.hover_enu: dict[str, np.ndarray] = {}
        self.ctl_ok: dict[str, bool] = dict.fromkeys(self.ids, True)  # not taken by an operator
        self.held_by_us: set[str] = set()
        # left offboard because an autopilot failsafe put it in Hold (not an RC pilot): an
        # operator's resume may take it back (fleet.recovery.rejoin); value: its mode then
        self.failsafe_held: dict[str, str] = {}
        self.rejoin_clock: Clock | None = None
        self.rejoin_gens: dict[str, SetpointGenerator] = {}
        self.rejoin_paths: dict[str, Trajectory] = {}
        self.offboard_ok: set[str] = set()  # confirmed OFFBOARD by us, still streaming
        self.return_clock: Clock | None = None
        self.return_paths: dict[str, Trajectory] = {}
        self.return_gens: dict[str, SetpointGenerator] = {}
        self._request: str | None = None
        # failure handling: set once arming was asked for; safe_end ran; injected failures
        # (tests: called with a point name "arm", "takeoff", "offboard", "hover", "execute",
        # "return", "monitor"; raising there is a failure in that phase)
        self.armed_once = False
        self.safe_end_done = False
        self.fault_hook: Callable[[str], None] | None = None
        self._stall_handled = False
        # a dead-man trip during the return legs: fly_return continues them (no operator wait)
        self.return_stalled = False
        self._wake = asyncio.Event()
        self._tg: asyncio.TaskGroup | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.duration_s = max(float(vp.trajectory.duration_s) for vp in self.vplans.values())

    # --- events and phase ----------------------------------------------------------------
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

    def set_phase(self, phase: str) -> None:
        if phase not in PHASES:
            raise ValueError(phase)
        if phase == self.phase:
            return
        old, self.phase = self.phase, phase
        self.emit("phase", f"phase {old} -> {phase}", phase=phase, previous=old)
        if self.recorder is not None:
            self.recorder.state(phase, self.sorties.offset_s + self.mission_time_s)

    # --- connect / preflight -------------------------------------------------------------
    async def connect(self) -> None:
        """Connect every vehicle (in parallel); ``ConnectionFailed`` names the ones missing."""
        await connect_fleet(self)

    async def preflight(self) -> None:
        self.set_phase("preflight")
        try:
            await run_preflight(self.vehicles, self.launch_enu, self.plan.origin, self.tol)
        except FleetError as err:
            self.emit("preflight_failed", str(err), level=logging.ERROR,
                      failures=getattr(err, "failures", {}))
            self.set_phase("failed")
            raise
        self.emit("preflight_ok", "preflight passed on every vehicle", failsafe_params={
            vid: v.failsafe_report for vid, v in self.vehicles.items()})

    def _on_telemetry_change(self, vid: str, stream: str, value: Any) -> None:
        if stream == "status_text":
            self.emit("status_text", f"{getattr(value, 'type', '')}: "
                      f"{getattr(value, 'text', value)}", vid, logging.DEBUG)
        elif stream == "flight_mode":
            mode = self.vehicles[vid].flight_mode
            self.emit("flight_mode", f"flight mode {mode}", vid, logging.DEBUG,
                      flight_mode=mode)
            if vid in self.failsafe_held and mode != self.failsafe_held[vid]:
                # a mode change after the failsafe (an RC pilot, or the autopilot): final
                del self.failsafe_held[vid]

    # --- commands ------------------------------------------------------------------------
    def pause(self, reason: str = "operator") -> None:
        active = self.return_clock if self.phase == "returning" else self.clock
        if active is None or not active.started or active.paused:
            return
        active.pause()
        if self.phase == "executing":
            self.set_phase("paused")
        self.emit("paused", f"pausing ({reason})", reason=reason)

    def resume(self) -> None:
        """Resume after a pause; re-enters offboard for vehicles we held. Raises
        ``CommandFailed`` when a vehicle is not controllable or a safety condition holds."""
        if self.phase == "swap":  # between sorties: fly the next one (fleet.sorties)
            from fleet.sorties import request_next

            request_next(self)
            return
        if self.phase not in ("paused", "returning"):
            raise CommandFailed(f"cannot resume in phase {self.phase}")
        from fleet.recovery import rejoin_candidates, resume_blocking

        rejoin = rejoin_candidates(self)
        blocking = resume_blocking(self, rejoin)
        lost = [vid for vid in self.ids if (not self.ctl_ok[vid] and vid not in rejoin) or
                not self.vehicles[vid].link_ok]
        if blocking or lost:
            why = blocking + [f"{v} not under mission control" for v in lost]
            raise CommandFailed("cannot resume: " + "; ".join(why))
        if self._tg is None:
            raise CommandFailed("cannot resume: the mission is not running")
        self._tg.create_task(self._resume_task(rejoin))

    async def _resume_task(self, rejoin: list[str] | None = None) -> None:
        if rejoin:
            from fleet.recovery import rejoin_vehicles

            if not await rejoin_vehicles(self, rejoin):
                return  # stays paused; the event says why
        if self.held_by_us:
            try:
                held = sorted(self.held_by_us)
                await self._reenter_offboard(held)
                if self.phase == "paused":  # a vehicle carried off its path: a leg back first
                    from fleet.recovery import fly_rejoin_leg, off_plan, rejoin_legs

                    far = off_plan(self, held)
                    if far:
                        await fly_rejoin_leg(self, rejoin_legs(self, far))
            except FleetError as err:  # the vehicles stay in Hold; the mission stays paused
                for vid in self.ids:
                    if self.stream[vid] == "hover":
                        self.stop_stream(vid)
                self.emit("resume_failed", f"cannot resume: {err}", err.vehicle_id,
                          logging.ERROR)
                await self._hold_all("resume failed")
                return
        active = self.return_clock if self.phase == "returning" else self.clock
        if active is not None:
            active.resume()
        if self.phase == "paused":
            self.set_phase("executing")
        self.emit("resumed", "resuming")

    async def hold(self, reason: str = "operator") -> None:
        """Pause the clock, and once mission time stopped, PX4 Hold on every vehicle (refused
        once landing: a Hold would stop the vehicles' descent)."""
        if self.phase in ("landing", "landed", "aborted", "failed", "swap"):
            raise CommandFailed(f"cannot hold in phase {self.phase}")
        self.pause(reason)
        await asyncio.sleep(max(0.0, self.clock.ramp_end_s() - self.clock.now_s()))
        if self.phase in ("landing", "landed", "aborted", "failed"):
            return  # a land (or the end) came meanwhile: never hold a landing vehicle
        await self._hold_all(f"hold ({reason})")

    async def abort(self) -> None:
        if self.phase in ("landed", "aborted", "failed", "idle"):
            raise CommandFailed(f"cannot abort in phase {self.phase}")
        if self.phase != "swap":  # in SWAP every vehicle is on the ground, disarmed
            await self._hold_all("abort")
        await self._ask("abort")

    async def return_home(self) -> None:
        await self._ask("return")

    async def land(self) -> None:
        await self._ask("land")

    async def _ask(self, what: str) -> None:
        if self.phase in ("landed", "aborted", "failed", "idle"):
            raise CommandFailed(f"cannot {what} in phase {self.phase}")
        self._request = what
        self._wake.set()
        for _ in range(200):
            if self.phase in ("returning", "landing", "landed", "aborted", "failed"):
                return
            await asyncio.sleep(0.05)

    async def _hold_all(self, why: str) -> None:
        """PX4 Hold on every reachable vehicle at once; streaming stops first."""
        self.clock.freeze()
        for c in (self.return_clock, self.rejoin_clock):
            if c is not None:
                c.freeze()
        targets = [vid for vid in self.ids if self.stream[vid] is not None]
        for vid in targets:
            self.stop_stream(vid)
        self.held_by_us.update(targets)
        piloted = [vid for vid in self.ids if not self.ctl_ok[vid]
                   and self.vehicles[vid].flight_mode in MANUAL_MODES]
        res = await asyncio.gather(*(self.vehicles[vid].hold() for vid in self.ids
                                     if self.vehicles[vid].link_ok and vid not in piloted),
                                   return_exceptions=True)
        bad = [str(r) for r in res if isinstance(r, BaseException)]
        if self.phase == "executing":
            self.set_phase("paused")
        self.emit("hold", f"Hold commanded on every vehicle: {why}", level=logging.WARNING,
                  failures=bad)

    def stop_stream(self, vid: str) -> None:
        """No more setpoints to ``vid`` (before Hold / Land, or when it left offboard)."""
        self.stream[vid] = None
        self.offboard_ok.discard(vid)

    def _deadman_tripped_threadsafe(self, stall_start_s: float, results: dict[str, str]) -> None:
        loop = self._loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._deadman_tripped, stall_start_s, results)

    def _stalled(self) -> None:
        """The dead-man tripped: see ``fleet.flight_watch.on_stall``."""
        flight_watch.on_stall(self)

    def _deadman_tripped(self, stall_start_s: float, results: dict[str, str]) -> None:
        flight_watch.on_stall(self)
        self.emit("deadman", "event loop stalled: the dead-man commanded Hold on every "
                  "vehicle", level=logging.WARNING, results=results,
                  commanded_after_s=(self.deadman.trip_commanded_s or 0.0) - stall_start_s)
        self.deadman.reset()
        self._stall_handled = False

    # --- the run ----------------------------------------------------------------------------
    async def run(self) -> FlightResult:
        if not self.generators:
            raise FleetError("connect() first")
        self._loop = asyncio.get_running_loop()
        self.deadman.start()
        try:
            try:
                async with asyncio.TaskGroup() as tg:
                    self._tg = tg
                    loops = [tg.create_task(self._setpoint_loop(tg)),
                             tg.create_task(self._monitor_loop()),
                             tg.create_task(self._telemetry_loop())]
                    try:
                        await self._sequence()
                    finally:
                        for t in loops:
                            t.cancel()
            except BaseExceptionGroup as group:
                raise _unwrap(group) from group
        except BaseException as err:
            if isinstance(err, Exception) and self.armed_once and not self.safe_end_done:
                # a loop of the TaskGroup failed: no setpoints any more, land in place
                from fleet.flight_sequence import safe_end
                await asyncio.shield(safe_end(self, err, setpoints=False))
            if self.phase not in ("landed", "aborted"):
                self.set_phase("failed")
                self.emit("failed", f"mission failed: {err!r}", level=logging.ERROR)
                if not self.safe_end_done:  # cancelled: whoever cancelled owns the vehicles
                    await asyncio.shield(self._safe_stop())
            raise
        finally:
            self._tg = None
            self.deadman.stop()
        return self.result()

    async def _safe_stop(self) -> None:
        with contextlib.suppress(Exception):
            airborne = [v for v in self.vehicles.values() if v.in_air and v.link_ok]
            await asyncio.gather(*(v.hold() for v in airborne), return_exceptions=True)

    async def _sequence(self) -> None:
        from fleet.flight_sequence import fly_sequence
        await fly_sequence(self)

    async def _setpoint_loop(self, tg: asyncio.TaskGroup) -> None:
        async for tick in self.clock.ticks(self.tol.setpoint_rate_hz, self.tol.late_tick_s):
            if not self.deadman.beat():
                self._stalled()
                continue
            st = tick.state
            self._send_setpoints(tick.now_s, st)
            if self.phase in ("executing", "paused") and self.clock.started:
                for vid, kind, k in self.captures.due(st.tau_s):
                    if self.stream.get(vid) == "plan" or kind == "trigger":
                        tg.create_task(self._capture_action(vid, kind, k, st.tau_s))

    def _send_setpoints(self, now_s: float, st: ClockState) -> None:
        """Every streaming vehicle's setpoint for ``now_s`` (``st``: the mission clock then)."""
        rst = self.return_clock.state_at(now_s) if self.return_clock else None
        for vid, mode in list(self.stream.items()):
            if mode is None:
                continue
            gen = self.generators[vid]
            if mode == "hover":
                sp = gen.hold_at(self.hover_enu[vid], float(gen.trajectory.yaw(0.0, 0)))
            elif mode == "return" and rst is not None:
                sp = self.return_gens[vid].at(rst)
            elif mode == "rejoin" and self.rejoin_clock is not None:
                sp = self.rejoin_gens[vid].at(self.rejoin_clock.state_at(now_s))
            else:
                sp = gen.at(st)
            try:
                self.vehicles[vid].send_setpoint(sp)
            except Exception as err:
                log.debug("%s: setpoint not sent: %s", vid, err)

    def _bridge_setpoints(self) -> None:
        """The dead-man thread's round during a short loop stall (fleet.deadman): the same
        setpoints the loop would send now."""
        now_s = self.clock.now_s()
        self._send_setpoints(now_s, self.clock.state_at(now_s))

    async def _capture_action(self, vid: str, kind: str, k: int, tau_s: float) -> None:
        try:
            await self.captures.run_action(self.vehicles[vid], kind, k, tau_s)
        except Exception as err:  # a camera problem must not end the flight
            self.emit("capture_failed", f"capture {k}: {err!r}", vid, logging.WARNING)

    def samples(self) -> dict[str, VehicleSample]:
        return flight_watch.samples(self)

    def planned_now(self) -> dict[str, np.ndarray]:
        return flight_watch.planned_now(self)

    def planned_separation(self, n: int = 9) -> dict[tuple[str, str], float]:
        return flight_watch.planned_separation(self, n)

    async def _monitor_loop(self) -> None:
        await flight_watch.monitor_loop(self)

    async def _telemetry_loop(self) -> None:
        await flight_watch.telemetry_loop(self)

    async def _reenter_offboard(self, vids: list[str]) -> None:
        """Stream the current position first, then OFFBOARD (vehicles we put in Hold)."""
        for vid in vids:
            pv = self.vehicles[vid].pos_vel_enu()
            if pv is None:
                raise CommandFailed("no position to resume from", vid)
            self.hover_enu[vid] = pv[0]
            self.stream[vid] = "hover"
            send_hover_now(self, vid)  # re-sent by MAVSDK even when the loop runs late
        await asyncio.sleep(self.tol.offboard_stream_first_s)
        await start_offboard_streaming(self, vids)
        for vid in vids:
            self.stream[vid] = "return" if self.phase == "returning" else "plan"
            self.held_by_us.discard(vid)
            self.offboard_ok.add(vid)

    # --- planned return --------------------------------------------------------------------
    def build_return(self, vids: list[str]) -> None:
        """Plan the synchronised return legs of ``vids`` (see the module docstring)."""
        build_return_legs(self, vids)

    async def close(self) -> None:
        """Release cameras, subscriptions and MAVSDK instances (call from ``finally``)."""
        self.deadman.stop()
        for cam in self.cameras.values():
            cam.close()
        for v in self.vehicles.values():
            await v.close()

    async def __aenter__(self) -> FleetMission:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # --- results ---------------------------------------------------------------------------
    def result(self) -> FlightResult:
        from fleet.flight_types import build_result
        return build_result(self)

    def snapshot(self) -> dict[str, Any]:
        from fleet.flight_types import build_snapshot
        return build_snapshot(self)
