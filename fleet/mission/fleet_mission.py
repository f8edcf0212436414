"""FleetMission: fly a plan on the fleet (the object ``reconfleet fly`` and the daemon drive).

Sequence of ``run()``: take off (every vehicle to its start point: the trajectory's position at
t = 0, at rest above its launch point at its staggered altitude), stream the start point for more
than a second, switch every vehicle to OFFBOARD (confirmed from telemetry), wait until all hover
within ``hover_tolerance_m``, start the mission clock, stream the plan (captures included; the
planned return legs are part of the trajectory), land every vehicle and wait until all are
disarmed on the ground.

Concurrency: one TaskGroup for the lifetime of ``run()`` holds the setpoint loop, the safety
monitor, the telemetry logger and every camera action; cancelling ``run()`` cancels them all (and
holds every airborne vehicle). The setpoints go out from a thread of their own
(``fleet.stream.ticker``, ``FlightTolerances.setpoint_thread``): each round runs through the
dead-man (``DeadMan.stream_round``: nothing once it tripped) and each vehicle's under its
``VehicleRun.send_lock``; the loop's side at the same rate beats the dead-man and starts the
captures due. The dead-man thread watches the event loop. The mission's
state (phase, one ``VehicleRun`` per vehicle, clocks, monitor, captures) and the primitives the
phases use are in ``fleet.mission.core.MissionCore``, which this class extends; what it watches
while flying (monitor and telemetry loops) is in ``fleet.mission.watch``; the phases in
``fleet.mission.phases`` (connection: ``fleet.mission.connect``); the sequence and the safe end in
``fleet.mission.sequence``. The phase is a ``fleet.mission.state.FleetPhase`` moved only along
its transition table. The daemon drives it through ``fleet.mission.handle.MissionHandle`` and reads
``fleet_snapshot()``.

Commands (same loop, while ``run()`` runs; fleet.mission.commands): ``pause()`` / ``resume()``
(clock ramps), ``await hold()`` (pause, then PX4 Hold), ``await abort()`` (Hold now, then planned
return and land), ``await return_home()``, ``await land()``. The awaitable commands return once
the mission has switched to the requested phase, not when the vehicles have landed; ``run()``
returns then.

Planned return (abort / return home): every controllable vehicle climbs vertically to its own
transit altitude (ordered as the vehicles are now, ``d_safe + margin`` apart), all fly level to
above their launch points, descend to their start altitude, then land. Legs are synchronised
(each leg starts when every vehicle finished the previous one), so the level legs never share an
altitude. PX4 RTL is not used: it sends every vehicle to the same return altitude.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
from typing import Any

from fleet.errors import FleetError
from fleet.mission.commands import _abort, _ask, _hold, _resume
from fleet.mission.connect import _connect_fleet
from fleet.mission.core import MissionCore
from fleet.mission.dropout import _start as start_dropout
from fleet.mission.flight_watch import watch_in_flight
from fleet.mission.handle import FleetSnapshot
from fleet.mission.phases import _build_return_legs
from fleet.mission.report import _build_result, _build_snapshot
from fleet.mission.sequence import _fly_sequence, _safe_end
from fleet.mission.setpoint_round import PreparedRound, _send_round
from fleet.mission.state import FleetPhase
from fleet.mission.types import FlightResult
from fleet.mission.vehicle_run import StreamMode
from fleet.mission.watch import _monitor_loop, _telemetry_loop
from fleet.safety.preflight import preflight as run_preflight
from fleet.stream.clock import ClockState, Tick
from fleet.stream.off_beat import BEAT_PHASE
from fleet.stream.ticker import TickThread

log = logging.getLogger(__name__)
P = FleetPhase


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


class FleetMission(MissionCore):
    """A plan flown on the fleet (see the module docstring); a
    ``fleet.mission.handle.MissionHandle``."""

    prepared: PreparedRound | None = None  # the setpoint thread's round while run() runs
    stream_priority: str | None = None  # what the setpoint thread got (thread_priority)

    # --- connect / preflight -------------------------------------------------------------
    async def connect(self) -> None:
        """Connect every vehicle (in parallel); ``ConnectionFailed`` names the ones missing."""
        await _connect_fleet(self)

    async def preflight(self) -> None:
        if self.sorties.resumed_in_swap:  # fleet.mission.sortie_resume: checked on resume
            self.set_phase(P.PREFLIGHT)
            self.emit("swap_resumed", f"continuing in SWAP before sortie {self.sorties.index + 2}"
                      f" of {self.sorties.n} at mission clock {self.sorties.offset_s:.1f} s; "
                      "the preflight runs on resume", level=logging.WARNING,
                      next_sortie=self.sorties.index + 2, mission_clock_s=self.sorties.offset_s)
            self.set_phase(P.SWAP)
            return
        self.set_phase(P.PREFLIGHT)
        try:
            await run_preflight(self.vehicles, self.launch_enu, self.plan.origin, self.tol)
        except FleetError as err:
            self.emit("preflight_failed", str(err), level=logging.ERROR,
                      failures=getattr(err, "failures", {}))
            self.set_phase(P.FAILED)
            raise
        self.emit("preflight_ok", "preflight passed on every vehicle", failsafe_params={
            vid: v.failsafe_report for vid, v in self.vehicles.items()})

    # --- commands (fleet.mission.commands) ------------------------------------------------
    def resume(self) -> None:
        """Resume after a pause; re-enters offboard for vehicles we held. Raises
        ``CommandFailed`` when a vehicle is not controllable or a safety condition holds."""
        _resume(self)

    async def hold(self, reason: str = "operator") -> None:
        """Pause the clock, and once mission time stopped, PX4 Hold on every vehicle (refused
        once landing: a Hold would stop the vehicles' descent; refused during the take-off: on
        the ground the arm and take-off followed it anyway, in the climb the take-off timed out
        in Hold and the flight failed)."""
        await _hold(self, reason)

    async def abort(self) -> None:
        """Hold now, then the planned return legs, then land (ends ABORTED)."""
        await _abort(self)

    async def return_home(self) -> None:
        await _ask(self, "return")

    def drop(self, vehicle_id: str, reason: str = "operator") -> None:
        """``vehicle_id`` leaves the mission for good; the others are re-planned and fly on
        (fleet.mission.dropout). Raises ``CommandFailed`` when refused."""
        start_dropout(self, vehicle_id, reason)

    async def land(self) -> None:
        await _ask(self, "land")

    # --- the run ----------------------------------------------------------------------------
    async def run(self) -> FlightResult:
        if not any(r.generator is not None for r in self.runs.values()):
            raise FleetError("connect() first")
        self.bind_loop()
        self.deadman.start()
        self.prepared = PreparedRound(self, self.tol.setpoint_prepared_max_late_s,
                                      self.tol.setpoint_send_gil_held) \
            if self.tol.setpoint_prepare else None
        stream = TickThread(self.clock, self.tol.setpoint_rate_hz, self._thread_round,
                            self.tol.late_tick_s, self.tol.gil_switch_interval_s,
                            prepare=self.prepared.prepare if self.prepared else None,
                            send_first=self._thread_send_first if self.prepared else None,
                            sched_policy=self.tol.setpoint_sched_policy,
                            sched_priority=self.tol.setpoint_sched_priority,
                            sched_fallback_nice=self.tol.setpoint_sched_fallback_nice,
                            sched_others=self.tol.setpoint_sched_others) \
            if self.tol.setpoint_thread and not self.virtual_time else None
        try:
            try:
                async with asyncio.TaskGroup() as tg:
                    self._tg = tg
                    loops = [tg.create_task(self._setpoint_loop() if stream is None
                                            else self._loop_beat(stream)),
                             tg.create_task(_monitor_loop(self)),
                             tg.create_task(_telemetry_loop(self)),
                             # the single-autopilot guard in flight (GLOBAL_POSITION_INT)
                             tg.create_task(watch_in_flight(self))]
                    if stream is not None:
                        if self.tol.setpoint_gc_freeze:
                            gc.collect()  # before the stream: one full pass, then none of
                            gc.freeze()  # today's objects is looked at by a later pass
                        stream.start()
                        if self.tol.loop_off_beat and stream.t0_s is not None:
                            self.off_beat.start(stream.t0_s, 1.0 / stream.rate_hz)
                    try:
                        await self._sequence()
                    finally:
                        if stream is not None:
                            stream.stop()  # nothing is sent after this (fleet.stream.ticker)
                        for t in loops:
                            t.cancel()
            except BaseExceptionGroup as group:
                raise _unwrap(group) from group
        except BaseException as err:
            if isinstance(err, Exception) and self.armed_once and not self.safe_end_done \
                    and not self.phase.terminal:
                # a loop of the TaskGroup failed: no setpoints any more, land in place
                await asyncio.shield(_safe_end(self, err, setpoints=False))
            if self.phase not in (P.LANDED, P.ABORTED):
                self.set_phase(P.FAILED)
                self.emit("failed", f"mission failed: {err!r}", level=logging.ERROR)
                if not self.safe_end_done:  # cancelled: whoever cancelled owns the vehicles
                    await asyncio.shield(self._safe_stop())
            raise
        finally:
            if stream is not None:
                stream.stop()
                self.off_beat.stop()
                self.stream_priority = f"{stream.priority_applied}; others raised: " \
                    f"{stream.others_raised}"
                if self.tol.setpoint_gc_freeze:
                    gc.unfreeze()
            self._tg = None
            self.deadman.stop()
        return self.result()

    async def _safe_stop(self) -> None:
        with contextlib.suppress(Exception):
            airborne = [v for v in self.vehicles.values() if v.in_air and v.link_ok]
            await asyncio.gather(*(v.hold() for v in airborne), return_exceptions=True)

    async def _sequence(self) -> None:
        await _fly_sequence(self)

    async def _setpoint_loop(self) -> None:
        """The setpoints on the event loop (``FlightTolerances.setpoint_thread`` off)."""
        async for tick in self.clock.ticks(self.tol.setpoint_rate_hz, self.tol.late_tick_s):
            if not self.deadman.beat():
                self.stall.handle()
                continue
            self._send_setpoints(tick.now_s, tick.state)
            self._captures_due(tick.state.tau_s)

    async def _loop_beat(self, stream: TickThread) -> None:
        """With the setpoint thread: the event loop's side at the same rate (the dead-man's
        beat, a dead-man trip, the captures due); raises what ended the thread."""
        # a quarter period after the setpoint thread's deadlines (fleet.stream.off_beat)
        t0_s = self.off_beat.next_after(stream.t0_s, BEAT_PHASE) \
            if stream.t0_s is not None and self.off_beat.grid is not None else None
        async for tick in self.loop_clock.ticks(self.tol.setpoint_rate_hz, self.tol.late_tick_s,
                                                t0_s):
            if stream.failed is not None:
                raise FleetError(f"the setpoint thread failed: {stream.failed!r}") \
                    from stream.failed
            if not self.deadman.beat():
                self.stall.handle()
                continue
            self._captures_due(self.clock.state_at(tick.now_s).tau_s)

    def _thread_send_first(self, deadline_s: float, woke_s: float) -> float | None:
        """The setpoint thread's first act after a wake-up: the setpoints prepared for
        ``deadline_s`` that are still valid, kept from a trip by the gate or the dead-man's round
        (nothing once tripped: fleet.safety.deadman); the
        time they left (None: none sent). ``_thread_round`` sends the rest."""
        prepared = self.prepared
        assert prepared is not None
        # one check for the whole round when nothing changed (PreparedRound.send_whole), else
        # each vehicle's checks through the dead-man's round
        if prepared.send_whole(deadline_s, woke_s):
            return self.clock.now_s()
        prepared.arm(deadline_s, woke_s)
        if self.deadman.stream_round(prepared.send_first) and prepared.first_sent:
            return self.clock.now_s()
        return None

    def _thread_round(self, tick: Tick) -> float | None:
        """The setpoint thread's tick: one round through the dead-man (nothing once tripped) of
        what ``_thread_send_first`` did not send; the time the round's setpoints left (None:
        none sent by this round)."""
        prepared = self.prepared
        if prepared is None:
            if self.deadman.stream_round(lambda: self._send_setpoints(tick.now_s, tick.state)):
                return self.clock.now_s()
            return None
        if not prepared.rest(tick):  # send_first sent every streaming vehicle's
            return None
        if self.deadman.stream_round(lambda: prepared.send(tick)) and prepared.last_sent:
            return self.clock.now_s()
        return None

    def _captures_due(self, tau_s: float) -> None:
        if self.phase in (P.EXECUTING, P.PAUSED) and self.clock.started:
            for vid, kind, k in self.captures.due(tau_s):
                if self.runs[vid].stream == StreamMode.PLAN or kind == "trigger":
                    self.spawn(self._capture_action(vid, kind, k, tau_s))

    def _send_setpoints(self, now_s: float, st: ClockState) -> None:
        """Every streaming vehicle's setpoint for ``now_s`` (``st``: the mission clock then),
        from the loop or the dead-man's bridge (fleet.mission.setpoint_round._send_round)."""
        _send_round(self, now_s, st)

    def _bridge_setpoints(self) -> None:
        """The dead-man thread's round during a short loop stall (fleet.safety.deadman): the same
        setpoints the loop would send now."""
        now_s = self.clock.now_s()
        self._send_setpoints(now_s, self.clock.state_at(now_s))

    async def _capture_action(self, vid: str, kind: str, k: int, tau_s: float) -> None:
        try:
            await self.captures.run_action(self.vehicles[vid], kind, k, tau_s)
        except Exception as err:  # a camera problem must not end the flight
            self.emit("capture_failed", f"capture {k}: {err!r}", vid, logging.WARNING)

    # --- planned return --------------------------------------------------------------------
    def build_return(self, vids: list[str]) -> None:
        """Plan the synchronised return legs of ``vids`` (see the module docstring)."""
        _build_return_legs(self, vids)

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
        return _build_result(self)

    def fleet_snapshot(self) -> FleetSnapshot:
        """The mission now, typed (``fleet.mission.handle.FleetSnapshot``)."""
        return _build_snapshot(self)

    def snapshot(self) -> dict[str, Any]:
        """``fleet_snapshot().as_dict()``: the JSON-ready form the daemon's payloads read."""
        return _build_snapshot(self).as_dict()
